"""A sweep's plan: its axes (``--vary``), the grid of points they make, each point's
``--set`` list and folder name, each run's key, and the checks of a sweep before anything runs
(:func:`check_sweep`, :func:`sweep_size_problem`, at most :data:`MAX_SWEEP_RUNS` runs)."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from components.sdk.problems import Problem, ProblemsError
from orchestrator.options import CLI, Door

#: the most runs (grid points x trials) one sweep takes: 16 times the paper's 630-run grid; at a
#: minute or more per run it is a week of a core, and checking an axis of that many values
#: takes about a minute (orchestrator.sweep.check_sweep, 8-9 ms per value)
MAX_SWEEP_RUNS = 10_000


@dataclass(frozen=True)
class Axis:
    """One swept override: ``key`` as in ``--set`` and the values it takes."""

    key: str
    values: tuple

    @classmethod
    def parse(cls, text: str, door: Door = CLI) -> Axis:
        """``vision.gain=1,2,5`` (a list of YAML values, read as a scenario's: ``1e9`` is a
        float), ``vision.threshold=0:20:4`` (start:stop:step, stop included; integers if all
        three are) or, for values that contain commas, a ``;``-separated list:
        ``world.start.position=[0,0];[-1,0.5]``. Commas inside brackets never split, so
        ``[0,0],[-1,0.5]`` works as well. A problem names the option in ``door``'s words."""
        from orchestrator.scenario.load import yaml_value

        key, sep, spec = text.partition("=")
        if not sep or not key or not spec:
            raise ProblemsError(
                [Problem(door.vary, f"{text!r} is not KEY=V1,V2,... or KEY=START:STOP:STEP")]
            )
        if ";" not in spec and spec.count(":") == 2 and "[" not in spec and "{" not in spec:
            parts = spec.split(":")
            try:
                start, stop, step = (float(v) for v in parts)
            except ValueError:
                raise ProblemsError(
                    [Problem(door.vary_of.format(key), f"{spec!r} is not START:STOP:STEP numbers")]
                ) from None
            if not all(math.isfinite(v) for v in (start, stop, step)):
                raise ProblemsError(
                    [
                        Problem(
                            door.vary_of.format(key),
                            f"{spec!r} is not finite numbers",
                            "e.g. 0:20:1",
                        )
                    ]
                )
            if step <= 0 or stop < start:
                raise ProblemsError(
                    [
                        Problem(
                            door.vary_of.format(key),
                            "needs step > 0 and stop >= start",
                            "e.g. 0:20:1",
                        )
                    ]
                )
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if count > MAX_SWEEP_RUNS:  # before building them: 10^9 values would fill memory
                raise ProblemsError(
                    [
                        Problem(
                            door.vary_of.format(key),
                            f"{spec} is {count:,} values; a sweep takes at most "
                            f"{MAX_SWEEP_RUNS:,} runs",
                            "use a larger step or a shorter range",
                        )
                    ]
                )
            if all(_is_int(v) for v in parts):
                values = tuple(int(start) + i * int(step) for i in range(count))
            else:
                values = tuple(round(start + i * step, 12) for i in range(count))
        else:
            items = spec.split(";") if ";" in spec else _split_commas(spec)
            try:
                values = tuple(yaml_value(v) for v in items if v.strip())
            except yaml.YAMLError as error:
                raise ProblemsError(
                    [
                        Problem(
                            door.vary_of.format(key),
                            f"not a list of YAML values: {error}".splitlines()[0],
                        )
                    ]
                ) from None
            if not values:
                raise ProblemsError([Problem(door.vary_of.format(key), f"{spec!r} has no values")])
        return cls(key.strip(), values)


def _is_int(text: str) -> bool:
    try:
        int(text.strip())
    except ValueError:
        return False
    return True


def _split_commas(spec: str) -> list[str]:
    """Split at the commas outside brackets and braces."""
    items, depth, current = [], 0, ""
    for char in spec:
        if char in "[{":
            depth += 1
        elif char in "]}":
            depth -= 1
        if char == "," and depth <= 0:
            items.append(current)
            current = ""
        else:
            current += char
    return items + [current]


def point_name(point: dict) -> str:
    text = "_".join(f"{key}={_yaml(value)}" for key, value in point.items())
    return text.replace("/", "-").replace(" ", "")


