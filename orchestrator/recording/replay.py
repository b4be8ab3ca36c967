"""Replay a recording into a fresh component and compare what it outputs with what was recorded.

``hector replay RECORDING.mcap --component vision --out DIR [--set vision.gain=5]``: the
recording's metadata holds the resolved scenario and the seed; the named component is set up as
in the run (same parameters unless ``--set`` changes them, same seed, same world) and stepped at
its period, in lockstep as recorded: at every step time t each connected input gets the latest
recorded sample of its producer stamped <= t - delay (exactly the orchestrator's lookup, see
:mod:`orchestrator.engine.bus`), every other input its start value. Its outputs are encoded as on
the bus, written to ``DIR/replay.mcap`` and compared byte for byte with the recorded ones.

Works for any component whose connected inputs are all in the recording at every sample (a
recording made with ``record.images: false`` has no camera frames, so it cannot replay the
vision block; one decimated with ``record.every`` lacks samples). The comparison covers the
component's recorded outputs; its unrecorded ones are produced but not compared.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from components.sdk import wire
from components.sdk.problems import Problem, ProblemsError, writable_folder
from components.sdk.protocol import ComponentDescription
from components.sdk.runner import ComponentHost, load_class
from orchestrator.engine.history import History, setup_request, start_payloads, world_to_json
from orchestrator.recording.mcap_file import Recorder, read_messages, read_metadata, topic
from orchestrator.scenario import Connection, Scenario, apply_overrides, parse_scenario
from orchestrator.scenario.graph import Plan, check


@dataclass
class OutputComparison:
    """One output: samples compared, how many were identical, the first that was not."""

    name: str
    compared: int = 0
    identical: int = 0
    first_difference_ns: int | None = None
    max_abs_difference: float = 0.0
    missing: int = 0  # recorded samples the replay did not produce at that time

    @property
    def same(self) -> bool:
        return self.compared == self.identical and self.missing == 0


@dataclass
class ReplayReport:
    component: str
    steps: int
    outputs: dict[str, OutputComparison] = field(default_factory=dict)
    recording: Path | None = None

    @property
    def identical(self) -> bool:
        return all(o.same for o in self.outputs.values())

    def lines(self) -> list[str]:
        out = []
        for comparison in self.outputs.values():
            if comparison.same:
                out.append(f"{comparison.name}: {comparison.compared} samples, all identical")
                continue
            first = (
                f", first at t = {comparison.first_difference_ns / 1e9:.3f} s"
                if comparison.first_difference_ns is not None
                else ""
            )
            out.append(
                f"{comparison.name}: {comparison.compared - comparison.identical} of "
                f"{comparison.compared} samples differ{first}, max |difference| "
                f"{comparison.max_abs_difference:.6g}"
                + (f", {comparison.missing} not produced" if comparison.missing else "")
            )
        return out


def recording_file(path: str | Path) -> Path:
    """The recording a command was given: the file, or ``recording.mcap`` in a run folder;
    one-line problems if there is none."""
    path = Path(path)
    if path.is_dir():
        inside = path / "recording.mcap"
        if inside.is_file():
            return inside
        raise ProblemsError(
            [
                Problem(
                    "RECORDING",
                    "is a folder without a recording.mcap",
                    "give a run's folder or its recording.mcap",
                    str(path),
                )
            ]
        )
    if not path.is_file():
        raise ProblemsError(
            [Problem("RECORDING", "file not found: no such recording", "check the path", str(path))]
        )
    return path


def _check_out_dir(out_dir: Path) -> None:
    """``--out`` of a replay: a folder that exists or can be made, and that can be written."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ProblemsError(
            [Problem("--out", f"{out_dir} is a file", "give a folder (replay.mcap goes in it)")]
        )
    writable_folder(out_dir, "--out")


def replay(
    recording: str | Path, component: str, out_dir: str | Path, overrides: list[str] | None = None
) -> ReplayReport:
    """Replay ``component`` of ``recording`` into ``out_dir`` (see the module docstring)."""
    recording = recording_file(recording)
    where = str(recording)
    scenario, plan = _recorded_scenario(recording, overrides)
    description = _description(plan, component, where)
    recorded = _recorded_samples(recording, scenario, plan, component)
    period = plan.periods_ns[component]
    end_ns = max(t for sequence in recorded.outputs.values() for t, _ in sequence)
    host = ComponentHost(load_class(scenario.components[component].class_spec), component)
    request = setup_request(plan, component, "replay", world_to_json(scenario))
    inputs = _Inputs(component, description, recorded, start_payloads(plan, component), where)
    out_dir = Path(out_dir)
    _check_out_dir(out_dir)  # after every check of the input: nothing made before
    recorded_names = {name.rsplit("/", 1)[1] for name in recorded.outputs}
    recorder = Recorder(
        out_dir / "replay.mcap",
        {component: description},
        {(component, name) for name in recorded_names},
    )
    produced: dict[str, list[tuple[int, bytes]]] = {name: [] for name in recorded_names}
    steps = _step(host, request, inputs, period, end_ns, recorder, produced)
    report = ReplayReport(component, steps, recording=out_dir / "replay.mcap")
    for name in sorted(recorded_names):
        report.outputs[name] = _compare(
            name,
            description.outputs[name],
            recorded.outputs[topic(component, name)],
            produced[name],
        )
    return report


