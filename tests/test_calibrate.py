"""The calibration fit (``carrynet.analysis.calibrate``) and its round trip on the parametric
model itself: simulate with known phase parameters, fit, recover them."""

import json
import math

import numpy as np
import pytest

from carrynet.analysis.calibrate import (
    THETA_MIN_S,
    fit_channel,
    fit_exp_uniform,
    fit_moments,
    log_density,
)
from carrynet.analysis.distribution import exp_uniform_cdf
from carrynet.api import run, run_config
from carrynet.cli import main
from carrynet.errors import ConfigError
from carrynet.experiments.calibration import (
    calibration_target,
    fit_logs,
    model_offset_s,
    ns3_source,
    phase_stats,
    profile_toml,
)
from carrynet.net.channel import PhaseTable, phase_index
from carrynet.net.packets import ChannelDraws
from carrynet.profiles import PROFILES
from carrynet.scenarios import scenario_config


def _sample(rng, n, theta, lo, hi):
    return theta * rng.standard_exponential(n) + lo + (hi - lo) * rng.random(n)


def test_log_density_is_the_derivative_of_the_closed_form_cdf():
    theta, lo, hi = 0.04, 0.04, 0.10
    x = np.linspace(0.041, 0.4, 200)
    h = 1e-7
    num = (exp_uniform_cdf(x + h, theta, lo, hi) - exp_uniform_cdf(x - h, theta, lo, hi)) / (2 * h)
    assert np.allclose(np.exp(log_density(x, theta, lo, hi)), num, rtol=1e-5)
    # w = 0: the shifted exponential exp(-(x - lo)/theta)/theta; at x = lo + theta: 1/(e theta)
    assert math.isclose(np.exp(log_density(np.array([0.03]), 0.01, 0.02, 0.02))[0],
                        1 / (math.e * 0.01), rel_tol=1e-12)  # fmt: skip
    assert log_density(np.array([0.039]), theta, lo, hi)[0] == -np.inf  # below j0


def test_moments_hand_cases():
    # {0, 2}: m = 1, v = 1, mu3 = 0 -> theta = theta_min, w = sqrt(12 (1 - theta^2)) ~ 3.46,
    # j0 = 1 - theta - w/2 < 0 -> j0 = 0, theta = (m + sqrt(12 v - 3 m^2))/4 = (1 + 3)/4 = 1,
    # w = 2 (m - theta) = 0: the exponential of mean 1 (mean 1, variance 1, both matched)
    f = fit_moments(np.array([0.0, 2.0] * 50))
    assert (f.exp_mean_s, f.jitter_lo_s, f.jitter_hi_s) == (1.0, 0.0, 0.0)
    # a constant 5 ms: v = 0, mu3 = 0 -> theta = theta_min, w = 0, j0 = 0.005 - theta_min
    f = fit_moments(np.full(20, 0.005))
    assert f.exp_mean_s == THETA_MIN_S and f.jitter_hi_s == f.jitter_lo_s
    assert math.isclose(f.jitter_lo_s, 0.005 - THETA_MIN_S, rel_tol=1e-12)
    assert math.isclose(f.mean_s, 0.005, rel_tol=1e-12)


@pytest.mark.parametrize("method", ["mle", "moments"])
@pytest.mark.parametrize("profile", ["nominal", "harsh"])
def test_fit_recovers_each_phase_of_the_paper(method, profile):
    rng = np.random.default_rng(7)
    n = 5000
    for ph in PROFILES[profile]:
        x = _sample(rng, n, ph.exp_mean_s, ph.jitter_lo_s, ph.jitter_hi_s)
        f = fit_exp_uniform(x, method)
        sd = math.sqrt(ph.exp_mean_s**2 + (ph.jitter_hi_s - ph.jitter_lo_s) ** 2 / 12)
        # the fitted mean within 4 standard errors sd/sqrt(n) of the true mean
        # (nominal congested: sd = sqrt(0.04^2 + 0.06^2/12) = 0.0436 s, 4 SE = 2.5 ms)
        assert abs(f.mean_s - (ph.exp_mean_s + (ph.jitter_lo_s + ph.jitter_hi_s) / 2)) < (
            4 * sd / math.sqrt(n)
        )
        # each parameter within 25 % of the phase's spread sd (measured RMSE at n = 3000 over
        # 20 replications: MLE <= 0.06 sd, moments <= 0.12 sd; 0.25 sd is 11 ms in the congested
        # harsh phase, 1.0 ms in the nominal good one)
        tol = 0.25 * sd
        assert abs(f.exp_mean_s - ph.exp_mean_s) < tol
        assert abs(f.jitter_lo_s - ph.jitter_lo_s) < tol
        assert abs(f.jitter_hi_s - ph.jitter_hi_s) < tol
        assert 0.0 <= f.jitter_lo_s <= f.jitter_hi_s and f.exp_mean_s >= THETA_MIN_S


