"""MCAP recording of every signal sample of a run, in the bus's own protobuf bytes.

One channel per component output, topic ``/<component>/<variable>``, message encoding
``protobuf``, schema = the message's FileDescriptorSet (``foxglove.RawImage``,
``foxglove.PoseInFrame`` or ``hector.Tensor``), ``log_time`` = the sample's simulated time [ns],
``publish_time`` = the simulated time of the step that produced it. Metadata records hold the
scenario text, the run settings and every component description, so a recording explains itself.
Foxglove opens the file as it is.

Messages are written in log-time order (``mcap doctor --strict-message-order`` is clean): a
tick's samples are queued with the time through which the recording is complete
(:meth:`Recorder.write_many`'s ``complete_ns``, the tick's time, since every later step stamps
its outputs at or after its own time), and those stamped later (a camera frame stamped a period
ahead) wait until the recording has reached them; ties keep the order they were queued in. A
chunk is only ever closed there, so the complete chunks of a file cut short (a killed run, a
full disk) hold exactly the samples stamped up to some tick: :func:`read_messages` and the
other readers take such a file up to its last complete chunk, with a :class:`SalvageWarning`,
and :func:`recover` rewrites it as a complete MCAP.

Writing (encoding a sample that came as an array, and zstd compression) happens on a background
thread fed in call order, so the file is the same as if written inline while the lockstep loop
does not wait for the compressor. The chunks are compressed at zstd level :data:`ZSTD_LEVEL`
(``record.zstd_level`` in a scenario), not at zstd's default 3: the same messages, a file
about 9 % larger, and a third of the compressor's time (docs/performance.md, "Where the closed loop's time
goes").
"""

from __future__ import annotations

