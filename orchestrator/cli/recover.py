"""``hector recover``: a recording cut short (a killed run, a full disk) as a complete MCAP."""

from __future__ import annotations

from pathlib import Path

from components.sdk.problems import Problem, ProblemsError


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "recover",
        help="rewrite a recording cut short (a killed run, a full disk) as a complete MCAP",
        description="Read a recording without its end up to its last complete chunk (every "
        "sample stamped up to some tick) and write it as a complete MCAP file. replay, "
        "export-rosbag and the Python readers read such a file as it is too, with a warning.",
    )
    parser.add_argument("recording", help="recording.mcap (or the run's folder)")
    parser.add_argument("--out", help="the complete file (default: RECORDING's .recovered.mcap)")
    parser.add_argument("--force", action="store_true", help="replace --out if it exists")
    parser.set_defaults(func=cmd_recover)


def cmd_recover(args) -> int:
    """Rewrite a recording cut short (a killed run, a full disk) as a complete MCAP."""
    from orchestrator.recording.mcap_file import is_finished, recover
    from orchestrator.recording.replay import recording_file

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
