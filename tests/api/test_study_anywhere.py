"""A study as a scientist writes it: a sweep from a guard-free script, stdin or ``python -c``
on 2 workers, its table as a DataFrame and read back from its folder, a run that keeps its
recording small, one-line reprs, and progress bars only where a person watches."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
from pathlib import Path

import pytest

import hector
from tests.scenarios import counting

ROOT = Path(__file__).resolve().parents[2]
SINGLE = ROOT / "scenarios" / "single_cylinder.yaml"

COUNTING = counting(stop_at=5)

#: a study without an ``if __name__ == "__main__":`` guard, as a new user writes it
STUDY = """
import hector

table = hector.sweep("s.yaml", {"c.initial": [0.0, 2.0]}, trials=1, workers=2, out="sweep")
frame = table.to_pandas()
print(frame[["c.initial", "trial", "seed", "outcome", "simulated_time_s"]].to_string())
"""


def _python(tmp_path: Path, how: str) -> subprocess.CompletedProcess:
    """The study run as ``python study.py``, ``python - < study.py`` or ``python -c``."""
    script = tmp_path / "study.py"
    script.write_text(STUDY)
    args = {"file": [str(script)], "stdin": ["-"], "-c": ["-c", STUDY]}[how]
    return subprocess.run(
        [sys.executable, *args],
        input=STUDY if how == "stdin" else None,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        timeout=240,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )


@pytest.mark.parametrize("how", ["file", "stdin", "-c"])
def test_a_guard_free_study_sweeps_on_two_workers_and_prints_its_table(tmp_path, how):
    (tmp_path / "s.yaml").write_text(COUNTING)
    done = _python(tmp_path, how)
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""  # no Dask warning, no bar (stderr is no terminal)
    lines = done.stdout.strip().splitlines()
    assert lines[0].split() == ["c.initial", "trial", "seed", "outcome", "simulated_time_s"]
    # count(t) = initial + t / 10 ms reaches 5 after (5 - initial) steps
    rows = [line.split()[1:] for line in lines[1:]]
    assert rows == [
        ["0.0", "0", "0", "stop_condition", "0.05"],
        ["2.0", "0", "0", "stop_condition", "0.03"],
    ]
    assert len({p.parent for p in (tmp_path / "sweep").glob("*/trial0/summary.json")}) == 2


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory):
    folder = tmp_path_factory.mktemp("sweep")
    path = folder / "s.yaml"
    path.write_text(COUNTING)
    vary = {"c.initial": [0.0, 2.0], "stop_time": "1e0,2e0"}  # the CLI's text: 1e0 a float
    return path, hector.sweep(path, vary, trials=2, seed=4, out=folder / "out", workers=2)


def test_the_table_as_a_dataframe_and_read_back_from_its_folder(finished_sweep):
    _, table = finished_sweep
    frame = table.to_pandas()
    assert list(frame.columns[:6]) == [
        "c.initial",
        "stop_time",
        "trial",
        "seed",
        "outcome",
        "path_length_m",
    ]
    assert len(frame) == 8 and frame["stop_time"].tolist() == [1.0, 1.0, 2.0, 2.0] * 2
    assert frame["seed"].tolist() == [4, 5] * 4
    assert frame.groupby("c.initial")["simulated_time_s"].mean().to_dict() == {0.0: 0.05, 2.0: 0.03}
    assert all(Path(d).parent.parent == table.folder for d in frame["run_dir"])
    again = hector.load_sweep(table.folder)
    assert again.keys == table.keys
    assert again.to_pandas().equals(frame)  # the same values, the same types
    with pytest.raises(hector.ProblemsError, match="folder: holds no readable results.csv"):
        hector.load_sweep(table.folder / "c.initial=0.0_stop_time=1.0")


def test_reprs_are_one_line_and_a_notebook_gets_a_table(finished_sweep):
    _, table = finished_sweep
    text = repr(table)
    assert "\n" not in text and len(text) < 200
    assert text.startswith("SweepResult(8 runs over c.initial x stop_time: 8 stop_condition;")
    page = table._repr_html_()
    assert page.count("<tr") == 1 + 8 and "stop_condition" in page
    with table.run(0) as run:
        line = repr(run)
        assert line.startswith("RunResult(stop_condition at t = 0.05 s") and "\n" not in line
        assert repr(run.signals("c.count")).startswith("Signal('/c/count', 6 samples of scalar")


def test_a_sweep_resumed_with_other_settings_is_refused_in_one_line(finished_sweep):
    path, table = finished_sweep
    with pytest.raises(hector.ProblemsError) as refused:
        hector.sweep(
            path,
            {"c.initial": [0.0, 2.0], "stop_time": [1.0, 2.0]},
            trials=3,
            seed=4,
            out=table.folder,
        )
    assert str(refused.value) == (
        "out: holds a sweep made with other settings: trials was 2 there, 3 now "
        "(fix: give the same settings to resume it, or another out)"
    )


@pytest.fixture(scope="module")
def five_seconds():
    """A 5 s run of the paper's scene with out=None: its folder's size [bytes] and result."""
    result = hector.run(SINGLE, set={"stop_time": 5})
    size = sum(p.stat().st_size for p in result.folder.rglob("*") if p.is_file())
    yield size, result
    result.close()


def test_a_five_second_api_run_writes_under_20_mb(five_seconds):
    size, result = five_seconds
    print(f"5 s API run, out=None: {size / 1e6:.1f} MB")
    assert size < 20e6
    assert "/renderer/image" not in result.topics() and "/vision/can" in result.topics()
    frame = result.signals("vision.can").to_pandas()
    assert list(frame.columns) == ["value"] and frame.index.name == "t_s" and len(frame) == 100
    path = result.trajectory.to_pandas()
    assert list(path.columns) == ["t_s", "x_m", "y_m", "yaw_rad"] and path["t_s"].iloc[-1] == 5.0


def _on_a_terminal(code: str) -> str:
    """What ``python -c code`` writes to a terminal (its stderr a pseudo-terminal)."""
    main, child = pty.openpty()
    process = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.DEVNULL, stderr=child, cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    os.close(child)
    chunks = []
    while True:
        try:
            chunk = os.read(main, 4096)
        except OSError:  # EIO: the child closed the terminal
            break
        if not chunk:
            break
        chunks.append(chunk)
    process.wait(timeout=120)
    os.close(main)
    return b"".join(chunks).decode(errors="replace")


def test_a_progress_bar_on_a_terminal_none_when_quiet(tmp_path):
    scenario = tmp_path / "s.yaml"
    scenario.write_text(counting(stop_at=1000))
    shown = _on_a_terminal(f"import hector; hector.run({str(scenario)!r}).close()")
    assert "1.00/1.00 sim s" in shown  # the bar at its end: 1 s of simulated time
    quiet = _on_a_terminal(f"import hector; hector.run({str(scenario)!r}, quiet=True).close()")
    assert "sim s" not in quiet and quiet.strip() == ""


def test_a_dataframe_is_shown_in_the_readme():
    readme = (ROOT / "README.md").read_text()
    assert "to_pandas()" in readme and "sweep: 100%|" in readme and len(readme.splitlines()) <= 200
