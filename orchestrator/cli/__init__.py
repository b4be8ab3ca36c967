"""The ``hector`` command line: validate, graph and run scenarios; serve a component; export an FMU.

Exit codes: 0 run finished (whatever its outcome: goal, collision, time limit), 1 a component
fault, 2 invalid input (scenario problems are printed one per line), 130 interrupted. A sweep:
0 every run finished, 1 any run ended in ``fault`` or ``error`` (all rows written), 2, 130.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from components.sdk.problems import SEED_MAX, Problem, ProblemsError, writable_folder


def _load(args) -> tuple:
    from orchestrator.graph import check
    from orchestrator.scenario import load_scenario

    scenario = load_scenario(
        args.scenario, getattr(args, "set", None) or [], getattr(args, "seed", None)
    )
    return scenario, check(scenario)


def cmd_validate(args) -> int:
    scenario, plan = _load(args)
    print(
        f"{scenario.file}: ok ({len(plan.descriptions)} components, "
        f"{len(scenario.connections)} connections, stop_time {scenario.stop_time_ns / 1e9:g} s)"
    )
    return 0


def cmd_schema(args) -> int:
    from orchestrator.schema import schema_text

    text = schema_text()
    if args.out is None:
        sys.stdout.write(text)
        return 0
    try:
        Path(args.out).write_text(text, encoding="utf-8")
    except OSError as error:
        raise ProblemsError(
            [
                Problem(
                    "--out",
                    f"cannot write {args.out}: {error.strerror or error}",
                    "name a writable file",
                )
            ]
        ) from None
    print(f"wrote {args.out}")
    return 0


def cmd_graph(args) -> int:
    from orchestrator.graph import describe_graph

    _, plan = _load(args)
    print(describe_graph(plan))
    return 0


def _check_out(out: str) -> None:
    """``--out`` must be (or become) a writable directory: a one-line problem, not a traceback
    after the run has started."""
    writable_folder(out, "--out")


def _run_out(args, scenario) -> Path:
    """The run's folder: ``--out`` (refused if it holds another run's files, unless ``--force``
    clears them), else a new numbered folder ``runs/<scenario>/NNN`` (printed)."""
    from orchestrator.runs import claim_run_folder, new_run_folder

    if args.out is None:
        if args.force:
            raise ProblemsError(
                [Problem("--force", "clears the folder given by --out", "add --out DIR")]
            )
        parent = Path("runs") / scenario.name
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
    return claim_run_folder(Path(args.out), args.force)


def _check_endpoints(listen: list[str] | None, connect: list[str] | None) -> None:
    """Zenoh endpoints (``--listen``, ``--connect``) must be ``<protocol>/<address>``."""
    import zenoh

    from components.sdk.bus import session_config

    problems = []
    for option, endpoints in (("--listen", listen), ("--connect", connect)):
        for endpoint in endpoints or []:
            try:
                session_config(**{option[2:]: [endpoint]})
            except zenoh.ZError:
                problems.append(
                    Problem(
                        option,
                        f"{endpoint!r} is not a zenoh endpoint",
                        "write <protocol>/<address>, e.g. tcp/0.0.0.0:7447",
                    )
                )
    if problems:
        raise ProblemsError(problems)


def _check_listen(listen: list[str] | None, zenoh_config: str | None) -> None:
    """Every ``--listen`` endpoint must be one Zenoh can listen on now (a busy port, an unknown
    protocol or an address this machine does not have is one line, exit 2)."""
    from components.sdk.bus import EndpointError, probe_listen

    try:
        probe_listen(list(listen or []), zenoh_config)
    except EndpointError as error:
        raise ProblemsError([Problem(error.flag, str(error), error.fix)]) from None


#: how long a ``--connect`` endpoint may take to answer before it counts as unreachable [s]
CONNECT_PROBE_S = 3.0


def _unreachable(connect: list[str] | None, zenoh_config: str | None) -> list[str]:
    from components.sdk.bus import unreachable

    return unreachable(list(connect or []), CONNECT_PROBE_S, zenoh_config) if connect else []


def _check_zenoh_config(path: str | None) -> None:
    """A ``--zenoh-config`` file must exist and parse as a Zenoh config (one line if not)."""
    if path is None:
        return
    from components.sdk.bus import ZenohConfigError, read_zenoh_config

    if not Path(path).is_file():
        raise ProblemsError([Problem("--zenoh-config", f"no file {path}", "give a JSON5 file")])
    try:
        read_zenoh_config(path)
    except ZenohConfigError as error:
        raise ProblemsError(
            [Problem("--zenoh-config", str(error), "see the Zenoh config reference")]
        ) from None


def _stop_at_the_next_tick(signum, frame):
    from orchestrator.lockstep import request_stop

    if request_stop():  # the second Ctrl-C: at once
        raise KeyboardInterrupt


#: the fastest pacing ``--speed`` takes [simulated s per wall s]; faster is an unpaced run
MAX_SPEED = 1e6


def cmd_run(args) -> int:
    from components.sdk.runner import PARENT_PID_ENV, die_with_parent
    from orchestrator.runs import run_scenario

    # Ctrl-C / SIGTERM end the run at the next tick boundary (a second one at once)
    signal.signal(signal.SIGINT, _stop_at_the_next_tick)
    signal.signal(signal.SIGTERM, _stop_at_the_next_tick)
    if PARENT_PID_ENV in os.environ:  # started by a sweep task: end with the worker, at once
        die_with_parent(signal.SIGKILL)  # (a bus run's components then end with this process)
        # a terminal's Ctrl-C reaches the whole process group: the sweep answers it (it stops
        # its workers, and their runs with them); a run that finishes meanwhile is kept
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    scenario, plan = _load(args)
    _check_endpoints(args.listen, args.connect)
    _check_zenoh_config(args.zenoh_config)
    execution = "in_process" if args.in_process else scenario.execution
    if execution == "bus":
        _check_listen(args.listen, args.zenoh_config)
        for endpoint in _unreachable(args.connect, args.zenoh_config):
            print(
                f"warning: --connect {endpoint}: no Zenoh peer answered within "
                f"{CONNECT_PROBE_S:g} s; the run goes on without it (start what should listen "
                "there, or drop the flag)",
                file=sys.stderr,
                flush=True,
            )
    problems = []
    speed = None
    if args.speed is not None and not args.realtime:
        problems.append(
            Problem(
                "--speed", "only paces a --realtime run", f"add --realtime --speed {args.speed:g}"
            )
        )
    elif args.realtime:
        speed = 1.0 if args.speed is None else args.speed
        if not (speed > 0 and speed < MAX_SPEED):
            problems.append(
                Problem(
                    "--speed",
                    f"must be a factor above 0 and below {MAX_SPEED:g} simulated s per wall s, "
                    f"got {args.speed:g}",
                    "e.g. --speed 0.5 (half real time); leave out --realtime to run unpaced",
                )
            )
    external = list(args.external or [])
    remote = list(args.remote or [])
    for flag, names in (("--external", external), ("--remote", remote)):
        for name in names:
            if name not in plan.descriptions:
                problems.append(
                    Problem(
                        flag,
                        f"no component {name!r}",
                        f"use one of {', '.join(plan.descriptions)}",
                    )
                )
        if names and execution == "in_process":
            problems.append(Problem(flag, "needs the bus", "drop --in-process"))
    if execution == "bus" and os.environ.get("HECTOR_RUN_KEY"):
        from components.sdk.auth import RunKey, RunKeyError

        try:
            RunKey.from_environment()
        except RunKeyError as error:
            problems.append(
                Problem("HECTOR_RUN_KEY", str(error), "unset it, or give 64 hex digits")
            )
    for name in remote:
        if name in external:
            problems.append(Problem("--remote", f"{name!r} is also --external", "give one of them"))
    if remote and not os.environ.get("HECTOR_RUN_KEY"):
        problems.append(
            Problem(
                "--remote",
                "a component served elsewhere needs the run's key",
                "export the same HECTOR_RUN_KEY (64 hex digits) here and where it runs",
            )
        )
    if external and speed is None:
        problems.append(
            Problem("--external", "an outside block runs on the wall clock", "add --realtime")
        )
    for flag, given in (("--parallel", args.parallel), ("--no-pipeline", not args.pipeline)):
        if given and execution != "in_process":
            problems.append(Problem(flag, "only means something in-process", "add --in-process"))
    if args.batch_ticks is not None:
        from orchestrator.engine import MAX_BATCH_TICKS

        if not 1 <= args.batch_ticks <= MAX_BATCH_TICKS:
            problems.append(
                Problem("--batch-ticks", f"must be 1 to {MAX_BATCH_TICKS}", "give e.g. 8")
            )
        elif args.batch_ticks == 1:  # tick by tick: goes with everything
            pass
        elif execution == "in_process":
            problems.append(
                Problem(
                    "--batch-ticks", "only means something on the bus", "leave out --in-process"
                )
            )
        else:
            from orchestrator.engine import batches_refused

            refused = batches_refused(speed, external, remote)
            if refused:
                problems.append(Problem("--batch-ticks", *refused))
    if problems:
        raise ProblemsError(problems)
    if execution == "bus":
        from orchestrator.engine import default_batch_ticks

        batch_ticks_default = default_batch_ticks(speed, external, remote)
    else:
        batch_ticks_default = 1
    out = _run_out(args, scenario)  # after every check of the command line: nothing made before
    run_id = args.run_id
    if external or remote:
        import uuid

        from components.sdk import bus

        run_id = run_id or uuid.uuid4().hex[:12]
    for name in external:
        sources = sorted(
            {
                bus.output_key(run_id, c.source.component, c.source.variable)
                for c in plan.inputs_by_consumer[name]
            }
        )
        outputs = [bus.output_key(run_id, name, o) for o in plan.descriptions[name].outputs]
        print(
            f"{name} is external: it reads {', '.join(sources) or 'nothing'} and publishes "
            f"{', '.join(outputs)}",
            flush=True,
        )
    for name in remote:
        print(
            f"{name} is remote: start it with hector component {name} --run-id {run_id} "
            f"--instance {name} --connect <this run's --listen endpoint>",
            flush=True,
        )
    if execution == "in_process" and (args.listen or args.connect or args.zenoh_config):
        raise ProblemsError(
            [
                Problem(
                    "--listen/--connect/--zenoh-config",
                    "an in-process run has no bus",
                    "drop them, or run on the bus (no --in-process, execution: bus)",
                )
            ]
        )
    progress = None
    bar = None
    if sys.stdout.isatty() and not args.quiet:
        from tqdm import tqdm

        total = scenario.stop_time_ns / 1e9
        bar = tqdm(
            total=total,
            unit="sim s",
            bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} sim s [{elapsed}]",
        )

        def progress(t_ns: int, stop_ns: int) -> None:
            bar.n = t_ns / 1e9
            bar.refresh()

    def report_fault(fault) -> None:  # at once, before the clean-up, summary and plot
        if bar is not None:
            bar.close()
        print(f"error: {fault}", file=sys.stderr, flush=True)
        fault.reported = True

    live = None
    if args.live:
        from orchestrator.live import LiveView

        live = LiveView(plan.descriptions, host=args.live_host, port=args.live_port)
        try:
            live.start()
        except RuntimeError as error:
            raise ProblemsError([Problem("--live-port", str(error), "pick a free port")]) from None
        print(f"live view: {live.url} ({live.PROTOCOL_NOTE})", flush=True)
    try:
        summary = run_scenario(
            plan,
            out,
            listen=args.listen,
            connect=args.connect,
            zenoh_config=args.zenoh_config,
            progress=progress,
            execution=execution,
            on_fault=report_fault,
            realtime_speed=speed,
            external=external,
            remote=remote,
            run_id=run_id,
            live=live,
            parallel=args.parallel,
            pipeline=args.pipeline,
            batch_ticks=args.batch_ticks or batch_ticks_default,
        )
        if bar is not None:
            bar.n = summary["simulated_time_s"]  # where the run ended (goal, collision, limit)
            bar.refresh()
    finally:
        if bar is not None:
            bar.close()
        if live is not None:
            live.close()
    print(
        f"{summary['outcome']}: {summary['reason']} at t = {summary['simulated_time_s']:.2f} s "
        f"(wall {summary['wall_time_s']:.1f} s, path {summary['path_length_m']:.2f} m)"
    )
    print(f"wrote {out}/recording.mcap, summary.json, trajectory.csv, trajectory.png")
    return 0


#: how long ``hector sweep --scheduler`` waits for the scheduler's port to accept [s]
SCHEDULER_PROBE_S = 5.0


def _scheduler_problem(address: str) -> Problem | None:
    """A Dask scheduler address that cannot be parsed, or whose port accepts no connection
    within :data:`SCHEDULER_PROBE_S`, as one problem; None if it looks usable."""
    import socket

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


def cmd_sweep(args) -> int:
    """Exit 0 when every run finished (goal, collision, time limit, a stop condition), 1 when
    any ended in ``fault`` or ``error`` (its row is written all the same), 2 invalid input
    (before anything runs), 130 Ctrl-C."""
    from orchestrator.sweep import FAILED, Axis, check_sweep, run_sweep, sweep_size_problem

    # Ctrl-C cancels the queued runs, also where the shell started us with SIGINT ignored
    # (a background job of a non-interactive shell), as `hector run` does
    signal.signal(signal.SIGINT, signal.default_int_handler)

    axes = [Axis.parse(text) for text in args.vary]
    size = sweep_size_problem(axes, args.trials)  # before anything is built (10^9 points)
    if size is not None:
        raise ProblemsError([size])
    scenario, _ = _load(args)  # validate the scenario (with --set and --seed) before starting
    problems = []
    if args.trials < 1:
        problems.append(Problem("--trials", f"must be >= 1, got {args.trials}", "e.g. --trials 3"))
    elif scenario.seed + args.trials - 1 > SEED_MAX:
        problems.append(
            Problem(
                "--seed",
                f"trial seeds {scenario.seed} .. {scenario.seed} + {args.trials - 1} go past "
                "2**63 - 1",
                "use a smaller --seed",
            )
        )
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        problems.append(Problem("--workers", f"must be >= 1, got {args.workers}", "e.g. 2"))
    if args.scheduler is not None and args.workers is not None:
        problems.append(
            Problem("--workers", "the cluster of --scheduler has its own workers", "drop --workers")
        )
    if args.scheduler is not None and not args.scheduler.strip():
        problems.append(Problem("--scheduler", "is empty", "e.g. --scheduler tcp://host:8786"))
    elif args.scheduler is not None:
        problem = _scheduler_problem(args.scheduler)
        if problem is not None:
            problems.append(problem)
    if args.run_timeout is not None and not args.run_timeout > 0:
        problems.append(
            Problem("--run-timeout", f"must be > 0, got {args.run_timeout}", "e.g. 600")
        )
    if problems:
        raise ProblemsError(problems)
    try:
        check_sweep(Path(args.scenario), axes, args.set or [], scenario.seed, args.trials)
    except KeyboardInterrupt:
        print(
            "interrupted while checking the sweep: no run started, nothing written", file=sys.stderr
        )
        return 130
    _check_out(args.out)
    try:
        rows = run_sweep(
            Path(args.scenario),
            axes,
            Path(args.out),
            trials=args.trials,
            seed=scenario.seed,
            workers=workers,
            overrides=args.set or [],
            record_images=args.record_images,
            bus=args.bus,
            scheduler=args.scheduler,
            progress=True,
            retry_failed=args.retry_failed,
            timeout=args.run_timeout,
            check=False,  # done above, before --out was created
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: queued runs cancelled, finished rows in {args.out}/results.csv "
            "(rerun the same command to resume)",
            file=sys.stderr,
        )
        return 130
    outcomes = {}
    for row in rows:
        outcomes[row["outcome"]] = outcomes.get(row["outcome"], 0) + 1
    print(f"{len(rows)} runs: " + ", ".join(f"{n} {o}" for o, n in sorted(outcomes.items())))
    print(f"wrote {args.out}/results.csv" + (", heatmap.png" if len(axes) == 2 else ""))
    failed = sum(n for o, n in outcomes.items() if o in FAILED)
    if failed:
        print(
            f"error: {failed} of {len(rows)} runs failed (error, fault): see the error column "
            f"of {args.out}/results.csv; --retry-failed runs them again",
            file=sys.stderr,
        )
        return 1
    return 0


def cmd_replay(args) -> int:
    from orchestrator.replay import replay

    report = replay(args.recording, args.component, Path(args.out), args.set or [])
    for line in report.lines():
        print(line)
    verdict = "identical" if report.identical else "DIFFERENT"
    print(
        f"{verdict}: {report.steps} steps of {report.component} replayed from {args.recording}; "
        f"wrote {report.recording}"
    )
    return 0 if report.identical else 1


def cmd_component(args) -> int:
    from components.sdk.runner import load_class, serve
    from orchestrator.scenario import BUILTIN_COMPONENTS

    spec = BUILTIN_COMPONENTS.get(args.name, args.name)
    _check_endpoints(args.listen, args.connect)
    _check_zenoh_config(args.zenoh_config)
    _check_listen(args.listen, args.zenoh_config)
    if args.free_running:
        return _free_running(args, load_class(spec))
    if not args.run_id:
        raise ProblemsError(
            [Problem("--run-id", "is required", "give the run id, or use --free-running")]
        )
    return serve(
        load_class(spec),
        args.run_id,
        args.instance or args.name,
        args.connect,
        args.listen or ["tcp/127.0.0.1:0"],
        args.zenoh_config,
    )


def _free_running(args, component_class) -> int:
    import math

    import yaml

    from components.sdk.free_running import (
        CODECS,
        FreeRunner,
        RosGraph,
        parse_goal,
        serve_free_running,
    )
    from components.sdk.ros2 import Node, check_namespace, check_node_name

    problems = []
    inputs = dict(_pairs(args.input, "--input", problems))
    outputs = dict(_pairs(args.output, "--output", problems))
    ros = args.encoding == "ros2"
    what, other = ("topic", "key") if ros else ("key", "topic")
    for port, name, table in (
        ("camera", "image", inputs),
        ("pose", "body_pose", inputs),
        ("command", "command", outputs),
    ):
        if getattr(args, f"{port}_{other}"):
            problems.append(
                Problem(
                    f"--{port}-{other}",
                    f"is for --encoding {'protobuf' if ros else 'ros2'}",
                    f"use --{port}-{what} with --encoding {args.encoding}",
                )
            )
        value = getattr(args, f"{port}_{what}")
        if value:
            table[name] = value
    trigger = args.trigger or ("image" if "image" in inputs else next(iter(inputs), None))
    if trigger is None or trigger not in inputs:
        problems.append(
            Problem(
                f"--camera-{what}/--input",
                f"no trigger input {what}",
                "e.g. --camera-topic /camera/image_raw" if ros else "e.g. --camera-key robot/cam",
            )
        )
    if not outputs:
        problems.append(
            Problem(
                f"--command-{what}/--output",
                f"no output {what}",
                "e.g. --command-topic /cmd_vel" if ros else "e.g. --command-key robot/cmd",
            )
        )
    node = None
    if ros:
        domain = args.ros_domain_id
        if domain is None:
            text = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
            domain = int(text) if text.isdigit() else -1
        if not 0 <= domain <= 232:
            problems.append(
                Problem("--ros-domain-id", f"{domain} is not a ROS 2 domain id", "0..232")
            )
        node = Node(domain, args.ros_node_name, args.ros_namespace)
        for flag, check in (
            ("--ros-node-name", lambda: check_node_name(args.ros_node_name)),
            ("--ros-namespace", lambda: check_namespace(args.ros_namespace)),
        ):
            try:
                check()
            except ValueError as error:
                problems.append(Problem(flag, str(error)))
        for name, topic in {**inputs, **outputs}.items():
            try:
                node.topic(topic)
            except ValueError as error:
                if not any(p.field in ("--ros-node-name", "--ros-namespace") for p in problems):
                    problems.append(Problem(f"{name} topic", str(error), TOPIC_FIX))
    parameters = {}
    for key, value in _pairs(args.param, "--param", problems):
        parameters[key] = yaml.safe_load(value)
    period_ns = session_ns = None
    for flag, seconds in (("--period", args.period), ("--session-reset", args.session_reset)):
        if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
            problems.append(Problem(flag, f"must be a number of seconds > 0, got {seconds}"))
    if not problems:
        period_ns = None if args.period is None else round(args.period * 1e9)
        session_ns = round(args.session_reset * 1e9)
    if not (math.isfinite(args.status_every) and args.status_every > 0):
        problems.append(Problem("--status-every", f"must be > 0 s, got {args.status_every}"))
    takes_bit_depth = "bit_depth" in component_class.describe({}).parameters
    if args.bit_depth is not None and not takes_bit_depth:
        problems.append(Problem("--bit-depth", f"{args.name} has no bit_depth parameter"))
    elif args.bit_depth is not None and "bit_depth" in parameters:
        problems.append(Problem("--bit-depth", "also given as --param bit_depth", "give one"))
    elif takes_bit_depth and "bit_depth" not in parameters:  # ROS 2's mono16: full range
        parameters["bit_depth"] = (16 if ros else 10) if args.bit_depth is None else args.bit_depth
    try:
        world = parse_goal(args.goal)
    except ValueError as error:
        problems.append(Problem("--goal", str(error)))
        world = None
    if problems:
        raise ProblemsError(problems)
    missing = _unreachable(args.connect, args.zenoh_config)  # once the flags are right
    if missing:
        raise ProblemsError(
            [
                Problem(
                    "--connect",
                    f"{endpoint}: no Zenoh peer answered within {CONNECT_PROBE_S:g} s, and "
                    "a free-running block has nothing else to talk to",
                    "start the robot's side first, or check the endpoint",
                )
                for endpoint in missing
            ]
        )
    try:
        runner = FreeRunner(
            component_class,
            trigger,
            parameters,
            seed=args.seed,
            world=world,
            log=lambda line: print(line, file=sys.stderr, flush=True),
            outputs=list(outputs),
            codec=CODECS[args.encoding],
            period_ns=period_ns,
            session_reset_ns=session_ns,
        )
    except ValueError as error:
        message = str(error).removeprefix(f"{args.name}: ")  # the problem names it already
        raise ProblemsError([Problem(args.name, message)]) from None
    start_lines = _free_running_start_lines(runner, args)
    unknown = sorted(set(inputs) - set(runner.description.inputs))
    if unknown:
        raise ProblemsError([Problem("--input", f"{args.name} has no inputs {unknown}")])
    graph = RosGraph(node, runner.description, inputs, outputs) if ros else None
    return serve_free_running(
        runner,
        inputs,
        outputs,
        connect=args.connect,
        listen=args.listen or ["tcp/127.0.0.1:0"],
        alive_key=args.alive_key,
        zenoh_config=args.zenoh_config,
        ros=graph,
        status_s=args.status_every,
        start_lines=start_lines,
        shared_memory=args.zenoh_shared_memory,
    )


#: how a bad ROS 2 topic name is put right
TOPIC_FIX = "e.g. /camera/image_raw (absolute), cmd_vel (in the namespace), ~/cmd (the node's)"


def _free_running_start_lines(runner, args) -> tuple[str, ...]:
    """The start lines of a free-running block: the intensity conversion (vision) and the
    period rule in force."""
    lines = []
    if "bit_depth" in runner.parameters:
        from components.vision.component import intensity_factors

        factors = intensity_factors(runner.parameters)
        bits = runner.parameters["bit_depth"]
        lines.append(
            f"intensities to 10-bit counts: 8-bit encodings (mono8, rgb8, bgr8, ...) x "
            f"{factors['uint8']:.6g}, 16-bit ones (mono16, rgb16, ...) at bit depth {bits} x "
            f"{factors['uint16']:.6g} (intensity_scale "
            f"{runner.parameters.get('intensity_scale', 1.0):g} included); float encodings "
            "(32FC1) refused as malformed"
        )
    if args.period is None:
        lines.append(
            "period: measured from the frames' stamps (the median interval of the first "
            f"second; {runner.period_ns / 1e6:g} ms until then)"
        )
    else:
        lines.append(f"period: fixed at {runner.period_ns / 1e6:g} ms (--period)")
    return tuple(lines)


def _pairs(items, flag, problems):
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            problems.append(Problem(flag, f"{item!r} is not NAME=VALUE"))
            continue
        yield key.strip(), value.strip()


def cmd_recover(args) -> int:
    """Rewrite a recording cut short (a killed run, a full disk) as a complete MCAP."""
    from orchestrator.recording import is_finished, recover
    from orchestrator.replay import recording_file

    recording = recording_file(args.recording)
    out = Path(args.out) if args.out else recording.with_suffix(".recovered.mcap")
    if is_finished(recording):
        print(f"{recording} is complete: nothing to recover")
        return 0
    if out.exists() and not args.force:
        raise ProblemsError(
            [Problem("--out", f"{out} exists", "give another file, or add --force to replace it")]
        )
    partial = out.with_name(f".{out.name}.partial")
    try:
        found = recover(recording, partial)
        partial.replace(out)
    except ValueError as error:
        partial.unlink(missing_ok=True)
        raise ProblemsError([Problem("RECORDING", str(error))]) from None
    except OSError as error:
        partial.unlink(missing_ok=True)
        raise ProblemsError(
            [Problem("--out", f"cannot write {out}: {error.strerror or error}")]
        ) from None
    through = found.through_ns
    until = "" if through is None else f" (every one up to t = {through / 1e9:.3f} s)"
    print(
        f"wrote {out}: {found.message_count} messages{until}, {found.read_bytes} of "
        f"{found.size_bytes} bytes of {recording} read"
    )
    return 0


def cmd_export_rosbag(args) -> int:
    from orchestrator.replay import recording_file
    from orchestrator.rosbag import export_rosbag

    recording = recording_file(args.recording)
    try:
        report = export_rosbag(recording, args.out)
    except ValueError as error:
        raise ProblemsError([Problem("export-rosbag", str(error))]) from None
    print(report.describe())
    return 0


def cmd_check_component(args) -> int:
    from components.sdk.check import CheckFailed
    from orchestrator.check_component import run_check

    try:
        spec, report = run_check(args.name, args.set, args.refuse, args.seed, args.steps)
    except CheckFailed as failed:
        print(f"check-component: {args.name}: {failed}", file=sys.stderr)
        return 1
    print(f"{spec}: {report.line()}")
    return 0


def cmd_export_fmu(args) -> int:
    from orchestrator.fmu_export import export_component

    path = export_component(
        args.name, Path(args.out), int(args.fmi), args.set or [], args.scenario, args.seed
    )
    print(f"wrote {path} (FMI {args.fmi}.0 co-simulation)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hector",
        description="Co-simulation of the hexapod robot HECTOR (dynamics, renderer, vision, walknet).",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    def scenario_args(p, with_run: bool = False):
        p.add_argument("scenario", help="scenario YAML file")
        p.add_argument(
            "--set",
            action="append",
            metavar="KEY=VALUE",
            help="override: stop_time=5 (top-level field) or vision.gain=2 (parameter of a component)",
        )
        if with_run:  # checked with the scenario (an integer 0 .. 2**63 - 1), one line if not
            p.add_argument("--seed", help="run seed (default: the scenario's seed)")

    p = sub.add_parser("validate", help="check a scenario file and its wiring")
    scenario_args(p, True)
    p.set_defaults(func=cmd_validate)
    p = sub.add_parser(
        "schema",
        help="print the JSON Schema (draft 2020-12) of scenario files, for editors",
        description="Print the JSON Schema of the scenario format (built from the validator's "
        "own definitions and the built-in components' parameters). Scenarios that start with "
        "'# yaml-language-server: $schema=PATH' are checked by any yaml-language-server "
        "editor (VS Code's YAML extension); hector validate checks more.",
    )
    p.add_argument("--out", metavar="FILE", help="write it to FILE instead of printing it")
    p.set_defaults(func=cmd_schema)
    p = sub.add_parser("graph", help="print components and connections")
    scenario_args(p, True)
    p.set_defaults(func=cmd_graph)
    p = sub.add_parser(
        "run", help="run a scenario: writes recording.mcap, summary.json, trajectory.png"
    )
    scenario_args(p, True)
    p.add_argument(
        "--out",
        help="output directory (default: a new numbered folder runs/<scenario>/NNN, printed); "
        "one that holds another run is refused unless --force",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="with --out: clear the previous run's files there first (recording.mcap, "
        "summary.json, trajectory.csv, trajectory.png, logs; nothing else)",
    )
    p.add_argument(
        "--listen",
        action="append",
        help="zenoh endpoint to listen on (default: a free 127.0.0.1 port)",
    )
    p.add_argument(
        "--connect", action="append", help="zenoh endpoint to connect to (another host / a router)"
    )
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh config (JSON5) for this process and every component: TLS, user/password "
        "authentication (README: Bus layout and isolation)",
    )
    p.add_argument(
        "--in-process",
        action="store_true",
        help="run every component in this process with direct calls (no bus; same recording)",
    )
    p.add_argument(
        "--parallel",
        action="store_true",
        help="with --in-process: step a wave's components at once, each on its own thread "
        "(same recording; slower where the models hold the GIL, as on a CPU-only machine)",
    )
    p.add_argument(
        "--no-pipeline",
        dest="pipeline",
        action="store_false",
        help="with --in-process: step every component at its place in the schedule instead of "
        "finishing the steps whose outputs are needed later (the camera chain) when they are "
        "needed (same recording; for stepping through the schedule in a debugger)",
    )
    p.add_argument(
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
    p.add_argument("--realtime", action="store_true", help="pace simulated time to the wall clock")
    p.add_argument("--speed", type=float, help="with --realtime: simulated s per wall s (1)")
    p.add_argument(
        "--external",
        action="append",
        metavar="NAME",
        help="do not start this component: a free-running block (robot I/O) reads its inputs "
        "from, and publishes its outputs on, the run's output keys (needs --realtime)",
    )
    p.add_argument(
        "--remote",
        action="append",
        metavar="NAME",
        help="do not start this component: it is served elsewhere (hector component NAME "
        "--run-id RUN_ID, e.g. on another host, with the same HECTOR_RUN_KEY) and stepped in "
        "lockstep like the others",
    )
    p.add_argument("--run-id", help="the run's key prefix hector/<run-id>/ (default: random)")
    p.add_argument(
        "--live", action="store_true", help="serve the run on a Foxglove WebSocket while it runs"
    )
    p.add_argument("--live-port", type=int, default=8765, help="live view port (8765)")
    p.add_argument("--live-host", default="127.0.0.1", help="live view address (127.0.0.1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_run)
    p = sub.add_parser(
        "sweep", help="run a grid of parameter values x trials; results.csv, heatmap, trajectories"
    )
    scenario_args(p)
    p.add_argument(
        "--vary",
        action="append",
        required=True,
        metavar="KEY=VALUES",
        help="swept override: vision.gain=1,5,10, vision.threshold=0:20:4 (stop included) or "
        "world.start.position='[0,0];[-1,0.5]' (;-separated YAML values)",
    )
    p.add_argument("--trials", type=int, default=3, help="runs per grid point (seeds seed..)")
    p.add_argument("--seed", default="0", help="seed of trial 0 (default 0)")
    p.add_argument(
        "--workers",
        type=int,
        help="worker processes of the local Dask cluster (default: the number of CPU cores)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run on an existing Dask cluster: tcp://HOST:8786 (default: a local cluster)",
    )
    p.add_argument(
        "--retry-failed",
        action="store_true",
        help="also rerun the stored runs that failed (error, fault); finished ones are kept",
    )
    p.add_argument(
        "--run-timeout",
        type=float,
        metavar="SECONDS",
        help="wall-time limit of one run (an error row when exceeded; default: none)",
    )
    p.add_argument(
        "--record-images",
        action="store_true",
        help="keep image outputs in the runs' recordings (large: ~10 MB per simulated second)",
    )
    p.add_argument(
        "--bus",
        action="store_true",
        help="run each sweep run over the bus (default: in-process, the same recordings)",
    )
    p.add_argument("--out", required=True, help="output directory")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser(
        "replay",
        help="feed a recording's inputs into a fresh component and compare its outputs "
        "(exit 0 identical, 1 different)",
    )
    p.add_argument("recording", help="recording.mcap of a finished run")
    p.add_argument("--component", required=True, help="component instance to replay, e.g. vision")
    p.add_argument("--out", required=True, help="output directory (replay.mcap)")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override as in hector run, e.g. vision.gain=5 (then the outputs differ)",
    )
    p.set_defaults(func=cmd_replay)
    p = sub.add_parser(
        "component", help="serve one component on the bus (what the orchestrator starts)"
    )
    p.add_argument(
        "name", help="built-in component (dynamics, renderer, vision, walknet, ...) or module:Class"
    )
    p.add_argument("--run-id", help="key prefix of the orchestrated run (not in --free-running)")
    p.add_argument("--instance", help="instance name (default: NAME)")
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--listen", action="append")
    p.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="Zenoh config (JSON5) for this process and every component: TLS, user/password "
        "authentication (README: Bus layout and isolation)",
    )
    free = p.add_argument_group(
        "free-running", "step on every sample of a trigger input, no orchestrator (robot I/O)"
    )
    free.add_argument("--free-running", action="store_true")
    free.add_argument("--camera-key", help="vision: key of the camera frames (foxglove.RawImage)")
    free.add_argument("--pose-key", help="vision: key of the body pose (foxglove.PoseInFrame)")
    free.add_argument("--command-key", help="vision: key to publish the command on")
    free.add_argument("--input", action="append", metavar="NAME=KEY", help="any input's key")
    free.add_argument("--output", action="append", metavar="NAME=KEY", help="any output's key")
    free.add_argument("--trigger", help="the input whose samples step the component")
    free.add_argument("--param", action="append", metavar="NAME=VALUE", help="a parameter")
    free.add_argument("--goal", help="vision: goal X,Y [m] in the pose's frame")
    free.add_argument("--seed", type=int, default=0)
    free.add_argument("--alive-key", help="declare a liveliness token on this key when ready")
    free.add_argument(
        "--bit-depth",
        type=int,
        help="vision: significant bits of 16-bit frames (mono16, rgb16, ...), scaled to the "
        "block's 10-bit counts; default 16 with --encoding ros2, 10 (the renderer's counts) "
        "with protobuf; 8-bit encodings are always x 1023/255",
    )
    free.add_argument(
        "--period",
        type=float,
        metavar="SECONDS",
        help="fix the frame period (default: measured from the frames' stamps, the median "
        "interval of the first second; intervals off a fixed one by > 10 %% are reported)",
    )
    free.add_argument(
        "--session-reset",
        type=float,
        default=1.0,
        metavar="SECONDS",
        help="a frame stamped this much before the last one starts a new robot session "
        "(controller reset), as does a new publisher GID; a smaller step back is out of "
        "order (default 1.0)",
    )
    free.add_argument(
        "--status-every",
        type=float,
        default=10.0,
        metavar="SECONDS",
        help="log the counters every SECONDS while samples arrive (default 10)",
    )
    free.add_argument(
        "--zenoh-shared-memory",
        action="store_true",
        help="keep Zenoh's shared memory on (off by default: every robot session's 16 MiB "
        "pool would stay mapped in the block after it left; docs/protocol.md)",
    )
    ros = p.add_argument_group(
        "ROS 2", "--free-running on a ROS 2 robot (rmw_zenoh keys, CDR; docs/protocol.md)"
    )
    ros.add_argument(
        "--encoding",
        choices=["protobuf", "ros2"],
        default="protobuf",
        help="the samples' encoding: this project's protobuf keys (default) or ROS 2 topics",
    )
    ros.add_argument("--camera-topic", help="vision: sensor_msgs/msg/Image topic")
    ros.add_argument("--pose-topic", help="vision: geometry_msgs/msg/PoseStamped topic")
    ros.add_argument("--command-topic", help="vision: geometry_msgs/msg/Twist topic to publish")
    ros.add_argument(
        "--ros-domain-id",
        type=int,
        help="ROS_DOMAIN_ID (default: the environment's ROS_DOMAIN_ID, else 0)",
    )
    ros.add_argument("--ros-node-name", default="hector_vision", help="node name (hector_vision)")
    ros.add_argument("--ros-namespace", default="/", help="node namespace (/)")
    p.set_defaults(func=cmd_component)
    p = sub.add_parser(
        "recover",
        help="rewrite a recording cut short (a killed run, a full disk) as a complete MCAP",
        description="Read a recording without its end up to its last complete chunk (every "
        "sample stamped up to some tick) and write it as a complete MCAP file. replay, "
        "export-rosbag and the Python readers read such a file as it is too, with a warning.",
    )
    p.add_argument("recording", help="recording.mcap (or the run's folder)")
    p.add_argument("--out", help="the complete file (default: RECORDING's .recovered.mcap)")
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.set_defaults(func=cmd_recover)
    p = sub.add_parser(
        "export-rosbag", help="write a recording as a ROS 2 bag (MCAP storage, CDR messages)"
    )
    p.add_argument("recording", help="recording.mcap of a run")
    p.add_argument("--out", required=True, help="bag directory to create")
    p.set_defaults(func=cmd_export_rosbag)
    p = sub.add_parser(
        "export-fmu", help="write an FMI 3.0 (or 2.0) co-simulation FMU of any component"
    )
    p.add_argument(
        "name",
        help="built-in type (walknet, vision, ...), package.module:Class, or an "
        "instance of --scenario",
    )
    p.add_argument("--out", required=True, help="FMU file or directory")
    p.add_argument(
        "--fmi",
        choices=["2", "3"],
        default="3",
        help="FMI version: 3 (default; arrays, images) or 2 (one scalar per array element)",
    )
    p.add_argument("--scenario", help="take NAME's parameters, world, seed and period from it")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="a parameter (with --scenario: as for hector run, e.g. vision.gain=2)",
    )
    p.add_argument("--seed", type=int, help="the seed setup gets (with --scenario: its seed)")
    p.set_defaults(func=cmd_export_fmu)
    p = sub.add_parser(
        "check-component",
        help="check a component class against the protocol (as Gymnasium's check_env does)",
        description="Describe, set up and step a component (two instances, the same seed) and "
        "check it against the protocol: a pure describe, units and start values, every output "
        "of its exact dtype and shape and nothing else, inputs left alone, the same outputs "
        "for the same seed, bad parameters refused before setup. Prints the step's wall time; "
        "exit 1 with one line naming the first problem.",
    )
    p.add_argument("name", help="registered type (vision, ...) or package.module:Class")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help="a parameter value (YAML)")
    p.add_argument(
        "--refuse",
        action="append",
        metavar="NAME=VALUE",
        help="a parameter value the component must refuse before setup (out of range)",
    )
    p.add_argument("--seed", type=int, default=0, help="the seed both instances get (0)")
    p.add_argument("--steps", type=int, default=3, help="steps per instance (3)")
    p.set_defaults(func=cmd_check_component)
    return parser


def _terminate_as_interrupt(signum, frame):
    raise KeyboardInterrupt


_warned: set[str] = set()


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning as one line on stderr (``warning: ...``), not Python's two-line form; each
    text once (a recording read three times by one command is said once)."""
    if str(message) not in _warned:
        _warned.add(str(message))
        print(f"warning: {message}", file=sys.stderr, flush=True)