import ctypes
import heapq
import json
import math
import os
import queue
import struct
import threading
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import mcap.writer
import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from components.sdk import wire
from components.sdk.problems import SalvageWarning
from components.sdk.protocol import ComponentDescription
from components.sdk.samples import Sample
from orchestrator.engine.faults import RecordingError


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
#: a chunk is closed at the first tick at which it holds this many message bytes, or spans
#: :data:`CHUNK_SPAN_NS` of simulated time (a run without images writes ~50 kB per simulated
#: second: a killed one keeps all but its last 10 s, not nothing)
CHUNK_BYTES = 4 * 1024 * 1024
CHUNK_SPAN_NS = 10_000_000_000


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
        # chunks are closed by the writer thread at the times the recording is complete
        # through (see the module docstring), never by the mcap writer in mid-tick
        self._writer = Writer(self._stream, compression=CompressionType.ZSTD, chunk_size=2**62)
        self._waiting: list[tuple[int, int, tuple]] = []  # (log time, sequence, message)
        self._chunk_bytes = 0
        self._chunk_start_ns: int | None = None  # the log time of the chunk's first message
        self._complete_bytes = 0  # the file's size up to its last complete record, on disk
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
                if self._error is not None:
                    return  # the file was cut back to its last complete record
                try:
                    self._release(math.inf)
                    self._writer.finish()
                    self._stream.flush()
                except BaseException as error:  # raised by close, see _check
                    self._error = error
                    if isinstance(error, OSError):
                        self._cut_to_complete()
                return
            if self._error is not None:
                continue  # keep draining so producers never block on a dead writer
            try:
                if item[0] == "metadata":
                    self._writer.add_metadata(item[1], item[2])
                    self._stream.flush()
                    self._complete_bytes = self._stream.tell()
                else:
                    for message in item[1]:
                        heapq.heappush(self._waiting, (message[1], message[4], message))
                    self._release(item[2])
            except BaseException as error:  # raised in the caller's thread, see _check
                self._error = error
                if isinstance(error, OSError):
                    self._cut_to_complete()

    def _release(self, complete_ns: float) -> None:
        """Write the waiting messages stamped at or before ``complete_ns`` in log-time order,
        then close the chunk if it has grown past :data:`CHUNK_BYTES` or
        :data:`CHUNK_SPAN_NS` (writer thread)."""
        while self._waiting and self._waiting[0][0] <= complete_ns:
            channel, log_time, data, publish_time, sequence = heapq.heappop(self._waiting)[2]
            if not isinstance(data, bytes):  # a Sample encoded here, off the
                data = data.payload()  # loop, or a published one's bytes
            self._writer.add_message(
                channel, log_time=log_time, data=data, publish_time=publish_time, sequence=sequence
            )
            self._chunk_bytes += len(data)
            if self._chunk_start_ns is None:
                self._chunk_start_ns = log_time
        long = (
            self._chunk_start_ns is not None
            and math.isfinite(complete_ns)  # (write(): no tick to close a chunk at)
            and complete_ns - self._chunk_start_ns >= CHUNK_SPAN_NS
        )
        if self._chunk_bytes >= CHUNK_BYTES or long:
            self._writer.flush()  # closes the chunk: complete through ``complete_ns``
            self._chunk_bytes, self._chunk_start_ns = 0, None
            self._complete_bytes = self._stream.tell()  # on disk (flush() flushed the stream)

    def _cut_to_complete(self) -> None:
        """After a failed write (a full disk): close the file and cut it back to its last
        complete record, which frees the space the broken chunk took (room for the run's
        summary) and leaves a file every reader takes up to that point."""
        try:
            self._stream.close()  # flushing what is buffered may fail again; closed anyway
        except OSError:
            pass
        try:
            os.truncate(self.path, self._complete_bytes)
        except OSError:
            pass

    def _check(self) -> None:
        if self._error is not None:
            error = self._error
            reason = getattr(error, "strerror", None) or str(error)
            raise RecordingError(f"writing {self.path} failed: {reason}") from error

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
        """Queue one message: its bytes, or a :class:`~components.sdk.samples.Sample` that the
        writer thread encodes."""
        self.write_many([(component, variable, payload, log_time_ns, publish_time_ns)])

    def write_many(
        self,
        records: list[tuple[str, str, bytes | Sample, int, int]],
        complete_ns: float = math.inf,
    ) -> None:
        """Queue messages (component, variable, payload, log time, publish time), as one item
        (a tick's samples). ``complete_ns``: no message queued later has a log time before it
        (a tick's time), so the ones stamped up to it are written now, in log-time order, and
        those stamped later wait for it; the default writes everything queued so far."""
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
        self._pending.put(("messages", batch, complete_ns))

    def close(self) -> None:
        """Write everything still queued, finish the file (index, summary) and close it."""
        if not self._closed:
            self._closed = True
            self._pending.put(None)  # the writer thread finishes the file (index, summary)
            self._thread.join()
            if not self._stream.closed:
                try:
                    self._stream.close()
                except OSError as error:  # a full disk
                    self._error = self._error or error
                    self._cut_to_complete()
            self._check()


#: the 8 bytes an MCAP file starts and ends with
MCAP_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class Salvage:
    """What a recording cut short still holds: its records up to the last complete chunk.

    ``message_count`` messages, the last stamped ``through_ns`` [ns] (None if none); of them,
    ``messages`` keeps those of the topics asked for (topic, schema name, log time [ns],
    payload, publish time [ns], sequence) in file order, which is log-time order for this
    project's recordings; ``metadata`` by name; ``read_bytes`` of ``size_bytes`` are those
    records."""

    path: Path
    messages: list[tuple[str, str, int, bytes, int, int]]
    message_count: int
    through_ns: int | None
    metadata: dict[str, dict[str, str]]
    read_bytes: int
    size_bytes: int

    def describe(self) -> str:
        """One line: what was read of the file, and how to make it complete."""
        read = (
            "no complete chunk"
            if self.through_ns is None
            else f"{self.message_count} messages, every one up to t = {self.through_ns / 1e9:.3f} s"
        )
        return (
            f"{self.path} has no end (its run was killed, or its disk filled): read {read} "
            f"({self.read_bytes} of {self.size_bytes} bytes); `hector recover {self.path}` "
            "rewrites it as a complete MCAP"
        )


