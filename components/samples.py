"""One sample of a port: its value as an array and as wire bytes, each made only when asked for.

A :class:`Sample` is what travels from a producer to its consumers, the recorder and the live
view. In one process it starts as the array the producer returned and is encoded (once) only if
something needs bytes: the recorder, the live view, a bus publication. From the bus it starts
as the received bytes and is decoded (once) only if something needs the array. Either way the
two forms are the same value: ``decode(encode(a)) == a`` bit for bit for every port kind
(:mod:`components.wire`), which is why a recording does not depend on where its values came
from.

The array of a sample is read-only (``flags.writeable`` off): consumers share it, so one that
writes into its input would change what the others (and the recording) see; it gets numpy's
"assignment destination is read-only" instead.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from components import wire
from components.protocol import Variable


def frozen(array: np.ndarray) -> np.ndarray:
    """``array`` made read-only; a view (which shares memory with something the producer may
    still write) is copied first."""
    if array.base is not None:
        array = array.copy()
    array.flags.writeable = False
    return array


class Sample:
    """A value of ``variable`` at simulated time ``stamp`` [ns], from an array or from bytes."""

    __slots__ = ("variable", "stamp", "_array", "_payload")

    def __init__(
        self,
        variable: Variable,
        stamp: int,
        array: np.ndarray | None = None,
        payload: bytes | None = None,
    ):
        if (array is None) == (payload is None):
            raise ValueError("a sample is made from an array or from bytes, not both or neither")
        self.variable = variable
        self.stamp = int(stamp)
        self._array = None if array is None else frozen(array)
        self._payload = payload

    @property
    def name(self) -> str:
        return self.variable.name

    def array(self) -> np.ndarray:
        """The value, read-only, with the variable's dtype and shape (decoded on first use)."""
        if self._array is None:
            array = wire.decode(self.variable, self._payload)  # fresh memory: no copy needed
            array.flags.writeable = False
            self._array = array
        return self._array

    def payload(self) -> bytes:
        """The wire bytes (:func:`components.wire.encode`, stamped; encoded on first use)."""
        if self._payload is None:
            self._payload = wire.encode(self.variable, self._array, self.stamp)
        return self._payload

    def port(self) -> wire.Port:
        """The sample as a control message's port (name, schema, bytes)."""
        return wire.Port(
            name=self.variable.name, schema=wire.schema_name(self.variable), payload=self.payload()
        )


def stamp_attachment(stamp: int) -> bytes:
    """A published sample's attachment: its simulated time [ns], int64 little-endian."""
    return int(stamp).to_bytes(8, "little", signed=True)


def attachment_stamp(attachment: bytes | None) -> int | None:
    """The sample time in a published sample's attachment (None if it carries none)."""
    if attachment is None or len(attachment) != 8:
        return None
    return int.from_bytes(attachment, "little", signed=True)


class SampleStore:
    """Bytes of published samples by (key, stamp), filled by subscriber callbacks (any thread)
    and taken by whoever needs a named sample: a component its inputs, the recorder what it
    records. :meth:`take` waits (bounded) for a sample that has not arrived yet."""

    def __init__(self) -> None:
        self._samples: dict[str, dict[int, bytes]] = {}
        self._arrived = threading.Condition()

    def put(self, key: str, stamp: int, payload: bytes) -> None:
        with self._arrived:
            self._samples.setdefault(key, {})[int(stamp)] = payload
            self._arrived.notify_all()

    def take(self, key: str, stamp: int, timeout_s: float, forget_older: bool = True) -> bytes:
        """The bytes of ``key``'s sample at ``stamp``, waiting up to ``timeout_s`` for it;
        ``forget_older`` drops the key's earlier samples (a consumer asks for its inputs' stamps
        in time order). TimeoutError names the sample if it does not come."""
        deadline = time.monotonic() + timeout_s
        with self._arrived:
            while True:
                samples = self._samples.get(key)
                if samples is not None and stamp in samples:
                    payload = samples[stamp]
                    if forget_older:
                        for older in [s for s in samples if s < stamp]:
                            del samples[older]
                    return payload
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(
                        f"the sample of {key} at t = {stamp / 1e9:.3f} s did not arrive within "
                        f"{timeout_s:g} s"
                    )
                self._arrived.wait(left)

    def forget_before(self, key: str, stamp: int) -> None:
        """Drop ``key``'s samples older than ``stamp`` (no one will ask for them)."""
        with self._arrived:
            samples = self._samples.get(key)
            if samples:
                for older in [s for s in samples if s < stamp]:
                    del samples[older]

    def __len__(self) -> int:
        with self._arrived:
            return sum(len(samples) for samples in self._samples.values())
