"""MCAP recording of every signal sample of a run, in the bus's own protobuf bytes.

One channel per component output, topic ``/<component>/<variable>``, message encoding
``protobuf``, schema = the message's FileDescriptorSet (``foxglove.RawImage``,
``foxglove.PoseInFrame`` or ``hector.Tensor``), ``log_time`` = the sample's simulated time [ns],
``publish_time`` = the simulated time of the step that produced it. Metadata records hold the
scenario text, the run settings and every component description, so a recording explains itself.
Foxglove opens the file as it is.

Writing (encoding a sample that came as an array, and zstd compression) happens on a background
thread fed in call order, so the file is the same as if written inline while the lockstep loop
does not wait for the compressor. The chunks are compressed at zstd level :data:`ZSTD_LEVEL`
(``record.zstd_level`` in a scenario), not at zstd's default 3: the same messages, a file
about 9 % larger, and a third of the compressor's time (README, "Where the closed loop's time
goes").
"""

from __future__ import annotations

import ctypes
import json
import queue
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import mcap.writer
import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from components import wire
from components.protocol import ComponentDescription
from components.samples import Sample


def topic(component: str, variable: str) -> str:
    return f"/{component}/{variable}"


#: zstd level of a recording's chunks. Measured on the single-cylinder run's camera chunks
#: (2026-12-22, this project's 2-core VM): the fisheye image compresses to 0.30 of its size at
#: level 1 and at level 3, at 535 against 146 MB/s; the float32 distance image to 0.60 against
#: 0.53, at 279 against 93 MB/s. Level 3 (zstd's default, the only one ``mcap``'s writer uses)
#: costs 2.2 CPU s of compression per 12 s simulated with images recorded, level 1 0.7; the
#: recorder as a whole takes 0.50-0.53 x the CPU for a 1.09 x file (benchmarks/recording.py).
ZSTD_LEVEL = 1
#: the levels a recording may use (zstd's standard levels; 20-22 need far more memory)
ZSTD_LEVELS = range(1, 20)


def zstd_level_problem(level) -> str | None:
    """What is wrong with ``level`` as a recording's zstd level; None for one of
    :data:`ZSTD_LEVELS` (the check of :class:`Recorder` and of ``record.zstd_level``)."""
    if isinstance(level, bool) or not isinstance(level, int) or level not in ZSTD_LEVELS:
        return f"must be an integer from {ZSTD_LEVELS[0]} to {ZSTD_LEVELS[-1]}, got {level!r}"
    return None


class _LevelledZstd:
    """Stands in for the ``zstandard`` module inside ``mcap.writer``, whose ``Writer``
    compresses every chunk with ``zstandard.compress(data)`` (zstd level 3) and takes no level
    (mcap 1.6). On a :class:`Recorder`'s writer thread, which sets :attr:`local.compressor`,
    a chunk is compressed at that recorder's level; on any other thread exactly as
    ``zstandard.compress`` does. Everything else is the module's own."""

    def __init__(self, module):
        self._module = module
        self.local = threading.local()

    def __getattr__(self, name: str):
        return getattr(self._module, name)

    def compress(self, data, *args, **kwargs) -> bytes:
        compressor = getattr(self.local, "compressor", None)
        if compressor is None or args or kwargs:
            return self._module.compress(data, *args, **kwargs)
        return compressor.compress(data)


if not isinstance(mcap.writer.zstandard, _LevelledZstd):
    mcap.writer.zstandard = _LevelledZstd(zstandard)
_ZSTD: _LevelledZstd = mcap.writer.zstandard


#: the writer thread's name, for Python and for the OS (``/proc/<pid>/task/*/comm``, where
#: the benchmarks' CPU accounting tells the recorder from the loop, benchmarks/cpu.py)
WRITER_THREAD = "mcap-writer"
_PR_SET_NAME = 15


def _name_os_thread(name: str) -> None:
    """Give the calling thread ``name`` in the OS too (Linux ``prctl``, 15 bytes at most;
    elsewhere nothing): Python's thread names stay inside the interpreter."""
    try:
        ctypes.CDLL(None).prctl(_PR_SET_NAME, name.encode()[:15], 0, 0, 0)
    except (OSError, AttributeError):
        pass


