"""Speed of the full closed loop (paper single-cylinder scenario), on the bus and in-process.

Runs ``scenarios/single_cylinder.yaml`` with its default record settings for ``SIM_SECONDS`` of
simulated time (before the robot reaches the cylinder), twice with every component its own
process over Zenoh (tick by tick, the default, and in batches of ``BATCH_TICKS`` ticks per
query, ``--batch-ticks``), once with every component in this process (``--in-process``, with the
pipeline: the camera chain finished when walknet needs its command) and once in-process
serial (``--no-pipeline``, the baseline of the pipeline's gain). The real-time factor is
simulated time / wall time of the stepping loop (start-up and the summary are left out and
printed separately). Bus: each process's CPU seconds during the loop (from /proc).
In-process: the wall seconds inside each component's calls (with the pipeline the renderer's
draw calls run on the driver's threads between its two halves, which are not counted). All
four runs must record the same messages (checked). In-process, each component's in-loop
cost per simulated second is split into its model's own ``step`` and the adapter around it
(outputs checked and made samples).

    python benchmarks/closed_loop.py     # last lines: RESULT closed_loop_real_time_factor=...
                                         #             RESULT in_process_pipeline_over_serial=...
                                         #             RESULT in_process_real_time_factor=...
                                         #             RESULT bus_batched_over_tick_by_tick=...
                                         #             RESULT bus_over_in_process=...
"""

from __future__ import annotations

import os
import resource
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks import dynamics as dynamics_benchmark  # noqa: E402
from components.runner import ComponentHost, load_class  # noqa: E402
from orchestrator.engine import Orchestrator  # noqa: E402
from orchestrator.graph import check  # noqa: E402
from orchestrator.history import setup_request, world_to_json  # noqa: E402
from orchestrator.in_process import InProcessOrchestrator  # noqa: E402
from orchestrator.metrics import RunMetrics  # noqa: E402
from orchestrator.recording import read_messages  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402

SIM_SECONDS = 12.0
BATCH_TICKS = 8  # the batched bus run: ticks per query
SCENARIO = ROOT / "scenarios" / "single_cylinder.yaml"
CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def process_cpu_seconds(pid: int) -> float:
    """utime + stime of a process [s] (threads included), from /proc/<pid>/stat."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS


def own_cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def capture_inputs(orchestrator: InProcessOrchestrator) -> dict[str, list]:
    """Keep every step's (t_ns, dt_ns, inputs) of each in-process component, as it is made."""
    captured: dict[str, list] = {}
    for name, host in orchestrator.hosts.items():
        steps = captured[name] = []

        def submit(t_ns, dt_ns, inputs, _submit=host.submit_samples, _steps=steps):
            _steps.append((t_ns, dt_ns, inputs))
            return _submit(t_ns, dt_ns, inputs)

        host.submit_samples = submit  # step_samples goes through it too
    return captured


def standalone_on_loop_inputs(plan, captured: dict[str, list]) -> dict[str, float]:
    """Each component alone (a fresh instance, the run's parameters, seed and world), stepped
    on the very inputs it was given in the loop, in order: the wall seconds of its ``step``
    calls. The same inputs give the same outputs, so each model does the loop's work without
    the loop around it."""
    world_json = world_to_json(plan.scenario)
    seconds = {}
    for name, steps in captured.items():
        host = ComponentHost(load_class(plan.scenario.components[name].class_spec), name)
        host.setup_samples(setup_request(plan, name, "standalone", world_json))
        model = host.component
        started = time.perf_counter()
        for t_ns, dt_ns, inputs in steps:
            model.step(t_ns, dt_ns, inputs)
        seconds[name] = time.perf_counter() - started
        host.terminate()
    return seconds


def run(
    execution: str, out: Path, pipeline: bool = True, capture: bool = False, batch_ticks: int = 1
) -> dict:
    plan = check(load_scenario(SCENARIO, [f"stop_time={SIM_SECONDS}"]))
    metrics = RunMetrics(plan.scenario)
    if execution == "in_process":
        orchestrator = InProcessOrchestrator(
            plan, out, observers=[metrics.observe], pipeline=pipeline
        )
    else:
        orchestrator = Orchestrator(plan, out, observers=[metrics.observe], batch_ticks=batch_ticks)
    started = time.perf_counter()
    try:
        orchestrator.start()
        captured = capture_inputs(orchestrator) if capture else {}
        ready = time.perf_counter()
        calls_before = dict(getattr(orchestrator, "call_seconds", {}))  # less the set-up calls
        cpu_before = {n: process_cpu_seconds(p.pid) for n, p in orchestrator.processes.items()}
        own_before = own_cpu_seconds()
        outcome, _, end_ns = orchestrator.run_loop(lambda t: metrics.verdict(orchestrator.latest))
        loop_s = time.perf_counter() - ready
        cpu = {
            n: process_cpu_seconds(p.pid) - cpu_before[n] for n, p in orchestrator.processes.items()
        }
        cpu["orchestrator" if execution == "bus" else "this process"] = (
            own_cpu_seconds() - own_before
        )
    finally:
        orchestrator.shutdown()
    return {
        "outcome": outcome,
        "sim_s": end_ns / 1e9,
        "startup_s": ready - started,
        "loop_s": loop_s,
        "cpu": cpu,
        "calls": {
            n: s - calls_before.get(n, 0.0)
            for n, s in getattr(orchestrator, "call_seconds", {}).items()
        },
        "models": getattr(orchestrator, "model_seconds", {}),
        "standalone": standalone_on_loop_inputs(plan, captured) if capture else {},
    }


