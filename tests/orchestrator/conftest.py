"""Fixtures of the orchestrator tests: a real FMI 2.0 co-simulation FMU built with pythonfmu;
the fault tests' checks that every component process was reaped and their runner of an
orchestrator on a thread; the check of a recording's chunk compression."""

import os
import subprocess
import sys
import threading

import pytest
import zstandard
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from orchestrator.engine.bus import ComponentFault, Orchestrator

SCALER = """
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Scaler(Fmi2Slave):
    description = "y = k * u and the time integral of u"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 2.0
        self.u = 0.0
        self.y = 0.0
        self.total = 0.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("total", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = self.k * self.u
        self.total += self.u * step_size
        return True
"""


@pytest.fixture(scope="module")
def scaler_fmu(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmu")
    (folder / "Scaler.py").write_text(SCALER)
    subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", "Scaler.py", "-d", str(folder)],
        cwd=folder,
        check=True,
        capture_output=True,
        timeout=120,
    )
    return folder / "Scaler.fmu"


def _assert_all_reaped(orchestrator: Orchestrator) -> None:
    assert orchestrator.processes, "processes were started"
    for process in orchestrator.processes.values():
        assert process.returncode is not None  # waited for: no zombie
        with pytest.raises(ProcessLookupError):
            os.killpg(process.pid, 0)  # nothing left in its process group


def _start_in_thread(orchestrator: Orchestrator) -> tuple[threading.Thread, list[ComponentFault]]:
    """Run ``orchestrator`` in a started thread; the list collects the fault it ends with."""
    errors: list[ComponentFault] = []

    def run():
        try:
            orchestrator.run()
        except ComponentFault as fault:
            errors.append(fault)

    thread = threading.Thread(target=run)
    thread.start()
    return thread, errors


@pytest.fixture
def assert_all_reaped():
    """assert_all_reaped(orchestrator): every component process waited for, its group empty."""
    return _assert_all_reaped


@pytest.fixture
def start_in_thread():
    """start_in_thread(orchestrator) -> (the started thread, the faults it ended with)."""
    return _start_in_thread


def recording_chunks(path) -> list[Chunk]:
    """The chunk records of an MCAP file, as written (compressed)."""
    with open(path, "rb") as stream:
        return [r for r in StreamReader(stream, emit_chunks=True).records if isinstance(r, Chunk)]


def _assert_compressed_at(path, level: int) -> None:
    found = recording_chunks(path)
    assert found, "no chunk written"
    for chunk in found:
        assert chunk.compression == "zstd"
        plain = zstandard.ZstdDecompressor().decompress(chunk.data)
        assert len(plain) == chunk.uncompressed_size
        assert chunk.data == zstandard.ZstdCompressor(level=level).compress(plain)


@pytest.fixture
def assert_compressed_at():
    """``assert_compressed_at(path, level)``: every chunk of the MCAP file at ``path`` is the
    zstd frame that ``level`` makes of its contents."""
    return _assert_compressed_at


@pytest.fixture
def chunks_of():
    return recording_chunks
