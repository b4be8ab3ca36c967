"""Live view: a run served on a Foxglove WebSocket while it runs (``hector run --live``).

One channel per recorded output, named and typed as in the MCAP recording (topic
``/<component>/<variable>``, protobuf, the same FileDescriptorSet schemas), so the Foxglove app
shows camera frames, nearness maps, poses and plots of any scalar. The server runs on its own
thread with its own asyncio loop; the lockstep loop only puts each new payload into a slot that
holds the latest sample per channel (O(1), never waits), and a sender task forwards the slots
to subscribed clients: a slow viewer skips samples instead of slowing the run. It listens on
127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import asyncio
import logging
import threading
import warnings
from base64 import b64encode

from components import wire
from components.protocol import ComponentDescription
from orchestrator.recording import topic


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
        self.channels: dict[tuple[str, str], dict] = {}
        for component, description in descriptions.items():
            for variable_name, variable in description.outputs.items():
                if recorded is not None and (component, variable_name) not in recorded:
                    continue
                schema = wire.schema_name(variable)
                self.channels[(component, variable_name)] = {
                    "topic": topic(component, variable_name),
                    "encoding": "protobuf",
                    "schemaName": schema,
                    "schema": b64encode(wire.file_descriptor_set(schema)).decode("ascii"),
                    "schemaEncoding": "protobuf",
                }
        self._latest: dict[tuple[str, str], tuple[int, bytes]] = {}
        self._lock = threading.Lock()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._serve, name="live-view", daemon=True)
        self.dropped = 0  # samples replaced before they could be sent

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def start(self, timeout_s: float = 10.0) -> None:
        self._thread.start()
        if not self._ready.wait(timeout_s) or self._error is not None:
            raise RuntimeError(f"live view could not listen on {self.url}: {self._error}")

    def publish(self, component: str, variable: str, payload: bytes, t_ns: int) -> None:
        """Offer a sample (non-blocking; the newer sample of a channel replaces the older)."""
        key = (component, variable)
        if key not in self.channels or self._loop is None:
            return
        with self._lock:
            if key in self._latest:
                self.dropped += 1
            self._latest[key] = (int(t_ns), payload)
        self._loop.call_soon_threadsafe(self._wake.set)

    def close(self) -> None:
        if self._loop is not None and self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=10)

    def _serve(self) -> None:
        self._stop = None
        try:
            asyncio.run(self._main())
        except BaseException as error:  # reported by start() or lost after the run
            self._error = error
            self._ready.set()

    async def _main(self) -> None:
        with warnings.catch_warnings():  # foxglove-websocket uses websockets' legacy server
            warnings.simplefilter("ignore", DeprecationWarning)
            from foxglove_websocket.server import FoxgloveServer
        logger = logging.getLogger("hector.live")
        logger.setLevel(logging.WARNING)
        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        self._stop = asyncio.Event()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            server = FoxgloveServer(self.host, self.port, self.name, logger=logger)
            server.start()
            await server.wait_opened()
        ids = {key: await server.add_channel(channel) for key, channel in self.channels.items()}
        self._ready.set()
        try:
            while not self._stop.is_set():
                waiter = asyncio.ensure_future(self._wake.wait())
                stopper = asyncio.ensure_future(self._stop.wait())
                await asyncio.wait({waiter, stopper}, return_when=asyncio.FIRST_COMPLETED)
                waiter.cancel()
                stopper.cancel()
                self._wake.clear()
                with self._lock:
                    batch, self._latest = self._latest, {}
                for key, (t_ns, payload) in batch.items():
                    try:
                        await server.send_message(ids[key], t_ns, payload)
                    except Exception:  # a client that went away mid-send
                        pass
        finally:
            server.close()
            await server.wait_closed()