def is_finished(path: str | Path) -> bool:
    """Whether an MCAP file ends with its footer and closing magic (a finished recording)."""
    with open(path, "rb") as stream:
        if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            return False
        size = stream.seek(0, os.SEEK_END)
        if size < 2 * len(MCAP_MAGIC):
            return False
        stream.seek(size - len(MCAP_MAGIC))
        return stream.read() == MCAP_MAGIC


def _complete_records(stream: BinaryIO, read_bytes: list[int]) -> Iterator:
    """The MCAP records of ``stream`` (from its start) up to the end of its last complete one,
    chunks opened into their records; ``read_bytes[0]`` is kept at the end of the last
    complete record read (a chunk's messages end where the chunk ends). ValueError if it is
    not an MCAP file at all."""
    from mcap.exceptions import McapError
    from mcap.records import Message
    from mcap.stream_reader import StreamReader

    if stream.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
        raise ValueError(f"{stream.name}: not an MCAP file (it does not start with MCAP's magic)")
    stream.seek(0)
    try:
        for record in StreamReader(stream, validate_crcs=True).records:
            if isinstance(record, Message):
                read_bytes[0] = max(read_bytes[0], stream.tell())
            else:
                read_bytes[0] = stream.tell()
            yield record
    except (McapError, EOFError, ValueError, KeyError, struct.error, zstandard.ZstdError):
        return  # the file ends inside a record (or a chunk is damaged): stop before it


def _schema_fields(schemas: dict, channel) -> tuple[str, str, bytes]:
    """(name, encoding, data) of a channel's schema among those read so far."""
    schema = schemas.get(channel.schema_id)
    return (schema.name, schema.encoding, schema.data) if schema else ("", "", b"")


def salvage(path: str | Path, topics: list[str] | None = None) -> Salvage:
    """Read an MCAP file record by record up to the end of its last complete record (the
    complete chunks of a recording cut short; the whole of a finished one), keeping the
    messages of ``topics`` (None: all; ``[]``: none, only their count and last stamp).
    ValueError if it is not an MCAP file at all."""
    from mcap.records import Channel, Message, Metadata, Schema

    path = Path(path)
    wanted = None if topics is None else set(topics)
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str]] = {}  # id -> (topic, schema name)
    messages: list[tuple[str, str, int, bytes, int, int]] = []
    metadata: dict[str, dict[str, str]] = {}
    count, through, read_bytes = 0, None, [0]
    with open(path, "rb") as stream:
        for record in _complete_records(stream, read_bytes):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = (record.topic, _schema_fields(schemas, record)[0])
            elif isinstance(record, Message) and record.channel_id in channels:
                count += 1
                through = record.log_time if through is None else max(through, record.log_time)
                name, schema = channels[record.channel_id]
                if wanted is None or name in wanted:
                    messages.append(
                        (name, schema, record.log_time, bytes(record.data),
                         record.publish_time, record.sequence)
                    )  # fmt: skip
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
    return Salvage(path, messages, count, through, metadata, read_bytes[0], path.stat().st_size)


def _salvaged(path: str | Path, topics: list[str] | None, stacklevel: int = 3) -> Salvage:
    """:func:`salvage` of a file that :func:`is_finished` says has no end, with its one-line
    :class:`SalvageWarning`."""
    found = salvage(path, topics)
    warnings.warn(found.describe(), SalvageWarning, stacklevel=stacklevel)
    return found


def read_messages(
    path: str | Path, topics: list[str] | None = None
) -> Iterator[tuple[str, str, int, bytes]]:
    """Yield (topic, schema name, log_time [ns], payload bytes) in log-time order. A file
    without its end is read up to its last complete chunk (:class:`SalvageWarning`)."""
    if not is_finished(path):
        found = _salvaged(path, topics).messages
        found.sort(key=lambda m: m[2])  # stable: ties in file order, as the indexed reader
        for name, schema, log_time, data, _, _ in found:
            yield name, schema, log_time, data
        return
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            yield channel.topic, schema.name if schema else "", message.log_time, message.data