def report(name: str, result: dict) -> float:
    factor = result["sim_s"] / result["loop_s"]
    print(
        f"{name}: {result['sim_s']:g} s simulated ({result['outcome']}) in {result['loop_s']:.2f} s"
        f" of loop wall time = {factor:.2f} x real time (start-up {result['startup_s']:.1f} s)"
    )
    total = sum(result["cpu"].values())
    shares = ", ".join(
        f"{n} {s:.2f} s ({100 * s / total:.0f} %)"
        for n, s in sorted(result["cpu"].items(), key=lambda item: -item[1])
    )
    print(f"  CPU seconds in the loop: {total:.2f} = {shares}")
    if result["calls"]:
        calls = ", ".join(
            f"{n} {s:.2f} s" for n, s in sorted(result["calls"].items(), key=lambda i: -i[1])
        )
        rest = result["loop_s"] - sum(result["calls"].values())
        print(f"  wall seconds inside component calls: {calls}; engine + recording {rest:.2f} s")
        print("  in-loop cost per simulated second: call (model + adapter) / model's own step:")
        for name, seconds in sorted(result["calls"].items(), key=lambda i: -i[1]):
            model = result["models"].get(name, 0.0)
            print(
                f"    {name:10s} {seconds / result['sim_s'] * 1e3:7.1f} ms / "
                f"{model / result['sim_s'] * 1e3:7.1f} ms  (x {seconds / max(model, 1e-9):.2f})"
            )
    if result["standalone"]:
        print(
            "  the same per simulated second, each component alone on the inputs it had in the "
            "loop (in-loop call / standalone step):"
        )
        for name, alone in sorted(result["standalone"].items(), key=lambda i: -i[1]):
            seconds = result["calls"][name]
            print(
                f"    {name:10s} {seconds / result['sim_s'] * 1e3:7.1f} ms / "
                f"{alone / result['sim_s'] * 1e3:7.1f} ms  (x {seconds / max(alone, 1e-9):.2f})"
            )
    return factor


def worst_in_loop_over_standalone(result: dict) -> float:
    """The largest in-loop call / standalone ratio of the components (see :func:`report`)."""
    return max(result["calls"][n] / max(s, 1e-9) for n, s in result["standalone"].items())


def main() -> None:
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        # in-process first: a bus run's processes and threads may still be winding down
        # after it, and would slow whatever runs next
        serial = run("in_process", out / "serial", pipeline=False, capture=True)
        local = run("in_process", out / "local")
        bus = run("bus", out / "bus")
        batched = run("bus", out / "batched", batch_ticks=BATCH_TICKS)
        recorded = [
            list(read_messages(out / name / "recording.mcap"))
            for name in ("bus", "batched", "local", "serial")
        ]
        same = all(r == recorded[0] for r in recorded[1:])
    print(f"machine: {os.cpu_count()} cores; scenario {SCENARIO.name}, default record settings")
    bus_factor = report("bus", bus)
    batched_factor = report(f"bus, batches of {BATCH_TICKS} ticks (--batch-ticks)", batched)
    local_factor = report("in-process (pipeline, the default)", local)
    serial_factor = report("in-process serial (--no-pipeline, the baseline)", serial)
    print(
        f"in-process / bus speed: {local_factor / bus_factor:.2f}; pipeline / serial: "
        f"{local_factor / serial_factor:.2f}; bus batched / tick by tick: "
        f"{batched_factor / bus_factor:.2f}; same messages in all four: {same}"
    )
    if not same:
        raise SystemExit("the runs recorded different messages")
    walking, _ = dynamics_benchmark.real_time_factor("walking")
    print(
        f"standalone (benchmarks/dynamics.py, walking-like pattern, physics only): dynamics "
        f"{1e3 / walking:.1f} ms per simulated second; walknet, vision and the renderer: "
        "benchmarks/walknet.py, vision.py, renderer.py (other inputs than the loop's)"
    )
    print(f"RESULT closed_loop_real_time_factor={bus_factor:.2f}")
    worst = worst_in_loop_over_standalone(serial)
    print(f"RESULT in_loop_over_standalone_worst={worst:.2f}")
    print(f"RESULT in_process_pipeline_over_serial={local_factor / serial_factor:.2f}")
    print(f"RESULT in_process_real_time_factor={local_factor:.2f}")
    print(f"RESULT bus_batched_over_tick_by_tick={batched_factor / bus_factor:.2f}")
    print(f"RESULT bus_batched_over_in_process={batched_factor / local_factor:.2f}")
    print(f"RESULT bus_over_in_process={bus_factor / local_factor:.2f}")


if __name__ == "__main__":
    main()
