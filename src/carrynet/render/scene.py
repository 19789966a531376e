"""What the renderer adds to the MuJoCo scene each frame, and where a world point lands in the
image: a camera that follows the payload, a ground grid (so that the motion shows), the
payload's path so far, and the packet markers of :mod:`carrynet.render.markers`.

The ``mujoco`` module is passed in (it is imported only once ``MUJOCO_GL`` is set); the
point sets are plain arrays, computed by the pure functions here.
"""

from __future__ import annotations

import math

import numpy as np

#: The camera: elevation and azimuth (deg), and its distance for N robots, ``a + b N`` (m).
CAM_ELEVATION_DEG, CAM_AZIMUTH_DEG = -50.0, 90.0
CAM_DISTANCE_M = (2.6, 0.3)
GRID_SPACING_M, GRID_HALF_M = 0.5, 4.0
PATH_TOL_M, PATH_WIDTH_PX = 0.005, 3.0
PATH_RGBA, OLD_PATH_RGBA = (0.1, 0.1, 0.1, 1.0), (0.62, 0.62, 0.6, 1.0)
#: The path of the last ``PATH_RECENT_S`` is dark, the older one light (the squares overlap).
PATH_RECENT_S = 20.0
GRID_RGBA = (0.45, 0.45, 0.42, 1.0)
MARKER_RADIUS_M = 0.06


def follow_camera(mujoco, n_robots: int):
    """A free camera looking down at the payload; :func:`aim` moves it every frame."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.elevation, cam.azimuth = CAM_ELEVATION_DEG, CAM_AZIMUTH_DEG
    cam.distance = CAM_DISTANCE_M[0] + CAM_DISTANCE_M[1] * n_robots
    return cam


def aim(cam, payload_xy_m: np.ndarray) -> None:
    """Point the camera at the payload (it keeps its distance and angles)."""
    cam.lookat[:] = (float(payload_xy_m[0]), float(payload_xy_m[1]), 0.0)


def path_between(t_s: np.ndarray, xy_m: np.ndarray, from_s: float, to_s: float) -> np.ndarray:
    """The payload's path over the samples with ``from_s <= t <= to_s``, simplified
    (:func:`simplify`, ``PATH_TOL_M``): t_s (T,) sorted, xy_m (T, 2); returns (K, 2)."""
    a = int(np.searchsorted(t_s, from_s - 1e-9, side="left"))
    b = int(np.searchsorted(t_s, to_s + 1e-9, side="right"))
    return simplify(xy_m[a:b], PATH_TOL_M)


def simplify(pts: np.ndarray, tol_m: float) -> np.ndarray:
    """Ramer-Douglas-Peucker: the subset of the polyline ``pts`` (K, 2) that keeps its ends and
    stays within ``tol_m`` of every point dropped."""
    if pts.shape[0] < 3:
        return pts
    keep = np.zeros(pts.shape[0], dtype=bool)
    keep[[0, -1]] = True
    stack = [(0, pts.shape[0] - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        seg = pts[b] - pts[a]
        rel = pts[a + 1 : b] - pts[a]
        length = float(np.hypot(*seg))
        if length > 0:
            dist = np.abs(seg[0] * rel[:, 1] - seg[1] * rel[:, 0]) / length
        else:
            dist = np.hypot(rel[:, 0], rel[:, 1])
        k = int(np.argmax(dist))
        if dist[k] > tol_m:
            keep[a + 1 + k] = True
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return pts[keep]


def grid_lines(centre_xy_m: np.ndarray) -> np.ndarray:
    """Ground grid lines within ``GRID_HALF_M`` of ``centre_xy_m`` on multiples of
    ``GRID_SPACING_M`` (fixed to the ground, so they slide past the moving camera):
    (L, 2, 2) line end points in m."""
    out = []
    for axis in (0, 1):
        c = centre_xy_m[axis]
        other = centre_xy_m[1 - axis]
        k0 = math.ceil((c - GRID_HALF_M) / GRID_SPACING_M)
        k1 = math.floor((c + GRID_HALF_M) / GRID_SPACING_M)
        for k in range(k0, k1 + 1):
            a, b = np.zeros(2), np.zeros(2)
            a[axis] = b[axis] = k * GRID_SPACING_M
            a[1 - axis], b[1 - axis] = other - GRID_HALF_M, other + GRID_HALF_M
            out.append((a, b))
    return np.array(out).reshape(-1, 2, 2)


def _add(mujoco, scene, gtype, size, pos, rgba):
    if scene.ngeom >= scene.maxgeom:
        return None
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g, gtype, np.asarray(size, float), np.asarray(pos, float), np.eye(3).ravel(),
        np.asarray(rgba, np.float32),
    )  # fmt: skip
    scene.ngeom += 1
    return g


def add_lines(
    mujoco, scene, segments_m: np.ndarray, z_m: float | None, rgba, width_px: float
) -> None:
    """Thin lines (``width_px`` pixels) for the segments: (L, 2, 2) in the plane at height
    ``z_m``, or (L, 2, 3) with ``z_m=None``."""
    line = mujoco.mjtGeom.mjGEOM_LINE
    if z_m is not None:
        segments_m = np.concatenate([segments_m, np.full(segments_m.shape[:2] + (1,), z_m)], axis=2)
    for a, b in segments_m:
        g = _add(mujoco, scene, line, (0, 0, 0), a, rgba)
        if g is None:
            return
        mujoco.mjv_connector(g, line, width_px, a, b)
        g.emission = 1.0  # unlit: a line's shading would depend on its direction


def add_spheres(mujoco, scene, pos_m: np.ndarray, rgba: np.ndarray, radius_m: float) -> None:
    """One sphere per row of ``pos_m`` (M, 3), coloured by ``rgba`` (M, 4)."""
    sphere = mujoco.mjtGeom.mjGEOM_SPHERE
    for p, c in zip(pos_m, rgba, strict=True):
        if _add(mujoco, scene, sphere, (radius_m, 0, 0), p, c) is None:
            return


def project(glcam, pts_m: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """Image pixel ``(column, row)`` of world points (M, 3) seen by the OpenGL camera
    ``glcam`` (an ``mjvGLCamera``, perspective: the frustum ``[c - w, c + w] x [bottom, top]``
    at distance ``near``, ``w = 0`` meaning the image's aspect ratio); returns (M, 2), rows
    counted from the top."""
    pos = np.asarray(glcam.pos, float)
    fwd = np.asarray(glcam.forward, float)
    up = np.asarray(glcam.up, float)
    right = np.cross(fwd, up)
    d = np.asarray(pts_m, float) - pos
    z = d @ fwd
    x = (d @ right) * glcam.frustum_near / z
    y = (d @ up) * glcam.frustum_near / z
    half_w = glcam.frustum_width
    if half_w == 0:  # MuJoCo's convention: the viewport's aspect ratio decides the width
        half_w = (glcam.frustum_top - glcam.frustum_bottom) / 2.0 * width_px / height_px
    col = (x - (glcam.frustum_center - half_w)) / (2.0 * half_w) * width_px
    row = (glcam.frustum_top - y) / (glcam.frustum_top - glcam.frustum_bottom) * height_px
    return np.column_stack([col, row])
