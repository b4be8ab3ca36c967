"""``hector sweep``: a grid of overrides x trials on a Dask cluster; results.csv and figures.

Exit 0 when every run finished (goal, collision, time limit, a stop condition), 1 when any
ended in ``fault`` or ``error`` (its row is written all the same), 2 invalid input (before
anything runs), 130 Ctrl-C.
"""

from __future__ import annotations

import signal
import socket
import sys
from pathlib import Path

from components.sdk.problems import Problem, ProblemsError, writable_folder
from orchestrator.cli.common import add_scenario_arguments, load
from orchestrator.options import CLI, sweep_options

#: how long ``hector sweep --scheduler`` waits for the scheduler's port to accept [s]
SCHEDULER_PROBE_S = 5.0


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "sweep", help="run a grid of parameter values x trials; results.csv, heatmap, trajectories"
    )
    add_scenario_arguments(parser)
    parser.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=VALUES",
        help="swept override: vision.gain=1,5,10, vision.threshold=0:20:4 (stop included) or "
        "world.start.position='[0,0];[-1,0.5]' (;-separated YAML values)",
    )
    parser.add_argument("--trials", type=int, default=3, help="runs per grid point (seeds seed..)")
    parser.add_argument("--seed", default="0", help="seed of trial 0 (default 0)")
    _add_cluster_arguments(parser)
    _add_run_arguments(parser)
    parser.add_argument(
        "--out",
        required=True,
        help="output directory; the same command again resumes it (a sweep of other settings "
        "there is refused)",
    )
    parser.set_defaults(func=cmd_sweep)


def _add_cluster_arguments(parser) -> None:
    parser.add_argument(
        "--workers",
        type=int,
        help="worker processes of the local Dask cluster (default: the number of CPU cores)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on an existing Dask cluster: tcp://HOST:8786 (default: a local cluster)",
    )
    parser.add_argument(
        "--retry-failed",
        action="store_true",
        help="also rerun the stored runs that failed (error, fault); finished ones are kept",
    )


def _add_run_arguments(parser) -> None:
    parser.add_argument(
        "--run-timeout",
        type=float,
        metavar="SECONDS",
        help="wall-time limit of one run (an error row when exceeded; default: none)",
    )
    parser.add_argument(
        "--record-images",
        action="store_true",
        help="keep image outputs in the runs' recordings (large: ~10 MB per simulated second)",
    )
    parser.add_argument(
        "--bus",
        action="store_true",
        help="run each sweep run over the bus (default: in-process, the same recordings)",
    )


def cmd_sweep(args) -> int:
    from orchestrator.sweep import Axis, check_sweep, run_sweep, sweep_size_problem

    # Ctrl-C cancels the queued runs, also where the shell started us with SIGINT ignored
    # (a background job of a non-interactive shell), as `hector run` does
    signal.signal(signal.SIGINT, signal.default_int_handler)

    axes = [Axis.parse(text) for text in args.vary]
    size = sweep_size_problem(axes, args.trials)  # before anything is built (10^9 points)
    if size is not None:
        raise ProblemsError([size])
    scenario, _ = load(args)  # validate the scenario (with --set and --seed) before starting
    options = sweep_options(
        CLI,
        trials=args.trials,
        seed=scenario.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        timeout=args.run_timeout,
        record_images=args.record_images,
        bus=args.bus,
        retry_failed=args.retry_failed,
        check_scheduler=scheduler_problem,
    )
    try:
        check_sweep(Path(args.scenario), axes, args.set or [], options.seed, options.trials)
    except KeyboardInterrupt:
        print(
            "interrupted while checking the sweep: no run started, nothing written", file=sys.stderr
        )
        return 130
    writable_folder(args.out, "--out")  # a one-line problem, not a traceback mid-sweep
    try:
        rows = run_sweep(
            Path(args.scenario),
            axes,
            Path(args.out),
            overrides=args.set or [],
            progress=True,
            check=False,  # done above, before --out was created
            **options.sweep_arguments(),
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: queued runs cancelled, finished rows in {args.out}/results.csv "
            "(rerun the same command to resume)",
            file=sys.stderr,
        )
        return 130
    return _report(rows, len(axes), args.out)


def _report(rows: list[dict], n_axes: int, out: str) -> int:
    """The outcomes' counts and what was written; 1 if any run failed."""
    from orchestrator.sweep import FAILED

    outcomes: dict[str, int] = {}
    for row in rows:
        outcomes[row["outcome"]] = outcomes.get(row["outcome"], 0) + 1
    print(f"{len(rows)} runs: " + ", ".join(f"{n} {o}" for o, n in sorted(outcomes.items())))
    print(f"wrote {out}/results.csv" + (", heatmap.png" if n_axes == 2 else ""))
    failed = sum(n for o, n in outcomes.items() if o in FAILED)
    if failed:
        print(
            f"error: {failed} of {len(rows)} runs failed (error, fault): see the error column "
            f"of {out}/results.csv; --retry-failed runs them again",
            file=sys.stderr,
        )
        return 1
    return 0


def scheduler_problem(address: str) -> Problem | None:
    """``--scheduler``'s problem: empty, not a Dask address, or a port that accepts no
    connection within :data:`SCHEDULER_PROBE_S`; None if it looks usable."""
    if not address.strip():
        return Problem("--scheduler", "is empty", "e.g. --scheduler tcp://host:8786")
    from distributed.comm.addressing import parse_address, parse_host_port

    fix = "give the scheduler's address, e.g. tcp://host:8786 (dask scheduler prints it)"
    try:
        protocol, location = parse_address(address, strict=True)
        if protocol not in ("tcp", "tls", "ws", "wss"):
            return None  # e.g. inproc:// or ucx://: left to Dask
        host, port = parse_host_port(location)
    except ValueError as error:
        return Problem("--scheduler", f"{address!r} is not a Dask address ({error})", fix)
    try:
        socket.create_connection((host, int(port)), timeout=SCHEDULER_PROBE_S).close()
    except OSError as error:
        reason = error.strerror or type(error).__name__
        return Problem(
            "--scheduler",
            f"{address}: nothing accepts a connection there ({reason})",
            "start the scheduler first (dask scheduler), or check the address",
        )
    return None