def _recorded_scenario(recording: Path, overrides: list[str] | None) -> tuple[Scenario, Plan]:
    """The scenario of ``recording`` as it ran (its resolved scenario and seed) with
    ``overrides`` on top, and its checked plan; one-line problems where it cannot be read."""
    resolved, scenario_file, seed = _run_metadata(recording)
    problems = apply_overrides(resolved, list(overrides or []), scenario_file)
    base_dir = Path(scenario_file).parent if scenario_file else recording.parent
    scenario = parse_scenario(resolved, file=scenario_file, base_dir=base_dir, problems=problems)
    plan = check(dataclasses.replace(scenario, seed=seed))  # the run's seed (--seed included)
    return scenario, plan


def _run_metadata(recording: Path) -> tuple[dict, str, int]:
    """The resolved scenario, the scenario file's name and the seed a recording's metadata
    holds; one-line problems for a file that is not MCAP or not a hector-cosim recording."""
    where = str(recording)
    try:
        metadata = read_metadata(recording)
    except Exception as error:  # not MCAP at all
        raise ProblemsError(
            [
                Problem(
                    "RECORDING",
                    f"not a readable MCAP file ({type(error).__name__}: {error})",
                    "give the recording.mcap of a run",
                    where,
                )
            ]
        ) from None
    if "scenario" not in metadata or "run" not in metadata:
        raise ProblemsError(
            [
                Problem(
                    "RECORDING",
                    "not a hector-cosim recording: it has no scenario and run metadata (a ROS 2 "
                    "bag, or another tool's MCAP?)",
                    "give the recording.mcap that hector run wrote",
                    where,
                )
            ]
        )
    try:
        resolved = json.loads(metadata["scenario"]["resolved"])
        scenario_file = metadata["scenario"].get("file", "")
        seed = int(metadata["run"]["seed"])
    except (KeyError, ValueError) as error:
        raise ProblemsError(
            [
                Problem(
                    "RECORDING",
                    f"its scenario or run metadata is damaged ({type(error).__name__}: {error})",
                    "give the recording.mcap that hector run wrote",
                    where,
                )
            ]
        ) from None
    return resolved, scenario_file, seed


def _description(plan: Plan, component: str, where: str) -> ComponentDescription:
    """The description of ``component`` in ``plan``; a problem if there is no such component."""
    if component not in plan.descriptions:
        raise ProblemsError(
            [
                Problem(
                    "--component",
                    f"no component {component!r} in the recorded scenario",
                    f"use one of {', '.join(plan.descriptions)}",
                    where,
                )
            ]
        )
    return plan.descriptions[component]


@dataclass
class _Recorded:
    """What a replay of one component takes from the recording."""

    connections: dict[str, Connection]  # input name -> the connection that feeds it
    sources: dict[str, History]  # connected input -> its producer's recorded samples
    outputs: dict[str, list[tuple[int, bytes]]]  # output topic -> recorded (stamp, payload)s


def _recorded_samples(recording: Path, scenario: Scenario, plan: Plan, component: str) -> _Recorded:
    """The recorded samples of the producers of ``component``'s connected inputs and of its
    outputs; problems where a producer is not recorded (or only every n-th sample of it) or
    no output of the component is."""
    where = str(recording)
    description = plan.descriptions[component]
    channels = {name for name, _, _, _ in read_messages(recording)}
    connections = {c.target.variable: c for c in plan.inputs_by_consumer[component]}
    wanted = {topic(c.source.component, c.source.variable) for c in connections.values()}
    recorded_outputs = {topic(component, name) for name in description.outputs} & channels
    # the orchestrator's own history: a later sample of the same stamp replaces the earlier
    samples = {name: History(keep_ns=0) for name in wanted}
    recorded_sequence: dict[str, list[tuple[int, bytes]]] = {t: [] for t in recorded_outputs}
    for name, _, log_time, payload in read_messages(recording, sorted(wanted | recorded_outputs)):
        if name in samples:
            samples[name].add(log_time, payload)
        if name in recorded_sequence:
            recorded_sequence[name].append((log_time, payload))
    sources, problems = _sources(scenario, component, connections, samples, channels, where)
    if not recorded_outputs:
        problems.append(
            Problem(
                "--component",
                f"the recording holds no output of {component!r} to compare with",
                "record its outputs",
                where,
            )
        )
    if problems:
        raise ProblemsError(problems)
    return _Recorded(connections, sources, recorded_sequence)