def test_fit_refuses_what_the_law_cannot_give():
    with pytest.raises(ConfigError, match="too few"):
        fit_exp_uniform(np.ones(3))
    with pytest.raises(ConfigError, match="2 of 20 residual delays are below 0"):
        fit_exp_uniform(np.r_[np.full(18, 0.01), -0.001, -0.002])
    with pytest.raises(ConfigError, match="method"):
        fit_exp_uniform(np.ones(30), method="median")


def test_fit_channel_loss_and_extra():
    # three windows with 1000 pairs each, lost 50, 250, 70: p_loss = 0.05 (the smallest),
    # extra = 0, 0.20, 0.02
    rng = np.random.default_rng(1)
    gen = np.concatenate([np.linspace(a, a + 50, 1000) for a in (0.0, 60.0, 120.0)])
    lost = np.zeros(3000, dtype=bool)
    for k, n_lost in enumerate((50, 250, 70)):
        lost[1000 * k : 1000 * k + n_lost] = True
    res = _sample(rng, 3000, 0.01, 0.0, 0.01)
    fit = fit_channel(gen, res, lost, [("a", 0, 60), ("b", 60, 120), ("c", 120, 200)])
    assert fit.p_loss == 0.05
    assert [round(p.extra_loss, 12) for p in fit.phases] == [0.0, 0.2, 0.02]
    assert [f.n_pairs for f in fit.fits] == [1000, 1000, 1000]


def test_model_offset_leaves_exactly_the_drawn_base_delay():
    """The residual D - D_sched - D_q of a parametric S1 run (delay-aware: T_s and D_q vary)
    is the drawn theta E + j0 + (j1 - j0) U of its phase, packet for packet."""
    r = run("S1", seed=2, comm_only=True)
    cfg, log = r.config, r.log
    dr = ChannelDraws.draw(cfg.seed, log.n_packets)
    ph = PhaseTable.from_phases(cfg.channel.phases, cfg.channel.p_loss)
    k = np.array([phase_index(t, ph.start_s) for t in log.gen_time_s])
    base = ph.exp_mean_s[k] * dr.exp_std + ph.jitter_lo_s[k]
    base += (ph.jitter_hi_s[k] - ph.jitter_lo_s[k]) * dr.jitter_u
    assert np.max(np.abs(log.delay_s - model_offset_s(cfg, log) - base)) < 1e-15


def test_csma_is_calibrated_in_its_deterministic_form():
    """CSMA's backoff is random: only its form without backoff and collision (p_busy = p_coll
    = 0) is calibrated, where the offset is 0 and the residual is the whole delay."""
    cfg = scenario_config("Baseline")
    log = run_config(cfg.replace(seed=0), comm_only=True).log
    with pytest.raises(ConfigError, match="calibrate its calibration form"):
        model_offset_s(cfg, log)
    form = calibration_target(cfg)
    assert (form.mac.params.p_busy, form.mac.params.p_coll) == (0.0, 0.0)
    assert np.all(model_offset_s(form, log) == 0.0)
    with pytest.raises(ConfigError, match="mac.name='tdma_negotiated' cannot be calibrated"):
        calibration_target(cfg.with_overrides({"mac.name": "tdma_negotiated"}))


def test_round_trip_on_the_parametric_model(tmp_path):
    """Fit S0 (nominal) on seeds 0-1, write the profile, run the calibrated profile on the
    held-out seeds 2-3 against S0 itself: the recovered phases are the table's, and the round
    trip's loss within 0.02 and mean delay within 10 % per phase."""
    cfg = scenario_config("S0")
    logs = [(cfg.replace(seed=s), run_config(cfg.replace(seed=s), comm_only=True).log)
            for s in (0, 1)]  # fmt: skip
    fit = fit_logs(cfg, logs)
    # ~2 x 1000 packets per 60 s phase at T_s = 60 ms; the loss of each phase within 4 binomial
    # standard errors: congested 0.25 -> 4 sqrt(0.25 0.75 / 2000) = 0.039
    for f, ph in zip(fit.fits, PROFILES["nominal"], strict=True):
        p = 0.05 + ph.extra_loss
        assert abs(f.loss - p) < 4 * math.sqrt(p * (1 - p) / f.n_pairs)
        sd = math.sqrt(ph.exp_mean_s**2 + (ph.jitter_hi_s - ph.jitter_lo_s) ** 2 / 12)
        assert abs(f.delay.exp_mean_s - ph.exp_mean_s) < 0.25 * sd
        assert abs(f.delay.jitter_lo_s - ph.jitter_lo_s) < 0.25 * sd
        assert abs(f.delay.jitter_hi_s - ph.jitter_hi_s) < 0.25 * sd
    path = tmp_path / "cal.toml"
    path.write_text(profile_toml(fit, cfg, ["S0 parametric, seeds 0-1"]))
    cal = scenario_config("S0", config_file=path)
    assert cal.channel.phases == fit.phases and cal.channel.p_loss == fit.p_loss
    held = (2, 3)
    ref = phase_stats(cfg, [run_config(cfg.replace(seed=s), comm_only=True).log for s in held])
    got = phase_stats(cal, [run_config(cal.replace(seed=s), comm_only=True).log for s in held])
    assert (abs(got["loss"] - ref["loss"]) < 0.02).all()
    assert (abs(got["mean_delay_s"] / ref["mean_delay_s"] - 1) < 0.10).all()


