"""Speed of the full closed loop (paper single-cylinder scenario), on the bus and in-process.

Runs ``scenarios/single_cylinder.yaml`` with its default record settings for ``SIM_SECONDS`` of
simulated time (before the robot reaches the cylinder), twice with every component its own
process over Zenoh (in batches of ``BATCH_TICKS`` ticks per query, as ``hector run`` steps the
bus, and tick by tick, ``--batch-ticks 1``), once with every component in this process
(``--in-process``, with the pipeline: the camera chain finished when walknet needs its
command) and once in-process serial (``--no-pipeline``, the baseline of the pipeline's gain).
The real-time factor is simulated time / wall time of the stepping loop (start-up and the
summary are left out and printed separately). Each process's CPU seconds during the loop,
by thread kind (Python, Zenoh's runtimes, llvmpipe, the recorder's writer thread), from
/proc. In-process: the wall seconds inside each component's calls (with the pipeline the
renderer's draw calls run on the driver's threads between its two halves, which are not
counted). Every run must record the same messages (checked by digest). The VM this runs on
changes speed by up to 2 x within minutes, so a ratio of two runs a minute apart says little:
the bus in batches and the in-process pipeline run ``PAIRS`` times in all, each pair back to
back (the first pair in the sequence above, then B A, A B, ...), and the RESULTs of those two
executions are medians (``bus_over_in_process`` the median of the pairs' own ratios).
In-process, each component's in-loop cost per simulated second is split into its model's own
``step`` and the adapter around it (outputs checked and made samples), and set against the
same model stepped without the loop on the same inputs, alone and interleaved with the others
(:func:`standalone_on_loop_inputs`).

    python benchmarks/closed_loop.py     # last lines, in this order: RESULT
        closed_loop_real_time_factor (the bus as hector run steps it), in_loop_over_standalone_worst,
        in_loop_over_interleaved_worst, in_process_pipeline_over_serial, in_process_real_time_factor,
        bus_batched_over_tick_by_tick, bus_tick_by_tick_over_in_process, bus_over_in_process
        (the tick-by-tick, serial and standalone figures from one run each, set against the
        first pair's runs)
"""

from __future__ import annotations

import hashlib
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from benchmarks import dynamics as dynamics_benchmark  # noqa: E402
from benchmarks.cpu import process_cpu_seconds, thread_cpu_seconds  # noqa: E402
from components.sdk.runner import ComponentHost, load_class  # noqa: E402
from orchestrator.engine.bus import DEFAULT_BATCH_TICKS, Orchestrator  # noqa: E402
from orchestrator.engine.history import setup_request, world_to_json  # noqa: E402
from orchestrator.engine.in_process import InProcessOrchestrator  # noqa: E402
from orchestrator.metrics import RunMetrics  # noqa: E402
from orchestrator.recording.mcap_file import read_messages  # noqa: E402
from orchestrator.scenario import load_scenario  # noqa: E402
from orchestrator.scenario.graph import check  # noqa: E402

SIM_SECONDS = 12.0
#: runs of the bus in batches and of the in-process pipeline, back to back in pairs
PAIRS = 3
BATCH_TICKS = DEFAULT_BATCH_TICKS  # the bus as `hector run` steps it: ticks per query
SCENARIO = ROOT / "scenarios" / "single_cylinder.yaml"
RUNS_WITHOUT_LOOP = ("alone", "alone_cpu", "interleaved", "interleaved_cpu")
ORDER = "(order)"  # captured inputs: the components in the order the loop stepped them


def own_cpu_seconds() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def capture_inputs(orchestrator: InProcessOrchestrator) -> dict[str, list]:
    """Keep every step's (t_ns, dt_ns, inputs) of each in-process component, as it is made,
    and the order in which the loop made them (``captured[ORDER]``: component names); count
    each call's CPU seconds on the calling thread in ``orchestrator.call_cpu_seconds``."""
    captured: dict[str, list] = {ORDER: []}
    for name, host in orchestrator.hosts.items():
        steps = captured[name] = []

        def submit(t_ns, dt_ns, inputs, _submit=host.submit_samples, _steps=steps, _name=name):
            _steps.append((t_ns, dt_ns, inputs))
            captured[ORDER].append(_name)
            return _submit(t_ns, dt_ns, inputs)

        host.submit_samples = submit  # step_samples goes through it too
    cpu = orchestrator.call_cpu_seconds = dict.fromkeys(orchestrator.hosts, 0.0)
    timed = orchestrator._timed

    def timed_on_cpu(name, function, arguments):
        started = time.thread_time()
        try:
            return timed(name, function, arguments)
        finally:
            cpu[name] += time.thread_time() - started

    orchestrator._timed = timed_on_cpu
    return captured


