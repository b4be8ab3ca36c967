"""orchestrator.options: each rule about which run (and sweep) options go together gives its
one line from either front door, in that door's words; the command line and the API that mean
the same bad combination get the same rule's problem."""

from __future__ import annotations

import inspect

import pytest

import hector as hector_api
from components.sdk.problems import ProblemsError
from orchestrator.options import API, CLI, run_options, sweep_options
from orchestrator.runs import run_scenario

NAMES = ("a", "g")  # the scenario's components
BUS = {"execution": "bus", "components": NAMES}
IN_PROCESS = {"execution": "in_process", "components": NAMES}

#: (options, the command line's problem, the API's problem): one rule each
RUN_RULES = [
    (
        {**BUS, "speed": 2.0},
        "--speed: only paces a --realtime run (fix: add --realtime --speed 2)",
        "speed: only paces a realtime=True run (fix: add realtime=True speed=2)",
    ),
    (
        {**BUS, "realtime": True, "speed": 0.0},
        "--speed: must be a factor above 0 and below 1e+06 simulated s per wall s, got 0 (fix: "
        "e.g. --speed 0.5 (half real time); leave out --realtime to run unpaced)",
        "speed: must be a factor above 0 and below 1e+06 simulated s per wall s, got 0 (fix: "
        "e.g. speed=0.5 (half real time); leave out realtime=True to run unpaced)",
    ),
    (
        {**BUS, "realtime": True, "external": ["nobody"]},
        "--external: no component 'nobody' (fix: use one of a, g)",
        "external: no component 'nobody' (fix: use one of a, g)",
    ),
    (
        {**IN_PROCESS, "external": ["a"], "realtime": True},
        "--external: needs the bus (fix: drop --in-process)",
        "external: needs the bus (fix: drop execution='in_process')",
    ),
    (
        {**BUS, "remote": ["a"]},
        "--remote: a component served elsewhere needs the run's key (fix: export the same "
        "HECTOR_RUN_KEY (64 hex digits) here and where it runs)",
        "remote: a component served elsewhere needs the run's key (fix: export the same "
        "HECTOR_RUN_KEY (64 hex digits) here and where it runs)",
    ),
    (
        {**BUS, "external": ["a"]},
        "--external: an outside block runs on the wall clock (fix: add --realtime)",
        "external: an outside block runs on the wall clock (fix: add realtime=True)",
    ),
    (
        {**BUS, "parallel": True},
        "--parallel: only means something in-process (fix: add --in-process)",
        "parallel: only means something in-process (fix: add execution='in_process')",
    ),
    (
        {**BUS, "pipeline": False},
        "--no-pipeline: only means something in-process (fix: add --in-process)",
        "pipeline: only means something in-process (fix: add execution='in_process')",
    ),
    (
        {**BUS, "batch_ticks": 0},
        "--batch-ticks: must be 1 to 16 (fix: give e.g. 8)",
        "batch_ticks: must be 1 to 16 (fix: give e.g. 8)",
    ),
    (
        {**IN_PROCESS, "batch_ticks": 4},
        "--batch-ticks: only means something on the bus (fix: leave out --in-process)",
        "batch_ticks: only means something on the bus (fix: leave out execution='in_process')",
    ),
    (
        {**BUS, "batch_ticks": 4, "realtime": True},
        "--batch-ticks: batches run ahead of the wall clock and of outside blocks: not with "
        "realtime pacing or external components (fix: leave out --realtime and --external, or "
        "--batch-ticks)",
        "batch_ticks: batches run ahead of the wall clock and of outside blocks: not with "
        "realtime pacing or external components (fix: leave out --realtime and --external, or "
        "--batch-ticks)",  # the engine's own words
    ),
    (
        {**IN_PROCESS, "force": True},
        "--force: clears the folder given by --out (fix: add --out DIR)",
        "force: clears the folder given by out (fix: add out=DIR)",
    ),
    (
        {**IN_PROCESS, "connect": ["tcp/127.0.0.1:7447"]},
        "--listen/--connect/--zenoh-config: an in-process run has no bus (fix: drop them, or run "
        "on the bus (no --in-process, execution: bus))",
        "listen/connect/zenoh_config: an in-process run has no bus (fix: drop them, or run on "
        "the bus (execution='bus'))",
    ),
    (
        {"execution": "threads"},
        "execution: must be 'in_process' or 'bus', got 'threads'",
        "execution: must be 'in_process' or 'bus', got 'threads'",
    ),
]


@pytest.fixture(autouse=True)
def no_run_key(monkeypatch):
    monkeypatch.delenv("HECTOR_RUN_KEY", raising=False)


def problem_lines(check, door, options: dict) -> list[str]:
    options = dict(options)
    with pytest.raises(ProblemsError) as raised:
        check(door, options.pop("execution"), options.pop("components", ()), **options)
    return [p.line() for p in raised.value.problems]


@pytest.mark.parametrize(("options", "cli", "api"), RUN_RULES, ids=lambda v: None)
def test_each_run_rule_is_one_line_in_each_doors_words(options, cli, api):
    assert problem_lines(run_options, CLI, options) == [cli]
    assert problem_lines(run_options, API, options) == [api]


def test_a_remote_component_also_external_and_a_bad_run_key(monkeypatch):
    lines = problem_lines(run_options, CLI, {**BUS, "remote": ["a"], "external": ["a"]})
    assert "--remote: 'a' is also --external (fix: give one of them)" in lines
    monkeypatch.setenv("HECTOR_RUN_KEY", "not hex")
    (line,) = problem_lines(run_options, API, {**BUS})
    assert line.startswith("HECTOR_RUN_KEY: ") and line.endswith(
        "(fix: unset it, or give 64 hex digits)"
    )
    assert run_options(API, "in_process").execution == "in_process"  # no bus, no key read