class Recorder:
    """Writes samples as they come; :meth:`close` finishes the file (also after errors).

    :meth:`metadata` and :meth:`write` only enqueue; one writer thread adds the records in
    that order. The queue is bounded (backpressure if the disk or compressor falls behind), and
    an error in the writer is raised by the next call or by :meth:`close`.
    """

    def __init__(
        self,
        path: str | Path,
        descriptions: dict[str, ComponentDescription],
        recorded: set[tuple[str, str]] | None = None,
        zstd_level: int = ZSTD_LEVEL,
    ):
        """``recorded``: the (component, output) channels to create; None = every output.
        ``zstd_level``: the chunks' compression level, one of :data:`ZSTD_LEVELS`."""
        problem = zstd_level_problem(zstd_level)
        if problem is not None:
            raise ValueError(f"zstd level {problem}")
        self.zstd_level = int(zstd_level)
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(
            self._stream, compression=CompressionType.ZSTD, chunk_size=4 * 1024 * 1024
        )
        self._writer.start(profile="", library="hector-cosim")
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence = 0
        self.message_count = 0
        for component, description in descriptions.items():
            for name, variable in description.outputs.items():
                if recorded is not None and (component, name) not in recorded:
                    continue
                schema = wire.schema_name(variable)
                if schema not in self._schemas:
                    self._schemas[schema] = self._writer.register_schema(
                        schema, "protobuf", wire.file_descriptor_set(schema)
                    )
                self._channels[(component, name)] = self._writer.register_channel(
                    topic(component, name),
                    "protobuf",
                    self._schemas[schema],
                    {"unit": variable.unit, "type": variable.type_signature()},
                )
        self._closed = False
        self._error: BaseException | None = None
        self._pending: queue.Queue = queue.Queue(maxsize=512)  # ticks
        self._thread = threading.Thread(target=self._drain, name=WRITER_THREAD, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        _name_os_thread(WRITER_THREAD)
        # every chunk is compressed here, the last one in finish() too: at this recorder's level
        _ZSTD.local.compressor = zstandard.ZstdCompressor(level=self.zstd_level)
        while True:
            item = self._pending.get()
            if item is None:  # close(): finish the file (index, summary), also after an error
                try:
                    self._writer.finish()
                except BaseException as error:  # raised by close, see _check
                    self._error = self._error or error
                return
            if self._error is not None:
                continue  # keep draining so producers never block on a dead writer
            try:
                if item[0] == "metadata":
                    self._writer.add_metadata(item[1], item[2])
                else:
                    for channel, log_time, data, publish_time, sequence in item[1]:
                        if not isinstance(data, bytes):  # a Sample encoded here, off the
                            data = data.payload()  # loop, or a published one's bytes
                        self._writer.add_message(
                            channel,
                            log_time=log_time,
                            data=data,
                            publish_time=publish_time,
                            sequence=sequence,
                        )
            except BaseException as error:  # raised in the caller's thread, see _check
                self._error = error

    def _check(self) -> None:
        if self._error is not None:
            raise RuntimeError(f"writing {self.path} failed: {self._error}") from self._error

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._check()
        self._pending.put(("metadata", name, dict(data)))

    def write(
        self,
        component: str,
        variable: str,
        payload: bytes | Sample,
        log_time_ns: int,
        publish_time_ns: int,
    ) -> None:
        """Queue one message: its bytes, or a :class:`~components.samples.Sample` that the
        writer thread encodes."""
        self.write_many([(component, variable, payload, log_time_ns, publish_time_ns)])

    def write_many(self, records: list[tuple[str, str, bytes | Sample, int, int]]) -> None:
        """Queue messages (component, variable, payload, log time, publish time) in this
        order, as one item (a tick's samples)."""
        self._check()
        batch = []
        for component, variable, payload, log_time_ns, publish_time_ns in records:
            self._sequence += 1
            batch.append(
                (
                    self._channels[(component, variable)],
                    int(log_time_ns),
                    payload,
                    int(publish_time_ns),
                    self._sequence,
                )
            )
        self.message_count += len(batch)
        self._pending.put(("messages", batch))

    def close(self) -> None:
        """Write everything still queued, finish the file (index, summary) and close it."""
        if not self._closed:
            self._closed = True
            self._pending.put(None)  # the writer thread finishes the file (index, summary)
            self._thread.join()
            self._stream.close()
            self._check()


def read_messages(
    path: str | Path, topics: list[str] | None = None
) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield (topic, schema name, log_time [ns], payload bytes) in log-time order."""
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            yield channel.topic, schema.name if schema else "", message.log_time, message.data


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}


def descriptions_from_recording(path: str | Path) -> dict[str, ComponentDescription]:
    meta = read_metadata(path)
    return {
        name: ComponentDescription.from_dict(json.loads(text))
        for name, text in meta.get("descriptions", {}).items()
    }


def read_signals(
    path: str | Path, topics: list[str] | None = None
) -> dict[str, list[tuple[int, np.ndarray]]]:
    """Decode a recording: topic -> [(log_time [ns], value as numpy array)] in time order.

    The component descriptions stored in the file say how to decode each channel, so this works
    on any recording without the scenario or the components at hand.
    """
    descriptions = descriptions_from_recording(path)
    values: dict[str, list[tuple[int, np.ndarray]]] = {}
    for name, _, log_time, payload in read_messages(path, topics):
        component, variable = name[1:].split("/")
        decoded = wire.decode(descriptions[component].outputs[variable], payload)
        values.setdefault(name, []).append((log_time, decoded))
    return values
