"""Live view: a run served on a Foxglove WebSocket while it runs (``hector run --live``).

Built on the Foxglove SDK (``foxglove-sdk``: its WebSocket server, channels and schemas). One
channel per recorded output, named and typed as in the MCAP recording (topic
``/<component>/<variable>``, protobuf, the same FileDescriptorSet schemas), so the Foxglove app
shows camera frames, nearness maps, poses and plots of any scalar. The lockstep loop only puts
each new payload into a slot that holds the latest sample per channel (O(1), never waits); a
sender thread hands the slots to the SDK, which queues them per client (and drops what a client
is too slow to take): a slow viewer skips samples instead of slowing the run. Channels without a
subscribed client cost nothing but the slot. The server listens on 127.0.0.1 unless told
otherwise, and lives in its own SDK context, so nothing else of the process is served.

The recordings stay on the ``mcap`` package: the SDK's MCAP writer took 1.25 x as long for the
messages of a closed loop and cannot set a message's publish time (``benchmarks/mcap_writers.py``).
"""

from __future__ import annotations

import threading

from components import wire
from components.protocol import ComponentDescription
from orchestrator.recording import topic

#: messages the SDK keeps per client before it drops the oldest (about 1 s of a full run)
CLIENT_BACKLOG = 256


class LiveView:
    """Foxglove WebSocket server of a run's outputs; :meth:`publish` from the run's thread."""

    def __init__(
        self,
        descriptions: dict[str, ComponentDescription],
        recorded: set[tuple[str, str]] | None = None,
        host: str = "127.0.0.1",
        port: int = 8765,
        name: str = "hector-cosim",
    ):
        self.host, self.port, self.name = host, port, name
        #: (component, output) -> (topic, schema name, FileDescriptorSet bytes)
        self.channels: dict[tuple[str, str], tuple[str, str, bytes]] = {}
        for component, description in descriptions.items():
            for variable_name, variable in description.outputs.items():
                if recorded is not None and (component, variable_name) not in recorded:
                    continue
                schema = wire.schema_name(variable)
                self.channels[(component, variable_name)] = (
                    topic(component, variable_name),
                    schema,
                    wire.file_descriptor_set(schema),
                )
        self._latest: dict[tuple[str, str], tuple[int, bytes]] = {}
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._server = None
        self._sdk_channels: dict = {}
        self._thread = threading.Thread(target=self._send, name="live-view", daemon=True)
        self.dropped = 0  # samples replaced in their slot before they could be sent

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def start(self, timeout_s: float = 10.0) -> None:
        """Listen and advertise every channel; RuntimeError if the address cannot be used."""
        import foxglove

        self._context = context = foxglove.Context()  # kept: the channels live in it
        try:
            self._server = foxglove.start_server(
                name=self.name,
                host=self.host,
                port=self.port,
                context=context,
                message_backlog_size=CLIENT_BACKLOG,
            )
        except Exception as error:  # the SDK raises its own error for a busy or bad address
            raise RuntimeError(f"live view could not listen on {self.url}: {error}") from None
        self.port = self._server.port
        for key, (name, schema, data) in self.channels.items():
            self._sdk_channels[key] = foxglove.Channel(
                name,
                schema=foxglove.Schema(name=schema, encoding="protobuf", data=data),
                message_encoding="protobuf",
                context=context,
            )
        self._thread.start()

    def publish(self, component: str, variable: str, payload: bytes, t_ns: int) -> None:
        """Offer a sample (non-blocking; the newer sample of a channel replaces the older)."""
        key = (component, variable)
        if key not in self.channels or self._server is None:
            return
        with self._lock:
            if key in self._latest:
                self.dropped += 1
            self._latest[key] = (int(t_ns), payload)
        self._wake.set()

    def close(self) -> None:
        if self._server is None:
            return
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=10)
        for channel in self._sdk_channels.values():
            channel.close()
        self._server.stop()
        self._server = None

    def _send(self) -> None:
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                batch, self._latest = self._latest, {}
            for key, (t_ns, payload) in batch.items():
                channel = self._sdk_channels[key]
                if channel.has_sinks():
                    channel.log(payload, log_time=t_ns)