def standalone_on_loop_inputs(plan, captured: dict[str, list]) -> dict[str, dict[str, float]]:
    """Each component without the loop around it (a fresh instance, the run's parameters,
    seed and world), stepped on the very inputs it was given in the loop: the wall seconds of
    its ``step`` calls, ``alone`` (all of one component's steps, then the next one's) and
    ``interleaved`` (the four models' steps in the loop's order, nothing else in between).
    The same inputs give the same outputs, so each model does the loop's work; alone against
    interleaved is what the models cost each other by taking turns on the machine (caches),
    interleaved against the loop what the engine and the recorder around them add. With
    ``_cpu``: the process's CPU seconds in the same calls (all threads: OpenCV's ``remap``
    runs on every core when it can, llvmpipe rasterises on its own threads)."""
    world_json = world_to_json(plan.scenario)
    names = [name for name in captured if name != ORDER]

    def fresh_hosts() -> dict[str, ComponentHost]:
        hosts = {}
        for name in names:
            host = ComponentHost(load_class(plan.scenario.components[name].class_spec), name)
            host.setup_samples(setup_request(plan, name, "standalone", world_json))
            hosts[name] = host
        return hosts

    seconds = {kind: dict.fromkeys(names, 0.0) for kind in RUNS_WITHOUT_LOOP}
    for kind in ("alone", "interleaved"):
        hosts = fresh_hosts()
        if kind == "alone":
            order = [name for name in names for _ in captured[name]]
        else:
            order = captured[ORDER]
        steps = {name: iter(captured[name]) for name in names}
        for name in order:
            model, (t_ns, dt_ns, inputs) = hosts[name].component, next(steps[name])
            started, started_cpu = time.perf_counter(), time.process_time()
            model.step(t_ns, dt_ns, inputs)
            seconds[kind][name] += time.perf_counter() - started
            seconds[kind + "_cpu"][name] += time.process_time() - started_cpu
        for host in hosts.values():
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
        pids = {n: p.pid for n, p in orchestrator.processes.items()}
        pids["orchestrator" if execution == "bus" else "this process"] = os.getpid()
        threads_before = {n: thread_cpu_seconds(pid) for n, pid in pids.items()}
        outcome, _, end_ns = orchestrator.run_loop(lambda t: metrics.verdict(orchestrator.latest))
        loop_s = time.perf_counter() - ready
        cpu = {
            n: process_cpu_seconds(p.pid) - cpu_before[n] for n, p in orchestrator.processes.items()
        }
        cpu["orchestrator" if execution == "bus" else "this process"] = (
            own_cpu_seconds() - own_before
        )
        threads = {}
        for n, pid in pids.items():
            after, before = thread_cpu_seconds(pid), threads_before[n]
            threads[n] = {k: after[k] - before.get(k, 0.0) for k in after}
    finally:
        orchestrator.shutdown()
    return {
        "outcome": outcome,
        "sim_s": end_ns / 1e9,
        "startup_s": ready - started,
        "loop_s": loop_s,
        "cpu": cpu,
        "threads": threads,
        "call_cpu": dict(getattr(orchestrator, "call_cpu_seconds", {})),  # set up after start
        "calls": {
            n: s - calls_before.get(n, 0.0)
            for n, s in getattr(orchestrator, "call_seconds", {}).items()
        },
        "models": getattr(orchestrator, "model_seconds", {}),
        "standalone": standalone_on_loop_inputs(plan, captured) if capture else {},
    }


def report(name: str, result: dict) -> float:
    real_time = factor(result)
    print(
        f"{name}: {result['sim_s']:g} s simulated ({result['outcome']}) in {result['loop_s']:.2f} s"
        f" of loop wall time = {real_time:.2f} x real time (start-up {result['startup_s']:.1f} s)"
    )
    total = sum(result["cpu"].values())
    shares = ", ".join(
        f"{n} {s:.2f} s ({100 * s / total:.0f} %)"
        for n, s in sorted(result["cpu"].items(), key=lambda item: -item[1])
    )
    print(f"  CPU seconds in the loop: {total:.2f} = {shares}")
    print(
        "  by thread: "
        + "; ".join(
            f"{n} "
            + ", ".join(f"{k} {v:.2f}" for k, v in sorted(kinds.items(), key=lambda i: -i[1]))
            for n, kinds in result["threads"].items()
        )
    )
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
            "  the same per simulated second, each component without the loop around it, on "
            "the inputs it had in the loop\n  (in-loop call / alone / interleaved: the four "
            "models in the loop's order, nothing in between; wall and CPU):"
        )
        without = result["standalone"]
        for name in sorted(without["alone"], key=lambda n: -result["calls"][n]):
            ms = {
                kind: seconds[name] / result["sim_s"] * 1e3
                for kind, seconds in (
                    ("loop", result["calls"]),
                    ("loop_cpu", result["call_cpu"]),
                    *without.items(),
                )
            }
            print(
                f"    {name:10s} {ms['loop']:6.1f} ms (CPU {ms['loop_cpu']:5.1f}) / "
                f"{ms['alone']:5.1f} ms (CPU {ms['alone_cpu']:5.1f}) / {ms['interleaved']:5.1f} ms "
                f"(CPU {ms['interleaved_cpu']:5.1f})  loop / alone x {ms['loop'] / ms['alone']:.2f},"
                f" interleaved / alone x {ms['interleaved'] / ms['alone']:.2f}"
            )
        print(
            "    (CPU: in the loop the calling thread's, alone and interleaved the whole "
            "process's: OpenCV's remap and llvmpipe's rasteriser run on threads of their own)"
        )
    return real_time


