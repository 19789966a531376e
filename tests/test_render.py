"""``carrynet render`` writes a video with the requested number of frames."""

from __future__ import annotations

import pytest

pytest.importorskip("carrynet.physics.model")


def test_render_mp4_frame_count(tmp_path):
    import imageio.v2 as iio

    from carrynet.render import render_video

    out = render_video("S2", seed=1, out=tmp_path / "s2.mp4", seconds=2.0, fps=10)
    reader = iio.get_reader(out, format="FFMPEG")
    try:
        assert reader.count_frames() == 20
        assert reader.get_data(0).shape == (480, 640, 3)
    finally:
        reader.close()


def test_render_gif_via_cli(tmp_path):
    from PIL import Image

    from carrynet.cli import main

    out = tmp_path / "s0.gif"
    assert main(["render", "S0", "--seconds", "1", "--fps", "10", "--out", str(out), "-q"]) == 0
    with Image.open(out) as im:
        assert im.n_frames == 10


def test_render_bad_suffix_is_usage_error(tmp_path):
    from carrynet.cli import main

    assert main(["render", "S0", "--seconds", "1", "--out", str(tmp_path / "x.avi")]) == 2
