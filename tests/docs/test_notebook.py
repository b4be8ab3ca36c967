"""examples/study.ipynb runs end to end in a Jupyter kernel (nbclient), with 2 s runs: every
cell without an error, the sweep's four rows as a DataFrame, the same table read back from the
sweep's folder; and the committed notebook holds the outputs of its full (15 s) runs."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[2]
NOTEBOOK = ROOT / "examples" / "study.ipynb"


def _texts(cell) -> str:
    """A cell's result as text (its last expression's value)."""
    return "".join(o.data.get("text/plain", "") for o in cell.outputs if "data" in o)


def test_the_study_notebook_runs_in_a_kernel(monkeypatch):
    monkeypatch.setenv("HECTOR_STUDY_STOP_TIME", "2")
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    resources = {"metadata": {"path": str(NOTEBOOK.parent)}}
    NotebookClient(notebook, timeout=240, resources=resources).execute()
    code = [c for c in notebook.cells if c.cell_type == "code"]
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]
    texts = [_texts(c) for c in code]
    assert "did you mean 'gain'?" in texts[0]
    assert texts[2] == "{'time_limit': 4}"  # the sweep: 4 runs of 2 s, its bar on stderr
    assert "sweep: 100%|" in _stream(code[2])
    table = texts[3].splitlines()
    assert table[0].split() == [
        "vision.gain",
        "seed",
        "outcome",
        "path_length_m",
        "min_camera_clearance_m",
    ]
    assert [line.split()[1:4] for line in table[1:]] == [
        ["1", "0", "time_limit"], ["1", "1", "time_limit"], ["10", "0", "time_limit"], ["10", "1", "time_limit"],
    ]  # fmt: skip
    assert texts[5] == "True"  # load_sweep gives the same DataFrame


def test_the_committed_notebook_shows_its_full_study():
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    code = [c for c in notebook.cells if c.cell_type == "code"]
    assert all(c.outputs for c in code[:-1])  # every cell but the closing one shows something
    texts = [_texts(c) for c in code]
    assert texts[2] == "{'time_limit': 4}" and "sweep: 100%|" in _stream(code[2])  # its bar
    means = texts[4].splitlines()[-2:]  # per gain: mean path [m], mean clearance [m]
    assert [line.split()[0] for line in means] == ["1", "10"]
    assert float(means[1].split()[2]) < float(means[0].split()[2])  # g = 10 goes nearer


def _stream(cell) -> str:
    return "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")