def read_metadata(path: str | Path) -> dict[str, dict[str, str]]:
    """The metadata records by name; of a file without its end, those before its cut."""
    if not is_finished(path):
        return _salvaged(path, []).metadata
    with open(path, "rb") as stream:
        reader = make_reader(stream)
        return {m.name: dict(m.metadata) for m in reader.iter_metadata()}


def copy_mcap(
    source: Path,
    target: BinaryIO,
    compression: CompressionType = CompressionType.ZSTD,
    channel_metadata=None,
    metadata=None,
) -> tuple[Writer, Salvage]:
    """Copy the MCAP file ``source`` up to the end of its last complete record (all of it if
    it is finished) to ``target``, record by record as they are read: header, schemas,
    channels, messages (log time, publish time, sequence, bytes) in the file's order, and
    metadata, chunked anew with ``compression``. ``channel_metadata(topic)`` gives entries to
    add to a channel's metadata; ``metadata(name, data)`` what to write for a metadata record
    (None: leave it out). Returns the writer, not finished (the caller may add records, then
    calls its ``finish()``), and what was read (its messages not kept)."""
    from mcap.records import Channel, Header, Message, Metadata, Schema

    schemas: dict[int, Schema] = {}
    schema_ids: dict[tuple[str, str, bytes], int] = {}
    channel_ids: dict[int, int] = {}
    found: dict[str, dict[str, str]] = {}
    count, through, read_bytes = 0, None, [0]
    writer = Writer(target, compression=compression, chunk_size=CHUNK_BYTES)
    with open(source, "rb") as stream:
        for record in _complete_records(stream, read_bytes):
            if isinstance(record, Header):
                writer.start(profile=record.profile, library=record.library)
            elif isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel) and record.id not in channel_ids:  # (the summary
                key = _schema_fields(schemas, record)  # repeats a finished file's channels)
                if key not in schema_ids:
                    schema_ids[key] = writer.register_schema(*key)
                extra = channel_metadata(record.topic) if channel_metadata else {}
                channel_ids[record.id] = writer.register_channel(
                    record.topic,
                    record.message_encoding,
                    schema_ids[key],
                    {**record.metadata, **extra},
                )
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                count += 1
                through = record.log_time if through is None else max(through, record.log_time)
                writer.add_message(
                    channel_ids[record.channel_id],
                    log_time=record.log_time,
                    data=bytes(record.data),
                    publish_time=record.publish_time,
                    sequence=record.sequence,
                )
            elif isinstance(record, Metadata):
                found[record.name] = dict(record.metadata)
                data = metadata(record.name, found[record.name]) if metadata else found[record.name]
                if data is not None:
                    writer.add_metadata(record.name, data)
    size = Path(source).stat().st_size
    return writer, Salvage(Path(source), [], count, through, found, read_bytes[0], size)


def recover(path: str | Path, out: str | Path) -> Salvage:
    """Write what a recording cut short still holds as a complete MCAP file ``out``
    (:func:`copy_mcap`: the same channels, schemas, metadata and messages in the file's order,
    which is log-time order for this project's recordings, chunk by chunk as they are read),
    plus a metadata record ``recovered`` saying from what. Returns what was read."""
    path = Path(path)
    with open(out, "wb") as target:
        writer, found = copy_mcap(path, target)
        writer.add_metadata(
            "recovered",
            {
                "from": path.name,
                "messages": str(found.message_count),
                "through_ns": "" if found.through_ns is None else str(found.through_ns),
                "read_bytes": str(found.read_bytes),
                "size_bytes": str(found.size_bytes),
            },
        )
        writer.finish()
    return found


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