def main(argv: list[str] | None = None) -> int:
    import warnings

    from components.sdk.problems import SalvageWarning
    from orchestrator.faults import ComponentFault, OutputsError, RecordingError

    warnings.simplefilter("always", SalvageWarning)  # _warning_line says each text once
    warnings.showwarning = _warning_line
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        code = args.func(args)
    except ProblemsError as error:
        print(str(error), file=sys.stderr)
        code = 2
    except ComponentFault as fault:
        if not getattr(fault, "reported", False):
            print(f"error: {fault}", file=sys.stderr)
        if getattr(fault, "unwritten", ""):
            print(f"error: could not write {fault.unwritten}", file=sys.stderr)
        code = 1
    except RecordingError as error:  # a full disk, a file system gone read-only
        unwritten = getattr(error, "unwritten", "")
        also = f"; could not write {unwritten} either" if unwritten else ""
        print(
            f"error: {error}{also} (free space there and run again; hector recover makes a "
            "complete file of what the recording holds)",
            file=sys.stderr,
        )
        code = 1
    except OutputsError as error:
        print(f"error: {error} (free space there and run again)", file=sys.stderr)
        code = 1
    except KeyboardInterrupt:
        stopped = "all components stopped" if args.command == "run" else "nothing left running"
        print(f"interrupted: {stopped}", file=sys.stderr)
        code = 130
    except BrokenPipeError:  # `hector ... | head`: the reader left; no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # for the exit flush
        code = 128 + signal.SIGPIPE
    sys.exit(code)


if __name__ == "__main__":
    main()
