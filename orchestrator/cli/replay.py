"""``hector replay``: a recording's inputs into a fresh component, its outputs compared."""

from __future__ import annotations

from pathlib import Path


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "replay",
        help="feed a recording's inputs into a fresh component and compare its outputs "
        "(exit 0 identical, 1 different)",
    )
    parser.add_argument("recording", help="recording.mcap of a finished run")
    parser.add_argument(
        "--component", required=True, help="component instance to replay, e.g. vision"
    )
    parser.add_argument("--out", required=True, help="output directory (replay.mcap)")
    parser.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override as in hector run, e.g. vision.gain=5 (then the outputs differ)",
    )
    parser.set_defaults(func=cmd_replay)


def cmd_replay(args) -> int:
    from orchestrator.recording.replay import replay

    report = replay(args.recording, args.component, Path(args.out), args.set or [])
    for line in report.lines():
        print(line)
    verdict = "identical" if report.identical else "DIFFERENT"
    print(
        f"{verdict}: {report.steps} steps of {report.component} replayed from {args.recording}; "
        f"wrote {report.recording}"
    )
    return 0 if report.identical else 1