def test_cli_calibrate_against_the_model_itself_then_run_it(tmp_path, capsys):
    """``carrynet calibrate --against parametric`` writes a [channel] file that ``carrynet run
    --config`` reads, with the round trip in its header; usage errors exit 2 in one line."""
    out = tmp_path / "s0.toml"
    rc = main(["calibrate", "S0", "--seeds", "2", "--check", "1", "--against", "parametric",
               "--out", str(out), "--json", str(tmp_path / "c.json"), "-q"])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    text = out.read_text()
    assert "# round trip on held-out seeds 2-2" in text and "[[channel.phases]]" in text
    res = json.loads((tmp_path / "c.json").read_text())
    assert [p["name"] for p in res["phases"]] == ["good", "congested", "recovery"]
    assert res["fit_seeds"] == [0, 1] and res["check_seeds"] == [2]
    assert "round trip on held-out seeds" in capsys.readouterr().out  # the tables
    assert main(["run", "S0", "--config", str(out), "--comm-only", "--json", "-"]) == 0
    assert json.loads(capsys.readouterr().out)["profile"] == "custom"
    for argv, msg in (
        (["--seeds", "0"], "--seeds must be at least 1"),
        (["--against", "omnet"], "--against 'omnet' is not one of"),
        (["--method", "median"], "--method 'median' is not one of"),
        (["--ns3-profile", "edge-ns3", "--against", "parametric"], "--ns3-profile needs"),
        (["--ns3-profile", "edge"], "--ns3-profile 'edge' is not an ns-3 profile"),
        (["--ns3-profile", "edge-ns3", "--profile", "harsh"], "add --profile nominal"),
    ):
        assert main(["calibrate", "S0", "--out", str(out), *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert msg in err and len(err.splitlines()) == 1
    rc = main(["calibrate", "S0", "--set", "mac.name=tdma_negotiated", "--out", str(out)])
    assert rc == 2 and "cannot be calibrated" in capsys.readouterr().err


def test_queue_model_none_leaves_only_the_slot_wait():
    """``channel.queue_model = "none"``: D = D_sched + D_base. S0 (T_s = 60 ms, N = 4, T_f =
    17 ms, leader 0): packet j at 60 j ms waits for the next multiple of 17 ms, so packet 1
    (60 ms) leaves at 68 ms: D_sched = 8 ms; the paper's D_q at rho = 17/60 would add
    0.2833 * 17 / 0.7167 = 6.72 ms. The controller's feed-forward keeps the paper's law."""
    from carrynet.net.sampling import feedforward_period_s

    cfg = scenario_config("S0", overrides={"channel.queue_model": "none"})
    log = run_config(cfg, comm_only=True).log
    off = model_offset_s(cfg, log)
    assert math.isclose(off[1], 0.008, abs_tol=1e-12) and off[0] == 0.0
    paper = model_offset_s(scenario_config("S0"), log)
    assert math.isclose(paper[1] - off[1], (17 / 60) * 0.017 / (1 - 17 / 60), rel_tol=1e-9)
    base = log.delay_s - off  # D_base >= j0 of its phase, and no D_q anywhere
    assert np.all(base[log.status != 3] >= 0.0)
    args = (0.017, 0.06, 0.012, 0.001)
    assert feedforward_period_s(*args, 2) == feedforward_period_s(*args, 0)


def test_the_ns3_source_of_a_target_and_of_a_named_ns3_profile():
    """``ns3_source``: by default the target profile's ns-3 counterpart; ``edge-ns3`` (which
    shares nominal's windows) with its radio (-82 + 10 + 48.29 = -23.71 dBm, Rayleigh), the
    user's own ``network.ns3.*`` settings applied last."""
    target = scenario_config("S0")
    plain = ns3_source(target)
    assert (plain.network.simulator, plain.channel.profile) == ("ns3", "nominal-ns3")
    assert plain.network.ns3.fading == "none"
    edge = ns3_source(target, None, "edge-ns3")
    assert edge.channel.profile == "edge-ns3"
    assert (edge.network.ns3.fading, edge.network.ns3.nakagami_m) == ("nakagami", 1.0)
    assert abs(edge.network.ns3.tx_power_dbm - (-82 + 10 + 48.29)) < 0.01
    mine = ns3_source(target, {"network.ns3.tx_power_dbm": -20.0}, "edge-ns3")
    assert mine.network.ns3.tx_power_dbm == -20.0 and mine.network.ns3.fading == "nakagami"
    with pytest.raises(ConfigError, match="phase windows of 'nominal'"):
        ns3_source(scenario_config("S0", profile="harsh"), None, "edge-ns3")
