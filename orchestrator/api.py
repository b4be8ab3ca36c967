"""The Python API: run a scenario, sweep a grid, and read the results back as arrays.

The same runs as ``hector run`` and ``hector sweep`` (the same engine, the same files), for a
script or a notebook, without the command line::

    import hector

    with hector.run("scenarios/single_cylinder.yaml", seed=3, set={"stop_time": 2}) as result:
        print(result.outcome, result.path_length_m, result.min_camera_clearance_m)
        t, can = result.signals("vision.can")  # t [s], CAN per camera frame

Every user error is a :class:`~components.sdk.problems.ProblemsError` whose text is the CLI's
one line per problem (file, field, what is wrong, the fix); :func:`validate` returns the same
problems as data instead. A run with ``out=None`` writes into a temporary folder that its
:class:`RunResult` owns: closing the result (or leaving its ``with`` block, or dropping the last
reference to it) removes the folder.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
import tempfile
import weakref
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from components.sdk.problems import Problem, ProblemsError, did_you_mean, writable_folder
from orchestrator.engine.faults import ComponentFault
from orchestrator.options import API, RunOptions, run_options
from orchestrator.progress import RunProgress, run_bar
from orchestrator.scenario import Scenario

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Overrides",
    "RunResult",
    "Signal",
    "Trajectory",
    "load_run",
    "load_scenario",
    "run",
    "validate",
]

#: what ``set`` takes: ``{"vision.gain": 2}`` or ``["vision.gain=2"]`` (the CLI's ``--set``)
Overrides = Mapping[str, Any] | Sequence[str] | None


# --------------------------------------------------------------------------- scenarios


def overrides_list(overrides: Overrides) -> list[str]:
    """``set`` as the CLI's ``--set KEY=VALUE`` items: a mapping's values written as YAML
    (``2`` -> ``2``, ``[-5, 0]`` -> ``[-5, 0]``, ``1e300`` -> ``1.0e+300``, strings as they
    are), a sequence of ``KEY=VALUE`` strings unchanged."""
    if overrides is None:
        return []
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, Mapping):
        return [f"{key}={_yaml_text(value)}" for key, value in overrides.items()]
    return [str(item) for item in overrides]


def _yaml_text(value: Any) -> str:
    if isinstance(value, str):
        return value
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf).strip()
    return text.removesuffix("...").strip()  # a scalar's document end marker


def load_scenario(path: str | Path, *, set: Overrides = None, seed: int | None = None) -> Scenario:
    """Read and validate the scenario file at ``path`` with the overrides ``set`` and the
    ``seed`` (as :func:`run` takes them), wiring included (what ``hector validate`` checks);
    every problem at once as a :class:`ProblemsError`."""
    from orchestrator.scenario import load_scenario as parse
    from orchestrator.scenario.graph import check

    scenario = parse(path, overrides_list(set), seed, API)
    check(scenario)
    return scenario


def validate(path: str | Path, *, set: Overrides = None, seed: int | None = None) -> list[Problem]:
    """The problems ``hector validate`` would print, as data (``[]``: the scenario is fine), for
    the scenario file at ``path`` with the overrides ``set`` and the ``seed`` (as :func:`run`
    takes them). Each :class:`~components.sdk.problems.Problem` has ``file``, ``field``,
    ``message``, ``fix`` and ``line()``, its one line in the API's words."""
    try:
        load_scenario(path, set=set, seed=seed)
    except ProblemsError as error:
        return list(error.problems)
    return []


# --------------------------------------------------------------------------- run results


@dataclass(frozen=True)
class Trajectory:
    """The body's path, one row per body-pose sample (the run's ``trajectory.csv``)."""

    t_s: np.ndarray  #: simulated time [s]
    x_m: np.ndarray  #: body position x [m]
    y_m: np.ndarray  #: body position y [m]
    yaw_rad: np.ndarray  #: body heading [rad]

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def xy(self) -> np.ndarray:
        """(n, 2) positions [m]."""
        return np.column_stack([self.x_m, self.y_m])

    def to_pandas(self) -> pd.DataFrame:
        """The path as a DataFrame: columns ``t_s``, ``x_m``, ``y_m``, ``yaw_rad``."""
        import pandas as pd

        return pd.DataFrame({f.name: getattr(self, f.name) for f in dataclasses.fields(self)})

    def __repr__(self) -> str:
        if not len(self):
            return "Trajectory(0 samples)"
        return (
            f"Trajectory({len(self)} samples, t {self.t_s[0]:g}..{self.t_s[-1]:g} s, "
            f"end ({self.x_m[-1]:.2f}, {self.y_m[-1]:.2f}) m)"
        )


