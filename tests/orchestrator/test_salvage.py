"""A recording cut short (a killed run, a full disk) is read up to its last complete chunk by
every reader, with one warning line, and ``hector recover`` rewrites it as a complete MCAP.

Chunks close only at tick boundaries (orchestrator.recording.mcap_file), so what the complete chunks hold
is exactly every sample stamped up to some time: checked at many cut points of a real run's
recording, and on the recording of an ``hector run`` killed with SIGKILL while it writes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

from components.sdk.problems import SalvageWarning
from orchestrator.recording.mcap_file import (
    is_finished,
    read_messages,
    read_metadata,
    read_signals,
    recover,
    salvage,
)

ROOT = Path(__file__).resolve().parents[2]
CAMERA = ROOT / "scenarios" / "camera.yaml"


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A real run's recording: 1.5 s of the camera scenario, images recorded (20 MB: chunks)."""
    out = tmp_path_factory.mktemp("finished")
    done = subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", "run", str(CAMERA), "--in-process",
         "--quiet", "--set", "stop_time=1.5", "--out", str(out)],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    return out / "recording.mcap"


def _cut(source: Path, target: Path, size: int) -> Path:
    with open(source, "rb") as stream:
        target.write_bytes(stream.read(size))
    return target


def test_the_recording_is_in_log_time_order_and_chunked_at_ticks(finished):
    from mcap.reader import make_reader

    with open(finished, "rb") as stream:
        reader = make_reader(stream)
        times = [m.log_time for _, _, m in reader.iter_messages(log_time_order=False)]
        chunks = reader.get_summary().chunk_indexes
    assert times == sorted(times) and len(times) > 300
    assert len(chunks) >= 3
    # each chunk ends at a tick: the next chunk starts later than it ends (no sample of a
    # tick split over two chunks), on the 10 ms base step
    for before, after in zip(chunks, chunks[1:], strict=False):
        assert after.message_start_time > before.message_end_time
        assert before.message_end_time % 10_000_000 == 0


@pytest.mark.parametrize("fraction", [0.05, 0.3, 0.55, 0.8, 0.999])
def test_a_cut_recording_reads_every_sample_up_to_a_tick_and_recovers(finished, tmp_path, fraction):
    full = list(read_messages(finished))
    cut = _cut(finished, tmp_path / "cut.mcap", int(finished.stat().st_size * fraction))
    assert not is_finished(cut) and is_finished(finished)
    with pytest.warns(SalvageWarning, match="has no end") as caught:
        got = list(read_messages(cut))
    (warning,) = caught
    found = salvage(cut)
    if fraction < 0.1:  # not even the first chunk: nothing, and the warning says so
        assert got == [] and "no complete chunk" in str(warning.message)
        return
    through = max(m[2] for m in got)
    assert got == [m for m in full if m[2] <= through]  # exactly the samples up to a time
    assert len(got) < len(full)
    assert f"every one up to t = {through / 1e9:.3f} s" in str(warning.message)
    assert found.read_bytes <= cut.stat().st_size
    with pytest.warns(SalvageWarning):
        assert read_metadata(cut) == read_metadata(finished)
    recovered = tmp_path / "recovered.mcap"
    recover(cut, recovered)
    assert is_finished(recovered)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete file: no warning
        assert list(read_messages(recovered)) == got
        signals = read_signals(recovered, ["/dynamics/camera_pose"])["/dynamics/camera_pose"]
        metadata = read_metadata(recovered)
    assert metadata["recovered"]["messages"] == str(len(got))
    assert metadata["scenario"] == read_metadata(finished)["scenario"]
    reference = read_signals(finished, ["/dynamics/camera_pose"])["/dynamics/camera_pose"]
    assert len(signals) < len(reference)
    for (t, value), (t_ref, value_ref) in zip(signals, reference, strict=False):
        assert t == t_ref and np.array_equal(value, value_ref)


def test_not_an_mcap_file_is_a_value_error(tmp_path):
    path = tmp_path / "x.mcap"
    path.write_bytes(b"hello, not an mcap file at all")
    with pytest.raises(ValueError, match="not an MCAP file"):
        salvage(path)


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> Path:
    """The folder of an ``hector run`` killed with SIGKILL once its recording passed 8 MB."""
    out = tmp_path_factory.mktemp("killed")
    child = subprocess.Popen(
        [sys.executable, "-m", "orchestrator.cli", "run", str(CAMERA), "--in-process",
         "--quiet", "--set", "stop_time=60", "--out", str(out)],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        recording = out / "recording.mcap"
        while not (recording.exists() and recording.stat().st_size > 8_000_000):
            assert child.poll() is None, "the run ended before it was killed"
            assert time.monotonic() < deadline, "the recording did not grow"
            time.sleep(0.05)
    finally:
        if child.poll() is None:
            os.killpg(child.pid, signal.SIGKILL)
        child.wait(timeout=30)
    assert child.returncode == -signal.SIGKILL
    assert not is_finished(out / "recording.mcap") and not (out / "summary.json").exists()
    return out


def _hector(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "orchestrator.cli", *map(str, args)],
        capture_output=True, text=True, timeout=180, cwd=ROOT,
    )  # fmt: skip