def test_every_problem_of_a_group_at_once_the_groups_in_turn():
    lines = problem_lines(
        run_options, CLI, {**IN_PROCESS, "parallel": True, "speed": 2.0, "batch_ticks": 0}
    )
    assert [line.split(":")[0] for line in lines] == ["--speed", "--batch-ticks"]
    # --force, then the bus flags, are told once the rules before them hold
    lines = problem_lines(run_options, CLI, {**IN_PROCESS, "speed": 2.0, "force": True})
    assert [line.split(":")[0] for line in lines] == ["--speed"]
    lines = problem_lines(run_options, CLI, {**IN_PROCESS, "force": True, "listen": ["x"]})
    assert [line.split(":")[0] for line in lines] == ["--force"]


def test_sound_options_resolved_as_hector_run_resolves_them():
    bus = run_options(CLI, "bus", NAMES)
    assert (bus.batch_ticks, bus.realtime_speed, bus.run_id) == (8, None, None)
    paced = run_options(CLI, "bus", NAMES, realtime=True, external=["a"])
    assert (paced.batch_ticks, paced.realtime_speed) == (1, 1.0)
    assert paced.external == ("a",) and len(paced.run_id) == 12  # a random key prefix
    assert run_options(CLI, "bus", NAMES, realtime=True, speed=0.5).realtime_speed == 0.5
    assert run_options(CLI, "bus", NAMES, batch_ticks=1, run_id="r").batch_ticks == 1
    here = run_options(API, "in_process", out="o", force=True)
    assert (here.batch_ticks, str(here.out), here.force) == (1, "o", True)
    # the engine is started from them: every keyword is one run_scenario takes
    assert set(here.engine_arguments()) <= set(inspect.signature(run_scenario).parameters)


#: (options, the command line's problem, the API's problem): one sweep rule each
SWEEP_RULES = [
    (
        {"trials": 0, "seed": 0},
        "--trials: must be >= 1, got 0 (fix: e.g. --trials 3)",
        "trials: must be >= 1, got 0 (fix: e.g. trials=3)",
    ),
    (
        {"trials": 2, "seed": 2**63 - 1},
        f"--seed: trial seeds {2**63 - 1} .. {2**63 - 1} + 1 go past 2**63 - 1 (fix: use a "
        "smaller --seed)",
        f"seed: trial seeds {2**63 - 1} .. {2**63 - 1} + 1 go past 2**63 - 1 (fix: use a "
        "smaller seed)",
    ),
    (
        {"trials": 1, "seed": 0, "workers": 0},
        "--workers: must be >= 1, got 0 (fix: e.g. 2)",
        "workers: must be >= 1, got 0 (fix: e.g. workers=2)",
    ),
    (
        {"trials": 1, "seed": 0, "workers": 2, "scheduler": "tcp://h:8786"},
        "--workers: the cluster of --scheduler has its own workers (fix: drop --workers)",
        "workers: the cluster of scheduler has its own workers (fix: drop workers)",
    ),
    (
        {"trials": 1, "seed": 0, "timeout": 0.0},
        "--run-timeout: must be > 0, got 0.0 (fix: e.g. 600)",
        "timeout: must be > 0, got 0.0 (fix: e.g. 600)",
    ),
]


@pytest.mark.parametrize(("options", "cli", "api"), SWEEP_RULES, ids=lambda v: None)
def test_each_sweep_rule_is_one_line_in_each_doors_words(options, cli, api):
    for door, line in ((CLI, cli), (API, api)):
        with pytest.raises(ProblemsError) as raised:
            sweep_options(door, **options)
        assert [p.line() for p in raised.value.problems] == [line]


def test_a_sweep_checks_its_scheduler_with_the_doors_check():
    said = []
    options = sweep_options(
        CLI, trials=2, seed=3, scheduler="tcp://h:1", check_scheduler=said.append
    )
    assert said == ["tcp://h:1"] and options.sweep_arguments()["seed"] == 3
    assert sweep_options(API, trials=1, seed=0).workers >= 1  # one per CPU core


COUNTER = "stop_time: 0.05\ncomponents:\n  a: {component: counter}\n"


def test_the_command_line_and_the_api_give_the_same_rules_problem(hector, tmp_path):
    """The one bad combination both doors can write today: --force without --out."""
    path = tmp_path / "s.yaml"
    path.write_text(COUNTER)
    done = hector("run", path, "--force", "--quiet")
    assert done.returncode == 2 and done.stderr.strip() == RUN_RULES[11][1]
    with pytest.raises(ProblemsError) as raised:
        hector_api.run(path, force=True)
    assert [p.line() for p in raised.value.problems] == [RUN_RULES[11][2]]


def test_a_bad_run_key_is_the_same_line_from_either_door(hector, tmp_path, monkeypatch):
    path = tmp_path / "s.yaml"
    path.write_text(COUNTER)
    monkeypatch.setenv("HECTOR_RUN_KEY", "not hex")
    done = hector("run", path, "--out", tmp_path / "cli", "--quiet")  # on the bus
    assert done.returncode == 2 and done.stderr.startswith("HECTOR_RUN_KEY: ")
    with pytest.raises(ProblemsError) as raised:
        hector_api.run(path, execution="bus", out=tmp_path / "api")
    assert str(raised.value) == done.stderr.strip()
    assert not (tmp_path / "cli").exists() and not (tmp_path / "api").exists()