def sweep_size_problem(axes: list[Axis], trials: int, door: Door = CLI) -> Problem | None:
    """The problem of a sweep of more than :data:`MAX_SWEEP_RUNS` runs (grid points x
    trials), worked out from the axes' lengths before any point is built; None if it fits."""
    points = math.prod(len(a.values) for a in axes)
    runs = points * max(trials, 0)
    if runs <= MAX_SWEEP_RUNS:
        return None
    shape = " x ".join(str(len(a.values)) for a in axes)
    return Problem(
        f"{door.vary}/{door.trials}",
        f"{shape} grid points x {trials:,} trials is {runs:,} runs; a sweep takes at most "
        f"{MAX_SWEEP_RUNS:,}",
        "use fewer values or trials, or split it into sweeps",
    )


def _value_key(value) -> tuple:
    """What makes two swept values the same value: numbers by value (1 and 1.0), booleans
    apart from numbers, anything else by its JSON text."""
    if isinstance(value, bool):
        return ("bool", value)
    if isinstance(value, int | float):
        return ("number", float(value))
    return ("json", json.dumps(value, sort_keys=True))


def grid(axes: list[Axis]) -> list[dict]:
    """Every combination of the axes' values, first axis slowest."""
    return [
        dict(zip([a.key for a in axes], values, strict=True))
        for values in itertools.product(*[a.values for a in axes])
    ]


def point_overrides(point: dict, overrides: list[str] | None = None) -> list[str]:
    """A grid point's ``--set`` list: ``overrides`` first, then the point's values."""
    return list(overrides or []) + [f"{k}={_yaml(v)}" for k, v in point.items()]


def check_sweep(
    scenario: Path,
    axes: list[Axis],
    overrides: list[str] | None = None,
    seed: int | None = None,
    trials: int = 1,
    door: Door = CLI,
) -> None:
    """Validate a sweep before anything runs; raise :class:`ProblemsError` (exit 2 in the
    CLI, one line per problem) where it is wrong.

    The scenario with ``overrides`` (``--set``), then with each value of each axis on top of
    them (the axis alone), goes through ``hector validate``'s checks
    (:func:`orchestrator.scenario.load_scenario` and :func:`orchestrator.scenario.graph.check`); a
    problem that every value of an axis has (an unknown key) is one line for the axis, one
    that some values have names them. Also: no key varied twice or also given with ``--set``,
    no two grid points that would write the same folder, at least one run and at most
    :data:`MAX_SWEEP_RUNS` (checked first). Combinations of values of different axes are not
    checked together (a pair that is only wrong together is an ``error`` row). Problems name
    the options in ``door``'s words (``--vary KEY``, the API's ``vary['KEY']``)."""
    from orchestrator.scenario import load_scenario
    from orchestrator.scenario.graph import check

    def problems_of(items: list[str]) -> list[Problem]:
        try:
            check(load_scenario(scenario, items, seed, door))
        except ProblemsError as error:
            return error.problems
        return []

    size = sweep_size_problem(axes, trials, door)
    if size is not None:  # before checking each value (8-9 ms each) or building a point
        raise ProblemsError([size])
    base = list(overrides or [])
    problems = problems_of(base)
    if problems:  # every run has them: report them as `hector validate` does
        raise ProblemsError(problems)
    problems = _key_problems(axes, base, door)
    first: dict[str, Axis] = {}  # a key varied twice: its first axis
    for axis in axes:
        first.setdefault(axis.key, axis)
    for axis in first.values():
        found = [problems_of(point_overrides({axis.key: v}, base)) for v in axis.values]
        problems += _value_problems(axis, found, door)
    problems += _grid_problems(axes, trials, door)
    if problems:
        raise ProblemsError(problems)


def _key_problems(axes: list[Axis], overrides: list[str], door: Door) -> list[Problem]:
    """A key varied twice, or varied and also given in ``overrides``."""
    problems, seen = [], set()
    set_keys = {item.partition("=")[0].strip() for item in overrides}
    for axis in axes:
        field = door.vary_of.format(axis.key)
        if axis.key in seen:
            fix = f"give all its values in one {door.vary}"
            problems.append(Problem(field, "is given twice", fix))
        elif axis.key in set_keys:
            message = f"is also given with {door.set} (the swept values would replace it)"
            problems.append(Problem(field, message, "drop one of them"))
        seen.add(axis.key)
    return problems


