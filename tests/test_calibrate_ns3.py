"""The calibration round trip against ns-3, reduced for CI: S0 over a 20 s mission (the good
phase only), fitted on one seed, checked on a held-out one. The full form (5 + 2 seeds, 200 s)
is ``carrynet calibrate S0 --seeds 5 --check 2`` (docs/ns3-validation.md)."""

from __future__ import annotations

import json

import pytest

from carrynet.cli import main
from carrynet.net.ns3 import runtime

pytestmark = pytest.mark.skipif(not runtime.installed(), reason='needs pip install -e ".[ns3]"')


def test_calibrated_parametric_model_matches_ns3_on_a_held_out_seed(tmp_path, capsys):
    out, js = tmp_path / "s0.toml", tmp_path / "s0.json"
    rc = main(["calibrate", "S0", "--seeds", "1", "--check", "1", "--set",
               "mission.n_segments=2", "--out", str(out), "--json", str(js), "-q"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    res = json.loads(js.read_text())
    (trip,) = res["round_trip"]  # 20 s: the good phase [0, 20) only
    # 20 s at T_s = 60 ms: 334 packets; ns-3 counts each at its 3 followers, the calibrated
    # model's one fate once (the same loss and delay statistics)
    assert trip["phase"] == "good" and (trip["pairs_ref"], trip["pairs_cal"]) == (1002, 334)
    # against ns-3 the calibrated model has no D_q (ns-3's queueing is in its delays)
    assert 'queue_model = "none"' in out.read_text()
    assert trip["loss_ok"] and abs(trip["loss_diff"]) <= 0.02
    assert trip["mean_delay_ok"] and abs(trip["mean_delay_rel"]) <= 0.10
    # the fitted law starts at the 802.11a frame: a 64-byte UDP broadcast at 6 Mbit/s is a
    # 128-byte MPDU (MAC header 24 + LLC/SNAP 8 + IP 20 + UDP 8 + 64 + FCS 4), so
    # ceil((16 + 8 * 128 + 6) / 24) = 44 OFDM symbols of 4 us = 176 us, plus 16 us preamble and
    # 4 us SIGNAL = 196 us on the air, after the DIFS of 16 + 2 * 9 = 34 us: 230 us (and a few
    # ns of propagation) above the slot start
    (ph,) = res["phases"]
    assert 229e-6 < ph["jitter_lo_s"] < 231e-6


def test_calibrate_on_edge_ns3_fits_its_fading_loss(tmp_path, capsys):
    """``--ns3-profile edge-ns3`` runs the source under edge-ns3's radio (10 dB of Rayleigh fade
    margin at the farthest follower): the fitted good phase then carries an extra loss near the
    outage the margins predict, 1 - exp(-10^-1.161) = 6.67 % at the two adjacent followers and
    1 - exp(-10^-1.0) = 9.52 % at the diagonal one, mean 7.6 % (plus ~1 % of shared
    hidden-terminal losses in the good phase, docs/ns3.md), not the 0 of nominal-ns3."""
    out, js = tmp_path / "edge.toml", tmp_path / "edge.json"
    rc = main(["calibrate", "S0", "--ns3-profile", "edge-ns3", "--seeds", "1", "--check", "0",
               "--set", "mission.n_segments=2", "--out", str(out), "--json", str(js),
               "-q"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    assert "(profile 'edge-ns3')" in out.read_text()
    res = json.loads(js.read_text())
    (ph,) = res["phases"]  # 20 s: 334 packets x 3 followers
    assert ph["pairs"] == 1002 and 0.04 < ph["lost"] / ph["pairs"] < 0.14
    assert abs(res["p_loss"] + ph["extra_loss"] - ph["lost"] / ph["pairs"]) < 1e-9
