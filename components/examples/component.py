"""Minimal components that exercise the co-simulation protocol (tests, benchmarks, examples).

All times are integer nanoseconds; values are dimensionless unless stated.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from components.sdk.protocol import Causality, Component, ComponentDescription, Variable

P, I, O = Causality.PARAMETER, Causality.INPUT, Causality.OUTPUT
IDENTITY = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]  # a pose at the origin, unrotated


class Null(Component):
    """Does nothing but answer each step with one scalar (the step time in seconds)."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "null",
            (Variable("time", O, unit="s", start=0.0, description="t of the step"),),
            10_000_000,
        )

    def step(self, t_ns, dt_ns, inputs):
        return {"time": t_ns * 1e-9}


class Counter(Component):
    """A discrete integrator (no feedthrough): ``count(t + dt) = count(t) + increment(t)``.

    Also outputs ``step_time`` = the ``t`` of the step that produced the sample [s], and
    ``seen`` = the ``increment`` input it was given, so tests can check the schedule exactly.
    """

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "counter",
            (
                Variable("initial", P, start=0.0, description="count at the start time"),
                Variable("noise", P, start=0.0, description="std of seeded noise added per step"),
                Variable("increment", I, start=1.0),
                Variable("count", O, start=0.0),
                Variable("step_time", O, unit="s", start=-1.0),
                Variable("seen", O, start=float("nan")),
            ),
            10_000_000,
        )

    def setup(self, parameters, seed, start_ns, world=None):
        self.count = float(parameters["initial"])
        self.noise = float(parameters["noise"])
        self.rng = np.random.default_rng(seed)
        return {"count": self.count}

    def step(self, t_ns, dt_ns, inputs):
        increment = float(inputs["increment"])
        self.count += increment + (self.rng.normal(0.0, self.noise) if self.noise else 0.0)
        return {"count": self.count, "step_time": t_ns * 1e-9, "seen": increment}


class Gain(Component):
    """Direct feedthrough: ``y(t) = gain * u(t)``; ``step_time`` as in :class:`Counter`."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "gain",
            (
                Variable("gain", P, start=1.0),
                Variable("u", I, start=0.0),
                Variable("y", O, start=0.0),
                Variable("step_time", O, unit="s", start=-1.0),
            ),
            10_000_000,
            feedthrough=True,
        )

    def setup(self, parameters, seed, start_ns, world=None):
        self.gain = float(parameters["gain"])

    def step(self, t_ns, dt_ns, inputs):
        return {"y": self.gain * float(inputs["u"]), "step_time": t_ns * 1e-9}


class Ramp(Component):
    """Direct feedthrough: ``y(t) = rate * t + u``, each step ``sleep`` s long (the set-up
    ``setup_sleep`` s); its set-up output is ``initial``, not the value at t = 0 (so a step
    at the start time replaces it).
    For tests of the schedule and of batches of ticks."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "ramp",
            (
                Variable("rate", P, unit="1/s", start=1.0),
                Variable("initial", P, start=-100.0, description="the set-up output"),
                Variable("sleep", P, unit="s", start=0.0, description="wall time per step"),
                Variable("setup_sleep", P, unit="s", start=0.0, description="wall time of set-up"),
                Variable("u", I, start=0.0),
                Variable("y", O, start=0.0),
            ),
            10_000_000,
            feedthrough=True,
        )

    def setup(self, parameters, seed, start_ns, world=None):
        self.rate = float(parameters["rate"])
        self.sleep = float(parameters["sleep"])
        time.sleep(float(parameters["setup_sleep"]))  # e.g. the consumers subscribed first
        return {"y": float(parameters["initial"])}

    def step(self, t_ns, dt_ns, inputs):
        if self.sleep > 0:
            time.sleep(self.sleep)
        return {"y": self.rate * t_ns * 1e-9 + float(inputs["u"])}


