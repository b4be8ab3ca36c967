"""The ``hector`` command line as a user runs it: help, graph, export-fmu, run with --set."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from orchestrator.environment import package_version
from orchestrator.recording.mcap_file import read_metadata

ROOT = Path(__file__).resolve().parents[2]


def test_help_everywhere(hector):
    for command in (
        [],
        ["run"],
        ["validate"],
        ["schema"],
        ["graph"],
        ["sweep"],
        ["component"],
        ["export-fmu"],
    ):
        done = hector(*command, "--help")
        assert done.returncode == 0 and "usage: hector" in done.stdout


def test_help_lists_every_command_in_order(hector):
    done = hector("--help")
    commands = "validate,schema,describe,graph,run,sweep,replay,component,recover,export-rosbag,"
    assert "{" + commands + "export-fmu,check-component}" in done.stdout.replace("\n", "")


def test_parsing_the_command_line_imports_nothing_heavy():
    """`hector --help` and `hector validate` stay fast: the commands import what they run."""
    heavy = ("numpy", "zenoh", "dask", "distributed", "dartpy", "moderngl", "matplotlib", "tqdm")
    code = (
        "import sys; from orchestrator.cli import build_parser; build_parser(); "
        f"print(sorted(set({heavy!r}) & set(sys.modules)))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert done.returncode == 0 and done.stdout.strip() == "[]", done.stdout + done.stderr


def test_graph_of_the_closed_loop_names_every_connection(hector):
    done = hector("graph", "scenarios/single_cylinder.yaml")
    assert done.returncode == 0, done.stderr
    assert "[renderer] builtin renderer  period 0.05 s  (feedthrough)" in done.stdout
    assert "renderer.image -> vision.image  (direct)" in done.stdout
    assert "vision.command -> walknet.command  (delay 0.05 s)" in done.stdout
    assert "walknet.joint_targets -> dynamics.joint_targets  (next step)" in done.stdout


def test_export_fmu_writes_a_valid_fmi2_cosimulation_fmu(hector, tmp_path):
    done = hector("export-fmu", "walknet", "--fmi", "2", "--out", str(tmp_path / "walknet.fmu"))
    assert done.returncode == 0, done.stderr
    fmu = tmp_path / "walknet.fmu"
    assert validate_fmu(str(fmu)) == []
    model = read_model_description(str(fmu))
    assert model.fmiVersion == "2.0" and model.coSimulation is not None
    assert model.defaultExperiment.stepSize == "0.01"
    names = {v.name for v in model.modelVariables}
    assert {"command[1]", "command[2]", "joint_angles[18]", "foot_contacts[6]"} <= names
    assert {f"joint_targets[{i + 1}]" for i in range(18)} <= names


def test_run_with_overrides_writes_recording_summary_and_plot(hector, tmp_path):
    out = tmp_path / "run"
    done = hector(
        "run", "scenarios/walk.yaml", "--out", str(out), "--set", "stop_time=1", "--seed", "3"
    )
    assert done.returncode == 0, done.stderr
    assert "time_limit: reached stop_time 1 s" in done.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["steps"]["dynamics"] == 100
    # the versions the run's numbers depend on, in the summary and in the recording
    assert summary["environment"]["dartpy"] == package_version("dartpy") != "not installed"
    assert summary["environment"]["numpy"] == np.__version__
    assert read_metadata(out / "recording.mcap")["environment"] == summary["environment"]
    assert (out / "recording.mcap").stat().st_size > 10_000
    assert (out / "trajectory.png").stat().st_size > 5_000


def test_sweep_command_writes_results_and_heatmap(hector, tmp_path):
    scenario = tmp_path / "count.yaml"
    scenario.write_text(
        "base_step: 0.01\nstop_time: 1\ncomponents:\n  c: {component: counter}\n"
        "stop_when:\n  - {signal: c.count, op: '>=', value: 5}\n"
    )
    out = tmp_path / "sweep"
    done = hector(
        "sweep", str(scenario), "--out", str(out), "--trials", "1", "--workers", "2",
        "--vary", "c.initial=0:2:2", "--vary", "c.noise=0",
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "2 runs: 2 stop_condition" in done.stdout
    assert (out / "results.csv").read_text().count("\n") == 3
    assert (out / "heatmap.png").is_file()


def test_component_command_serves_a_component_on_the_bus():
    """`hector component NAME` (what runs a block by hand, e.g. on another host) answers the
    life-cycle queries on its run's keys that carry the run's key (HECTOR_RUN_KEY)."""
    import json as json_module
    import os
    import signal
    import time

    from components.sdk import auth, bus, wire

    key = auth.RunKey.new()
    port = bus.free_loopback_port()
    session = bus.open_session(listen=[f"tcp/127.0.0.1:{port}"])
    token = session.liveliness().declare_token(bus.orchestrator_key("clitest"))
    process = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "component", "counter", "--run-id", "clitest",
         "--instance", "c1", "--connect", f"tcp/127.0.0.1:{port}"],
        cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        env=os.environ | key.environment(),
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30
        while not list(session.liveliness().get(bus.alive_key("clitest", "c1"), timeout=1.0)):
            assert time.monotonic() < deadline and process.poll() is None, "component not up"
        attachment = key.sign_query("clitest", "c1", "describe", 1, b"")
        replies = list(
            session.get(
                bus.control_key("clitest", "c1", "describe"), attachment=attachment, timeout=10.0
            )
        )
        answer = replies[0].ok.payload.to_bytes()
        assert key.verify_reply(
            "clitest", "c1", "describe", 1, answer, replies[0].ok.attachment.to_bytes()
        )
        description = json_module.loads(wire.Reply.FromString(answer).description_json)
        assert description["name"] == "counter"
        assert {v["name"] for v in description["variables"]} >= {"increment", "count"}
        token.undeclare()  # the orchestrator goes away: the component exits by itself
        assert process.wait(timeout=20) is not None
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        session.close()


def test_a_reader_that_leaves_early_gets_no_traceback(tmp_path):
    """`hector run ... | head -1`: the pipe closes before the last lines; exit 141, no trace."""
    scenario = tmp_path / "s.yaml"
    scenario.write_text("stop_time: 0.5\ncomponents:\n  a: {component: counter}\n")
    process = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out",
         str(tmp_path / "out"), "--in-process"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    process.stdout.close()  # the reader is gone before anything is printed
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 141, stderr
    assert b"Traceback" not in stderr and b"BrokenPipe" not in stderr
    assert (tmp_path / "out" / "summary.json").is_file()  # the run itself finished