@dataclass(frozen=True)
class Signal:
    """One recorded signal: every sample's time and value, decoded from the recording.

    ``t, values = signal`` unpacks to times [s] and values; ``t_ns`` holds the exact times."""

    topic: str  #: ``/<component>/<variable>``
    t_ns: np.ndarray  #: (n,) int64 simulated times [ns] (each sample's stamp)
    values: np.ndarray  #: (n, *shape) the samples, as the component's description types them

    @property
    def t_s(self) -> np.ndarray:
        """(n,) simulated times [s]."""
        return self.t_ns / 1e9

    def __iter__(self) -> Iterator[np.ndarray]:
        return iter((self.t_s, self.values))

    def __len__(self) -> int:
        return len(self.t_ns)

    def to_pandas(self) -> pd.DataFrame:
        """The samples as a DataFrame indexed by ``t_s`` [s]: one column ``value`` for a scalar
        signal, ``value[0]``, ``value[1]``, ... for a vector (a pose: its 7 numbers); an image
        or other array of two or more dimensions has no natural table (a ``ValueError``: use
        :attr:`values`)."""
        import pandas as pd

        index = pd.Index(self.t_s, name="t_s")
        if self.values.ndim == 1:
            return pd.DataFrame({"value": self.values}, index=index)
        if self.values.ndim == 2:
            columns = [f"value[{k}]" for k in range(self.values.shape[1])]
            return pd.DataFrame(self.values, index=index, columns=columns)
        raise ValueError(
            f"{self.topic}: samples of shape {self.values.shape[1:]} make no table; "
            "use .values (an array of shape (n, *shape))"
        )

    def __repr__(self) -> str:
        shape = "x".join(map(str, self.values.shape[1:])) or "scalar"
        span = f", t {self.t_s[0]:g}..{self.t_s[-1]:g} s" if len(self) else ""
        return f"Signal({self.topic!r}, {len(self)} samples of {shape} {self.values.dtype}{span})"


def _topic(name: str) -> str:
    """``vision.can``, ``vision/can`` or ``/vision/can`` -> ``/vision/can``."""
    name = name.strip()
    if name.startswith("/"):
        return name
    return "/" + name.replace(".", "/", 1)


def _remove(folder: str) -> None:
    shutil.rmtree(folder, ignore_errors=True)