class Faulty(Component):
    """Counts steps, then crashes (process exit) or hangs at a chosen time, for fault tests."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "faulty",
            (
                Variable(
                    "crash_at", P, unit="s", start=-1.0, description="exit at this t (<0: never)"
                ),
                Variable(
                    "hang_at", P, unit="s", start=-1.0, description="hang at this t (<0: never)"
                ),
                Variable(
                    "fail_at", P, unit="s", start=-1.0, description="raise at this t (<0: never)"
                ),
                Variable(
                    "u", I, start=0.0, description="ignored (lets a test place it behind another)"
                ),
                Variable("steps", O, start=0.0),
            ),
            10_000_000,
        )

    def setup(self, parameters: Mapping[str, Any], seed, start_ns, world=None):
        self.crash_at = float(parameters["crash_at"])
        self.hang_at = float(parameters["hang_at"])
        self.fail_at = float(parameters["fail_at"])
        self.steps = 0

    def step(self, t_ns, dt_ns, inputs):
        t = t_ns * 1e-9
        if 0 <= self.crash_at <= t:
            os._exit(3)
        if 0 <= self.hang_at <= t:
            threading.Event().wait()
        if 0 <= self.fail_at <= t:
            raise RuntimeError(f"failing on purpose at t={t:.3f} s")
        self.steps += 1
        return {"steps": float(self.steps)}


class Signals(Component):
    """Emits one value of every port kind and dtype (a pose, two images, tensors) for encoding
    and recording tests. Inputs echo back through ``echo_*`` outputs."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "signals",
            (
                Variable("pose", O, "float64", (7,), "m", start=IDENTITY, kind="pose"),
                Variable("image", O, "uint16", (4, 6), start=0, kind="image"),
                Variable("depth", O, "float32", (4, 6), "m", start=0.0, kind="image"),
                Variable("vector", O, "float64", (3,), start=0.0),
                Variable("flags", O, "bool", (2,), start=False),
                Variable("index", O, "int32", start=0),
                Variable("pose_in", I, "float64", (7,), "m", start=IDENTITY, kind="pose"),
                Variable("echo_pose", O, "float64", (7,), "m", start=IDENTITY, kind="pose"),
            ),
            10_000_000,
        )

    def step(self, t_ns, dt_ns, inputs):
        k = t_ns // 10_000_000
        angle = 0.01 * k
        return {
            "pose": np.array([0.1 * k, -0.2, 0.4, 0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)]),
            "image": (np.arange(24, dtype=np.uint16).reshape(4, 6) * 40 + k) % 1024,
            "depth": np.full((4, 6), 1.5 + k, dtype=np.float32),
            "vector": np.array([k, k * 0.5, -k], dtype=np.float64),
            "flags": np.array([k % 2 == 0, True]),
            "index": np.int32(k),
            "echo_pose": np.array(inputs["pose_in"], dtype=np.float64),
        }


class Sink(Component):
    """Has one input without a start value (it must be connected) and echoes it."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "sink", (Variable("value", I), Variable("echo", O, start=0.0)), 10_000_000
        )

    def step(self, t_ns, dt_ns, inputs):
        return {"echo": float(inputs["value"])}


class Schedule(Component):
    """A piecewise-constant signal source: ``value(t) = values[i]`` for ``times[i] <= t <
    times[i + 1]`` (times in s, ascending, the first 0). Feedthrough: the sample at t is the
    scheduled value at t. E.g. a scripted walking command for walknet."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        parameters = parameters or {}
        values = np.asarray(parameters.get("values", [[0.0]]), dtype=float)
        if values.ndim == 1:
            values = values[:, None]
        if values.ndim != 2 or values.shape[0] < 1:
            raise ValueError("schedule 'values' must be a list of equal-length lists")
        count, width = values.shape
        return ComponentDescription(
            "schedule",
            (
                Variable("times", P, "float64", (count,), "s", [0.0] * count, "segment starts"),
                Variable("values", P, "float64", (count, width), start=values.tolist()),
                Variable("value", O, "float64", (width,), start=values[0].tolist()),
            ),
            10_000_000,
            feedthrough=True,
        )

    def setup(self, parameters, seed, start_ns, world=None):
        self.times_ns = np.round(np.asarray(parameters["times"], float) * 1e9).astype(np.int64)
        self.values = np.asarray(parameters["values"], float)
        if self.times_ns[0] != 0 or np.any(np.diff(self.times_ns) <= 0):
            raise ValueError("schedule 'times' must start at 0 and increase")
        return {"value": self.values[0]}

    def step(self, t_ns, dt_ns, inputs):
        index = int(np.searchsorted(self.times_ns, t_ns, side="right")) - 1
        return {"value": self.values[index]}


class ImageSum(Component):
    """Sums the pixels of a 4 x 6 ``uint16`` image (an image port takes the data plane on the
    bus: from its producer straight to this component, not through the orchestrator)."""

    @classmethod
    def describe(cls, parameters=None) -> ComponentDescription:
        return ComponentDescription(
            "image_sum",
            (
                Variable("image", I, "uint16", (4, 6), start=0, kind="image"),
                Variable("total", O, start=0.0),
            ),
            10_000_000,
        )

    def step(self, t_ns, dt_ns, inputs):
        return {"total": float(inputs["image"].sum(dtype=np.int64))}
