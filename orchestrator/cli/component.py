"""``hector component``: serve one component on the bus, stepped by an orchestrator (what
``hector run`` starts) or free-running on a robot's samples (``--free-running``, robot I/O)."""

from __future__ import annotations

import math
import os
import sys

from components.sdk.problems import Problem, ProblemsError
from orchestrator.cli.endpoints import (
    CONNECT_PROBE_S,
    add_zenoh_config_argument,
    check_endpoints,
    check_listen,
    check_zenoh_config,
    unreachable,
)

#: how a bad ROS 2 topic name is put right
TOPIC_FIX = "e.g. /camera/image_raw (absolute), cmd_vel (in the namespace), ~/cmd (the node's)"
#: the free-running block's ports with flags of their own: (the flags' port, variable, which)
NAMED_PORTS = (
    ("camera", "image", "input"),
    ("pose", "body_pose", "input"),
    ("command", "command", "output"),
)


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "component", help="serve one component on the bus (what the orchestrator starts)"
    )
    parser.add_argument(
        "name", help="built-in component (dynamics, renderer, vision, walknet, ...) or module:Class"
    )
    parser.add_argument(
        "--run-id", help="key prefix of the orchestrated run (not in --free-running)"
    )
    parser.add_argument("--instance", help="instance name (default: NAME)")
    parser.add_argument("--connect", action="append", default=[])
    parser.add_argument("--listen", action="append")
    add_zenoh_config_argument(parser)
    _add_free_running_arguments(parser)
    _add_ros_arguments(parser)
    parser.set_defaults(func=cmd_component)