@dataclass(eq=False)
class RunResult:
    """One finished run: its summary, its path as arrays, and its recording's signals.

    A context manager: leaving the ``with`` block closes it, which removes the run's folder
    if the result owns it (``out=None``); a result nobody refers to any more does the same
    when it is collected. With ``out`` given the folder is the caller's and stays."""

    folder: Path  #: the run's folder (recording.mcap, summary.json, trajectory.csv, .png)
    summary: dict  #: ``summary.json`` as written (outcome, reason, times, path, clearance, ...)
    trajectory: Trajectory | None  #: None for a scenario without a robot body pose
    owned: bool = False  #: True: the folder is a temporary one of this result's
    _finalizer: weakref.finalize | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.owned and self._finalizer is None:
            self._finalizer = weakref.finalize(self, _remove, str(self.folder))

    # the summary's main fields as attributes (None where a scenario has no such metric)
    @property
    def outcome(self) -> str:
        """``goal_reached``, ``collision``, ``time_limit``, ``stop_condition``, ``fault``
        or ``interrupted``."""
        return self.summary["outcome"]

    @property
    def reason(self) -> str:
        """Why the run ended, in words (``reached the goal at t = 68.23 s``)."""
        return self.summary["reason"]

    @property
    def path_length_m(self) -> float:
        """Length of the body's path [m]."""
        return self.summary["path_length_m"]

    @property
    def min_camera_clearance_m(self) -> float | None:
        """The camera's least distance from an obstacle's surface during the run [m]."""
        return self.summary.get("min_camera_clearance_m")

    @property
    def collision_rules(self) -> dict[str, dict | None]:
        """Every collision rule of the run (``orchestrator.metrics``): ``contact``,
        ``camera_touch``, ``camera_margin``, ``body_overlap`` -> None where the run cannot tell
        (contact without physical obstacles, a scenario without the signal), else ``hit``, the
        first time ``t_s``, the ``obstacle``, ``stops_run``; body_overlap also ``max_depth_m``
        and ``duration_s``. Empty for a run recorded before the rules were reported."""
        return dict(self.summary.get("collision_rules") or {})

    @property
    def final_goal_distance_m(self) -> float | None:
        """The body's distance from the goal at the end [m]."""
        return self.summary.get("final_goal_distance_m")

    @property
    def simulated_time_s(self) -> float:
        """Simulated time at the end of the run [s]."""
        return self.summary["simulated_time_s"]

    @property
    def wall_time_s(self) -> float:
        """Wall-clock time the run took [s]."""
        return self.summary["wall_time_s"]

    @property
    def recording(self) -> Path:
        """The run's MCAP recording (open it in Foxglove; :meth:`signals` reads it)."""
        return self.folder / "recording.mcap"

    @property
    def closed(self) -> bool:
        """True once an owned folder was removed (:meth:`close`): the signals are gone."""
        return self.owned and not self.folder.exists()

    def __repr__(self) -> str:
        path = self.summary.get("path_length_m")
        path_text = f", path {path:.2f} m" if isinstance(path, int | float) else ""
        state = " (closed)" if self.closed else ""
        return (
            f"RunResult({self.outcome} at t = {self.simulated_time_s:g} s{path_text}, "
            f"folder {str(self.folder)!r}{state})"
        )

    def topics(self) -> list[str]:
        """Every recorded signal's topic, ``/<component>/<variable>``, sorted."""
        from mcap.reader import make_reader

        self._check_open()
        with open(self.recording, "rb") as stream:
            summary = make_reader(stream).get_summary()
        return sorted(channel.topic for channel in summary.channels.values())

    def signals(self, topic: str) -> Signal:
        """One recorded signal as arrays: ``t, values = result.signals("vision.can")``.

        ``topic``: ``component.variable`` or ``/component/variable``. The values are the
        recorded samples decoded (:func:`orchestrator.recording.mcap_file.read_signals`), stacked along
        a first axis; a topic that is not recorded is a :class:`ProblemsError` naming those
        that are."""
        from orchestrator.recording.mcap_file import read_signals

        self._check_open()
        name = _topic(topic)
        samples = read_signals(self.recording, [name]).get(name)
        if not samples:
            recorded = self.topics()
            if name not in recorded:
                raise ProblemsError(
                    [
                        Problem(
                            "topic",
                            f"{topic!r} is not recorded in {self.recording}"
                            + did_you_mean(name, recorded),
                            "one of " + ", ".join(recorded),
                        )
                    ]
                )
            return Signal(name, np.zeros(0, dtype=np.int64), np.zeros(0))
        t_ns = np.array([t for t, _ in samples], dtype=np.int64)
        return Signal(name, t_ns, np.stack([value for _, value in samples]))

    def close(self) -> None:
        """Remove the folder if this result owns it (``out=None``); else nothing."""
        if self._finalizer is not None:
            self._finalizer()

    def __enter__(self) -> RunResult:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _check_open(self) -> None:
        if self.closed:
            raise ValueError(f"the run's folder {self.folder} was removed (the result is closed)")


def load_run(folder: str | Path) -> RunResult:
    """The result of a run already on disk (a ``hector run --out`` folder, a sweep's
    ``<point>/trial<k>``): its summary, trajectory and recording; the folder stays."""
    folder = Path(folder)
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError) as error:
        raise ProblemsError(
            [Problem("folder", f"{folder} holds no readable summary.json ({error})", "")]
        ) from None
    return RunResult(folder, summary, _read_trajectory(folder / "trajectory.csv"))


def _read_trajectory(path: Path) -> Trajectory | None:
    if not path.is_file():
        return None
    from orchestrator.metrics import read_trajectory

    data = read_trajectory(path)
    return Trajectory(*(np.ascontiguousarray(data[:, k]) for k in range(4)))


# --------------------------------------------------------------------------- one run


def _out_folder(out: str | Path | None, prefix: str) -> tuple[Path, bool]:
    """The run's folder and whether the result owns it: a fresh temporary one for None, else
    ``out`` (created; a one-line problem if it cannot be, as the CLI's ``--out``)."""
    if out is None:
        return Path(tempfile.mkdtemp(prefix=prefix)), True
    return writable_folder(out, "out"), False


def _run_folder(options: RunOptions) -> tuple[Path, bool]:
    """A run's folder (:func:`_out_folder`); one that holds another run is refused unless
    ``force`` clears that run's files first, as ``hector run --out ... --force``."""
    if options.out is None:
        return _out_folder(None, "hector-run-")
    from orchestrator.runs import claim_run_folder

    return claim_run_folder(options.out, options.force, "out", "force=True"), False


