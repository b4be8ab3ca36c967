"""The Python API's sweeps: :func:`sweep` runs a grid as ``hector sweep`` does, its
:class:`SweepResult` is the results table (rows, a pandas DataFrame, an HTML table in a
notebook), and :func:`load_sweep` reads a finished sweep's folder back the same way.

A sweep runs from anywhere Python runs: a script without an ``if __name__ == "__main__":``
guard, code on stdin, ``python -c`` or a notebook kernel. Its local Dask cluster is hosted in a
child process of its own (:mod:`orchestrator.sweep.cluster`), so the workers never import the
caller's ``__main__``.
"""

from __future__ import annotations

import csv
import json
import weakref
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from components.sdk.problems import Problem, ProblemsError
from orchestrator.api import (
    Overrides,
    RunResult,
    _out_folder,
    _plan,
    _remove,
    load_run,
    overrides_list,
)
from orchestrator.options import API, sweep_options

if TYPE_CHECKING:
    import pandas as pd
    from distributed import Client

__all__ = ["SweepResult", "load_sweep", "sweep"]

#: the columns an HTML table and a repr show (the rest are in :meth:`SweepResult.to_pandas`)
SHOWN = ("trial", "seed", "outcome", "path_length_m", "simulated_time_s", "min_camera_clearance_m")


@dataclass(eq=False)
class SweepResult:
    """A finished sweep: one row per run (its grid values, ``trial``, ``seed`` and the summary
    fields: ``outcome``, ``path_length_m`` [m], ``simulated_time_s`` [s], ``wall_time_s`` [s],
    ``min_camera_clearance_m`` [m], ..., ``run_dir``), as ``results.csv`` holds them.
    :meth:`to_pandas` is the same table as a DataFrame. Closing it removes the folder if it
    owns it (``out=None``), as :class:`~orchestrator.api.RunResult`; the rows stay."""

    folder: Path  #: the sweep's folder: results.csv, sweep.json, heatmap.png, <point>/trial<k>/
    keys: tuple[str, ...]  #: the varied keys, in grid order (first axis slowest)
    rows: list[dict]  #: one dict per run, in grid order
    owned: bool = False  #: True: the folder is a temporary one of this result's
    _finalizer: weakref.finalize | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.owned and self._finalizer is None:
            self._finalizer = weakref.finalize(self, _remove, str(self.folder))

    def __len__(self) -> int:
        return len(self.rows)

    def column(self, name: str) -> np.ndarray:
        """One column over all runs, e.g. ``column("path_length_m")`` (floats: NaN where a run
        has none) or ``column("outcome")`` (strings)."""
        values = [row.get(name) for row in self.rows]
        if all(v is None or isinstance(v, int | float) for v in values):
            return np.array([np.nan if v is None else v for v in values], dtype=float)
        return np.array(values, dtype=object)

    def counts(self) -> dict[str, int]:
        """How many runs ended with each outcome."""
        out: dict[str, int] = {}
        for row in self.rows:
            out[row["outcome"]] = out.get(row["outcome"], 0) + 1
        return out

    def to_pandas(self) -> pd.DataFrame:
        """The table as a pandas DataFrame, one row per run in grid order: the varied keys
        (a list value, e.g. a start position, as a tuple so that it groups), then ``trial``,
        ``seed``, ``outcome``, the figures (``path_length_m`` [m], times [s], clearance [m],
        ...), the run's folder ``run_dir``, ``error``, its ``key`` and ``host`` (the columns of
        results.csv). ``df.groupby("vision.gain").path_length_m.mean()``
        averages over the trials."""
        import pandas as pd

        from orchestrator.sweep.results import ROW_COLUMNS

        columns = [*self.keys, *ROW_COLUMNS]
        table = [
            {c: _hashable(row.get(c)) for c in columns} | _extra(row, columns) for row in self.rows
        ]
        return pd.DataFrame(table, columns=columns if not table else None)

    @property
    def results_csv(self) -> Path:
        """The sweep's ``results.csv`` (the same rows, as text)."""
        return self.folder / "results.csv"

    def run(self, index: int) -> RunResult:
        """Row ``index``'s run (its folder stays the sweep's)."""
        return load_run(self.rows[index]["run_dir"])

    def close(self) -> None:
        """Remove the folder if this result owns it (``out=None``); the rows stay."""
        if self._finalizer is not None:
            self._finalizer()

    def __enter__(self) -> SweepResult:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        over = " x ".join(self.keys) or "no axes"
        counts = ", ".join(f"{n} {o}" for o, n in sorted(self.counts().items()))
        return f"SweepResult({len(self)} runs over {over}: {counts or 'none'}; {self.folder})"

    def _repr_html_(self) -> str:
        """The table in a notebook: the varied keys and the main figures, a row per run."""
        frame = self.to_pandas()
        shown = frame[[c for c in (*self.keys, *SHOWN) if c in frame.columns]]
        caption = f"<p>{_escape(repr(self))}</p>"
        return caption + shown.to_html(max_rows=40, index=False, float_format="{:.4g}".format)


def _hashable(value: Any) -> Any:
    if isinstance(value, list):
        return tuple(_hashable(v) for v in value)
    return value


def _extra(row: dict, columns: list[str]) -> dict:
    return {k: _hashable(v) for k, v in row.items() if k not in columns}


def _escape(text: str) -> str:
    import html

    return html.escape(text)


