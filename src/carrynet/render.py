"""Offscreen video of one run: ``carrynet render S2 --seed 1 --out s2.mp4``.

It sits beside :mod:`carrynet.api`, not in the report: the report never simulates, this does.

Runs a real simulation (:func:`carrynet.api.run_config`), then poses a MuJoCo model of the
team frame by frame from the trace (payload pose, robot positions, leader per 10 ms) and renders
it headless (``MUJOCO_GL=egl`` unless set). The current leader is drawn in orange, the time,
channel phase and leader are written on each frame. MP4 goes through imageio-ffmpeg, GIF
through Pillow.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path

# must be set before mujoco is first imported
os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] == "osmesa":
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

from carrynet.api import run_config  # noqa: E402
from carrynet.errors import ConfigError, SimulationError  # noqa: E402
from carrynet.scenarios import scenario_config  # noqa: E402

LEADER_RGBA = (0.90, 0.45, 0.0, 1.0)
FOLLOWER_RGBA = (0.2, 0.4, 0.8, 0.8)


def _phase_name(phases, t_s: float) -> str:
    name = ""
    for k, ph in enumerate(phases):
        if t_s >= ph.start_s:
            name = ph.name or f"phase {k + 1}"
    return name


def _writer(out: Path, fps: int):
    """A ``(append(frame), close())`` pair for ``.mp4`` or ``.gif``."""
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
        from PIL import Image

        frames: list = []

        def close() -> None:
            if not frames:
                raise SimulationError("no frames to write")
            pal = [f.convert("P", palette=Image.Palette.ADAPTIVE, colors=128) for f in frames]
            pal[0].save(
                out,
                save_all=True,
                append_images=pal[1:],
                duration=max(10, int(round(1000 / fps / 10)) * 10),
                loop=0,
                optimize=False,
                disposal=1,
            )

        return (lambda a: frames.append(Image.fromarray(a))), close
    raise ConfigError(f"--out must end in .mp4 or .gif, got {out.name!r}")


class _NoContext(Exception):
    pass


def render_video(scenario: str = "S2", **kw) -> Path:
    """Simulate ``scenario`` and write a video of its first ``seconds`` (default: all);
    see :func:`_render_here` for the arguments.

    When this process has no offscreen GL context (mujoco was imported before ``MUJOCO_GL``
    was set, or EGL fails), the render runs in a fresh interpreter with ``MUJOCO_GL=egl``,
    then ``osmesa``.
    """
    try:
        return _render_here(scenario, **kw)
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


def _check_options(out: Path, fps: int, width: int, height: int) -> None:
    if fps < 1 or fps > 120:
        raise ConfigError(f"--fps must be in [1, 120], got {fps}")
    if width % 16 or height % 16:
        raise ConfigError("width and height must be multiples of 16")
    if out.suffix.lower() not in (".mp4", ".gif"):
        raise ConfigError(f"--out must end in .mp4 or .gif, got {out.name!r}")


def _shown_config(cfg, seconds: float | None):
    """``(cfg simulated only as far as shown, seconds shown)``."""
    if seconds is None:
        return cfg, cfg.horizon_s
    if not (seconds > 0):
        raise ConfigError(f"--seconds must be positive, got {seconds}")
    seconds = min(float(seconds), cfg.horizon_s)
    n_seg = max(1, math.ceil(seconds / cfg.mission.segment_s - 1e-9))
    return cfg.with_overrides({"mission.n_segments": n_seg}), seconds


def _trajectory(tr) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """From the trace: times (T,), payload pose (T, 3), robot positions (T, N, 2), leader (T,)."""
    if "payload_x_m" not in tr:
        raise SimulationError("the run has no plant trace to render")
    n = sum(1 for c in tr.columns if c.startswith("r") and c.endswith("_cmd_age_s"))
    pose = np.column_stack([tr["payload_x_m"], tr["payload_y_m"], tr["payload_yaw_rad"]])
    robots = np.stack(
        [np.column_stack([tr[f"r{i}_x_m"], tr[f"r{i}_y_m"]]) for i in range(n)], axis=1
    )
    return tr["time_s"].to_numpy(), pose, robots, tr["leader"].to_numpy(dtype=int)


def _camera(mujoco, pose_shown: np.ndarray, n_robots: int):
    """A fixed camera over the payload path shown, so that the motion is visible."""
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.elevation, cam.azimuth = -55.0, 90.0
    lo, hi = pose_shown[:, :2].min(axis=0), pose_shown[:, :2].max(axis=0)
    centre = (lo + hi) / 2.0
    cam.lookat[:] = (centre[0], centre[1], 0.0)
    cam.distance = 3.5 + 0.25 * n_robots + 1.3 * float(np.max(hi - lo))
    return cam


def _render_here(
    scenario: str = "S2",
    *,
    seed: int = 0,
    out: str | Path = "carrynet.mp4",
    seconds: float | None = None,
    profile: str | None = None,
    n_robots: int | None = None,
    fps: int = 25,
    width: int = 640,
    height: int = 480,
    progress: Callable[[str], None] | None = None,
) -> Path:
    """Simulate ``scenario`` and write a video of its first ``seconds`` (default: all).

    The video has ``round(seconds * fps)`` frames; frame k shows the state at ``t = k / fps``.
    """
    # mujoco (and the model builder, which imports it) only now: MUJOCO_GL is set above, and a
    # process that imported mujoco earlier with another backend is detected below
    import mujoco

    from carrynet.physics.model import build_model

    say = progress or (lambda _m: None)
    out = Path(out)
    _check_options(out, fps, width, height)
    cfg, seconds = _shown_config(
        scenario_config(scenario, n_robots=n_robots, profile=profile, seed=seed), seconds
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
    t_tr, pose, robots, leader = _trajectory(run_config(cfg).trace)
    model = build_model(cfg.plant, cfg.n_robots)  # our own model: safe to recolour per frame
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    model.vis.headlight.ambient[:] = (0.45, 0.45, 0.45)
    model.vis.headlight.diffuse[:] = (0.6, 0.6, 0.6)
    shown = pose[: min(pose.shape[0], int(seconds / max(t_tr[1] - t_tr[0], 1e-9)) + 1)]
    cam = _camera(mujoco, shown, cfg.n_robots)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # no GL context in this process (mujoco imported earlier)
        raise _NoContext(str(exc)) from exc
    n_frames = int(round(seconds * fps))
    frames = _Frames(mujoco, model, renderer, cam, cfg, (t_tr, pose, robots, leader))
    append, close = _writer(out, fps)
    try:
        for k in range(n_frames):
            append(frames.at(k / fps))
            if k % max(1, n_frames // 10) == 0:
                say(f"frame {k + 1}/{n_frames}")
    finally:
        renderer.close()
        close()
    say(f"wrote {out} ({n_frames} frames at {fps} fps)")
    return out


class _Frames:
    """Draws the frame at time ``t``: the team posed from the trace, the leader coloured, and
    a line of text (scenario, profile, time, phase, leader)."""

    def __init__(self, mujoco, model, renderer, cam, cfg, trajectory) -> None:
        from PIL import ImageFont

        self.mujoco, self.model, self.renderer, self.cam, self.cfg = (
            mujoco, model, renderer, cam, cfg,
        )  # fmt: skip
        self.t_tr, self.pose, self.robots, self.leader = trajectory
        self.data = mujoco.MjData(model)
        self.geoms = [
            np.flatnonzero(
                model.geom_bodyid == mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"robot{i}")
            )
            for i in range(cfg.n_robots)
        ]
        size = max(12, renderer.height // 28)
        try:
            self.font = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1
            self.font = ImageFont.load_default()

    def at(self, t: float) -> np.ndarray:
        from PIL import Image, ImageDraw

        j = min(int(np.searchsorted(self.t_tr, t - 1e-9)), self.t_tr.size - 1)
        qpos = np.concatenate([self.pose[j], self.robots[j].ravel()])
        self.data.qpos[: qpos.size] = qpos
        self.mujoco.mj_kinematics(self.model, self.data)
        for i, g in enumerate(self.geoms):
            self.model.geom_rgba[g] = LEADER_RGBA if i == self.leader[j] else FOLLOWER_RGBA
        self.renderer.update_scene(self.data, camera=self.cam)
        img = Image.fromarray(self.renderer.render())
        draw = ImageDraw.Draw(img)
        cfg = self.cfg
        label = (
            f"{cfg.scenario} | {cfg.channel.profile} | t = {t:6.2f} s | phase: "
            f"{_phase_name(cfg.channel.phases, t)} | leader: robot {self.leader[j]}"
        )
        top = self.font.size + 10 if hasattr(self.font, "size") else 22
        draw.rectangle([0, 0, img.width, top], fill=(255, 255, 255))
        draw.text((8, 4), label, fill=(0, 0, 0), font=self.font)
        return np.asarray(img)


if __name__ == "__main__":  # the subprocess of render_video
    _kw = json.loads(sys.argv[1])
    print(_render_here(_kw.pop("scenario"), **_kw))
