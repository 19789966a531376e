"""``carrynet render``: where packets are drawn (a pure function of time and the log), the
payload's path, the strip (congested band at the right columns, the cursor, stale command
ages), the camera projection, the GIF writer, and short renders end to end."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("carrynet.physics.model")

from carrynet.net.packets import DELIVERED, DROPPED, ERASED, LATE, PacketLog  # noqa: E402
from carrynet.profiles import PROFILES, Phase  # noqa: E402
from carrynet.render import markers, scene, strip  # noqa: E402

NAN = float("nan")
Z0, ARC = 0.3, 0.25


def _log(gen, sender, delay, status) -> PacketLog:
    gen = np.asarray(gen, dtype=np.float64)
    delay = np.asarray(delay, dtype=np.float64)
    return PacketLog(
        gen_time_s=gen,
        sender=np.asarray(sender, dtype=np.int64),
        tx_time_s=gen + 0.0 * delay,
        delay_s=delay,
        status=np.asarray(status, dtype=np.int8),
        ts_time_s=np.zeros(1),
        ts_s=np.full(1, 0.02),
        dhat_time_s=np.zeros(0),
        dhat_s=np.zeros(0),
        leaders=np.zeros(1, dtype=np.int64),
        t_rot_s=10.0,
        horizon_s=10.0,
    )


# p0 delivered, p1 late, p2 erased, p3 dropped (never on the air), p4 sent by robot 2
LOG = _log(
    gen=[1.00, 1.02, 1.04, 1.05, 2.00],
    sender=[0, 0, 0, 0, 2],
    delay=[0.10, 0.20, 0.04, NAN, 0.20],
    status=[DELIVERED, LATE, ERASED, DROPPED, DELIVERED],
)
ROBOTS = np.array([[0.0, 0.0], [2.0, 0.0], [0.0, 4.0]])


# ---- packet markers ---------------------------------------------------------------------------
def test_markers_halfway_at_half_the_delay():
    # t = 1.05: p0 at f = 0.05/0.10 = 1/2, p1 at f = 0.03/0.20 = 0.15, p2 at f = 0.01/0.04 = 1/4;
    # p3 dropped. Each goes from robot 0 to robots 1 (2, 0) and 2 (0, 4): xy = f * target;
    # z = 0.3 + 4 * 0.25 * f (1 - f): f=1/2 -> 0.55, f=0.15 -> 0.4275, f=1/4 -> 0.4875
    pos, rgba, recv = markers.packet_markers(LOG, 1.05, ROBOTS, Z0, ARC)
    expected = [
        (1.0, 0.0, 0.55), (0.0, 2.0, 0.55),
        (0.3, 0.0, 0.4275), (0.0, 0.6, 0.4275),
        (0.5, 0.0, 0.4875), (0.0, 1.0, 0.4875),
    ]  # fmt: skip
    np.testing.assert_allclose(pos, expected, atol=1e-12)
    assert recv.tolist() == [1, 2, 1, 2, 1, 2]
    want = [markers.STATUS_RGBA[s] for s in (DELIVERED, DELIVERED, LATE, LATE, ERASED, ERASED)]
    np.testing.assert_allclose(rgba, want)


def test_markers_leave_with_generation_and_stop_at_arrival():
    idx, frac = markers.in_flight(LOG, 1.0)  # p0 generated now: f = 0, at its sender
    assert idx.tolist() == [0] and frac.tolist() == [0.0]
    # t = 1.12: p0 arrived at 1.10 and p2 at 1.08; p1 (arrives 1.22) at f = 0.10/0.20 = 1/2
    idx, frac = markers.in_flight(LOG, 1.12)
    assert idx.tolist() == [1]
    assert frac == pytest.approx([0.5], abs=1e-12)
    assert markers.in_flight(LOG, 0.5)[0].size == 0
    assert markers.packet_markers(LOG, 1.5, ROBOTS, Z0, ARC)[0].shape == (0, 3)


def test_markers_from_the_sender_that_leads():
    # p4: robot 2 at (0, 4) sends at 2.00, delay 0.20; t = 2.10 -> f = 1/2: halfway to robot 0
    # (0, 2) and to robot 1 (1, 2), z = 0.3 + 0.25 = 0.55
    pos, _, recv = markers.packet_markers(LOG, 2.10, ROBOTS, Z0, ARC)
    np.testing.assert_allclose(pos, [(0.0, 2.0, 0.55), (1.0, 2.0, 0.55)], atol=1e-12)
    assert recv.tolist() == [0, 1]


def test_arc_points_are_the_markers_path():
    pts = markers.arc_points(ROBOTS[0], ROBOTS[1], Z0, ARC, 4)
    # f = 0, 1/4, 1/2, 3/4, 1: x = 2 f, z = 0.3 + f (1 - f)
    np.testing.assert_allclose(pts[:, 0], [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(pts[:, 2], [0.3, 0.4875, 0.55, 0.4875, 0.3])


def test_fates_counted_at_arrival():
    # arrivals: p0 1.10, p1 1.22, p2 1.08, p4 2.20; at 1.10 delivered p0, erased p2, late none
    assert markers.fates_so_far(LOG, 1.10) == {DELIVERED: 1, LATE: 0, ERASED: 1}
    assert markers.fates_so_far(LOG, 3.0) == {DELIVERED: 2, LATE: 1, ERASED: 1}


def test_fates_of_the_clip_count_only_its_packets():
    # a clip from 1.05 s: the packets generated before it (p0 at 1.0) are not counted
    gen = LOG.gen_time_s
    since = 1.05
    want = markers.fates_so_far(LOG, 3.0)
    early = {code: int(np.sum((gen < since) & (LOG.status == code)
                              & (gen + LOG.delay_s <= 3.0))) for code in want}  # fmt: skip
    got = markers.fates_so_far(LOG, 3.0, since_s=since)
    assert got == {code: want[code] - early[code] for code in want}
    assert sum(early.values()) >= 1  # the clip really leaves some out


# ---- path and camera --------------------------------------------------------------------------
def test_path_is_simplified_and_cut_at_now():
    t = np.arange(7) * 0.1
    # an L: (0,0) (1,0) (2,0) then (2,1) (2,2) (2,3) (2,4)
    xy = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [2, 3], [2, 4]], dtype=float)
    np.testing.assert_array_equal(scene.path_between(t, xy, 0.0, 0.6), [[0, 0], [2, 0], [2, 4]])
    np.testing.assert_array_equal(scene.path_between(t, xy, 0.0, 0.35), [[0, 0], [2, 0], [2, 1]])
    np.testing.assert_array_equal(scene.path_between(t, xy, 0.2, 0.4), [[2, 0], [2, 2]])
    # a kink of 4 mm stays inside the 5 mm tolerance, one of 6 mm does not
    kink = np.array([[0, 0], [1, 0.004], [2, 0]])
    assert scene.simplify(kink, 0.005).shape[0] == 2
    assert scene.simplify(kink + [[0, 0], [0, 0.002], [0, 0]], 0.005).shape[0] == 3


def test_grid_lines_on_multiples_of_the_spacing_around_the_payload():
    lines = scene.grid_lines(np.array([0.3, -0.2]))
    # x in [0.3 - 4, 0.3 + 4] on multiples of 0.5: -3.5 .. 4.0 (16 lines); y in [-4.2, 3.8]:
    # -4.0 .. 3.5 (16 lines)
    assert lines.shape == (32, 2, 2)
    np.testing.assert_allclose(lines[0], [[-3.5, -4.2], [-3.5, 3.8]])
    np.testing.assert_allclose(lines[16], [[-3.7, -4.0], [4.3, -4.0]])


def test_projection_of_a_camera_looking_down():
    # camera at z = 10 looking down, image 200 x 100, near 1, top/bottom +-1, width 0 -> half
    # width 1 * 200/100 = 2. (0,0,0): straight ahead -> the centre (100, 50). (5, 2.5, 0): at
    # depth 10, x = 5/10 = 0.5 -> column (0.5 + 2)/4 * 200 = 125; y = 0.25 -> row
    # (1 - 0.25)/2 * 100 = 37.5
    cam = SimpleNamespace(
        pos=(0.0, 0.0, 10.0), forward=(0.0, 0.0, -1.0), up=(0.0, 1.0, 0.0), frustum_near=1.0,
        frustum_top=1.0, frustum_bottom=-1.0, frustum_width=0.0, frustum_center=0.0,
    )  # fmt: skip
    px = scene.project(cam, np.array([[0, 0, 0], [5, 2.5, 0]]), 200, 100)
    np.testing.assert_allclose(px, [[100, 50], [125, 37.5]])


# ---- the strip --------------------------------------------------------------------------------
def _strip(window=(50.0, 74.0)) -> strip.Strip:
    t = np.arange(0, 80, 0.01)
    # T_s 30 ms, D-hat 50 ms, D_max 150 ms: the y axis is [0, 1.25 * 150 = 187.5] ms
    return strip.Strip(
        t, np.full_like(t, 0.03), np.full_like(t, 0.05), PROFILES["nominal"], window, 0.15,
        640, 144,
    )  # fmt: skip


def _band_rgb(faded: bool) -> np.ndarray:
    a = strip.CONGESTED_ALPHA
    rgb = 255 * (1 - a) + 255 * np.array(strip.CONGESTED_RGB) * a
    return rgb * (1 - strip.FUTURE_FADE) + 255 * strip.FUTURE_FADE if faded else rgb


def test_congested_band_at_its_columns():
    s = _strip()
    # window [50, 74], axes from 0.075 to 0.7 of 640 px: t -> 640 (0.075 + 0.625 (t - 50)/24);
    # t = 60 -> 214.67 -> 215, t = 74 -> 448, t = 50 -> 48
    assert (s.column(50), s.column(60), s.column(74)) == (48, 215, 448)
    top, bottom = s.rows
    row = int(round(bottom - (bottom - top) * 100 / 187.5))  # the 100 ms level: no curve there
    img = s.at(74.0, np.zeros(4), 0).astype(float)
    for c in (218, 300, 440):
        np.testing.assert_allclose(img[row, c], _band_rgb(False), atol=1.5)
    for c in (60, 150, 211):
        np.testing.assert_array_equal(img[row, c], (255, 255, 255))
    # at t = 55 the cursor is at 640 (0.075 + 0.625 * 5/24) = 131.3 -> 131; after it faded
    img = s.at(55.0, np.zeros(4), 0).astype(float)
    np.testing.assert_array_equal(img[row, 131], (20, 20, 20))
    np.testing.assert_allclose(img[row, 300], _band_rgb(True), atol=1.5)
    np.testing.assert_array_equal(img[row, 150], (255, 255, 255))


def test_strip_before_the_congested_phase_has_no_band():
    img = _strip((10.0, 30.0)).at(30.0, np.zeros(4), 0)
    assert not np.any(np.all(np.abs(img - _band_rgb(False)) < 1.5, axis=-1))


def test_stale_command_age_bar_is_red():
    s = _strip()
    red = np.array(strip.STALE_RGB)
    fresh = s.at(60.0, np.array([0.0, 0.05, 0.1, math.inf]), 0)
    assert not np.any(np.all(fresh == red, axis=-1))
    stale = s.at(60.0, np.array([0.0, 0.05, 0.2, math.inf]), 0)  # robot 2: 200 ms > D_max
    assert np.any(np.all(stale == red, axis=-1))


def test_command_age_bars_have_a_scale_with_d_max():
    # D_max = 150 ms: the scale under the bars reads 0 and 300 ms at its ends and
    # "D_max = 150 ms" under its middle; its grey axis line spans the bars (about 90 px)
    s = _strip()
    img = s.at(60.0, np.array([0.0, 0.05, 0.1, math.inf]), 0)
    grey = np.all(img == (90, 90, 90), axis=-1)
    rows = np.flatnonzero(grey[:, s.cols[1] + 40 :].sum(axis=1) > 50)  # a long grey line
    assert rows.size >= 1 and rows.max() > s.height_px - 60
    # the text of the scale is drawn (dark pixels) under that line, right of the plot
    below = img[rows.max() + 4 :, s.cols[1] + 40 :]
    assert np.any(np.all(below == (60, 60, 60), axis=-1))


def test_congested_phase_is_the_worst():
    assert strip.congested_phase(PROFILES["nominal"]) == 1
    assert strip.congested_phase(PROFILES["harsh"]) == 1
    one = Phase(0.0, 0.0, 0.02, 0.015, 0.0, "only")
    assert strip.congested_phase((one,)) is None
    milder = Phase(10.0, 0.0, 0.01, 0.01, 0.0, "calm")
    assert strip.congested_phase((one, milder)) is None
    spans = strip.phase_spans(PROFILES["nominal"], 50.0, 130.0)
    assert spans == [(0, 50.0, 60.0), (1, 60.0, 120.0), (2, 120.0, 130.0)]


# ---- the GIF writer ---------------------------------------------------------------------------
def test_gif_frames_decode_to_their_colours(tmp_path):
    from PIL import Image

    from carrynet.render.frame import key_colours
    from carrynet.render.writers import writer

    keys = key_colours()
    frames = []
    for k in range(4):  # a still background, a moving block of each key colour in turn
        a = np.full((32, 48, 3), 255, np.uint8)
        a[:, :8] = keys[0]
        a[8:16, 8 + 8 * k : 16 + 8 * k] = keys[1 + k]
        frames.append(a)
    append, close = writer(tmp_path / "t.gif", 10, keys)
    for a in frames:
        append(a)
    close()
    with Image.open(tmp_path / "t.gif") as im:
        assert im.n_frames == 4
        for k, a in enumerate(frames):
            im.seek(k)
            np.testing.assert_array_equal(np.asarray(im.convert("RGB")), a)


# ---- end to end -------------------------------------------------------------------------------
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


def test_render_gif_via_cli_from_start_shows_the_congested_band(tmp_path):
    from PIL import Image

    from carrynet.cli import main
    from carrynet.render.video import strip_height_px

    out = tmp_path / "s2.gif"
    argv = ["render", "S2", "--start", "59", "--seconds", "2", "--fps", "5", "--out", str(out)]
    assert main([*argv, "-q"]) == 0
    with Image.open(out) as im:
        assert (im.n_frames, im.size) == (10, (640, 480))
        im.seek(9)  # t = 59 + 9/5 = 60.8
        last = np.asarray(im.convert("RGB")).astype(float)
    # strip: the bottom 144 rows; window [59, 61]: t = 60 at 640 (0.075 + 0.625/2) = 248,
    # t = 60.8 (cursor) at 640 (0.075 + 0.625 * 0.9) = 408
    assert strip_height_px(480) == 144
    band = np.all(np.abs(last[-144:] - _band_rgb(False)) <= 2.0, axis=-1).sum(axis=0)
    assert band[:246].sum() == 0
    assert np.all(band[252:404] > 10)


def test_render_bad_options_are_usage_errors(tmp_path):
    from carrynet.cli import main

    assert main(["render", "S0", "--seconds", "1", "--out", str(tmp_path / "x.avi")]) == 2
    assert main(["render", "S0", "--start", "-1", "--out", str(tmp_path / "x.gif")]) == 2
    assert main(["render", "S0", "--start", "500", "--out", str(tmp_path / "x.gif")]) == 2