def test_replay_export_and_recover_take_a_killed_runs_recording(killed, tmp_path):
    replayed = _hector("replay", killed, "--component", "renderer", "--out", tmp_path / "r")
    assert replayed.returncode == 0, replayed.stderr
    assert replayed.stdout.splitlines()[-1].startswith("identical: ")
    warning_lines = [line for line in replayed.stderr.splitlines() if line.startswith("warning:")]
    assert len(warning_lines) == 1 and "has no end" in warning_lines[0], replayed.stderr
    assert "Traceback" not in replayed.stderr

    exported = _hector("export-rosbag", killed / "recording.mcap", "--out", tmp_path / "bag")
    assert exported.returncode == 0, exported.stderr
    assert exported.stderr.count("warning:") == 1
    salvaged = salvage(killed / "recording.mcap")
    assert f"wrote {tmp_path / 'bag'}: {len(salvaged.messages)} messages" in exported.stdout

    recovered = _hector("recover", killed)
    assert recovered.returncode == 0, recovered.stderr
    complete = killed / "recording.recovered.mcap"
    assert recovered.stdout.startswith(f"wrote {complete}: {len(salvaged.messages)} messages")
    assert is_finished(complete)
    again = _hector("recover", killed)
    assert again.returncode == 2 and "exists" in again.stderr and again.stderr.count("\n") == 1
    assert _hector("recover", complete).stdout.endswith("is complete: nothing to recover\n")


def test_replay_names_what_is_wrong_with_its_input_and_its_out(killed, tmp_path):
    bag = tmp_path / "bag"
    assert _hector("export-rosbag", killed, "--out", bag).returncode == 0
    (bag_file,) = bag.glob("*.mcap")
    cases = {
        "a ROS 2 bag": ((bag_file, "--out", tmp_path / "a"), "not a hector-cosim recording"),
        "a folder without": ((tmp_path, "--out", tmp_path / "a"), "a folder without a recording"),
        "--out a file": ((killed, "--out", bag_file), f"--out: {bag_file} is a file"),
        "--out unwritable": ((killed, "--out", "/proc/hector"), "--out: cannot create the"),
    }
    for name, (args, says) in cases.items():
        done = _hector("replay", *args[:1], "--component", "renderer", *args[1:])
        errors = [line for line in done.stderr.splitlines() if not line.startswith("warning:")]
        assert done.returncode == 2 and len(errors) == 1, (name, done.stderr)
        assert says in errors[0] and "Traceback" not in done.stderr, (name, done.stderr)


def test_small_samples_close_a_chunk_every_10_simulated_seconds(tmp_path):
    """A run without images fills 4 MB in minutes: its chunks also close once they span 10 s of
    simulated time (at a tick), so a killed run keeps all but its last seconds."""
    from components.sdk.protocol import Causality, ComponentDescription, Variable
    from components.sdk.samples import Sample
    from orchestrator.recording.mcap_file import CHUNK_SPAN_NS, Recorder

    value = Variable("x", Causality.OUTPUT)
    recorder = Recorder(tmp_path / "r.mcap", {"c": ComponentDescription("c", (value,), 10**7)})
    for tick in range(2501):  # 25 s of 10 ms ticks, one small sample each, stamped a tick on
        t_ns = tick * 10**7
        sample = Sample(value, t_ns + 10**7, array=np.array(float(tick)))
        recorder.write_many([("c", "x", sample, t_ns + 10**7, t_ns)], t_ns)
    recorder.close()
    from mcap.reader import make_reader

    with open(tmp_path / "r.mcap", "rb") as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    spans = [(c.message_start_time, c.message_end_time) for c in chunks]
    assert len(spans) == 3, spans
    for start, end in spans[:-1]:  # closed at the first tick 10 s after their first sample
        assert end - start == CHUNK_SPAN_NS
    inside_the_last = chunks[-1].chunk_start_offset + chunks[-1].chunk_length // 2
    cut = _cut(tmp_path / "r.mcap", tmp_path / "cut.mcap", inside_the_last)
    assert salvage(cut).through_ns == spans[1][1]  # the two complete chunks: up to 20.02 s
    # cut inside the summary section (a record's length field cut short): every message read
    size = (tmp_path / "r.mcap").stat().st_size
    assert (
        len(salvage(_cut(tmp_path / "r.mcap", tmp_path / "end.mcap", size - 100)).messages) == 2501
    )
