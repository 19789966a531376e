"""The edge-ns3 profile (docs/ns3.md, "Profiles"): its radio derived by hand from 802.11a's
sensitivity, and ns-3's losses on its links against the Rayleigh outage that derivation
predicts; the ns-3 study's cells that carry it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from carrynet.experiments.studies import STUDIES
from carrynet.ns3config import (
    EDGE_FARTHEST_M,
    NS3_PROFILE_SETTINGS,
    NS3_PROFILES,
    Ns3Options,
    path_loss_db,
    rayleigh_loss,
)


def test_the_edge_radio_is_the_link_budget_worked_by_hand():
    o = Ns3Options()
    # the farthest follower: the diagonal of the 0.8 m square, 0.8 sqrt(2) = 1.1314 m;
    # ns-3's log-distance loss: 46.6777 + 30 log10(1.1314) = 46.6777 + 1.6082 = 48.2859 dB
    assert math.isclose(EDGE_FARTHEST_M, 1.131371, abs_tol=1e-6)
    assert path_loss_db(EDGE_FARTHEST_M, o) == pytest.approx(48.2859, abs=1e-4)
    # within the 1 m reference distance ns-3 keeps the reference loss (0.8 m: 46.6777 dB)
    assert path_loss_db(0.8, o) == o.reference_loss_db
    # tx = sensitivity + fade margin + path loss = -82 + 10 + 48.2859 = -23.7141 dBm
    radio = NS3_PROFILE_SETTINGS["edge-ns3"]
    assert radio == {"tx_power_dbm": -23.7142, "fading": "nakagami", "nakagami_m": 1.0}
    # Rayleigh outage 1 - exp(-10^(-M/10)): 10 dB -> 1 - exp(-0.1) = 0.09516
    assert rayleigh_loss(10.0) == pytest.approx(0.0951626, abs=1e-7)
    assert rayleigh_loss(0.0) == pytest.approx(1.0 - math.exp(-1.0), rel=1e-12)
    # the interferers (10 m, ns-3's 16.02 dBm) hear the team at -23.71 - 46.68 - 30 =
    # -100.39 dBm, under the -82 dBm sensitivity: hidden terminals
    assert radio["tx_power_dbm"] - path_loss_db(10.0, o) == pytest.approx(-100.39, abs=0.01)
    # the load phases are nominal-ns3's: only the radio differs
    assert NS3_PROFILES["edge-ns3"] == NS3_PROFILES["nominal-ns3"]


def test_the_study_carries_edge_ns3_with_its_radio_against_nominal():
    import carrynet.api  # noqa: F401 - registers the parts

    for exp in STUDIES["ns3"].experiments():
        cell = exp.cell("edge/ns3")
        assert cell.ref_cell == "nominal/parametric"
        cfg = cell.config(0)
        assert cfg.network.simulator == "ns3" and cfg.channel.profile == "edge-ns3"
        assert cfg.network.ns3.tx_power_dbm == -23.7142 and cfg.network.ns3.fading == "nakagami"
        assert [p.name for p in cfg.channel.phases] == ["good", "congested", "recovery"]


ns3 = pytest.importorskip("carrynet.net.ns3.runtime")


@pytest.mark.skipif(not ns3.installed(), reason='needs pip install -e ".[ns3]"')
def test_ns3_loses_on_the_edge_links_what_rayleigh_fading_predicts():
    """S0 over edge-ns3's radio with no interferer (60 s, one seed): each follower's loss is
    the Rayleigh outage of its link's margin. Robot 0 sends; robots 1 and 3 are 0.8 m away
    (margin 10 + 48.2859 - 46.6777 = 11.608 dB: 1 - exp(-10^-1.1608) = 0.0667), robot 2 on
    the diagonal (10 dB: 0.0952). With 1000 packets a follower's loss has a binomial standard
    error of about 0.008-0.009; the tolerances are about 3 of them. Had ns-3 extrapolated the
    log-distance law below 1 m, the adjacent robots would lose 0.0348."""
    import carrynet

    res = carrynet.run("S0", profile="edge-ns3", seed=0, comm_only=True, overrides={
        "network.simulator": "ns3", "mission.n_segments": 6,
        "network.ns3.phases": [{"start_s": 0.0, "interferers": 0, "load_mbps": 0.0}],
        **{f"network.ns3.{k}": v for k, v in NS3_PROFILE_SETTINGS["edge-ns3"].items()},
    })  # fmt: skip
    st = res.log.rx_status
    assert (st[:, 0] == -1).all()
    lost = (st[:, 1:] != 0).mean(axis=0)
    adjacent, diagonal = rayleigh_loss(10.0 + 48.2859 - 46.6777), rayleigh_loss(10.0)
    assert adjacent == pytest.approx(0.0667, abs=1e-4)
    assert lost[[0, 2]] == pytest.approx([adjacent] * 2, abs=0.025)
    assert lost[1] == pytest.approx(diagonal, abs=0.03)
    # fading is drawn per (frame, receiver): the followers lose nearly independently
    from carrynet.analysis.receivers import joint_loss

    assert abs(joint_loss(st).phi) < 0.1
    assert np.isin(st[:, 1:], (0, 1)).all()  # delivered or erased, never late: no queue
