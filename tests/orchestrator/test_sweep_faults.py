"""Sweeps under faults: a worker that dies takes its run (and the run's components) with it,
the retry writes its own folder, a wrong --vary fails before anything runs, and the exit code
says whether every run finished."""

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import psutil
import pytest

from components.sdk.problems import ProblemsError
from orchestrator.recording.mcap_file import read_metadata
from orchestrator.sweep import Axis, check_sweep, sweep_task
from tests.scenarios import counting

ROOT = Path(__file__).resolve().parents[2]
#: a counter, one output every 10 ms of simulated time, for ``stop_time`` (set per test)
COUNTING = counting()
FAULTY_BLOCK = "  f: {component: faulty}\n"
FAULTY = counting(blocks=FAULTY_BLOCK)
#: how long the processes of a run may outlive their worker [s] (the issue's bound)
ORPHAN_LIMIT_S = 2.0


def _rows(path: Path) -> list[dict]:
    with open(path) as stream:
        return list(csv.DictReader(stream))


def _sweep(out: Path, *args: str) -> subprocess.Popen:
    """``hector sweep ... --out out`` in its own process group (text pipes)."""
    return subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "sweep", *args, "--out", str(out)],
        cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, start_new_session=True,
    )  # fmt: skip


def _runs_of(out: Path) -> list[psutil.Process]:
    """The live ``hector run`` processes that write under ``out`` (their --out is in it)."""
    found = []
    for process in psutil.process_iter(["cmdline", "status"]):
        cmdline = process.info["cmdline"] or []
        if process.info["status"] == psutil.STATUS_ZOMBIE or "run" not in cmdline:
            continue
        if "orchestrator.cli" in cmdline and any(a.startswith(str(out)) for a in cmdline):
            found.append(process)
    return found


def _alive(process: psutil.Process) -> bool:
    try:
        return process.is_running() and process.status() != psutil.STATUS_ZOMBIE
    except psutil.NoSuchProcess:
        return False


def _kill_all(processes: list[psutil.Process]) -> None:
    """SIGKILL what is left of ``processes`` (a failed test leaves no orphans behind)."""
    for process in processes:
        with contextlib.suppress(psutil.NoSuchProcess):
            process.kill()
    psutil.wait_procs(processes, timeout=10)


def _stop(sweep: subprocess.Popen) -> None:
    """SIGKILL the sweep's process group if it still runs; reap it."""
    if sweep.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(sweep.pid, signal.SIGKILL)
        sweep.communicate(timeout=10)


def _finish(sweep: subprocess.Popen, timeout: float) -> tuple[str, str]:
    """The sweep's output once it ends within ``timeout`` [s]; killed (group) and reaped if not."""
    try:
        return sweep.communicate(timeout=timeout)
    finally:
        _stop(sweep)


@pytest.mark.parametrize(
    ("execution", "stop_time"), [("in_process", 60), ("bus", 15)], ids=["in_process", "bus"]
)
def test_a_killed_worker_leaves_no_run_and_the_retry_its_own_folder(
    write_scenario, tmp_path, execution, stop_time
):
    """SIGKILL of the Dask worker that runs a task (a run of a few seconds): within 2 s no
    process of that run is left (the run, and on the bus its component); Dask runs the task
    again, in a folder of its own; every run has one row and one folder, readable."""
    path = write_scenario(COUNTING)
    out = tmp_path / "sweep"
    bus = ["--bus"] if execution == "bus" else []
    sweep = _sweep(
        out, str(path), "--vary", f"stop_time={stop_time},{stop_time + 1}", "--trials", "1",
        "--workers", "2", *bus,
    )  # fmt: skip
    seen: list[psutil.Process] = []
    try:
        deadline = time.monotonic() + 120
        victim = None
        while victim is None:  # a run under way: its recording open, on the bus its component
            assert time.monotonic() < deadline, "no run got under way"
            assert sweep.poll() is None, sweep.communicate()
            for run in _runs_of(out):
                with contextlib.suppress(psutil.NoSuchProcess):
                    folder = Path(run.cmdline()[run.cmdline().index("--out") + 1])
                    if (folder / "recording.mcap").is_file() and (bus == [] or run.children()):
                        victim = run
                        break
            time.sleep(0.05)
        tree = [victim, *victim.children(recursive=True)]
        seen += tree
        worker = victim.parent()
        assert worker is not None and worker.pid != sweep.pid
        worker.kill()
        killed = time.monotonic()
        while any(_alive(p) for p in tree) and time.monotonic() - killed < ORPHAN_LIMIT_S:
            time.sleep(0.02)
        gone_after_s = time.monotonic() - killed
        left = [p.pid for p in tree if _alive(p)]
        assert not left, (
            f"processes {left} of the run outlived their worker by {gone_after_s:.2f} s"
        )
        print(f"{execution}: the run's {len(tree)} processes were gone {gone_after_s:.3f} s after")
        # the run was killed under way: its attempt folder never got a summary (or is gone,
        # removed by the retry that finished)
        assert not (folder / "summary.json").is_file()
        stdout, stderr = _finish(sweep, timeout=180)
    finally:
        _stop(sweep)
        _kill_all(seen + _runs_of(out))
    assert sweep.returncode == 0, stderr
    table = _rows(out / "results.csv")
    assert sorted(r["stop_time"] for r in table) == [str(stop_time), str(stop_time + 1)]
    assert all(r["outcome"] == "time_limit" for r in table), table
    assert len({r["run_dir"] for r in table}) == 2
    for row in table:
        run_dir = Path(row["run_dir"])
        assert run_dir.parent.parent == out
        assert read_metadata(run_dir / "recording.mcap")["run"]["execution"] == execution
        summary = json.loads((run_dir / "summary.json").read_text())
        assert summary["recording"] == str(run_dir / "recording.mcap")
        assert json.loads((run_dir / "sweep_run.json").read_text())["key"] == row["key"]
    folders = sorted(p.relative_to(out).as_posix() for p in out.glob("*/*") if p.is_dir())
    assert folders == [f"stop_time={stop_time}/trial0", f"stop_time={stop_time + 1}/trial0"]
    assert not [p for p in out.glob("*/.*")], "an attempt's folder was left behind"
    assert not _runs_of(out)


