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

Protocol: the SDK's server speaks the Foxglove WebSocket protocol under the subprotocol name
``foxglove.sdk.v1`` only (:data:`SUBPROTOCOL`): a client that offers only the older name
``foxglove.websocket.v1`` gets HTTP 400, and the SDK has no setting to accept it.

Closing is bounded (:meth:`LiveView.close`, :data:`CLOSE_S`): clients get :data:`GRACE_S` to take
their close frame, then the connections still open are cut (a client that stopped reading would
otherwise hold the SDK's ``stop()`` forever), and a server that still has not stopped is left to
end with the process. A lost client's failed sends are logged as one line, not one per queued
message (:class:`_OneLinePerClient`).

The recordings stay on the ``mcap`` package: the SDK's MCAP writer took 1.25 x as long for the
messages of a closed loop and cannot set a message's publish time (``benchmarks/mcap_writers.py``).
"""

from __future__ import annotations

import logging
import os
import re
import socket
import sys
import threading
import time

from components.sdk import wire
from components.sdk.protocol import ComponentDescription
from orchestrator.recording.mcap_file import topic

#: messages the SDK keeps per client before it drops the oldest (about 1 s of a full run)
CLIENT_BACKLOG = 256
#: the WebSocket subprotocol the SDK's server accepts (it refuses ``foxglove.websocket.v1``)
SUBPROTOCOL = "foxglove.sdk.v1"
#: what the start line says about the protocol
PROTOCOL_NOTE = (
    f"Foxglove: Open connection, Foxglove WebSocket; subprotocol {SUBPROTOCOL}, clients "
    "offering only foxglove.websocket.v1 are refused"
)
#: longest time [s] :meth:`LiveView.close` takes, whatever the clients do
CLOSE_S = 2.0
#: time [s] connected clients get to take their close frame before their connections are cut
GRACE_S = 0.5
#: the SDK's logger of a client connection's send and receive errors
SDK_CLIENT_LOGGER = "foxglove.websocket.connected_client.poller"


class _OneLinePerClient(logging.Filter):
    """Passes a client's first send or receive error and drops the rest of that client's
    (the SDK logs one per message queued for it: 256 lines for a client reset mid-run)."""

    PATTERN = re.compile(r"^Error (?:sending message to|receiving from) client (\S+?):? (.*)$")

    def __init__(self):
        super().__init__()
        self.reported: set[str] = set()
        self.suppressed = 0  # lines dropped

    def filter(self, record: logging.LogRecord) -> bool:
        match = self.PATTERN.match(record.getMessage())
        if match is None:
            return True
        client, reason = match.groups()
        if client in self.reported:
            self.suppressed += 1
            return False
        self.reported.add(client)
        record.msg, record.args = f"live view: lost client {client} ({reason})", ()
        return True


#: installed once per process on :data:`SDK_CLIENT_LOGGER`
_CLIENT_ERRORS = _OneLinePerClient()


class LiveView:
    """Foxglove WebSocket server of a run's outputs; :meth:`publish` from the run's thread."""

    PROTOCOL_NOTE = PROTOCOL_NOTE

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
        self.cut = 0  # connections cut by the last close (clients that did not let go)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def start(self, timeout_s: float = 10.0) -> None:
        """Listen and advertise every channel; RuntimeError if the address cannot be used."""
        import foxglove

        client_errors = logging.getLogger(SDK_CLIENT_LOGGER)
        if _CLIENT_ERRORS not in client_errors.filters:
            client_errors.addFilter(_CLIENT_ERRORS)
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

    def close(self, timeout_s: float = CLOSE_S) -> None:
        """Stop serving within ``timeout_s`` [s], whatever the clients do.

        The clients are told the server stops; those still connected after :data:`GRACE_S`
        (e.g. one that subscribed and stopped reading, whose unsent data the SDK's ``stop()``
        would wait on forever) have their connections cut, which frees their queues. A server
        that still has not stopped by then is left to end with the process. Ctrl-C ends the
        wait at once (KeyboardInterrupt)."""
        if self._server is None:
            return
        server, self._server = self._server, None
        deadline = time.monotonic() + timeout_s
        self._stop.set()
        self._wake.set()
        if self._thread.is_alive():
            self._thread.join(timeout=max(0.0, deadline - time.monotonic()))
        for channel in self._sdk_channels.values():
            channel.close()
        # stop() waits for every client's task; in its own thread the wait is bounded here
        stopper = threading.Thread(target=server.stop, name="live-view-stop", daemon=True)
        stopper.start()
        stopper.join(timeout=max(0.0, min(GRACE_S, deadline - time.monotonic())))
        if stopper.is_alive():
            self.cut = self._cut_connections()
            stopper.join(timeout=max(0.0, deadline - time.monotonic()))
        if stopper.is_alive():
            print(
                f"live view: the server did not stop within {timeout_s:g} s; "
                "it ends with the process",
                file=sys.stderr,
                flush=True,
            )

    def _cut_connections(self) -> int:
        """Shut down (both directions) this process's TCP connections accepted on the live
        view's port; the number cut. The SDK's sends on them fail at once, so its client
        tasks end. Found through the process's descriptors (``/proc/self/fd``, else
        ``/dev/fd``); each is checked to be a connected stream socket on our port."""
        folder = "/proc/self/fd" if os.path.isdir("/proc/self/fd") else "/dev/fd"
        try:
            descriptors = [int(name) for name in os.listdir(folder)]
        except OSError:
            return 0
        cut = 0
        for descriptor in descriptors:
            try:
                if folder == "/proc/self/fd" and not os.readlink(
                    f"{folder}/{descriptor}"
                ).startswith("socket:"):
                    continue
                connection = socket.socket(fileno=descriptor)
            except OSError:
                continue  # closed meanwhile, or not a socket
            try:
                if (
                    connection.family in (socket.AF_INET, socket.AF_INET6)
                    and connection.type == socket.SOCK_STREAM
                    and connection.getsockname()[1] == self.port
                ):
                    connection.getpeername()  # OSError for the listening socket
                    connection.shutdown(socket.SHUT_RDWR)
                    cut += 1
            except OSError:
                pass
            finally:
                connection.detach()  # the descriptor stays the SDK's
        return cut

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