def _value_problems(axis: Axis, found: list[list[Problem]], door: Door) -> list[Problem]:
    """One line per distinct problem of ``axis``'s values (``found[i]``: those of value
    ``i``), naming the axis where every value has it (an unknown key), else those values."""
    values_of: dict[str, tuple[Problem, list]] = {}  # line -> (the problem, values with it)
    for value, problems in zip(axis.values, found, strict=True):
        for problem in problems:
            values_of.setdefault(problem.line(), (problem, []))[1].append(value)
    lines = []
    for problem, values in values_of.values():
        label = axis.key
        if len(values) < len(axis.values):
            label += "=" + ",".join(_yaml(v) for v in values)
        message = problem.message
        if problem.field not in (axis.key, door.set_of.format(axis.key)):
            message = f"{problem.field}: {message}"
        lines.append(Problem(door.vary_of.format(label), message, problem.fix, problem.file))
    return lines


def _grid_problems(axes: list[Axis], trials: int, door: Door) -> list[Problem]:
    """One value written two ways (``1,1.0``); grid points that would share a folder (a value
    given twice); a sweep without runs (its size is checked first, by :func:`check_sweep`)."""
    problems = []
    for axis in axes:
        seen: dict[tuple, object] = {}
        for value in axis.values:
            earlier = seen.setdefault(_value_key(value), value)
            if earlier is not value and _yaml(earlier) != _yaml(value):  # (same text: below)
                message = f"{_yaml(earlier)} and {_yaml(value)} are the same value"
                field = door.vary_of.format(axis.key)
                problems.append(Problem(field, message, "give each value once"))
    points = grid(axes)
    if len({a.key for a in axes}) == len(axes):  # (a key varied twice collapses the points)
        names: dict[str, int] = {}
        for point in points:
            names[point_name(point)] = names.get(point_name(point), 0) + 1
        for name, count in names.items():
            if count > 1:
                message = (
                    f"{count} grid points would write the same folder {name}/ (a value "
                    "given twice, or values that differ only in '/' or spaces)"
                )
                problems.append(Problem(door.vary, message, "give each value once"))
    if not points or trials < 1:
        fix = f"give values and {door.trials} >= 1"
        problems.append(Problem(f"{door.vary}/{door.trials}", "the sweep has no runs", fix))
    return problems


def run_key(scenario: Path, overrides: list[str], seed: int, record_images: bool) -> str:
    """sha256 of what decides a run's outputs: the scenario file's content, the overrides
    (in order), the seed and whether images are recorded."""
    content = hashlib.sha256(Path(scenario).read_bytes()).hexdigest()
    text = json.dumps(
        {"scenario": content, "overrides": list(overrides), "seed": seed, "images": record_images},
        sort_keys=True,
    )
    return hashlib.sha256(text.encode()).hexdigest()


def _yaml(value) -> str:
    return json.dumps(value) if not isinstance(value, str) else value


#: the file in a sweep's folder that holds the settings it was made with
SETTINGS = "sweep.json"


def sweep_settings(
    scenario: Path,
    axes: list[Axis],
    overrides: list[str] | None,
    trials: int,
    seed: int,
    record_images: bool,
    bus: bool,
) -> dict:
    """What a sweep's folder holds the runs of (its ``sweep.json``): the scenario file, the
    axes, the overrides, trials, seed and how the runs record and execute. A resumed sweep
    must give the same (:func:`settings_problem`); the workers, timeout and cluster may differ."""
    return {
        "scenario": str(Path(scenario).resolve()),
        "vary": {a.key: list(a.values) for a in axes},
        "set": list(overrides or []),
        "trials": trials,
        "seed": seed,
        "record_images": record_images,
        "bus": bus,
    }


def settings_problem(stored: dict, settings: dict, door: Door = CLI) -> Problem | None:
    """The first difference between a folder's stored settings and a resumed sweep's, as one
    line in ``door``'s words; None where they agree."""
    names = {"scenario": "the scenario", "vary": door.vary, "set": door.set, "trials":
             door.trials, "seed": door.seed, "record_images": door.record_images, "bus": door.bus_runs}  # fmt: skip
    for key, name in names.items():
        before, now = stored.get(key), settings[key]
        if json.dumps(before, sort_keys=True) != json.dumps(now, sort_keys=True):
            return Problem(
                door.out,
                f"holds a sweep made with other settings: {name} was {_shown(before)} there, "
                f"{_shown(now)} now",
                f"give the same settings to resume it, or another {door.out}",
            )
    return None


def _shown(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."