def _axes(vary: Mapping[str, Any] | Iterable[str]) -> list:
    from orchestrator.sweep import Axis

    if isinstance(vary, str):
        vary = [vary]
    if isinstance(vary, Mapping):
        axes = []
        for key, values in vary.items():
            if isinstance(values, str):  # "1:10:1" or "1,5" as on the command line
                axes.append(Axis.parse(f"{key}={values}", API))
            elif isinstance(values, Iterable):
                axes.append(Axis(str(key), tuple(values)))
            else:
                fix = f"e.g. vary={{{str(key)!r}: [{values!r}]}}"
                problem = Problem(
                    API.vary_of.format(key), f"must be a list of values, got {values!r}", fix
                )
                raise ProblemsError([problem])
        return axes
    return [Axis.parse(text, API) for text in vary]


def sweep(
    scenario: str | Path,
    vary: Mapping[str, Any] | Iterable[str],
    *,
    trials: int = 3,
    seed: int | None = None,
    set: Overrides = None,
    out: str | Path | None = None,
    workers: int = 1,
    scheduler: str | Client | None = None,
    bus: bool = False,
    record_images: bool = False,
    timeout: float | None = None,
    retry_failed: bool = False,
    log: Callable[[str], None] | None = None,
    quiet: bool = False,
) -> SweepResult:
    """A grid of overrides x trials, as ``hector sweep``; return its :class:`SweepResult`.

    ``vary``: ``{"vision.gain": [1, 5, 10], "vision.threshold": "0:20:4"}`` (values, or the
    CLI's ``--vary`` text) or ``["vision.gain=1,5,10"]``. ``trials`` runs per grid point; trial
    k runs with seed ``seed + k`` (default: the scenario's seed) at every point. ``set``: the
    overrides of every run, as :func:`~orchestrator.api.run`'s. The runs go to a Dask cluster: a local one
    of ``workers`` processes (hosted in a child process: no ``__main__`` guard needed), or
    ``scheduler`` (an address ``tcp://host:8786`` or a ``distributed.Client``); each run is its
    own process. ``bus``: each run over Zenoh, a process per block (default: in-process, the
    same recordings); ``record_images``: keep image outputs in the recordings (large);
    ``timeout``: a run's wall-time limit [s]; ``retry_failed``: rerun the stored runs that
    failed. ``out``: the sweep's folder (a rerun with the same settings resumes it; other
    settings are refused), None for a temporary one the result owns. A progress bar in runs
    is drawn on stderr where a person watches (a terminal or a notebook), none with
    ``quiet=True``; ``log(line)`` gets the sweep's lines (without a bar: one per run).
    Invalid input is a :class:`ProblemsError` before anything runs.
    """
    from orchestrator.sweep import check_sweep, run_sweep

    overrides = overrides_list(set)
    axes = _axes(vary)
    checked = _plan(scenario, overrides, seed).scenario  # the scenario, as hector sweep does
    options = sweep_options(
        API,
        trials=trials,
        seed=checked.seed,
        workers=workers if scheduler is None else None,  # a cluster's own workers are its own
        scheduler=scheduler,
        timeout=timeout,
        record_images=record_images,
        bus=bus,
        retry_failed=retry_failed,
    )
    check_sweep(Path(scenario), axes, overrides, options.seed, options.trials, API)
    folder, owned = _out_folder(out, "hector-sweep-")
    try:
        rows = run_sweep(
            Path(scenario),
            axes,
            folder,
            overrides=overrides,
            log=log or (lambda line: None),
            progress=not quiet,
            check=False,  # done above
            door=API,
            **options.sweep_arguments(),
        )
    except BaseException:
        if owned:
            _remove(str(folder))
        raise
    return SweepResult(folder, tuple(a.key for a in axes), rows, owned)


def load_sweep(folder: str | Path) -> SweepResult:
    """A finished (or cut short) sweep's table from its folder (a ``hector sweep --out``
    folder, a :func:`sweep`'s ``out``): its ``results.csv`` read back with the values typed
    as :func:`sweep` returns them (the varied values as YAML reads them, numbers as numbers,
    an empty cell as None); the folder stays."""
    folder = Path(folder)
    path = folder / "results.csv"
    try:
        with open(path, newline="") as stream:
            records = list(csv.DictReader(stream))
            header = list(records[0]) if records else _header(path)
    except OSError as error:
        message = f"holds no readable results.csv ({error.strerror or error})"
        raise ProblemsError([Problem("folder", message, "give a sweep's folder")]) from None
    keys = _keys(folder, header)
    rows = [_typed(record, keys) for record in records]
    return SweepResult(folder, keys, rows)


def _header(path: Path) -> list[str]:
    with open(path, newline="") as stream:
        return next(csv.reader(stream), [])


def _keys(folder: Path, header: list[str]) -> tuple[str, ...]:
    """The varied keys: the folder's ``sweep.json``, else the columns before ``trial``."""
    try:
        return tuple(json.loads((folder / "sweep.json").read_text())["vary"])
    except (OSError, ValueError, KeyError, TypeError):
        return tuple(header[: header.index("trial")]) if "trial" in header else ()


def _typed(record: dict[str, str], keys: tuple[str, ...]) -> dict:
    """A results.csv row with its cells typed: the varied values as YAML (``1e9`` a float),
    the others as numbers where they are, ``True``/``False`` as booleans, empty as None."""
    from orchestrator.scenario.load import yaml_value

    row: dict[str, Any] = {}
    for name, text in record.items():
        if text is None or text == "":
            row[name] = None
        elif name in keys:
            row[name] = yaml_value(text)
        elif name in TEXT:
            row[name] = text
        else:
            row[name] = _cell(text)
    return row


#: the columns that hold text whatever it reads as
TEXT = ("outcome", "collided_with", "obstacles", "error", "run_dir", "key", "host")


def _cell(text: str) -> Any:
    if text in ("True", "False"):
        return text == "True"
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text
