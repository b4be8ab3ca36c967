"""``hector export-rosbag``: a recording as a ROS 2 bag (MCAP storage, CDR messages)."""

from __future__ import annotations

from components.sdk.problems import Problem, ProblemsError


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "export-rosbag", help="write a recording as a ROS 2 bag (MCAP storage, CDR messages)"
    )
    parser.add_argument("recording", help="recording.mcap of a run")
    parser.add_argument("--out", required=True, help="bag directory to create")
    parser.set_defaults(func=cmd_export_rosbag)


def cmd_export_rosbag(args) -> int:
    from orchestrator.recording.replay import recording_file
    from orchestrator.recording.rosbag import export_rosbag

    recording = recording_file(args.recording)
    try:
        report = export_rosbag(recording, args.out)
    except ValueError as error:
        raise ProblemsError([Problem("export-rosbag", str(error))]) from None
    print(report.describe())
    return 0
