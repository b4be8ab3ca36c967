"""Write examples/study.ipynb (a small study with the Python API) and run it in place with its
outputs: ``.venv/bin/python scripts/make_study_notebook.py`` (about half a minute)."""

from __future__ import annotations

from pathlib import Path

import nbformat
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK = ROOT / "examples" / "study.ipynb"

CELLS = [
    (
        "markdown",
        """# A small study with the Python API

How does the gain g of the weighting function W (Meyer et al. 2016, eq. 6) change the first
seconds in front of the single cylinder? Two gains x two trials (seeds 0 and 1), 15 s of
simulated time each: check the settings, look at one run, sweep the grid on two workers, and
compare the gains in a DataFrame. Run it from `examples/` (Jupyter's default here); the sweep
takes about half a minute (`HECTOR_STUDY_STOP_TIME=2` makes every run 2 s, as the test suite
runs it).""",
    ),
    (
        "code",
        """import os
from pathlib import Path

import hector

SCENARIO = Path("../scenarios/single_cylinder.yaml")
STOP = {"stop_time": float(os.environ.get("HECTOR_STUDY_STOP_TIME", 15))}  # simulated s per run

# a typo is caught before anything runs, with the closest name
[problem.line() for problem in hector.validate(SCENARIO, set={"vision.gian": 2})]""",
    ),
    ("markdown", "One run, in this process; its signals come back as arrays or DataFrames."),
    (
        "code",
        """with hector.run(SCENARIO, seed=0, set={"vision.gain": 10, **STOP}, quiet=True) as run:
    print(run.outcome, f"{run.path_length_m:.2f} m")
    can = run.signals("vision.can").to_pandas()  # CAN per camera frame, indexed by t [s]
can.describe().round(3)""",
    ),
    (
        "markdown",
        """The grid as a sweep: every run its own process on a local Dask cluster of two
workers (no `if __name__ == "__main__"` needed anywhere). The result shows as a table.""",
    ),
    (
        "code",
        """table = hector.sweep(SCENARIO, {"vision.gain": [1, 10]}, trials=2, set=STOP, workers=2)
table.counts()""",
    ),
    (
        "code",
        """frame = table.to_pandas()
frame[["vision.gain", "seed", "outcome", "path_length_m", "min_camera_clearance_m"]].round(3)""",
    ),
    (
        "code",
        """frame.groupby("vision.gain")[["path_length_m", "min_camera_clearance_m"]].mean().round(3)""",
    ),
    ("markdown", "The same table is read back from the sweep's folder as long as it is kept:"),
    ("code", """hector.load_sweep(table.folder).to_pandas().equals(frame)"""),
    ("code", """table.close()  # out=None: the sweep's temporary folder goes"""),
]


def main() -> None:
    notebook = nbformat.v4.new_notebook()
    notebook.metadata["kernelspec"] = {
        "name": "python3",
        "display_name": "Python 3",
        "language": "python",
    }
    for kind, text in CELLS:
        make = nbformat.v4.new_markdown_cell if kind == "markdown" else nbformat.v4.new_code_cell
        notebook.cells.append(make(text))
    NotebookClient(
        notebook, timeout=300, resources={"metadata": {"path": str(NOTEBOOK.parent)}}
    ).execute()
    nbformat.write(notebook, NOTEBOOK)
    print(f"wrote {NOTEBOOK.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
