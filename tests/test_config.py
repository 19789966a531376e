"""Configuration: paper defaults, strict validation, TOML round trip, overrides."""

import tomllib

import pytest

from carrynet.config import RunConfig, from_dict
from carrynet.errors import ConfigError
from carrynet.profiles import Phase
from carrynet.scenarios import scenario_config
from carrynet.userinput import load_toml, parse_override


def test_paper_defaults():
    cfg = RunConfig()
    # Table tab:sim-params
    assert cfg.plant.kp_n_per_m == 2.0e4 and cfg.plant.kd_n_s_per_m == 1.0e3
    assert cfg.plant.kprop_n == 120 and cfg.plant.kpsi_n_m_per_rad == 50
    assert cfg.frame.slot_s == 0.004 and cfg.frame.guard_s == 0.001
    assert cfg.channel.d_max_s == 0.15 and cfg.channel.p_loss == 0.05
    assert cfg.sampling.t_fixed_s == 0.060
    assert (cfg.sampling.t_min_s, cfg.sampling.t_max_s) == (0.022, 0.12)
    ffpi = scenario_config("S1").sampling.params
    assert (ffpi.kp, ffpi.ki, ffpi.gamma) == (1.2, 0.18, 0.25)
    assert (ffpi.beta_up, ffpi.beta_down) == (0.30, 0.85)
    csma = scenario_config("Baseline").mac.params
    assert csma.p_busy == 0.30 and csma.p_coll == 0.03 and csma.max_stages == 5
    assert cfg.horizon_s == 200.0
    # T_f = N * slot + guard = 4 * 0.004 + 0.001 = 0.017 s (eq. frame_duration)
    assert cfg.frame_s == pytest.approx(0.017, abs=1e-15)
    # N = 8: 8 * 0.004 + 0.001 = 0.033 s
    assert cfg.replace(n_robots=8).frame_s == pytest.approx(0.033, abs=1e-15)


def test_profiles_are_the_table():
    nominal = RunConfig().channel.phases
    assert [p.start_s for p in nominal] == [0.0, 60.0, 120.0]
    assert [(p.jitter_lo_s, p.jitter_hi_s, p.exp_mean_s, p.extra_loss) for p in nominal] == [
        (0.0, 0.02, 0.015, 0.0),
        (0.04, 0.10, 0.040, 0.20),
        (0.0, 0.02, 0.015, 0.02),
    ]
    harsh = RunConfig().with_overrides({"channel.profile": "harsh"}).channel.phases
    assert [(p.jitter_lo_s, p.jitter_hi_s, p.exp_mean_s, p.extra_loss) for p in harsh] == [
        (0.02, 0.06, 0.03, 0.05),
        (0.08, 0.20, 0.08, 0.35),
        (0.02, 0.06, 0.03, 0.10),
    ]


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            {"sampling.policy": "delay_aware", "sampling.params.kp": -1.0},
            "sampling.params.kp=-1.0 is out of range (sampling policy 'delay_aware'): "
            "allowed [0.0, inf]",
        ),
        (
            {"sampling.policy": "delay_aware", "sampling.params.kq": 1.0},
            "unknown setting sampling.params.kq (sampling policy 'delay_aware'); it has "
            "b_floor_s, beta_down,",
        ),
        (
            {"sampling.params.kp": 1.0},
            "unknown setting sampling.params.kp (sampling policy 'fixed'); it has no parameters",
        ),  # fmt: skip
        (
            {"mac.name": "csma", "mac.params.p_busy": 1.5},
            "mac.params.p_busy=1.5 is out of range (MAC 'csma'): allowed [0.0, 1.0]",
        ),
        ({"mac.name": "csma", "mac.params.w0": 2.5}, "mac.params.w0: expected an integer"),
        ({"sampling.kq": 1.0}, "unknown setting 'sampling.kq'"),
        ({"bogus.kp": 1.0}, "unknown setting 'bogus.kp'"),
        ({"sampling.k_frames": 1.5}, "sampling.k_frames: expected an integer"),
        ({"channel.p_loss": 1.5}, "channel.p_loss=1.5 is out of range: allowed [0.0, 1.0]"),
        ({"channel.d_max_s": "fast"}, "channel.d_max_s: expected a finite number"),
        ({"channel.profile": "stormy"}, "channel.profile='stormy' is not one of"),
        ({"channel.queue_model": "mm1"}, "channel.queue_model='mm1' is not one of paper, md1"),
        ({"n_robots": 1}, "n_robots=1 is out of range"),
        (
            {"mac.name": "aloha"},
            "mac.name='aloha' is not a registered MAC; choose one of csma, ",
        ),
        ({"sampling.policy": "pid"}, "sampling.policy='pid' is not a registered sampling policy"),
        ({"channel.loss_model": "x"}, "channel.loss_model='x' is not a registered loss model"),
        ({"sampling.t_min_s": 0.2}, "must not exceed"),
        ({"leadership.static_leader": 4}, "must be below n_robots=4"),
    ],
)
def test_bad_values_name_field_value_and_range(overrides, message):
    with pytest.raises(ConfigError) as exc:
        RunConfig().with_overrides(overrides)
    assert message in str(exc.value)