def _add_free_running_arguments(parser) -> None:
    free = parser.add_argument_group(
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


def _add_ros_arguments(parser) -> None:
    ros = parser.add_argument_group(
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


def cmd_component(args) -> int:
    from components.sdk.runner import load_class, serve
    from orchestrator.scenario.registry import component_types

    spec = component_types().get(args.name, args.name)
    check_endpoints(args.listen, args.connect)
    check_zenoh_config(args.zenoh_config)
    check_listen(args.listen, args.zenoh_config)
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


# --------------------------------------------------------------------------- free-running


def _free_running(args, component_class) -> int:
    """Check the free-running flags (every problem at once), then serve the block."""
    from components.sdk.free_running import RosGraph, serve_free_running

    problems: list[Problem] = []
    inputs, outputs, trigger = _ports(args, problems)
    node = _ros_node(args, inputs, outputs, problems) if args.encoding == "ros2" else None
    parameters = {key: _yaml(value) for key, value in _pairs(args.param, "--param", problems)}
    periods = _periods(args, problems)
    _bit_depth(args, component_class, parameters, problems)
    world = _goal(args.goal, problems)
    if problems:
        raise ProblemsError(problems)
    _check_reachable(args)
    runner = _runner(args, component_class, trigger, parameters, world, outputs, periods)
    start_lines = _free_running_start_lines(runner, component_class, args)
    unknown = sorted(set(inputs) - set(runner.description.inputs))
    if unknown:
        raise ProblemsError([Problem("--input", f"{args.name} has no inputs {unknown}")])
    graph = None if node is None else RosGraph(node, runner.description, inputs, outputs)
    try:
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
    except ValueError as error:  # the block refused the measured period (vision: its EMD rate)
        raise ProblemsError([Problem(args.name, str(error))]) from None


def _yaml(text: str):
    import yaml

    return yaml.safe_load(text)


def _ports(args, problems: list[Problem]) -> tuple[dict, dict, str | None]:
    """The inputs' and outputs' keys (or topics) and the trigger input, from ``--input``,
    ``--output`` and the named ports' flags of the encoding (``--camera-key`` or
    ``--camera-topic``, ...)."""
    inputs = dict(_pairs(args.input, "--input", problems))
    outputs = dict(_pairs(args.output, "--output", problems))
    ros = args.encoding == "ros2"
    what, other = ("topic", "key") if ros else ("key", "topic")
    for port, name, direction in NAMED_PORTS:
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
            (inputs if direction == "input" else outputs)[name] = value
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
    return inputs, outputs, trigger


def _ros_node(args, inputs: dict, outputs: dict, problems: list[Problem]):
    """The ROS 2 node the block appears as; its domain, names and the topics checked."""
    from components.sdk.ros2 import Node, check_namespace, check_node_name

    domain = args.ros_domain_id
    if domain is None:
        text = os.environ.get("ROS_DOMAIN_ID", "0") or "0"
        domain = int(text) if text.isdigit() else -1
    if not 0 <= domain <= 232:
        problems.append(Problem("--ros-domain-id", f"{domain} is not a ROS 2 domain id", "0..232"))
    node = Node(domain, args.ros_node_name, args.ros_namespace)
    for flag, check, value in (
        ("--ros-node-name", check_node_name, args.ros_node_name),
        ("--ros-namespace", check_namespace, args.ros_namespace),
    ):
        try:
            check(value)
        except ValueError as error:
            problems.append(Problem(flag, str(error)))
    for name, topic in {**inputs, **outputs}.items():
        try:
            node.topic(topic)
        except ValueError as error:
            if not any(p.field in ("--ros-node-name", "--ros-namespace") for p in problems):
                problems.append(Problem(f"{name} topic", str(error), TOPIC_FIX))
    return node


def _periods(args, problems: list[Problem]) -> tuple[int | None, int | None]:
    """``--period`` and ``--session-reset`` in ns (None, None where any problem is found so
    far); ``--status-every`` checked too."""
    period_ns = session_ns = None
    for flag, seconds in (("--period", args.period), ("--session-reset", args.session_reset)):
        if seconds is not None and not (math.isfinite(seconds) and seconds > 0):
            problems.append(Problem(flag, f"must be a number of seconds > 0, got {seconds}"))
    if not problems:
        period_ns = None if args.period is None else round(args.period * 1e9)
        session_ns = round(args.session_reset * 1e9)
    if not (math.isfinite(args.status_every) and args.status_every > 0):
        problems.append(Problem("--status-every", f"must be > 0 s, got {args.status_every}"))
    return period_ns, session_ns


def _bit_depth(args, component_class, parameters: dict, problems: list[Problem]) -> None:
    """``--bit-depth`` into ``parameters`` (a block with a ``bit_depth`` parameter gets the
    encoding's default: ROS 2's mono16 uses the full range)."""
    takes_bit_depth = "bit_depth" in component_class.describe({}).parameters
    if args.bit_depth is not None and not takes_bit_depth:
        problems.append(Problem("--bit-depth", f"{args.name} has no bit_depth parameter"))
    elif args.bit_depth is not None and "bit_depth" in parameters:
        problems.append(Problem("--bit-depth", "also given as --param bit_depth", "give one"))
    elif takes_bit_depth and "bit_depth" not in parameters:
        default = 16 if args.encoding == "ros2" else 10
        parameters["bit_depth"] = default if args.bit_depth is None else args.bit_depth


def _goal(text: str | None, problems: list[Problem]):
    from components.sdk.free_running import parse_goal

    try:
        return parse_goal(text)
    except ValueError as error:
        problems.append(Problem("--goal", str(error)))
        return None


def _check_reachable(args) -> None:
    """Every ``--connect`` endpoint answers (checked once the flags are right): a free-running
    block has nothing else to talk to."""
    missing = unreachable(args.connect, args.zenoh_config)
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


def _runner(args, component_class, trigger, parameters, world, outputs, periods):
    """The block, set up to step on ``trigger``; a parameter it refuses is one line."""
    from components.sdk.free_running import CODECS, FreeRunner

    period_ns, session_ns = periods
    try:
        return FreeRunner(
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


def _free_running_start_lines(runner, component_class, args) -> tuple[str, ...]:
    """The start lines of a free-running block: the intensity conversion (a block whose class
    tells it, as vision's does) and the period rule in force."""
    lines = []
    factors_of = getattr(component_class, "intensity_factors", None)
    if factors_of is not None and "bit_depth" in runner.parameters:
        factors = factors_of(runner.parameters)
        bits = runner.parameters["bit_depth"]
        lines.append(
            f"intensities to 10-bit counts: 8-bit encodings (mono8, rgb8, bgr8, ...) x "
            f"{factors['uint8']:.6g}, 16-bit ones (mono16, rgb16, ...) at bit depth {bits} x "
            f"{factors['uint16']:.6g} (intensity_scale "
            f"{runner.parameters.get('intensity_scale', 1.0):g} included); float encodings "
            "(32FC1) refused as malformed"
        )
    rate_of = getattr(component_class, "rate_line", None)  # what it does with the rate
    if rate_of is not None:
        lines.append(rate_of(runner.parameters))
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