def recording_digest(path: Path) -> str:
    """A digest of a recording's messages (topic, schema, log time, bytes), in log-time order."""
    digest = hashlib.sha256()
    for topic, schema, log_time, data in read_messages(path):
        digest.update(f"{topic}\0{schema}\0{log_time}\0{len(data)}\0".encode())
        digest.update(data)
    return digest.hexdigest()


def factor(result: dict) -> float:
    return result["sim_s"] / result["loop_s"]


def worst_in_loop_over(result: dict, baseline: str) -> float:
    """The largest in-loop call / standalone (``alone`` or ``interleaved``) ratio of the
    components (see :func:`report`)."""
    standalone = result["standalone"][baseline]
    return max(result["calls"][n] / max(s, 1e-9) for n, s in standalone.items())


def main() -> None:
    digests = {}
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)

        def run_and_digest(name: str, *args, **kwargs) -> dict:
            result = run(*args, out / name, **kwargs)
            digests[name] = recording_digest(out / name / "recording.mcap")
            shutil.rmtree(out / name)
            return result

        # in-process first: a bus run's processes and threads may still be winding down
        # after it, and would slow whatever runs next
        serial = run_and_digest("serial", "in_process", pipeline=False, capture=True)
        local = run_and_digest("local", "in_process")
        bus = run_and_digest("bus", "bus")  # tick by tick
        batched = run_and_digest("batched", "bus", batch_ticks=BATCH_TICKS)
        pairs = [(batched, local)]
        for k in range(1, PAIRS):  # B A, then A B, ...: the VM's drift falls on both
            order = ("bus", "in_process") if k % 2 else ("in_process", "bus")
            runs = {}
            for execution in order:
                options = {"batch_ticks": BATCH_TICKS} if execution == "bus" else {}
                runs[execution] = run_and_digest(f"{execution}_{k}", execution, **options)
            pairs.append((runs["bus"], runs["in_process"]))
    same = len(set(digests.values())) == 1
    print(f"machine: {os.cpu_count()} cores; scenario {SCENARIO.name}, default record settings")
    bus_factor = report("bus, tick by tick (--batch-ticks 1)", bus)
    report(f"bus, batches of {BATCH_TICKS} ticks (hector run's default)", batched)
    report("in-process (pipeline, the default)", local)
    serial_factor = report("in-process serial (--no-pipeline, the baseline)", serial)
    for k, (bus_run, local_run) in enumerate(pairs, 1):
        print(
            f"pair {k}: bus in batches {factor(bus_run):.2f} x real time, in-process pipeline "
            f"{factor(local_run):.2f} x; bus / in-process {factor(bus_run) / factor(local_run):.2f}"
        )
    batched_factor = statistics.median(factor(b) for b, _ in pairs)
    local_factor = statistics.median(factor(p) for _, p in pairs)
    bus_over_local = statistics.median(factor(b) / factor(p) for b, p in pairs)
    print(
        f"medians of the {len(pairs)} pairs: bus in batches {batched_factor:.2f}, in-process "
        f"{local_factor:.2f}, bus / in-process {bus_over_local:.2f}; pipeline / serial: "
        f"{factor(local) / serial_factor:.2f}; bus batched / tick by tick: "
        f"{factor(batched) / bus_factor:.2f} (first pair); same messages in all "
        f"{len(digests)} runs: {same}"
    )
    if not same:
        raise SystemExit("the runs recorded different messages")
    walking, _ = dynamics_benchmark.real_time_factor("walking")
    print(
        f"standalone (benchmarks/dynamics.py, walking-like pattern, physics only): dynamics "
        f"{1e3 / walking:.1f} ms per simulated second; walknet, vision and the renderer: "
        "benchmarks/walknet.py, vision.py, renderer.py (other inputs than the loop's)"
    )
    print(f"RESULT closed_loop_real_time_factor={batched_factor:.2f}")
    print(f"RESULT in_loop_over_standalone_worst={worst_in_loop_over(serial, 'alone'):.2f}")
    print(f"RESULT in_loop_over_interleaved_worst={worst_in_loop_over(serial, 'interleaved'):.2f}")
    print(f"RESULT in_process_pipeline_over_serial={factor(local) / serial_factor:.2f}")
    print(f"RESULT in_process_real_time_factor={local_factor:.2f}")
    print(f"RESULT bus_batched_over_tick_by_tick={factor(batched) / bus_factor:.2f}")
    print(f"RESULT bus_tick_by_tick_over_in_process={bus_factor / factor(local):.2f}")
    print(f"RESULT bus_over_in_process={bus_over_local:.2f}")


if __name__ == "__main__":
    main()