def test_two_attempts_at_one_run_never_share_a_folder(tmp_path):
    """The same task twice at once (as when Dask runs it again while the first attempt's
    worker is cut off, not dead), beside the folder of an attempt that died under way: the two
    runs write different folders; the run's folder is then one whole attempt (the last to
    finish replaced the first), the paths in rows and summary name it, nothing else is left."""
    scenario = tmp_path / "s.yaml"
    scenario.write_text(COUNTING)
    run_dir = tmp_path / "out" / "point" / "trial0"
    job = {
        "scenario": str(scenario), "run_dir": str(run_dir), "seed": 3,
        "overrides": ["stop_time=0.5"], "record_images": False, "bus": False, "key": "k",
    }  # fmt: skip
    dead = run_dir.with_name(".trial0.attempt-0123456789ab")  # its worker died: lock free
    dead.mkdir(parents=True)
    (dead / ".attempt.lock").touch()
    (dead / "recording.mcap").write_bytes(b"half a recording")
    with ThreadPoolExecutor(2) as pool:  # as a Dask worker's threads run tasks
        attempts = [pool.submit(sweep_task, job) for _ in range(2)]
        deadline = time.monotonic() + 60
        folders: set[str] = set()
        while len(folders) < 2 and not all(a.done() for a in attempts):
            assert time.monotonic() < deadline, "the two runs did not start"
            runs = [r.cmdline() for r in _runs_of(run_dir.parent)]
            folders |= {c[c.index("--out") + 1] for c in runs if "--out" in c}
            time.sleep(0.02)
        rows = [a.result(timeout=60) for a in attempts]
    assert len(folders) == 2, f"the attempts wrote {folders}"
    assert str(run_dir) not in folders and not folders & {str(dead)}
    assert [r["outcome"] for r in rows] == ["time_limit"] * 2, rows
    assert all(r["run_dir"] == str(run_dir) for r in rows)
    assert sorted(p.name for p in run_dir.parent.iterdir()) == ["trial0"]
    metadata = read_metadata(run_dir / "recording.mcap")["run"]
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["run_id"] == metadata["run_id"] and metadata["seed"] == "3"
    assert summary["recording"] == str(run_dir / "recording.mcap")
    assert json.loads((run_dir / "sweep_run.json").read_text())["key"] == "k"


