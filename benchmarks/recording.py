"""The recorder's cost per simulated second of camera outputs, at zstd level 1 (the default,
``record.zstd_level``) and at zstd's own default 3 (what ``mcap``'s writer would use).

Runs the paper's single-cylinder loop for 3 s simulated in one process (``hector run
--in-process``, images recorded), takes the renderer's fisheye images and float32 distance
images from its recording (the two outputs that make up about 95 % of a recording's bytes),
and records them again with :class:`orchestrator.recording.mcap_file.Recorder` at each level, in rounds
A B B A: the CPU time of the process while it does (the writer thread's compression, almost
all of it) and the file's size. The last line is
``RESULT recording_level1_over_level3_cpu=<ratio>`` (lower is better; the file size ratio is
printed before it).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from components.renderer.component import Renderer  # noqa: E402
from orchestrator.recording.mcap_file import Recorder, read_messages  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
SIMULATED_S = 3.0
NAMES = ("image", "distance")
ROUNDS = 4  # A B B A


def camera_messages(folder: Path) -> list[tuple[str, int, bytes]]:
    """(output, log time [ns], bytes) of the renderer's image and distance outputs of a short
    closed-loop run, in log-time order."""
    run = folder / "run"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "orchestrator.cli",
            "run",
            str(ROOT / "scenarios" / "single_cylinder.yaml"),
            "--in-process",
            "--set",
            f"stop_time={SIMULATED_S:g}",
            "--out",
            str(run),
            "--quiet",
        ],
        check=True,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
    )
    topics = [f"/renderer/{n}" for n in NAMES]
    return [
        (topic.rsplit("/", 1)[1], stamp, payload)
        for topic, _, stamp, payload in read_messages(run / "recording.mcap", topics)
    ]


def record(path: Path, messages: list[tuple[str, int, bytes]], level: int) -> tuple[float, int]:
    """CPU seconds of the process (the caller queueing, the writer thread writing and
    compressing) and file bytes of one recording of ``messages``."""
    description = Renderer.describe()
    started = time.process_time()
    recorder = Recorder(
        path, {"renderer": description}, {("renderer", n) for n in NAMES}, zstd_level=level
    )
    for name, stamp, payload in messages:
        recorder.write("renderer", name, payload, stamp, stamp)
    recorder.close()
    return time.process_time() - started, path.stat().st_size


def main() -> None:
    results: dict[int, list[tuple[float, int]]] = {1: [], 3: []}
    with tempfile.TemporaryDirectory() as folder:
        messages = camera_messages(Path(folder))
        payload = sum(len(p) for _, _, p in messages)
        print(
            f"{len(messages)} messages of {SIMULATED_S:g} s simulated: "
            f"{payload / 1e6:.1f} MB of fisheye and distance images"
        )
        for round_index in range(ROUNDS):
            order = (1, 3) if round_index in (0, 3) else (3, 1)
            for level in order:
                results[level].append(record(Path(folder) / "r.mcap", messages, level))
    for level, runs in results.items():
        cpu = statistics.median(c for c, _ in runs)
        size = runs[0][1]
        print(
            f"zstd level {level}: {cpu:.3f} CPU s = {cpu / SIMULATED_S:.3f} per simulated s "
            f"(median of {len(runs)}), file {size / 1e6:.1f} MB ({size / payload:.2f} of the bytes)"
        )
    ratios = [a[0] / b[0] for a, b in zip(results[1], results[3], strict=True)]
    print(f"file size level 1 / level 3: {results[1][0][1] / results[3][0][1]:.3f}")
    print(f"RESULT recording_level1_over_level3_cpu={statistics.median(ratios):.2f}")


if __name__ == "__main__":
    main()