def _sources(
    scenario: Scenario,
    component: str,
    connections: dict[str, Connection],
    samples: dict[str, History],
    channels: set[str],
    where: str,
) -> tuple[dict[str, History], list[Problem]]:
    """Per connected input, its producer's recorded samples; the problems of the inputs whose
    producer is not in the recording or was recorded only every n-th sample."""
    every = {(r.component, r.variable): n for r, n in scenario.record.every.items()}
    sources: dict[str, History] = {}
    problems = []
    for input_name, connection in connections.items():
        source = connection.source
        key = topic(source.component, source.variable)
        if key not in channels:
            problems.append(
                Problem(
                    f"{component}.{input_name}",
                    f"its producer {source} is not in the recording",
                    "record it (e.g. record.images: true for camera frames) and run again",
                    where,
                )
            )
        elif every.get((source.component, source.variable), 1) > 1:
            problems.append(
                Problem(
                    f"{component}.{input_name}",
                    f"its producer {source} was recorded only every "
                    f"{every[(source.component, source.variable)]}-th sample",
                    "record every sample of it (drop it from record.every)",
                    where,
                )
            )
        else:
            sources[input_name] = samples[key]
    return sources, problems


@dataclass
class _Inputs:
    """The component's inputs at a step time t, in lockstep as recorded: each connected input
    the latest recorded sample of its producer stamped <= t - delay, every other input (and
    a connected one before its first sample) its start value."""

    component: str
    description: ComponentDescription
    recorded: _Recorded
    fallbacks: dict[str, bytes]  # input name -> its start value's payload
    where: str
    schemas: dict[str, str] = field(init=False)  # input name -> its message name

    def __post_init__(self) -> None:
        self.schemas = {n: wire.schema_name(v) for n, v in self.description.inputs.items()}

    def at(self, t_ns: int) -> list[wire.Port]:
        ports = []
        sources, connections = self.recorded.sources, self.recorded.connections
        for input_name in self.description.inputs:
            payload = None
            if input_name in sources:
                payload = sources[input_name].at(t_ns - connections[input_name].delay_ns)
            if payload is None:
                payload = self.fallbacks.get(input_name)
            if payload is None:
                raise ProblemsError(
                    [
                        Problem(
                            f"{self.component}.{input_name}",
                            f"has no value at t = {t_ns / 1e9:.3f} s",
                            "give the input a start value",
                            self.where,
                        )
                    ]
                )
            ports.append(
                wire.Port(name=input_name, schema=self.schemas[input_name], payload=payload)
            )
        return ports


def _step(
    host: ComponentHost,
    request: wire.SetupRequest,
    inputs: _Inputs,
    period: int,
    end_ns: int,
    recorder: Recorder,
    produced: dict[str, list[tuple[int, bytes]]],
) -> int:
    """Set the component up and step it at its period until its outputs are stamped past
    ``end_ns`` (the last recorded output); the outputs named in ``produced`` go there and to
    ``recorder``. Ends the component and closes ``recorder``; returns the number of steps."""
    component, description = inputs.component, inputs.description
    steps = 0
    try:
        for port in host.setup(request):
            if port.name in produced:
                produced[port.name].append((0, port.payload))
                recorder.write(component, port.name, port.payload, 0, 0)
        t_ns = 0
        stamp_offset = 0 if description.feedthrough else period
        while t_ns + stamp_offset <= end_ns:
            step = wire.StepRequest(t_ns=t_ns, dt_ns=period)
            step.inputs.extend(inputs.at(t_ns))
            for port in host.step(step):
                if port.name in produced:
                    produced[port.name].append((t_ns + stamp_offset, port.payload))
                    recorder.write(component, port.name, port.payload, t_ns + stamp_offset, t_ns)
            steps += 1
            t_ns += period
    finally:
        host.terminate()
        recorder.close()
    return steps


def _compare(name, variable, recorded, produced) -> OutputComparison:
    comparison = OutputComparison(f"{name}")
    replayed = {}
    for stamp, payload in produced:
        replayed.setdefault(stamp, []).append(payload)
    used: dict[int, int] = {}
    for stamp, payload in recorded:
        candidates = replayed.get(stamp, [])
        index = used.get(stamp, 0)
        if index >= len(candidates):
            comparison.missing += 1
            continue
        used[stamp] = index + 1
        comparison.compared += 1
        mine = candidates[index]
        if mine == payload:
            comparison.identical += 1
            continue
        if comparison.first_difference_ns is None:
            comparison.first_difference_ns = stamp
        a = np.asarray(wire.decode(variable, payload), dtype=np.float64)
        b = np.asarray(wire.decode(variable, mine), dtype=np.float64)
        if a.shape == b.shape:
            difference = float(np.max(np.abs(a - b))) if a.size else 0.0
            comparison.max_abs_difference = max(comparison.max_abs_difference, difference)
    return comparison
