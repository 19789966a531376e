"""The study options: one frozen object, validated when it is made, that every study function
and command takes (:mod:`carrynet.experiments.options`, :mod:`carrynet.cli.study_options`)."""

from __future__ import annotations

import dataclasses
import inspect

import pytest
import typer

from carrynet.cli import study as study_cli
from carrynet.cli.optimize import optimize_command
from carrynet.cli.study_options import study_options
from carrynet.errors import ConfigError
from carrynet.experiments import study
from carrynet.experiments.options import StudyOptions

#: the fields that are not command-line options (how the study reports)
REPORTING = {"progress", "command", "notify"}


def test_defaults_and_derived_values():
    o = StudyOptions(seeds=3, seed_start=7, horizon_s=20)
    assert o.seed_list == range(7, 10)
    assert o.horizon_overrides == {"mission.n_segments": 2}  # 20 s / 10 s segments
    assert StudyOptions().horizon_overrides == {}
    assert o.comm_only is None and o.with_comm_only(True).comm_only is True
    assert StudyOptions(comm_only=False).with_comm_only(True).comm_only is False
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.seeds = 4  # type: ignore[misc]


@pytest.mark.parametrize(
    "fields, says",
    [
        ({"seeds": 0}, "--seeds must be at least 1, got 0"),
        ({"seed_start": -1}, "--seed-start must be at least 0, got -1"),
        ({"seeds": 2.5}, "seeds must be an integer"),
        ({"jobs": 0}, "--jobs must be at least 1"),
        ({"traces": "some"}, "--traces='some' is not one of all, first, none"),
        ({"horizon_s": 15.0}, "--horizon-s must be a positive multiple of 10 s"),
        ({"comm_only": "no"}, "comm_only must be True or False"),
        ({"plugins": "mod.py"}, "plugins must be a sequence"),
    ],
)
def test_a_wrong_value_is_refused_when_made(fields, says):
    with pytest.raises(ConfigError, match=says.replace("(", r"\(").replace("?", r"\?")):
        StudyOptions(**fields)
    with pytest.raises(ConfigError):  # replacing a field checks it again
        StudyOptions().replace(**fields)


def test_keywords_replace_the_fields_of_the_object():
    base = StudyOptions(seeds=4, traces="none")
    o = StudyOptions.of(base, seeds=2)
    assert (o.seeds, o.traces) == (2, "none") and base.seeds == 4
    assert StudyOptions.of(None) == StudyOptions() and StudyOptions.of(base) is base
    assert StudyOptions(plugins=["a", "b"]).plugins == ("a", "b")  # a tuple, hashable
    with pytest.raises(TypeError, match="seed"):
        StudyOptions.of(None, seed=1)  # a misspelt option is not silently ignored
    with pytest.raises(TypeError):
        study.reproduce("x", only=["main"], sedes=2)


def test_no_study_function_repeats_an_option():
    """The study functions take the object (or its fields as keywords), never an option of
    their own: a new option is added in one place."""
    names = {f.name for f in dataclasses.fields(StudyOptions)}
    for fn in (study.run_study, study.reproduce, study.sweep, study.run_named_study,
               study.run_readings):  # fmt: skip
        params = set(inspect.signature(fn).parameters)
        assert not params & names, (fn.__name__, params & names)


def _ctx(command, **params) -> typer.Context:
    ctx = typer.Context(typer.main.get_command(_app(command)))
    ctx.params = params
    return ctx


def _app(command) -> typer.Typer:
    app = typer.Typer()
    app.command()(command)
    return app


@pytest.mark.parametrize("command", [study_cli.reproduce, study_cli.sweep, study_cli.study])
def test_the_commands_declare_every_option(command):
    """Each study command declares every option of the object (under the field's name), so
    that :func:`study_options` reads them all."""
    params = set(inspect.signature(command).parameters)
    # carrynet study has no --seed-start: its studies run seeds 0..R-1 (the default)
    lacks = {"seed_start"} if command is study_cli.study else set()
    assert {f.name for f in dataclasses.fields(StudyOptions)} - REPORTING - lacks <= params


def test_optimize_declares_the_options_it_uses():
    params = set(inspect.signature(optimize_command).parameters)
    used = {"seeds", "seed_start", "comm_only", "horizon_s", "plugins", "executor", "jobs",
            "allow_mixed", "dry_run"}  # fmt: skip
    assert used <= params


def test_study_options_reads_the_command_once():
    ctx = _ctx(study_cli.sweep, seeds=3, seed_start=2, jobs=1, traces="none", horizon_s=20.0,
               executor="local", comm_only=True, allow_mixed=True, plugins=None, scenario="S1",
               dry_run=False, retry_failed=True)  # fmt: skip
    o = study_options(ctx, notify=print)
    assert (o.seeds, o.seed_start, o.jobs, o.traces, o.horizon_s) == (3, 2, 1, "none", 20.0)
    assert o.comm_only and o.allow_mixed and o.retry_failed and o.plugins == ()
    assert o.notify is print and o.command["options"]["scenario"] == "S1"
    with pytest.raises(ConfigError, match="unknown executor 'nowhere'"):
        study_options(_ctx(study_cli.sweep, executor="nowhere", jobs=None))
