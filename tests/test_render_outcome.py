"""render: exit 0 only with a video of at least one frame; a clip with no frame is a usage
error before the simulation; a failure in the render's subprocess names its own cause (not an
OSMesa hint); the video is written to a temporary file and renamed, so a failure leaves none."""

from __future__ import annotations

import pytest

from carrynet.cli import main
from carrynet.errors import ConfigError, SimulationError
from carrynet.render import video
from carrynet.scenarios import scenario_config


def _no_simulation(*_a, **_k):
    raise AssertionError("the simulation started before the window was checked")


@pytest.mark.parametrize(("start", "seconds"), [("199.99", None), ("0", "0.001"), ("100", "0.019")])
def test_a_clip_without_a_frame_is_refused_up_front(tmp_path, monkeypatch, capsys, start, seconds):
    # 25 fps: round(s * 25) frames: s = 0.01 (to the end at 200 s) -> round(0.25) = 0,
    # s = 0.001 -> round(0.025) = 0, s = 0.019 -> round(0.475) = 0
    monkeypatch.setattr(video, "run_config", _no_simulation)
    args = ["render", "S0", "--start", start, "--out", str(tmp_path / "v.mp4")]
    assert main(args + (["--seconds", seconds] if seconds else [])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has no frame at 25 fps" in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_the_window_counts_frames_by_rounding():
    cfg = scenario_config("S0")
    # 0.02 s at 25 fps: round(0.5) = 0 (banker's rounding) -> refused; 0.03 s: round(0.75) = 1
    with pytest.raises(ConfigError, match="no frame"):
        video._shown_config(cfg, 10.0, 0.02, 25)
    assert video._shown_config(cfg, 10.0, 0.03, 25)[2] == pytest.approx(0.03)
    assert video.n_frames_of(0.03, 25) == 1


def test_a_failure_in_the_subprocess_names_its_cause(tmp_path, monkeypatch):
    def no_context(*_a, **_k):
        raise video.NoContext("mujoco uses glfw")

    calls = []

    def child(payload, env):
        calls.append(env["MUJOCO_GL"])
        return 1, "", "carrynet: SimulationError: no frames to write\n"

    monkeypatch.setattr(video, "render_here", no_context)
    monkeypatch.setattr(video, "_child", child)
    with pytest.raises(SimulationError) as exc:
        video.render_video("S0", out=tmp_path / "v.mp4")
    assert str(exc.value) == "SimulationError: no frames to write"
    assert "osmesa" not in str(exc.value)
    assert calls == ["egl"]  # a real failure is not retried with another backend


def test_no_gl_context_in_either_backend_gives_the_install_hint(tmp_path, monkeypatch):
    def no_context(*_a, **_k):
        raise video.NoContext("mujoco uses glfw")

    monkeypatch.setattr(video, "render_here", no_context)
    monkeypatch.setattr(
        video, "_child", lambda p, e: (video.NO_CONTEXT_STATUS, "", "no EGL display\n")
    )
    with pytest.raises(SimulationError, match="egl and osmesa.*libosmesa6"):
        video.render_video("S0", out=tmp_path / "v.mp4")
