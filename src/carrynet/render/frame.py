"""One frame at time ``t``: the MuJoCo scene of the team (posed from the trace, the leader
coloured, grid, path, the leader's links and the packets on them, robot names, a line of text
and the packet legend) over the strip of :class:`carrynet.render.strip.Strip`."""

from __future__ import annotations

import numpy as np

from carrynet.render import markers, scene
from carrynet.render.strip import Strip
from carrynet.render.text import font, font_px, rgb255, text_at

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


def key_colours() -> tuple[tuple[int, int, int], ...]:
    """The colours that must stay exact in a GIF: packets, leader, followers, the strip's."""
    rgba = [*markers.STATUS_RGBA.values(), LEADER_RGBA, FOLLOWER_RGBA]
    return tuple([rgb255(c) for c in rgba] + Strip.key_rgb())


class Frames:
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
        # legible at the default 640 x 480: 15 px and 14 px
        self.font = font(max(15, renderer.height // 22))
        self.small = font(max(14, renderer.height // 24))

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
        """Each robot's name under it, on a white box: the packets travel on arcs above the
        robots, so they never cover a name (the names are drawn over the rendered scene)."""
        pts = np.column_stack([robots, np.zeros(robots.shape[0])])
        for i, (c, r) in enumerate(scene.project(glcam, pts, *size)):
            colour = (150, 70, 0) if i == lead else (20, 40, 110)
            x0, y0, x1, y1 = draw.textbbox((0, 0), f"r{i}", font=self.small)
            w, h = x1 - x0, y1 - y0
            box = [c - w / 2 - 3, r + 6, c + w / 2 + 3, r + 6 + h + 6]
            draw.rectangle(box, fill=(255, 255, 255), outline=colour)
            text_at(draw, (c, r + 9), f"r{i}", self.small, "ma", fill=colour)

    def _header(self, draw, width: int, t: float, lead: int) -> None:
        cfg = self.cfg
        label = (
            f"{cfg.scenario} | {cfg.channel.profile} | t = {t:6.2f} s | phase: "
            f"{_phase_name(cfg.channel.phases, t)} | leader: r{lead}"
        )
        draw.rectangle([0, 0, width, font_px(self.font) + 10], fill=(255, 255, 255))
        text_at(draw, (8, 5), label, self.font, fill=(0, 0, 0))

    def _legend(self, draw, height: int, t: float) -> None:
        """Packet colours, with how many packets of this clip (generated since its start) met
        each fate so far, labelled as such."""
        counts = markers.fates_so_far(self.log, t, since_s=self.strip.t0_s)
        size = font_px(self.small)
        y = height - size / 2 - 8  # the legend's middle line
        head = "packets in this clip:"
        hw = draw.textbbox((0, 0), head, font=self.small)[2] + 10
        draw.rectangle([0, y - size / 2 - 5, 8 + hw + 130 * len(markers.LEGEND), height],
                       fill=(255, 255, 255))  # fmt: skip
        text_at(draw, (8, y), head, self.small, "lm", fill=(0, 0, 0))
        x = 8 + hw
        for code, word in markers.LEGEND:
            r = size / 2 - 1
            draw.ellipse([x, y - r, x + 2 * r, y + r], fill=rgb255(markers.STATUS_RGBA[code]))
            text_at(draw, (x + 2 * r + 4, y), f"{word} {counts[code]}", self.small, "lm",
                    fill=(0, 0, 0))  # fmt: skip
            x += 130