def test_an_unknown_vary_parameter_fails_before_anything_runs(hector, tmp_path):
    """The issue's typo: one line, exit 2, nothing started (not even --out created)."""
    out = tmp_path / "sweep"
    done = hector(
        "sweep", ROOT / "scenarios" / "walk.yaml", "--out", out, "--trials", "1",
        "--workers", "2", "--vary", "walknet.speed=0.1,0.15,0.2,0.25",
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "--vary walknet.speed:" in lines[0], lines
    assert "unknown parameter 'speed'" in lines[0]
    assert not out.exists()


def test_wrong_values_and_grids_without_runs_are_problems(write_scenario):
    """Each bad value is named (once per problem), a key varied twice or also set, a value
    given twice (two points, one folder) and a grid without runs are problems too."""
    path = write_scenario(COUNTING)

    def lines(axes, overrides=(), trials=1) -> list[str]:
        with pytest.raises(ProblemsError) as caught:
            check_sweep(path, axes, list(overrides), 0, trials)
        return str(caught.value).splitlines()

    bad = lines([Axis("stop_time", (1.0, -1.0, 2.0, 0.0)), Axis("c.initial", ("oops", 1.0))])
    assert len(bad) == 3, bad
    assert "--vary stop_time=-1.0: must be > 0 s" in bad[0]
    assert "--vary stop_time=0.0: must be > 0 s" in bad[1]
    assert "--vary c.initial=oops:" in bad[2] and "'initial'" in bad[2]
    assert "given twice" in lines([Axis("c.noise", (0.0,)), Axis("c.noise", (1.0,))])[0]
    assert "also given with --set" in lines([Axis("c.noise", (0.0,))], ["c.noise=1"])[0]
    assert "same folder c.noise=1" in lines([Axis("c.noise", (1, 1))])[0]
    assert "no runs" in lines([Axis("c.noise", ())])[0]
    assert "no runs" in lines([Axis("c.noise", (0.0,))], trials=0)[0]
    check_sweep(path, [Axis("stop_time", (0.5, 1.0)), Axis("c.initial", (0.0, 2.0))])


def test_a_sweep_with_a_failed_run_exits_1_with_every_row(write_scenario, tmp_path):
    """One run faults, the other finishes: both rows are written and the sweep exits 1."""
    path = write_scenario(counting(stop_time=0.1, blocks=FAULTY_BLOCK))
    out = tmp_path / "sweep"
    sweep = _sweep(out, str(path), "--vary", "f.fail_at=-1,0.02", "--trials", "1",
                   "--workers", "2")  # fmt: skip
    stdout, stderr = _finish(sweep, timeout=180)
    assert sweep.returncode == 1, stderr
    by_value = {r["f.fail_at"]: r for r in _rows(out / "results.csv")}
    assert by_value["-1"]["outcome"] == "time_limit"
    assert by_value["0.02"]["outcome"] == "fault"
    assert "failing on purpose" in by_value["0.02"]["error"]
    assert "1 of 2 runs failed" in stderr.strip().splitlines()[-1]
    assert "1 fault, 1 time_limit" in stdout


def test_a_process_whose_parent_is_already_gone_ends_at_once():
    """die_with_parent: where the parent named in HECTOR_PARENT_PID is not our parent (it died
    before the call), the process ends at once with the signal asked for."""
    code = "from components.sdk.runner import die_with_parent; import signal, time\n"
    code += "die_with_parent(signal.SIGTERM); time.sleep(60)"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HECTOR_PARENT_PID": str(2**22 + 1)}
    child = subprocess.Popen([sys.executable, "-c", code], env=env, start_new_session=True)
    try:
        assert child.wait(timeout=30) == -signal.SIGTERM
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
            child.wait(timeout=10)


def test_runaway_sweeps_are_refused_before_anything_is_built(hector, write_scenario, tmp_path):
    path = write_scenario(COUNTING)
    cases = {
        ("--vary", "stop_time=1:1000000:0.001"): "is 999,999,001 values; a sweep takes at most",
        ("--vary", "stop_time=1,2", "--trials", "100000000"): "is 200,000,000 runs",
        ("--vary", "stop_time=1:200:1", "--vary", "c.noise=0:100:1"): "200 x 101 grid points",
    }
    for args, says in cases.items():
        done = hector("sweep", path, *args, "--out", tmp_path / "out", timeout=30)
        assert done.returncode == 2 and done.stderr.count("\n") == 1, done.stderr
        assert says in done.stderr and "10,000" in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


def test_one_value_written_two_ways_is_given_twice(write_scenario):
    path = write_scenario(COUNTING)
    with pytest.raises(ProblemsError) as caught:
        check_sweep(path, [Axis("stop_time", (1, 1.0, 2.5))])
    (problem,) = caught.value.problems
    assert problem.line() == (
        "--vary stop_time: 1 and 1.0 are the same value (fix: give each value once)"
    )
    check_sweep(path, [Axis("c.noise", (1, True))])  # a boolean is not the number 1


def test_a_run_that_lands_while_the_sweep_stops_is_in_results_csv(
    write_scenario, tmp_path, monkeypatch
):
    """Ctrl-C while runs are still going: a run that finishes before its worker is stopped
    moves its folder into place; the sweep takes its row from there, so results.csv and the
    folders agree. (Here the interrupted run loop runs one job for real and is then cut.)"""
    import orchestrator.sweep.running as sweep_module

    path = write_scenario(COUNTING)

    def interrupted(jobs, todo, rows, results, *args):
        sweep_module.sweep_task(jobs[todo[1]][2])  # lands, but its row never reaches the loop
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep_module, "_run_on_dask", interrupted)
    out = tmp_path / "sweep"
    with pytest.raises(KeyboardInterrupt):
        sweep_module.run_sweep(path, [Axis("stop_time", (0.05, 0.1, 0.15))], out, trials=1)
    rows = _rows(out / "results.csv")
    assert [(r["stop_time"], r["outcome"]) for r in rows] == [("0.1", "time_limit")]
    finished = [str(p.parent) for p in out.glob("*/trial*/summary.json")]
    assert finished == [rows[0]["run_dir"]]