def test_toml_round_trip_and_custom_phases(tmp_path):
    cfg = scenario_config("S2", profile="harsh", seed=7, overrides={"sampling.params.kp": 1.8})
    assert from_dict(load_toml_text(tmp_path, cfg.to_toml())) == cfg
    text = """
scenario = "mine"
[channel]
[[channel.phases]]
start_s = 0
jitter_lo_s = 0.0
jitter_hi_s = 0.01
exp_mean_s = 0.01
extra_loss = 0.0
[[channel.phases]]
start_s = 30
jitter_lo_s = 0.05
jitter_hi_s = 0.05
exp_mean_s = 0.02
extra_loss = 0.5
"""
    cfg2 = from_dict(load_toml_text(tmp_path, text))
    assert cfg2.channel.phases[1] == Phase(30.0, 0.05, 0.05, 0.02, 0.5)


def load_toml_text(tmp_path, text):
    p = tmp_path / "c.toml"
    p.write_text(text)
    return load_toml(p)


def test_bad_phases_and_files(tmp_path):
    with pytest.raises(ConfigError, match="start_s must begin at 0"):
        RunConfig().with_phases([Phase(5.0, 0, 0, 0.01, 0)])
    with pytest.raises(ConfigError, match="jitter_hi_s=0.01 is below jitter_lo_s=0.02"):
        Phase(0.0, 0.02, 0.01, 0.01, 0.0)
    with pytest.raises(ConfigError, match="config file not found"):
        load_toml(tmp_path / "missing.toml")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_toml_text(tmp_path, "a = = 1")


def test_parse_override_reads_toml_values():
    assert parse_override("sampling.params.kp=1.8") == ("sampling.params.kp", 1.8)
    assert parse_override("sampling.k_frames=5") == ("sampling.k_frames", 5)
    assert parse_override("channel.profile=harsh") == ("channel.profile", "harsh")
    with pytest.raises(ConfigError, match="key=value"):
        parse_override("sampling.params.kp")


def test_scenarios_resolve():
    assert scenario_config("S0").sampling.policy == "fixed"
    assert scenario_config("S1").sampling.policy == "delay_aware"
    s2 = scenario_config("S2", n_robots=8)
    assert (s2.leadership.policy, s2.n_robots) == ("random", 8)
    b = scenario_config("Baseline")
    assert (b.mac.name, b.sampling.policy) == ("csma", "fixed")
    with pytest.raises(ConfigError, match="unknown scenario"):
        scenario_config("S7")


def test_part_parameters_from_toml_and_overrides(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text(
        'scenario = "S1"\n[sampling]\npolicy = "delay_aware"\n[sampling.params]\nkp = 2\n'
        '[mac]\nname = "csma"\n[mac.params]\np_busy = 0.5\n'
    )
    cfg = from_dict(load_toml(path))
    assert cfg.sampling.params.kp == 2.0 and isinstance(cfg.sampling.params.kp, float)
    assert cfg.sampling.params.ki == 0.18  # the rest take the part's defaults
    assert (cfg.mac.name, cfg.mac.params.p_busy, cfg.mac.params.w0) == ("csma", 0.5, 2)
    # the resolved configuration round-trips through TOML, parameters included
    assert from_dict(tomllib.loads(cfg.to_toml())) == cfg


def test_naming_another_part_drops_the_old_parts_parameters():
    cfg = scenario_config("Baseline", overrides={"mac.params.p_busy": 0.4})
    assert cfg.mac.params.p_busy == 0.4
    tdma = cfg.with_overrides({"mac.name": "tdma"})
    from carrynet.net.mac.tdma import TdmaParams

    assert tdma.mac.name == "tdma" and tdma.mac.params == TdmaParams()  # CSMA's are gone
    # the new part's parameters in the same overrides apply to the new part, in any order
    back = tdma.with_overrides({"mac.params.w0": 4, "mac.name": "csma"})
    assert (back.mac.params.w0, back.mac.params.p_busy) == (4, 0.3)
