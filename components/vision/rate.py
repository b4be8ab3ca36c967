"""The vision block at any camera rate: the paper's 20 Hz EMD on the frames nearest a 50 ms grid.

The EMD's magnitude is not rate-free: its filters are exact for any frame interval, but the
image moves further between two slower frames, and the correlation of the delayed and the
undelayed signal grows faster than the motion (a drifting pattern at 60 px/s: 2.7 x the 20 Hz
CAN at 10 Hz, 0.59 x at 30 Hz). The paper's n0 = 12 holds at its 20 Hz. So the block
(``emd_rate``, :data:`EMD_RATES`):

* ``"paper"`` (default): runs the 20 Hz model (:data:`MODEL_PERIOD_NS`: the filters' dt 50 ms,
  the active gaze counting 20 Hz frames) on the frame nearest each point of a 50 ms grid
  anchored at the first frame (:class:`Grid`); every other frame repeats the last outputs (new
  arrays, the same values). The detector sees frames only through their differences; the
  difference between two frames taken is scaled by 50 ms over their interval (a 30 Hz
  camera's frames nearest the grid are 33 and 67 ms apart in turn), as if it were over 50 ms.
  At 20 Hz every frame is taken, 50 ms apart, scale 1: the block computes exactly what it did
  without the grid. A camera slower than 20 Hz (a period more than
  :data:`SLOWEST_PERIOD_NS`) is refused, naming the factor its CAN would have
  (:func:`rate_factor`, measured here on :func:`drifting` frames). The true front ends
  (``nearness_source``) take the frame's own map.
* ``"camera"``: the EMD at every frame, with the camera's interval (its CAN x
  :func:`rate_factor` of the 20 Hz one).

:class:`Grid` is the frame picker; :func:`drifting` the test pattern (the same image motion per
second at any rate).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from components.sdk.protocol import NS_PER_S

#: ``emd_rate`` choices (module docstring)
EMD_RATES = ("paper", "camera")
#: the paper's frame period, the EMD model's
MODEL_PERIOD_NS = 50_000_000
#: the slowest camera the ``paper`` rate takes: 10 % above the model's period (a 20 Hz camera's
#: jitter), as the free-running block's period rule
SLOWEST_PERIOD_NS = 55_000_000


@dataclass
class Grid:
    """Which frames the 20 Hz model takes: the one nearest each point of a ``MODEL_PERIOD_NS``
    grid anchored at the first frame, for a camera of period ``period_ns`` (a frame less than
    half a period before the next point, or past it)."""

    period_ns: int = MODEL_PERIOD_NS
    anchor_ns: int | None = None
    taken: int = -1  # the grid point the last frame taken serves
    taken_ns: int = 0  # that frame's time

    def take(self, t_ns: int) -> tuple[int, float]:
        """(grid points, difference scale) of a frame at ``t_ns`` [ns]: the points the model
        advances by (0: the frame is not taken) and their time over the interval since the
        frame taken before (1.0 at 20 Hz)."""
        t_ns = int(t_ns)
        if self.anchor_ns is None:
            self.anchor_ns, self.taken, self.taken_ns = t_ns, 0, t_ns
            return 1, 1.0
        point = (t_ns - self.anchor_ns + self.period_ns // 2) // MODEL_PERIOD_NS
        if point <= self.taken or t_ns <= self.taken_ns:
            return 0, 0.0
        steps = point - self.taken
        scale = steps * MODEL_PERIOD_NS / (t_ns - self.taken_ns)
        self.taken, self.taken_ns = point, t_ns
        return steps, scale


def rate_line(parameters: Mapping[str, Any], component_class) -> str:
    """What a vision block (``component_class``) does with the camera's rate, one line (the
    free-running start line)."""
    if parameters.get("emd_rate", "paper") == "camera":
        slow, fast = (rate_factor(p, component_class) for p in (100_000_000, 33_333_333))
        return (
            "EMD rate: the camera's (emd_rate camera): the filters at each frame's interval; "
            f"CAN x {slow:.2g} of the 20 Hz one at 10 Hz, x {fast:.2g} at 30 Hz, so n0 means "
            "the paper's at 20 Hz only"
        )
    return (
        "EMD rate: the paper's 20 Hz (emd_rate paper): the frame nearest each 50 ms point "
        "(its difference from the one before scaled to 50 ms), the others repeat its outputs; "
        "a camera slower than "
        f"{NS_PER_S / SLOWEST_PERIOD_NS:.3g} Hz is refused"
    )


def refusal(period_ns: int, component_class) -> str:
    """Why the ``paper`` rate of a vision block (``component_class``) refuses a camera period
    [ns] (slower than 20 Hz), one line."""
    hz = NS_PER_S / period_ns
    factor = rate_factor(period_ns, component_class)
    return (
        f"emd_rate paper: a {hz:.3g} Hz camera is slower than the EMD model's 20 Hz; at "
        f"{hz:.3g} Hz the same image motion gives {factor:.2f} x the 20 Hz CAN "
        "(measured on a drifting pattern), so n0 would not be the paper's (fix: a camera of "
        "20 Hz or faster, or emd_rate camera with threshold scaled by that factor)"
    )


def drifting(
    hz: float, seconds: float, speed_px_s: float = 60.0, seed: int = 5
) -> Iterator[tuple[int, Any]]:
    """(stamp [ns], uint16 frame 400 x 400) of a blurred random pattern (``seed``) drifting
    ``speed_px_s`` to the left whatever the frame rate ``hz``; the left half of the view has
    2.5 x the contrast of the right (the block turns right)."""
    import cv2

    rng = np.random.default_rng(seed)
    pattern = cv2.GaussianBlur(rng.normal(0, 1, (400, 1200)).astype(np.float32), (0, 0), 3)
    pattern /= pattern.std()
    contrast = np.where(np.arange(400) < 200, 200.0, 80.0)
    for k in range(round(seconds * hz) + 1):
        stamp = round(k * NS_PER_S / hz)
        view = np.roll(pattern, -round(speed_px_s * stamp / NS_PER_S), axis=1)[:, :400]
        yield stamp, np.clip(512 + view * contrast, 0, 1023).round().astype(np.uint16)


def mean_can(
    component_class,
    hz: float,
    emd_rate: str = "paper",
    seconds: float = 4.0,
    settle_s: float = 1.0,
    speed_px_s: float = 60.0,
    seed: int = 5,
) -> float:
    """The mean ``can_measured`` of a vision block (``component_class``, set up with
    ``emd_rate`` and a translation longer than the run) over the frames of :func:`drifting` at
    ``hz`` after ``settle_s`` [s] (each output counted once per frame, so a repeated output
    weighs as long as it stands)."""
    from components.sdk.protocol import set_up

    block = component_class()
    set_up(block, {"emd_rate": emd_rate, "translation_s": 10.0, "averaging_s": 3.0})
    period = round(NS_PER_S / hz)
    block.set_period(period)
    pose = np.array([0.0, 0.0, 0.4, 0.0, 0.0, 0.0, 1.0])
    cans = []
    for stamp, frame in drifting(hz, seconds, speed_px_s, seed):
        out = block.step(stamp, period, {"image": frame, "body_pose": pose})
        if stamp >= settle_s * NS_PER_S:
            cans.append(float(out["can_measured"]))
    return float(np.mean(cans))


@lru_cache(maxsize=16)
def rate_factor(period_ns: int, component_class) -> float:
    """CAN at a camera period [ns] with the EMD at the camera's rate over CAN at 20 Hz, of a
    vision block (``component_class``) on :func:`drifting` frames (about 0.2 s; cached)."""
    at_rate = mean_can(component_class, NS_PER_S / period_ns, "camera")
    return at_rate / mean_can(component_class, 20.0, "camera")
