"""The samples a consumer is given: each output's history with zero-order hold, the start
values used before a producer's first sample, the set-up requests, and the data plane's
references to samples that went producer -> consumer on the bus (:class:`Published`)."""

from __future__ import annotations

import bisect
import json

import numpy as np

from components.sdk import wire
from components.sdk.samples import Sample, SampleStore
from orchestrator.scenario.graph import Plan


class History:
    """Samples of one output: sorted stamps and payloads, with zero-order-hold lookup."""

    __slots__ = ("stamps", "payloads", "keep_ns")

    def __init__(self, keep_ns: int):
        self.stamps: list[int] = []
        self.payloads: list[bytes] = []
        self.keep_ns = keep_ns

    def add(self, stamp: int, payload: bytes) -> None:
        if self.stamps and stamp <= self.stamps[-1]:
            # the same stamp again (e.g. setup value then a feedthrough step at t0): replace
            index = bisect.bisect_left(self.stamps, stamp)
            if index < len(self.stamps) and self.stamps[index] == stamp:
                self.payloads[index] = payload
                return
            self.stamps.insert(index, stamp)
            self.payloads.insert(index, payload)
            return
        self.stamps.append(stamp)
        self.payloads.append(payload)

    def at(self, t_ns: int) -> bytes | None:
        index = bisect.bisect_right(self.stamps, t_ns) - 1
        return self.payloads[index] if index >= 0 else None

    def prune(self, now_ns: int) -> None:
        """Forget samples no consumer can still ask for (keeps the last one before the horizon)."""
        horizon = now_ns - self.keep_ns
        index = bisect.bisect_right(self.stamps, horizon) - 1
        if index > 0:
            del self.stamps[:index]
            del self.payloads[:index]


#: an output at least this big [bytes] (and every image) goes from producer to consumer on
#: its key only (the data plane); smaller ones travel in the replies and step queries
LARGE_BYTES = 16384


def is_large(variable) -> bool:
    """Whether samples of ``variable`` take the data plane (see :data:`LARGE_BYTES`)."""
    size = int(np.prod(variable.shape, dtype=np.int64)) * np.dtype(variable.dtype).itemsize
    return variable.kind == "image" or size >= LARGE_BYTES


#: how long the recorder waits for a published sample of a completed tick to arrive
RECORD_WAIT_S = 10.0


class Published:
    """An output sample that went from its producer onto the bus, not through the
    orchestrator (the data plane): its variable, stamp and key. Its bytes, where the
    orchestrator needs them (the recorder), come from its own subscription to the key."""

    __slots__ = ("variable", "stamp", "key", "store")

    def __init__(self, variable, stamp: int, key: str, store: SampleStore):
        self.variable, self.stamp, self.key, self.store = variable, int(stamp), key, store

    @property
    def name(self) -> str:
        return self.variable.name

    def payload(self) -> bytes:
        """The sample's bytes, as published (waits up to :data:`RECORD_WAIT_S` for them)."""
        return self.store.take(self.key, self.stamp, RECORD_WAIT_S)


def world_to_json(scenario) -> str:
    """The scenario's world as the JSON a setup request carries ("" without a world)."""
    return json.dumps(scenario.world.to_dict()) if scenario.world else ""


def setup_request(plan: Plan, name: str, run_id: str, world_json: str) -> wire.SetupRequest:
    """The setup request of component ``name`` of ``plan`` (parameters, seed, world, period)."""
    return wire.SetupRequest(
        run_id=run_id,
        seed=plan.scenario.seed,
        start_ns=0,
        parameters_json=json.dumps(plan.scenario.components[name].effective_parameters()),
        world_json=world_json,
        period_ns=plan.periods_ns[name],
    )


def start_samples(plan: Plan, consumer: str) -> dict[str, Sample]:
    """Start values of ``consumer``'s inputs (stamp 0), used until their producer's first
    sample: the input's own start value, else its producer's output start value."""
    connected = {c.target.variable: c for c in plan.inputs_by_consumer[consumer]}
    samples = {}
    for name, variable in plan.descriptions[consumer].inputs.items():
        start = variable.start_array()
        connection = connected.get(name)
        if start is None and connection is not None:
            source = connection.source
            start = plan.variable(source.component, source.variable).start_array()
        if start is not None:
            samples[name] = Sample(variable, 0, array=start)
    return samples


def start_payloads(plan: Plan, consumer: str) -> dict[str, bytes]:
    """:func:`start_samples` encoded."""
    return {name: sample.payload() for name, sample in start_samples(plan, consumer).items()}
