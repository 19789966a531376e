"""The part checker (``carrynet check-part PLUGIN [NAME]``, :mod:`carrynet.net.checkpart`): the
examples keep every rule; a part that breaks one is a configuration error naming the rule
(exit 2, one line), at registration for the cheap rules, at run time for the constants, never
an internal error."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from carrynet.cli import main

ROOT = Path(__file__).resolve().parents[1]
MAC_HEAD = """
    from typing import NamedTuple
    import numpy as np
    from numba import njit
    from carrynet.net.mac import MacBase, register_mac
    from carrynet.net.packets import DELIVERED

    class C(NamedTuple):
        d: float

    @njit
    def tx(ctx, c, draws):
        return ctx.t_ns * 1e-9, 0.0, c.d, DELIVERED
"""


def _run(args, capsys):
    status = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return status, out, err


@pytest.fixture(autouse=True)
def _log_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("CARRYNET_LOG_DIR", str(tmp_path / "logs"))


def test_the_examples_keep_every_rule(capsys):
    status, out, err = _run(["check-part", ROOT / "examples" / "slotted_aloha.py"], capsys)
    assert status == 0, err
    assert out == (
        "MAC 'slotted_aloha': ok (interface, defaults, constants, compiled-signature, "
        "returns, agrees)\n"
    )
    status, out, err = _run(["check-part", ROOT / "examples" / "custom_sampling.py", "aimd"],
                            capsys)  # fmt: skip
    assert status == 0, err
    assert out.startswith("sampling policy 'aimd': ok (interface, defaults, constants")


@pytest.mark.parametrize(
    "name, body, rule, why",
    [
        # the docs' AIMD as it was: a plain tuple as constants
        ("plain_tuple", """
            class M(MacBase):
                compiled = tx
                def constants(self, params, cfg):
                    return (0.001,)
            register_mac("t_plain_tuple", M())
         """, "constants", "it returned a tuple, not a NamedTuple"),
        ("not_numbers", """
            class NT(NamedTuple):
                d: str
            class M(MacBase):
                compiled = tx
                def constants(self, params, cfg):
                    return NT("x")
            register_mac("t_not_numbers", M())
         """, "constants", "NT.d must be a number"),
        ("not_njit", """
            class M(MacBase):
                compiled = tx.py_func
                def constants(self, params, cfg):
                    return C(0.001)
            register_mac("t_not_njit", M())
         """, "interface", "not an @njit function"),
    ],
)  # fmt: skip
def test_the_cheap_rules_refuse_a_part_as_it_registers(tmp_path, capsys, name, body, rule, why):
    p = tmp_path / f"{name}.py"
    p.write_text(textwrap.dedent(MAC_HEAD) + textwrap.dedent(body))
    for args in (["check-part", p], ["run", "S0", "--comm-only", "--plugin", p]):
        status, out, err = _run(args, capsys)
        assert status == 2 and out == "" and err.count("\n") == 1, err
        assert f"--plugin {p}: MAC 't_{name}' breaks rule '{rule}'" in err, err
        assert why in err and "internal error" not in err


@pytest.mark.parametrize(
    "name, body, rule, why",
    [
        ("bad_signature", """
            @njit
            def tx2(ctx, c):
                return 0.0, 0.0, 0.0, DELIVERED
            class M(MacBase):
                compiled = tx2
                def constants(self, params, cfg):
                    return C(0.001)
            register_mac("t_bad_signature", M())
         """, "compiled-signature", "TypingError"),
        ("bad_arity", """
            class M(MacBase):
                def constants(self, params, cfg):
                    return C(0.001)
                def transmit(self, ctx, consts, draws):
                    return 0.0, 0.0, DELIVERED
            register_mac("t_bad_arity", M())
         """, "returns", "not (tx_s, access_s, post_s, status)"),
        ("bad_status", """
            class M(MacBase):
                def constants(self, params, cfg):
                    return C(0.001)
                def transmit(self, ctx, consts, draws):
                    return 0.0, 0.0, 0.0, 7
            register_mac("t_bad_status", M())
         """, "returns", "status 7 is not DELIVERED, ERASED or DROPPED"),
        ("disagrees", """
            class M(MacBase):
                compiled = tx
                def constants(self, params, cfg):
                    return C(0.001)
                def transmit(self, ctx, consts, draws):  # the plain form adds a millisecond
                    return ctx.t_ns * 1e-9, 0.001, consts.d, DELIVERED
            register_mac("t_disagrees", M())
         """, "agrees", "packets differ"),
        ("raises", """
            class M(MacBase):
                def constants(self, params, cfg):
                    return C(0.001)
                def transmit(self, ctx, consts, draws):
                    raise ZeroDivisionError("oops")
            register_mac("t_raises", M())
         """, "returns", "ZeroDivisionError: oops"),
    ],
)  # fmt: skip
def test_check_part_names_the_rule_broken(tmp_path, capsys, name, body, rule, why):
    p = tmp_path / f"{name}.py"
    p.write_text(textwrap.dedent(MAC_HEAD) + textwrap.dedent(body))
    status, out, err = _run(["check-part", p], capsys)
    assert status == 2 and out == "" and err.count("\n") == 1, err
    assert f"MAC 't_{name}' breaks rule '{rule}'" in err, err
    assert why in err and "internal error" not in err and "Traceback" not in err


def test_constants_that_break_the_rule_at_run_time_are_a_configuration_error(tmp_path, capsys):
    p = tmp_path / "late.py"
    p.write_text(textwrap.dedent(MAC_HEAD) + textwrap.dedent("""
        from dataclasses import dataclass
        from carrynet.params import Params, param

        @dataclass(frozen=True)
        class P(Params):
            d: float = param(0.001, 0.0, 1.0)

        class M(MacBase):
            Params = P
            compiled = tx
            def constants(self, params, cfg):  # a plain tuple unless the default
                return C(params.d) if params.d == 0.001 else (params.d,)
        register_mac("t_late", M())
    """))  # fmt: skip
    status, _, err = _run(
        ["run", "S0", "--comm-only", "--plugin", p, "--set", "mac.name=t_late",
         "--set", "mac.params.d=0.002", "--set", "mission.n_segments=1"], capsys)  # fmt: skip
    assert status == 2 and err.count("\n") == 1, err
    assert "MAC 't_late' breaks rule 'constants'" in err and "internal error" not in err


def test_check_part_of_a_plugin_without_parts_or_an_unknown_name(tmp_path, capsys):
    p = tmp_path / "empty_parts.py"
    p.write_text("X = 1\n")
    status, _, err = _run(["check-part", p], capsys)
    assert status == 2 and f"check-part: {p} registers no part" in err
    status, _, err = _run(["check-part", p, "no_such_part_q"], capsys)
    assert status == 2 and "'no_such_part_q' is in no registry" in err