def run(
    scenario: str | Path,
    *,
    seed: int | None = None,
    set: Overrides = None,
    execution: str = "in_process",
    out: str | Path | None = None,
    record_images: bool = False,
    isolate: bool = False,
    progress: RunProgress | None = None,
    quiet: bool = False,
    force: bool = False,
) -> RunResult:
    """Run a scenario file, as ``hector run``; return its :class:`RunResult`.

    ``seed``: the run's seed (default: the scenario's); ``set``: overrides, ``{"vision.gain":
    2}`` or ``["vision.gain=2"]`` (the CLI's ``--set``); ``execution``: ``"in_process"`` (the
    components called directly in this process, ``hector run --in-process``) or ``"bus"`` (a
    process per component over Zenoh, in batches of ticks as ``hector run``); both write the
    same recording bytes. ``out``: the run's folder (created), or None for a temporary folder
    the result owns. ``record_images``: keep camera frames, distance images and nearness maps
    in the recording (about 10 MB per simulated second; off by default, as in sweeps: the
    API's run records ``record.images=false``, every other signal the same as ``hector run``).
    ``isolate``: run in a fresh child process (its models, GL context and memory go with it;
    what a study of many runs uses); the result is the same. ``progress(t_ns, stop_ns)`` is
    called as the run goes [ns]; without it a progress bar in simulated seconds is drawn on
    stderr where a person watches (a terminal or a notebook), none with ``quiet=True``.
    An ``out`` that holds another run is refused unless ``force`` (its run's files removed
    first), as ``hector run --out DIR --force`` (``force`` without ``out`` is refused, as
    ``--force`` without ``--out``).

    Invalid input is a :class:`ProblemsError` (the CLI's lines) before anything is written; a
    component fault is a :class:`~orchestrator.engine.faults.ComponentFault` whose ``result`` holds
    the run up to the fault (its summary says ``fault``).
    """
    options = run_options(API, execution, out=out, force=force)  # hector run's rules
    overrides = overrides_list(set) + ([] if record_images else ["record.images=false"])
    plan = _plan(scenario, overrides, seed)  # every problem before a folder is made
    folder, owned = _run_folder(options)
    try:
        bar = None
        if progress is None and not isolate:  # (the child's progress does not come back)
            bar, progress = run_bar(plan.scenario.stop_time_ns, quiet)
        try:
            if isolate:
                _run_in_child(str(scenario), overrides, seed, options, folder)
            else:
                _run_plan(plan, options, folder, progress)
            if bar is not None:  # where the run ended (goal, collision, time limit)
                bar.n = json.loads((folder / "summary.json").read_text())["simulated_time_s"]
                bar.refresh()
        finally:
            if bar is not None:
                bar.close()
    except ComponentFault as fault:
        if (folder / "summary.json").is_file():
            fault.result = RunResult(
                folder,
                json.loads((folder / "summary.json").read_text()),
                _read_trajectory(folder / "trajectory.csv"),
                owned,
            )
        elif owned:
            _remove(str(folder))
        raise
    except BaseException:
        if owned:
            _remove(str(folder))
        raise
    summary = json.loads((folder / "summary.json").read_text())
    return RunResult(folder, summary, _read_trajectory(folder / "trajectory.csv"), owned)


def _plan(scenario: str | Path, overrides: list[str], seed: int | None):
    from orchestrator.scenario import load_scenario as parse
    from orchestrator.scenario.graph import check

    return check(parse(scenario, overrides, seed, API))


def _run_plan(plan, options: RunOptions, folder: Path, progress) -> None:
    from orchestrator.runs import run_scenario

    run_scenario(plan, folder, progress=progress, **options.engine_arguments())


def _run_in_child(
    scenario: str, overrides: list[str], seed: int | None, options: RunOptions, folder: Path
) -> None:
    """The run in a fresh (spawned) process that ends with this one; its problems and faults
    come back as this process's exceptions."""
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        kind, detail = pool.submit(_child, scenario, overrides, seed, options, str(folder)).result()
    if kind == "problems":
        raise ProblemsError([Problem(**p) for p in detail])
    if kind == "fault":
        raise ComponentFault(*detail)


def _child(scenario: str, overrides: list[str], seed, options: RunOptions, folder: str):
    import signal

    from components.sdk.runner import die_with_parent

    die_with_parent(signal.SIGKILL)  # no run left behind if the caller dies
    try:
        _run_plan(_plan(scenario, overrides, seed), options, Path(folder), None)
    except ProblemsError as error:  # its own pickling loses the problems: send them as data
        return "problems", [dataclasses.asdict(p) for p in error.problems]
    except ComponentFault as fault:
        return "fault", (fault.component, str(fault))
    return "ok", None
