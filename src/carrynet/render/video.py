"""Simulate one run and write its video (MP4 through imageio-ffmpeg, GIF through Pillow).

Runs a real simulation (:func:`carrynet.api.run_config`) as far as the clip goes, then poses a
MuJoCo model of the team frame by frame from the trace (payload pose, robot positions, leader,
every ``sim.trace_dt_s``) and renders it headless (``MUJOCO_GL=egl`` unless set). Frame ``k``
shows ``t = start + k / fps``: the scene (the current leader in orange, the payload's path so
far, a ground grid, every packet on the air as a sphere coloured by its fate, each robot's
name; scenario, time, phase and leader on top, the legend with the fates counted so far at the
bottom; :mod:`.frame`) over the strip of :class:`carrynet.render.strip.Strip`, written by
:mod:`.writers`.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from carrynet import interrupts
from carrynet.api import run_config
from carrynet.errors import ConfigError, SimulationError
from carrynet.render.frame import Frames, key_colours
from carrynet.render.strip import Strip
from carrynet.render.writers import writer
from carrynet.scenarios import scenario_config


class NoContext(Exception):  # noqa: N818 - the outcome's name, not an error of carrynet
    """No OpenGL context could be made for MuJoCo's renderer (``python -m carrynet.render``
    exits with :data:`NO_CONTEXT_STATUS` then)."""


def render_video(scenario: str = "S2", **kw) -> Path:
    """Simulate ``scenario`` and write a video of ``seconds`` from ``start`` (default: all);
    see :func:`render_here` for the arguments.

    When this process has no offscreen GL context (mujoco was imported before ``MUJOCO_GL``
    was set, or EGL fails), the render runs in a fresh interpreter with ``MUJOCO_GL=egl``,
    then ``osmesa``.
    """
    try:
        return render_here(scenario, **kw)
    except NoContext as first:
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
            code, stdout, stderr = _child(payload, env)
            if code == 0:
                return Path(stdout.strip().splitlines()[-1])
            last = (stderr.strip().splitlines() or ["?"])[-1]
            if code != NO_CONTEXT_STATUS:  # rendered, but failed for another reason: say it
                raise (ConfigError if code == 2 else SimulationError)(
                    last.removeprefix("carrynet: ").removeprefix("error: ")
                ) from None
        raise SimulationError(
            f"offscreen rendering failed (egl and osmesa): {last}; "
            "for osmesa: apt-get install libosmesa6"
        ) from first


#: The exit status of ``python -m carrynet.render`` when it has no offscreen GL context (any
#: other failure is the render's own, and its message is passed on as it is).
NO_CONTEXT_STATUS = 3


def _child(payload: str, env: dict[str, str]) -> tuple[int, str, str]:
    """Run ``python -m carrynet.render payload`` in its own session (a Ctrl-C reaches it
    through this process only); on any interruption here it is killed with everything it
    started (the ffmpeg encoder), so nothing goes on writing. Returns (status, out, err)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "carrynet.render", payload],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate()
    except BaseException:
        with contextlib.suppress(OSError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    return proc.returncode, out, err


def n_frames_of(seconds: float, fps: int) -> int:
    """The frames of a clip of ``seconds`` at ``fps``: ``round(seconds * fps)``."""
    return int(round(seconds * fps))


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


def _shown_config(cfg, start: float, seconds: float | None, fps: int = 25):
    """``(cfg simulated only as far as shown, start, seconds shown)``."""
    if not (0 <= start < cfg.horizon_s):
        raise ConfigError(f"--start must be in [0, {cfg.horizon_s:g}) s, got {start}")
    whole = seconds is None
    if whole:
        seconds = cfg.horizon_s - start
    if not (seconds > 0):
        raise ConfigError(f"--seconds must be positive, got {seconds}")
    seconds = min(float(seconds), cfg.horizon_s - start)
    if n_frames_of(seconds, fps) < 1:
        raise ConfigError(
            f"the clip from --start {start:g} s for {seconds:g} s has no frame at {fps} fps "
            f"(a frame every {1 / fps:g} s): give a longer --seconds or an earlier --start "
            f"(the mission ends at {cfg.horizon_s:g} s)"
        )
    if whole:
        return cfg, float(start), seconds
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
        scenario_config(scenario, n_robots=n_robots, profile=profile, seed=seed),
        start,
        seconds,
        fps,
    )
    if getattr(mujoco, "GLContext", None) is not None and not str(
        mujoco.GLContext.__module__
    ).endswith(("egl", "osmesa")):
        # mujoco was imported before MUJOCO_GL was set: no headless context in this process
        raise NoContext(f"mujoco uses {mujoco.GLContext.__module__}")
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
        raise NoContext(str(exc)) from exc
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0  # a third of a frame's time
    strip = Strip(
        traj["t"], traj["ts"], traj["dhat"], cfg.channel.phases, (start, start + seconds),
        cfg.channel.d_max_s, width, height - scene_h,
    )  # fmt: skip
    n_frames = n_frames_of(seconds, fps)
    frames = Frames(mujoco, model, renderer, cfg, traj, res.log, strip)
    # a temporary file beside ``out`` (same suffix: ffmpeg picks the format by it), renamed
    # when whole: an interrupt or a failure leaves no truncated video
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp{out.suffix}")
    interrupts.remove_on_exit(tmp)
    try:
        append, close = writer(tmp, fps, key_colours(), strip.base)
        try:
            for k in range(n_frames):
                append(frames.at(start + k / fps))
                if k % max(1, n_frames // 10) == 0:
                    say(f"frame {k + 1}/{n_frames}")
        except BaseException:
            with contextlib.suppress(Exception):
                close()
            raise
        close()
        if not tmp.is_file() or tmp.stat().st_size == 0:
            raise SimulationError(f"the video writer wrote nothing to {out}")
        os.replace(tmp, out)
    finally:
        renderer.close()
        with contextlib.suppress(OSError):
            tmp.unlink()
        interrupts.forget(tmp)
    say(f"wrote {out} ({n_frames} frames at {fps} fps)")
    return out
