"""Parameter sweeps: a grid of ``--set`` overrides x trials, one Dask task per run.

Every grid point x trial is one task on a ``dask.distributed`` cluster (by default a
``LocalCluster`` of worker processes on this machine, one thread each, hosted in a child
process so that the workers never import the caller's ``__main__``:
:mod:`~orchestrator.sweep.cluster`; or an existing scheduler's cluster). A task is one ordinary ``hector run`` in its own process
(:func:`run_one`: ``--in-process`` unless the sweep asks for the bus; on the bus each run has
its own run id and loopback port, so runs never see each other) writing
``<out>/<point>/trial<k>/``; trial ``k`` uses seed ``seed + k`` for every grid point, so points
differ only by their parameters (the paper's trial-to-trial variability comes from the seeded
initial posture).

Outputs: the workers write each run's folder under the sweep's ``--out`` path, which must be
the same path on every worker host (a shared file system on a multi-host cluster); each task
returns its row to the client, which writes ``<out>/results.csv`` as rows arrive (so a sweep
cut short keeps what finished) and, at the end, ``<out>/heatmap.png`` for a two-parameter grid
(the layout of Meyer et al. 2016, Fig. 3A) and ``<out>/<point>/trajectories.png`` per point.

Resuming: the sweep's settings are in ``<out>/sweep.json``, and a sweep with other settings
is refused there (:func:`~orchestrator.sweep.planning.settings_problem`); every run has a key, the sha256 of the scenario file's content, the overrides, the
seed and the recording setting; a finished task writes ``sweep_run.json`` (key and row) into
its folder, and a rerun of the same sweep skips the runs whose folder holds their key.
Recordings of sweep runs leave out image outputs unless asked (``record_images``).

Faults: the sweep is validated before anything runs (:func:`check_sweep`); a run dies with the
worker that started it (:func:`run_one`); each attempt at a run, Dask's own after a worker
died included, writes its own folder and only a finished one is moved into place
(:class:`Attempt`).

The package by role, each module importing the others directly (never this ``__init__``):
:mod:`~orchestrator.sweep.planning` (axes, grid, run keys, settings, the checks before anything
runs), :mod:`~orchestrator.sweep.cluster` (the local cluster's host process),
:mod:`~orchestrator.sweep.landing` (attempt folders, markers, the gate on ``--out``),
:mod:`~orchestrator.sweep.results` (results.csv, the heatmap and trajectory figures) and
:mod:`~orchestrator.sweep.running` (the Dask client and the tasks its workers run). This
``__init__`` re-exports their names.
"""

from orchestrator.sweep.landing import (
    FAILED,
    LOCK,
    MARKER,
    OPEN,
    STAGING,
    Attempt,
    Gate,
    completed_row,
    land,
    remove_dead_attempts,
)
from orchestrator.sweep.planning import (
    MAX_SWEEP_RUNS,
    Axis,
    check_sweep,
    grid,
    point_name,
    point_overrides,
    run_key,
    sweep_size_problem,
)
from orchestrator.sweep.results import (
    FIELDS,
    KNOWN_UNITS,
    ResultsFile,
    axis_unit,
    mean_path_lengths,
    plot_heatmap,
    plot_point_trajectories,
    point_outcomes,
    write_figures,
    write_results,
)
from orchestrator.sweep.running import gated_sweep_task, run_one, run_sweep, sweep_task

__all__ = [
    "FAILED",
    "FIELDS",
    "KNOWN_UNITS",
    "LOCK",
    "MARKER",
    "MAX_SWEEP_RUNS",
    "OPEN",
    "STAGING",
    "Attempt",
    "Axis",
    "Gate",
    "ResultsFile",
    "axis_unit",
    "check_sweep",
    "completed_row",
    "gated_sweep_task",
    "grid",
    "land",
    "mean_path_lengths",
    "plot_heatmap",
    "plot_point_trajectories",
    "point_name",
    "point_outcomes",
    "point_overrides",
    "remove_dead_attempts",
    "run_key",
    "run_one",
    "run_sweep",
    "sweep_size_problem",
    "sweep_task",
    "write_figures",
    "write_results",
]
