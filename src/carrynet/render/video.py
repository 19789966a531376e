"""Simulate one run and write its video (MP4 through imageio-ffmpeg, GIF through Pillow).

Runs a real simulation (:func:`carrynet.api.run_config`) as far as the clip goes, then poses a
MuJoCo model of the team frame by frame from the trace (payload pose, robot positions, leader,
every ``sim.trace_dt_s``) and renders it headless (``MUJOCO_GL=egl`` unless set). Frame ``k``
shows ``t = start + k / fps``: the scene (the current leader in orange, the payload's path so
far, a ground grid, every packet on the air as a sphere coloured by its fate, each robot's
name; scenario, time, phase and leader on top, the legend with the fates counted so far at the
bottom) over the strip of :class:`carrynet.render.strip.Strip`.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from carrynet.api import run_config
from carrynet.errors import ConfigError, SimulationError
from carrynet.render import markers, scene
from carrynet.render.strip import Strip, _font
from carrynet.scenarios import scenario_config

LEADER_RGBA = (0.90, 0.45, 0.0, 1.0)
FOLLOWER_RGBA = (0.2, 0.4, 0.8, 0.9)
#: Height of the packets' arc over the robots' tops (m).
ARC_M = 0.25
LINK_RGBA = (0.35, 0.35, 0.35, 1.0)


def _phase_name(phases, t_s: float) -> str:
    name = ""
    for k, ph in enumerate(phases):
        if t_s >= ph.start_s:
            name = ph.name or f"phase {k + 1}"
    return name


def _writer(
    out: Path,
    fps: int,
    key_rgb: tuple[tuple[int, int, int], ...] = (),
    sample: np.ndarray | None = None,
):
    """A ``(append(frame), close())`` pair for ``.mp4`` or ``.gif``. A GIF has one palette:
    the colours of its first frame over the image ``sample`` (H, W, 3; same width), and the
    colours ``key_rgb`` exactly."""
    suffix = out.suffix.lower()
    if suffix == ".mp4":
        import imageio.v2 as iio
        import imageio_ffmpeg

        os.environ.setdefault("IMAGEIO_FFMPEG_EXE", imageio_ffmpeg.get_ffmpeg_exe())
        w = iio.get_writer(
            out,
            format="FFMPEG",
            mode="I",
            fps=fps,
            codec="libx264",
            pixelformat="yuv420p",
            macro_block_size=16,
            quality=7,
        )
        return w.append_data, w.close
    if suffix == ".gif":
        return _gif_writer(out, fps, key_rgb, sample)
    raise ConfigError(f"--out must end in .mp4 or .gif, got {out.name!r}")


#: The GIF palette index that means "as in the previous frame" (transparent).
_KEEP = 255


def _gif_writer(out: Path, fps: int, key_rgb, sample):
    """The GIF half of :func:`_writer`: one palette (``_KEEP`` reserved); every frame after
    the first stores only the pixels that changed, the rest transparent over the frame
    before (so a moving camera over a flat ground stays small)."""
    from PIL import Image

    frames: list = []
    state: dict = {}

    def append(a: np.ndarray) -> None:
        if not state:
            seen = a if sample is None else np.vstack([a, sample])
            n_free = _KEEP - len(key_rgb)
            rgb = Image.fromarray(seen).quantize(colors=n_free).getpalette()[: 3 * n_free]
            rgb += [0] * (3 * n_free - len(rgb)) + [c for k in key_rgb for c in k]
            state["nearest"] = _Nearest(np.array(rgb).reshape(-1, 3))
            state["rgb"] = rgb + rgb[:3]  # index _KEEP (transparent): never chosen
        shown = state["nearest"](a)
        idx = shown
        if "prev" in state:
            idx = np.where(shown == state["prev"], _KEEP, shown).astype(np.uint8)
        state["prev"] = shown
        img = Image.frombytes("P", (idx.shape[1], idx.shape[0]), np.ascontiguousarray(idx))
        img.putpalette(state["rgb"])
        frames.append(img)

    def close() -> None:
        if not frames:
            raise SimulationError("no frames to write")
        frames[0].save(
            out,
            save_all=True,
            append_images=frames[1:],
            duration=max(10, int(round(1000 / fps / 10)) * 10),
            loop=0,
            optimize=False,
            disposal=1,
            transparency=_KEEP,
        )

    return append, close


class _Nearest:
    """Maps RGB images (H, W, 3) uint8 to the index (H, W) of the nearest colour of a palette
    (K, 3) (Euclidean; the first on a tie), remembering every colour met in a table."""

    def __init__(self, palette_rgb: np.ndarray) -> None:
        self.rgb = palette_rgb.astype(np.int32)
        self.table = np.full(1 << 24, -1, dtype=np.int16)

    def __call__(self, a: np.ndarray) -> np.ndarray:
        a = a.astype(np.int32)
        codes = (a[..., 0] << 16) | (a[..., 1] << 8) | a[..., 2]
        idx = self.table[codes]
        if np.any(idx < 0):
            new = np.unique(codes[idx < 0])
            for lo in range(0, new.size, 4096):
                u = new[lo : lo + 4096]
                cols = np.stack([u >> 16, (u >> 8) & 255, u & 255], axis=-1)
                d = ((cols[:, None, :] - self.rgb[None, :, :]) ** 2).sum(axis=-1)
                self.table[u] = np.argmin(d, axis=1)
            idx = self.table[codes]
        return idx.astype(np.uint8)


class _NoContext(Exception):
    pass


def render_video(scenario: str = "S2", **kw) -> Path:
    """Simulate ``scenario`` and write a video of ``seconds`` from ``start`` (default: all);
    see :func:`render_here` for the arguments.

    When this process has no offscreen GL context (mujoco was imported before ``MUJOCO_GL``
    was set, or EGL fails), the render runs in a fresh interpreter with ``MUJOCO_GL=egl``,
    then ``osmesa``.
    """
    try:
        return render_here(scenario, **kw)
    except _NoContext as first:
        say = kw.get("progress") or (lambda _m: None)
        args = {k: (str(v) if isinstance(v, Path) else v) for k, v in kw.items() if k != "progress"}
        payload = json.dumps({"scenario": scenario, **args})
        last = str(first)
        for backend in ("egl", "osmesa"):
            say(f"rendering in a subprocess with MUJOCO_GL={backend}")
            env = dict(os.environ, MUJOCO_GL=backend)
            if backend == "osmesa":
                env["PYOPENGL_PLATFORM"] = "osmesa"
            else:
                env.pop("PYOPENGL_PLATFORM", None)
            proc = subprocess.run(
                [sys.executable, "-m", "carrynet.render", payload],
                env=env,
                capture_output=True,
                text=True,
            )
            if proc.returncode == 0:
                return Path(proc.stdout.strip().splitlines()[-1])
            last = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise SimulationError(
            f"offscreen rendering failed (egl and osmesa): {last}; "
            "for osmesa: apt-get install libosmesa6"
        ) from first


def strip_height_px(height_px: int) -> int:
    """Height of the strip in a frame ``height_px`` tall: about 30 %, a multiple of 16."""
    return 16 * max(6, int(round(0.3 * height_px / 16)))


def _check_options(out: Path, fps: int, width: int, height: int) -> None:
    if fps < 1 or fps > 120:
        raise ConfigError(f"--fps must be in [1, 120], got {fps}")
    if width % 16 or height % 16:
        raise ConfigError("width and height must be multiples of 16")
    if width < 480 or height < 320:
        raise ConfigError(f"the frame must be at least 480 x 320, got {width} x {height}")
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ConfigError(f"--out must end in .mp4 or .gif, got {out.name!r}")


def _shown_config(cfg, start: float, seconds: float | None):
    """``(cfg simulated only as far as shown, start, seconds shown)``."""
    if not (0 <= start < cfg.horizon_s):
        raise ConfigError(f"--start must be in [0, {cfg.horizon_s:g}) s, got {start}")
    if seconds is None:
        return cfg, float(start), cfg.horizon_s - start
    if not (seconds > 0):
        raise ConfigError(f"--seconds must be positive, got {seconds}")
    seconds = min(float(seconds), cfg.horizon_s - start)
    n_seg = max(1, math.ceil((start + seconds) / cfg.mission.segment_s - 1e-9))
    return cfg.with_overrides({"mission.n_segments": n_seg}), float(start), seconds


def _trajectory(tr) -> dict[str, np.ndarray]:
    """From the trace: ``t`` (T,), ``pose`` (T, 3) payload x, y, yaw, ``robots`` (T, N, 2),
    ``leader`` (T,), ``age`` (T, N) command ages, ``ts``, ``dhat`` (T,)."""
    if "payload_x_m" not in tr:
        raise SimulationError("the run has no plant trace to render")
    n = sum(1 for c in tr.columns if c.startswith("r") and c.endswith("_cmd_age_s"))
    return {
        "t": tr["time_s"].to_numpy(),
        "pose": np.column_stack([tr["payload_x_m"], tr["payload_y_m"], tr["payload_yaw_rad"]]),
        "robots": np.stack(
            [np.column_stack([tr[f"r{i}_x_m"], tr[f"r{i}_y_m"]]) for i in range(n)], axis=1
        ),
        "leader": tr["leader"].to_numpy(dtype=int),
        "age": np.column_stack([tr[f"r{i}_cmd_age_s"] for i in range(n)]),
        "ts": tr["ts_s"].to_numpy(),
        "dhat": tr["dhat_s"].to_numpy(),
    }


def render_here(
    scenario: str = "S2",
    *,
    seed: int = 0,
    out: str | Path = "carrynet.mp4",
    start: float = 0.0,
    seconds: float | None = None,
    profile: str | None = None,
    n_robots: int | None = None,
    fps: int = 25,
    width: int = 640,
    height: int = 480,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Simulate ``scenario`` and write a video of ``seconds`` (default: to the end) from
    ``start`` (s of simulated time), ``width`` x ``height`` pixels.

    The video has ``round(seconds * fps)`` frames; frame k shows the state at
    ``t = start + k / fps``.
    """
    # mujoco (and the model builder, which imports it) only now: MUJOCO_GL is set by the
    # package, and a process that imported mujoco earlier with another backend is detected
    import mujoco

    from carrynet.physics.model import build_model

    say = progress or (lambda _m: None)
    out = Path(out)
    _check_options(out, fps, width, height)
    cfg, start, seconds = _shown_config(
        scenario_config(scenario, n_robots=n_robots, profile=profile, seed=seed), start, seconds
    )
    if getattr(mujoco, "GLContext", None) is not None and not str(
        mujoco.GLContext.__module__
    ).endswith(("egl", "osmesa")):
        # mujoco was imported before MUJOCO_GL was set: no headless context in this process
        raise _NoContext(f"mujoco uses {mujoco.GLContext.__module__}")
    say(
        f"simulating {cfg.scenario} ({cfg.channel.profile}, N={cfg.n_robots}, seed {seed}, "
        f"{cfg.horizon_s:g} s)"
    )
    res = run_config(cfg)
    traj = _trajectory(res.trace)
    model = build_model(cfg.plant, cfg.n_robots)  # our own model: safe to recolour per frame
    scene_h = height - strip_height_px(height)
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, scene_h)
    # the camera's headlight only: the model's spot light would slide over the ground as the
    # camera follows the payload (every GIF frame different)
    model.light_active[:] = 0
    model.vis.headlight.ambient[:] = (0.45, 0.45, 0.45)
    model.vis.headlight.diffuse[:] = (0.6, 0.6, 0.6)
    model.vis.headlight.specular[:] = (0.0, 0.0, 0.0)
    try:
        renderer = mujoco.Renderer(model, height=scene_h, width=width)
    except Exception as exc:  # no GL context in this process (mujoco imported earlier)
        raise _NoContext(str(exc)) from exc
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0  # a third of a frame's time
    strip = Strip(
        traj["t"], traj["ts"], traj["dhat"], cfg.channel.phases, (start, start + seconds),
        cfg.channel.d_max_s, width, height - scene_h,
    )  # fmt: skip
    n_frames = int(round(seconds * fps))
    frames = _Frames(mujoco, model, renderer, cfg, traj, res.log, strip)
    append, close = _writer(out, fps, _key_colours(), strip.base)
    try:
        for k in range(n_frames):
            append(frames.at(start + k / fps))
            if k % max(1, n_frames // 10) == 0:
                say(f"frame {k + 1}/{n_frames}")
    finally:
        renderer.close()
        close()
    say(f"wrote {out} ({n_frames} frames at {fps} fps)")
    return out


def _key_colours() -> tuple[tuple[int, int, int], ...]:
    """The colours that must stay exact in a GIF: packets, leader, followers, the strip's."""
    rgba = [*markers.STATUS_RGBA.values(), LEADER_RGBA, FOLLOWER_RGBA]
    scene_rgb = [tuple(int(round(255 * c)) for c in x[:3]) for x in rgba]
    return tuple(scene_rgb + Strip.key_rgb())


class _Frames:
    """Draws the frame at time ``t``: the scene (the team posed from the trace, the leader
    coloured, grid, path, packets, robot names, a line of text and the legend) over the
    strip."""

    def __init__(self, mujoco, model, renderer, cfg, traj, log, strip: Strip) -> None:
        self.mujoco, self.model, self.renderer, self.cfg = mujoco, model, renderer, cfg
        self.traj, self.log, self.strip = traj, log, strip
        self.data = mujoco.MjData(model)
        body = mujoco.mjtObj.mjOBJ_BODY
        self.geoms = [
            np.flatnonzero(model.geom_bodyid == mujoco.mj_name2id(model, body, f"robot{i}"))
            for i in range(cfg.n_robots)
        ]
        box = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "box")
        self.box_top_m = 2.0 * float(model.geom_size[box, 2])
        self.cam = scene.follow_camera(mujoco, cfg.n_robots)
        self.font = _font(max(12, renderer.height // 24))
        self.small = _font(max(11, renderer.height // 28))

    def at(self, t: float) -> np.ndarray:
        from PIL import Image, ImageDraw

        mj, tr = self.mujoco, self.traj
        j = min(int(np.searchsorted(tr["t"], t - 1e-9)), tr["t"].size - 1)
        pose, robots, lead = tr["pose"][j], tr["robots"][j], int(tr["leader"][j])
        self.data.qpos[: 3 + robots.size] = np.concatenate([pose, robots.ravel()])
        mj.mj_kinematics(self.model, self.data)
        for i, g in enumerate(self.geoms):
            self.model.geom_rgba[g] = LEADER_RGBA if i == lead else FOLLOWER_RGBA
        scene.aim(self.cam, pose[:2])
        self.renderer.update_scene(self.data, camera=self.cam)
        scn = self.renderer.scene
        scene.add_lines(mj, scn, scene.grid_lines(pose[:2]), 0.02, scene.GRID_RGBA, 1.0)
        recent = t - scene.PATH_RECENT_S
        for (a, b), rgba in (((0.0, recent), scene.OLD_PATH_RGBA), ((recent, t), scene.PATH_RGBA)):
            path = scene.path_between(tr["t"], tr["pose"][:, :2], a, b)
            segments = np.stack([path[:-1], path[1:]], axis=1)
            scene.add_lines(mj, scn, segments, 0.03, rgba, scene.PATH_WIDTH_PX)
        z_m = self.box_top_m + 0.05
        for i in range(robots.shape[0]):  # the leader's links, on which the packets travel
            if i != lead:
                arc = markers.arc_points(robots[lead], robots[i], z_m, ARC_M, 12)
                links = np.stack([arc[:-1], arc[1:]], axis=1)
                scene.add_lines(mj, scn, links, None, LINK_RGBA, 1.5)
        pos, rgba, _ = markers.packet_markers(self.log, t, robots, z_m, ARC_M)
        scene.add_spheres(mj, scn, pos, rgba, scene.MARKER_RADIUS_M)
        img = Image.fromarray(self.renderer.render())
        draw = ImageDraw.Draw(img)
        self._names(draw, scn.camera[0], robots, lead, img.size)
        self._header(draw, img.width, t, lead)
        self._legend(draw, img.height, t)
        return np.vstack([np.asarray(img), self.strip.at(t, tr["age"][j], lead)])

    def _names(self, draw, glcam, robots: np.ndarray, lead: int, size: tuple[int, int]) -> None:
        pts = np.column_stack([robots, np.full(robots.shape[0], self.box_top_m + 0.05)])
        for i, (c, r) in enumerate(scene.project(glcam, pts, *size)):
            colour = (150, 70, 0) if i == lead else (20, 40, 110)
            draw.text((c, r - 10), f"r{i}", fill=colour, font=self.small, anchor="md",
                      stroke_width=2, stroke_fill=(255, 255, 255))  # fmt: skip

    def _header(self, draw, width: int, t: float, lead: int) -> None:
        cfg = self.cfg
        label = (
            f"{cfg.scenario} | {cfg.channel.profile} | t = {t:6.2f} s | phase: "
            f"{_phase_name(cfg.channel.phases, t)} | leader: r{lead}"
        )
        top = self.font.size + 10 if hasattr(self.font, "size") else 22
        draw.rectangle([0, 0, width, top], fill=(255, 255, 255))
        draw.text((8, 4), label, fill=(0, 0, 0), font=self.font)

    def _legend(self, draw, height: int, t: float) -> None:
        """Packet colours, with how many met each fate so far."""
        counts = markers.fates_so_far(self.log, t)
        size = self.small.size if hasattr(self.small, "size") else 11
        y = height - size - 8
        draw.rectangle([0, y - 4, 8 + 130 * len(markers.LEGEND) + 70, height], fill=(255, 255, 255))
        draw.text((8, y), "packets:", fill=(0, 0, 0), font=self.small)
        x = 8 + 70
        for code, word in markers.LEGEND:
            rgb = tuple(int(255 * v) for v in markers.STATUS_RGBA[code][:3])
            draw.ellipse([x, y + 1, x + size - 2, y + size - 1], fill=rgb)
            draw.text((x + size + 2, y), f"{word} {counts[code]}", fill=(0, 0, 0), font=self.small)
            x += 130
