"""One sample of a port: its value as an array and as wire bytes, each made only when asked for.

A :class:`Sample` is what travels from a producer to its consumers, the recorder and the live
view. In one process it starts as the array the producer returned and is encoded (once) only if
something needs bytes: the recorder, the live view, a bus publication. From the bus it starts
as the received bytes and is decoded (once) only if something needs the array. Either way the
two forms are the same value: ``decode(encode(a)) == a`` bit for bit for every port kind
(:mod:`components.sdk.wire`), which is why a recording does not depend on where its values came
from.

The array of a sample is read-only (``flags.writeable`` off): consumers share it, so one that
writes into its input would change what the others (and the recording) see; it gets numpy's
"assignment destination is read-only" instead.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from components.sdk import wire
from components.sdk.protocol import Variable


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
        """The wire bytes (:func:`components.sdk.wire.encode`, stamped; encoded on first use)."""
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


#: what follows the stamp in the attachment of an end notice (:func:`end_attachment`)
_END = b"end"


def end_attachment(stamp: int) -> bytes:
    """The attachment of an end notice on an output key: no sample at or after ``stamp`` [ns]
    will be published there (the producer's step at ``stamp`` failed); the notice's payload is
    the reason, UTF-8. Eleven bytes, so :func:`attachment_stamp` leaves it out."""
    return stamp_attachment(stamp) + _END


def attachment_end(attachment: bytes | None) -> int | None:
    """The stamp of an end notice's attachment (None if it is not one)."""
    if attachment is None or len(attachment) != 8 + len(_END) or not attachment.endswith(_END):
        return None
    return attachment_stamp(attachment[:8])


class SampleEnded(RuntimeError):
    """A sample that will not come: its producer failed before it or is gone."""


def sample_ended(key: str, stamp: int, reason: str) -> SampleEnded:
    """The error of a wait for ``key``'s sample at ``stamp`` [ns] that will not come."""
    return SampleEnded(f"the sample of {key} at t = {stamp / 1e9:.3f} s will not come: {reason}")


def sample_timeout(key: str, stamp: int, timeout_s: float) -> TimeoutError:
    """The error of a wait for ``key``'s sample at ``stamp`` [ns] that did not end in time."""
    return TimeoutError(
        f"the sample of {key} at t = {stamp / 1e9:.3f} s did not arrive within {timeout_s:g} s"
    )


class SampleStore:
    """Bytes of published samples by (key, stamp), filled from the subscriptions (any thread:
    the recorder's callbacks, a component's :class:`components.sdk.bus.InputChannels`) and taken
    by whoever needs a named sample: a component its inputs, the recorder what it records.
    :meth:`take` waits (bounded) for a sample that has not arrived yet, and no longer than
    until the key is ended (:meth:`end`, :meth:`gone`)."""

    def __init__(self) -> None:
        self._samples: dict[str, dict[int, bytes]] = {}
        self._ended: dict[str, tuple[int, str]] = {}  # key -> (first stamp that won't come, why)
        self._gone: dict[str, str] = {}  # key -> why: its producer is gone (until it is back)
        self._arrived = threading.Condition()

    def put(self, key: str, stamp: int, payload: bytes) -> None:
        with self._arrived:
            self._samples.setdefault(key, {})[int(stamp)] = payload
            self._arrived.notify_all()

    def take(self, key: str, stamp: int, timeout_s: float, forget_older: bool = True) -> bytes:
        """The bytes of ``key``'s sample at ``stamp``, waiting up to ``timeout_s`` for it;
        ``forget_older`` drops the key's earlier samples (a consumer asks for its inputs' stamps
        in time order). TimeoutError names the sample if it does not come in time,
        :class:`SampleEnded` at once if the key has ended before it."""
        deadline = time.monotonic() + timeout_s
        with self._arrived:
            while True:
                payload = self._find(key, stamp, forget_older)
                if payload is not None:
                    return payload
                left = deadline - time.monotonic()
                if left <= 0:
                    raise sample_timeout(key, stamp, timeout_s)
                self._arrived.wait(left)

    def poll(self, key: str, stamp: int, forget_older: bool = True) -> bytes | None:
        """:meth:`take` without waiting: the bytes if the sample is here, else None
        (:class:`SampleEnded` if it will not come)."""
        with self._arrived:
            return self._find(key, stamp, forget_older)

    def _find(self, key: str, stamp: int, forget_older: bool) -> bytes | None:
        samples = self._samples.get(key)
        if samples is not None and stamp in samples:
            payload = samples[stamp]
            if forget_older:
                for older in [s for s in samples if s < stamp]:
                    del samples[older]
            return payload
        # a failed step's end notice names the reason for the stamps it covers, also once its
        # producer has gone (which follows it; which of the two a consumer sees first depends
        # on when it empties its channel); earlier stamps end with the producer's going
        ended = self._ended.get(key)
        if ended is not None and stamp >= ended[0]:
            reason = ended[1]
        else:
            reason = self._gone.get(key)
        if reason is not None:
            raise sample_ended(key, stamp, reason)
        return None

    def end(self, key: str, from_stamp: int, reason: str) -> None:
        """No sample of ``key`` at or after ``from_stamp`` [ns] will come (its producer's step
        failed); a waiting :meth:`take` of one raises :class:`SampleEnded` now."""
        with self._arrived:
            earlier = self._ended.get(key)
            if earlier is None or from_stamp < earlier[0]:
                self._ended[key] = (int(from_stamp), reason)
            self._arrived.notify_all()

    def gone(self, key: str, reason: str) -> None:
        """``key``'s producer is gone: no sample that has not arrived will come (until
        :meth:`resume`); a waiting :meth:`take` raises :class:`SampleEnded` now."""
        with self._arrived:
            self._gone[key] = reason
            self._arrived.notify_all()

    def resume(self, key: str) -> None:
        """Undo :meth:`gone`: the producer is back (its token answers again). An end from a
        failed step stays."""
        with self._arrived:
            self._gone.pop(key, None)

    def ended(self, key: str) -> str | None:
        """Why ``key`` has ended (its producer gone, or a failed step), None if it has not."""
        with self._arrived:
            if key in self._gone:
                return self._gone[key]
            ended = self._ended.get(key)
            return ended[1] if ended is not None else None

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
