"""``hector run``: one scenario, on the bus or in-process; its recording, summary and plot.

The flags are translated into :func:`orchestrator.options.run_options`, which holds every rule
about which go together; what is here is the command line's own: the endpoints' checks, the
run's folder, the lines that say what to start elsewhere, the progress bar and the live view.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

from components.sdk.problems import Problem, ProblemsError
from orchestrator.cli.common import add_scenario_arguments, load
from orchestrator.cli.endpoints import (
    CONNECT_PROBE_S,
    add_zenoh_config_argument,
    check_endpoints,
    check_listen,
    check_zenoh_config,
    unreachable,
)
from orchestrator.options import CLI, RunOptions, run_options


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "run", help="run a scenario: writes recording.mcap, summary.json, trajectory.png"
    )
    add_scenario_arguments(parser, True)
    _add_folder_arguments(parser)
    _add_bus_arguments(parser)
    _add_stepping_arguments(parser)
    _add_component_arguments(parser)
    _add_view_arguments(parser)
    parser.set_defaults(func=cmd_run)


def _add_folder_arguments(parser) -> None:
    parser.add_argument(
        "--out",
        help="output directory (default: a new numbered folder runs/<scenario>/NNN, printed); "
        "one that holds another run is refused unless --force",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="with --out: clear the previous run's files there first (recording.mcap, "
        "summary.json, trajectory.csv, trajectory.png, logs; nothing else)",
    )


def _add_bus_arguments(parser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        help="zenoh endpoint to listen on (default: a free 127.0.0.1 port)",
    )
    parser.add_argument(
        "--connect", action="append", help="zenoh endpoint to connect to (another host / a router)"
    )
    add_zenoh_config_argument(parser)


def _add_stepping_arguments(parser) -> None:
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="run every component in this process with direct calls (no bus; same recording)",
    )
    parser.add_argument(
        "--parallel",
        action="store_true",
        help="with --in-process: step a wave's components at once, each on its own thread "
        "(same recording; slower where the models hold the GIL, as on a CPU-only machine)",
    )
    parser.add_argument(
        "--no-pipeline",
        dest="pipeline",
        action="store_false",
        help="with --in-process: step every component at its place in the schedule instead of "
        "finishing the steps whose outputs are needed later (the camera chain) when they are "
        "needed (same recording; for stepping through the schedule in a debugger)",
    )
    parser.add_argument(
        "--batch-ticks",
        type=int,
        metavar="N",
        help="on the bus: send each component N ticks of steps per query; the components take "
        "each other's outputs from the bus and run up to 2 N ticks ahead of the orchestrator "
        "(same recording, 1.3-1.4 x faster than tick by tick on 2 cores; a component that dies "
        "abruptly may take its last replies with it, so the recording can end up to 2 N "
        "ticks before its crash); 1 to 16; default 8, and 1 (tick by tick) with --realtime, "
        "--external or --remote",
    )
    parser.add_argument(
        "--realtime", action="store_true", help="pace simulated time to the wall clock"
    )
    parser.add_argument("--speed", type=float, help="with --realtime: simulated s per wall s (1)")


def _add_component_arguments(parser) -> None:
    parser.add_argument(
        "--external",
        action="append",
        metavar="NAME",
        help="do not start this component: a free-running block (robot I/O) reads its inputs "
        "from, and publishes its outputs on, the run's output keys (needs --realtime)",
    )
    parser.add_argument(
        "--remote",
        action="append",
        metavar="NAME",
        help="do not start this component: it is served elsewhere (hector component NAME "
        "--run-id RUN_ID, e.g. on another host, with the same HECTOR_RUN_KEY) and stepped in "
        "lockstep like the others",
    )
    parser.add_argument("--run-id", help="the run's key prefix hector/<run-id>/ (default: random)")


def _add_view_arguments(parser) -> None:
    parser.add_argument(
        "--live", action="store_true", help="serve the run on a Foxglove WebSocket while it runs"
    )
    parser.add_argument("--live-port", type=int, default=8765, help="live view port (8765)")
    parser.add_argument("--live-host", default="127.0.0.1", help="live view address (127.0.0.1)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def cmd_run(args) -> int:
    _stop_on_signals()
    scenario, plan = load(args)
    execution = "in_process" if args.in_process else scenario.execution
    _check_bus_flags(args, execution)
    options = run_options(
        CLI,
        execution,
        plan.descriptions,
        out=args.out,
        force=args.force,
        realtime=args.realtime,
        speed=args.speed,
        external=args.external or (),
        remote=args.remote or (),
        parallel=args.parallel,
        pipeline=args.pipeline,
        batch_ticks=args.batch_ticks,
        listen=args.listen or (),
        connect=args.connect or (),
        zenoh_config=args.zenoh_config,
        run_id=args.run_id,
    )
    out = _run_folder(options, scenario.name)  # after every check: nothing made before
    _announce(options, plan)
    summary = _execute(args, plan, options, out)
    print(
        f"{summary['outcome']}: {summary['reason']} at t = {summary['simulated_time_s']:.2f} s "
        f"(wall {summary['wall_time_s']:.1f} s, path {summary['path_length_m']:.2f} m)"
    )
    print(f"wrote {out}/recording.mcap, summary.json, trajectory.csv, trajectory.png")
    return 0


def _stop_at_the_next_tick(signum, frame):
    from orchestrator.engine.lockstep import request_stop

    if request_stop():  # the second Ctrl-C: at once
        raise KeyboardInterrupt


def _stop_on_signals() -> None:
    """Ctrl-C / SIGTERM end the run at the next tick boundary (a second one at once)."""
    from components.sdk.runner import PARENT_PID_ENV, die_with_parent

    signal.signal(signal.SIGINT, _stop_at_the_next_tick)
    signal.signal(signal.SIGTERM, _stop_at_the_next_tick)
    if PARENT_PID_ENV in os.environ:  # started by a sweep task: end with the worker, at once
        die_with_parent(signal.SIGKILL)  # (a bus run's components then end with this process)
        # a terminal's Ctrl-C reaches the whole process group: the sweep answers it (it stops
        # its workers, and their runs with them); a run that finishes meanwhile is kept
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def _check_bus_flags(args, execution: str) -> None:
    """The endpoints and config file as written; on the bus, whether they can be used now (a
    ``--connect`` nobody answers on is a warning: the run may not need it)."""
    check_endpoints(args.listen, args.connect)
    check_zenoh_config(args.zenoh_config)
    if execution != "bus":
        return
    check_listen(args.listen, args.zenoh_config)
    for endpoint in unreachable(args.connect, args.zenoh_config):
        print(
            f"warning: --connect {endpoint}: no Zenoh peer answered within "
            f"{CONNECT_PROBE_S:g} s; the run goes on without it (start what should listen "
            "there, or drop the flag)",
            file=sys.stderr,
            flush=True,
        )


def _run_folder(options: RunOptions, scenario_name: str) -> Path:
    """The run's folder: ``--out`` (refused if it holds another run's files, unless ``--force``
    clears them), else a new numbered folder ``runs/<scenario>/NNN`` (printed)."""
    from orchestrator.runs import claim_run_folder, new_run_folder

    if options.out is not None:
        return claim_run_folder(options.out, options.force)
    parent = Path("runs") / scenario_name
    try:
        out = new_run_folder(parent)
    except OSError as error:
        raise ProblemsError(
            [
                Problem(
                    "--out",
                    f"cannot create a run folder under {parent}: {error.strerror or error}",
                    "give --out DIR",
                )
            ]
        ) from None
    print(f"run folder: {out}", flush=True)
    return out


def _announce(options: RunOptions, plan) -> None:
    """What the components not started here read and publish, or how to start them."""
    run_id = options.run_id
    if options.external:
        from components.sdk.bus import output_key

        for name in options.external:
            sources = sorted(
                {
                    output_key(run_id, c.source.component, c.source.variable)
                    for c in plan.inputs_by_consumer[name]
                }
            )
            outputs = [output_key(run_id, name, o) for o in plan.descriptions[name].outputs]
            print(
                f"{name} is external: it reads {', '.join(sources) or 'nothing'} and publishes "
                f"{', '.join(outputs)}",
                flush=True,
            )
    for name in options.remote:
        print(
            f"{name} is remote: start it with hector component {name} --run-id {run_id} "
            f"--instance {name} --connect <this run's --listen endpoint>",
            flush=True,
        )


def _execute(args, plan, options: RunOptions, out: Path) -> dict:
    """Run the plan into ``out`` with a progress bar (on a terminal) and the live view (with
    ``--live``); its summary."""
    from orchestrator.progress import run_bar
    from orchestrator.runs import run_scenario

    bar, progress = run_bar(plan.scenario.stop_time_ns, args.quiet, sys.stdout)

    def report_fault(fault) -> None:  # at once, before the clean-up, summary and plot
        if bar is not None:
            bar.close()
        print(f"error: {fault}", file=sys.stderr, flush=True)
        fault.reported = True

    live = _start_live(args, plan) if args.live else None
    try:
        summary = run_scenario(
            plan,
            out,
            progress=progress,
            on_fault=report_fault,
            live=live,
            **options.engine_arguments(),
        )
        if bar is not None:
            bar.n = summary["simulated_time_s"]  # where the run ended (goal, collision, limit)
            bar.refresh()
    finally:
        if bar is not None:
            bar.close()
        if live is not None:
            live.close()
    return summary


def _start_live(args, plan):
    """The live view (``--live``), serving; a port it cannot have is one line."""
    from orchestrator.recording.live import LiveView

    live = LiveView(plan.descriptions, host=args.live_host, port=args.live_port)
    try:
        live.start()
    except RuntimeError as error:
        raise ProblemsError([Problem("--live-port", str(error), "pick a free port")]) from None
    print(f"live view: {live.url} ({live.PROTOCOL_NOTE})", flush=True)
    return live
