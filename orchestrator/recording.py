"""MCAP recording of every signal sample of a run, in the bus's own protobuf bytes.

One channel per component output, topic ``/<component>/<variable>``, message encoding
``protobuf``, schema = the message's FileDescriptorSet (``foxglove.RawImage``,
``foxglove.PoseInFrame`` or ``hector.Tensor``), ``log_time`` = the sample's simulated time [ns],
``publish_time`` = the simulated time of the step that produced it. Metadata records hold the
scenario text, the run settings and every component description, so a recording explains itself.
Foxglove opens the file as it is.

Writing (encoding a sample that came as an array, and zstd compression) happens on a background
thread fed in call order, so the file is the same as if written inline while the lockstep loop
does not wait for the compressor.
"""

from __future__ import annotations

import json
import queue
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np
from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer

from components import wire
from components.protocol import ComponentDescription
from components.samples import Sample


def topic(component: str, variable: str) -> str:
    return f"/{component}/{variable}"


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
    ):
        """``recorded``: the (component, output) channels to create; None = every output."""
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
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while True:
            item = self._pending.get()
            if item is None:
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
            self._pending.put(None)
            self._thread.join()
            try:
                self._writer.finish()
            finally:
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
