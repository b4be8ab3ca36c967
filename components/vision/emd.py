"""Stage (b) of the vision block: correlation-type elementary motion detectors (EMDs).

Model (Meyer et al. 2016, sec. 2.3 (b); Schwegmann et al. 2014): every photoreceptor signal
passes a first-order temporal high-pass (tau_hp = 20 ms) that removes the mean luminance.
Horizontally and vertically aligned EMDs correlate direct neighbours only: each half-detector
multiplies the low-pass-delayed (tau_lp = 35 ms) signal of one input with the undelayed signal
of its neighbour, and each EMD subtracts its two mirror-symmetric half-detectors. The local
motion energy ``mu_r = sqrt(h^2 + v^2)`` (eq. 1) is the contrast-weighted relative nearness.

``nearness_transform`` (:data:`NEARNESS_TRANSFORMS`): ``"sqrt"`` is eq. 1; ``"log1p"`` is
``log(1 + h^2 + v^2)``, the form of the first author's later code (hgmeyer/BIVAC ``EMD.py``:
``log(h^2 + v^2 + e^0)``). The logarithm compresses the map's dynamic range: one near, high-
contrast patch no longer outweighs the rest of the view, and the map's scale grows only with
the log of the contrast. The map is then nearly uniform, so CAN sits on another scale than
eq. 1's (measured with ``python -m components.vision.can_scale --options``: 0.2-0.8 on the
single-cylinder walk, where eq. 1 gives 2-56, components/vision/README.md), and the paper's
n0 = 0..20 has another meaning.

Discretisation (exact for the frame interval ``dt``): both filters are the zero-order-hold
(step-invariant, ``c2d(..., 'zoh')``) discretisation of their continuous first-order systems,
i.e. the exact solution of the ODE when each frame's value is held until the next frame, sampled
at the frame times. With ``a = exp(-dt / tau)``:

* high-pass ``H(s) = s tau / (1 + s tau)`` (has direct feedthrough)::

      hp[k] = a_hp * hp[k-1] + x[k] - x[k-1]

* low-pass delay ``1 / (1 + s tau)`` (no direct feedthrough, so it lags by one frame)::

      lp[k] = a_lp * lp[k-1] + (1 - a_lp) * hp[k-1]

  At 20 Hz (a_lp = exp(-50/35) = 0.24) the delayed signal is 76 % the previous frame, so the
  detector correlates "now" with "one frame ago" as a sampled Reichardt detector should; a
  discretisation with feedthrough in the delay filter would correlate mostly "now" with "now"
  and lose most of the motion signal.

The other discretisation in common use in EMD code (``filters="recursive"``, e.g. the
first-order recursive filters of many Reichardt-detector implementations) is the backward-Euler
form with ``a = tau / (tau + dt)``::

      hp[k] = a_hp * (hp[k-1] + x[k] - x[k-1])
      lp[k] = lp[k-1] + (1 - a_lp) * (hp[k] - lp[k-1])

Its low-pass has feedthrough; in the EMD difference the "now x now" products cancel, so it
correlates ``a_lp lp[k-1]`` with the current signal. At 20 Hz with the paper's time constants
(a_hp = 0.286, a_lp = 0.412 instead of 0.082 and 0.240) it sits much closer to the continuous-time
detector and gives a different absolute scale of mu_r (hence of CAN and of what n0 means):
DESIGN.md section 6 measured ~1/14 of the ZOH response at walking-speed temporal frequencies.

Initial state: on the first frame ``x[k-1] := x[0]`` and all filter states are zero, i.e. the
scene is taken to have been static forever, so there is no switch-on transient.

Sign conventions (array row 0 = top, column 0 = left, as in :mod:`components.vision.retina`):

* ``h > 0`` for motion towards +azimuth (leftwards, towards column 0): between columns c and
  c+1, ``h = lp[c+1] * hp[c] - lp[c] * hp[c+1]``;
* ``v > 0`` for motion towards +elevation (upwards, towards row 0): between rows r and r+1,
  ``v = lp[r+1] * hp[r] - lp[r] * hp[r+1]``.

The n x (n-1) horizontal and (n-1) x n vertical pair outputs are put onto the n x n receptor
grid by averaging the (one or two) pairs each receptor belongs to, so ``h``, ``v`` and ``mu``
all sit at the receptor directions (no half-spacing bias in azimuth). Units: products of two
high-passed intensities, i.e. (input intensity units)^2 -- (10-bit counts)^2 for the renderer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: discretisations of the two first-order filters (module docstring)
DISCRETISATIONS = ("zoh", "recursive")
#: the local nearness from the two EMD outputs (module docstring)
NEARNESS_TRANSFORMS = ("sqrt", "log1p")


@dataclass(frozen=True)
class EMDConfig:
    """Time constants of the EMD array [s] (paper: tau_hp = 0.020, tau_lp = 0.035), the
    filters' discretisation (:data:`DISCRETISATIONS`) and the nearness transform
    (:data:`NEARNESS_TRANSFORMS`)."""

    tau_hp: float = 0.020
    tau_lp: float = 0.035
    discretisation: str = "zoh"
    nearness_transform: str = "sqrt"

    def __post_init__(self) -> None:
        if not self.tau_hp > 0 or not self.tau_lp > 0:
            raise ValueError("tau_hp and tau_lp must be > 0 s")
        if self.discretisation not in DISCRETISATIONS:
            raise ValueError(
                f"discretisation must be one of {DISCRETISATIONS}, got {self.discretisation!r}"
            )
        if self.nearness_transform not in NEARNESS_TRANSFORMS:
            raise ValueError(
                f"nearness_transform must be one of {NEARNESS_TRANSFORMS}, "
                f"got {self.nearness_transform!r}"
            )

    def coefficients(self, dt: float) -> tuple[float, float]:
        """(a_hp, a_lp) for a frame interval dt [s]: exp(-dt / tau) (``zoh``) or
        tau / (tau + dt) (``recursive``)."""
        if not dt > 0:
            raise ValueError(f"frame interval must be > 0 s, got {dt}")
        if self.discretisation == "recursive":
            return self.tau_hp / (self.tau_hp + dt), self.tau_lp / (self.tau_lp + dt)
        return math.exp(-dt / self.tau_hp), math.exp(-dt / self.tau_lp)


class EMDArray:
    """A retinotopic array of horizontal and vertical EMDs on an (rows, cols) receptor grid.

    Call :meth:`step` once per frame with the receptor intensities and the frame interval; it
    returns ``mu`` (rows, cols) float32 and leaves ``h`` and ``v`` (same shape) as attributes.
    All returned arrays are internal buffers, overwritten by the next step.
    """

    def __init__(self, shape: tuple[int, int], config: EMDConfig | None = None):
        rows, cols = (int(s) for s in shape)
        if rows < 2 or cols < 2:
            raise ValueError("the EMD array needs at least 2 x 2 receptors")
        self.shape = (rows, cols)
        self.config = config if config is not None else EMDConfig()
        f32 = np.float32
        self.previous = np.zeros((rows, cols), f32)  # x[k-1]
        self.hp = np.zeros((rows, cols), f32)  # high-passed receptor signals
        self.lp = np.zeros((rows, cols), f32)  # delayed (low-passed) high-passed signals
        self.h = np.zeros((rows, cols), f32)
        self.v = np.zeros((rows, cols), f32)
        self.mu = np.zeros((rows, cols), f32)
        self._tmp = np.empty((rows, cols), f32)
        self._h_pairs = np.empty((rows, cols - 1), f32)
        self._h_tmp = np.empty((rows, cols - 1), f32)
        self._v_pairs = np.empty((rows - 1, cols), f32)
        self._v_tmp = np.empty((rows - 1, cols), f32)
        self._coefficients: tuple[float, float, float] | None = None
        self._dt: float | None = None
        self.frames = 0

    def reset(self) -> None:
        """Forget the history: the next frame is treated as the first."""
        for array in (self.previous, self.hp, self.lp, self.h, self.v, self.mu):
            array.fill(0.0)
        self.frames = 0

    def _coefficients_for(self, dt: float) -> tuple[float, float, float]:
        if self._dt != dt:
            a_hp, a_lp = self.config.coefficients(dt)
            self._coefficients = (a_hp, a_lp, 1.0 - a_lp)
            self._dt = dt
        assert self._coefficients is not None
        return self._coefficients

    def step(self, receptors: np.ndarray, dt: float, scale: float = 1.0) -> np.ndarray:
        """Advance by one frame of receptor intensities (rows, cols); return ``mu`` (buffer).

        ``scale`` multiplies the frame difference ``x[k] - x[k-1]`` that drives the high-pass
        (the only way the frames enter: the detector sees their differences), e.g. 50 ms / the
        frames' interval, so that a difference over another interval counts as one over the
        model's (:mod:`components.vision.rate`)."""
        x = receptors
        if x.shape != self.shape:
            raise ValueError(f"receptor array has shape {x.shape}, expected {self.shape}")
        a_hp, a_lp, b_lp = self._coefficients_for(float(dt))
        if self.frames == 0:
            np.copyto(self.previous, x, casting="unsafe")
        self.frames += 1
        hp, lp, tmp = self.hp, self.lp, self._tmp
        if self.config.discretisation == "zoh":
            # delay filter first: it sees the previous frame's high-pass output (no D term)
            lp *= a_lp
            np.multiply(hp, b_lp, out=tmp)
            lp += tmp
            # high-pass: hp[k] = a hp[k-1] + x[k] - x[k-1]
            hp *= a_hp
            np.subtract(x, self.previous, out=tmp, casting="unsafe")
            if scale != 1.0:
                tmp *= np.float32(scale)
            hp += tmp
        else:  # recursive (backward Euler): hp[k] = a (hp[k-1] + x[k] - x[k-1])
            np.subtract(x, self.previous, out=tmp, casting="unsafe")
            if scale != 1.0:
                tmp *= np.float32(scale)
            hp += tmp
            hp *= a_hp
            # lp[k] = a lp[k-1] + (1 - a) hp[k]
            lp *= a_lp
            np.multiply(hp, b_lp, out=tmp)
            lp += tmp
        np.copyto(self.previous, x, casting="unsafe")
        # horizontal pairs (c, c+1): + for motion towards column 0 (+azimuth, left)
        hpairs, htmp = self._h_pairs, self._h_tmp
        np.multiply(lp[:, 1:], hp[:, :-1], out=hpairs)
        np.multiply(lp[:, :-1], hp[:, 1:], out=htmp)
        hpairs -= htmp
        # vertical pairs (r, r+1): + for motion towards row 0 (+elevation, up)
        vpairs, vtmp = self._v_pairs, self._v_tmp
        np.multiply(lp[1:], hp[:-1], out=vpairs)
        np.multiply(lp[:-1], hp[1:], out=vtmp)
        vpairs -= vtmp
        # onto the receptor grid: mean of the pairs each receptor belongs to
        h, v = self.h, self.v
        np.add(hpairs[:, :-1], hpairs[:, 1:], out=h[:, 1:-1])
        h[:, 1:-1] *= 0.5
        h[:, 0] = hpairs[:, 0]
        h[:, -1] = hpairs[:, -1]
        np.add(vpairs[:-1], vpairs[1:], out=v[1:-1])
        v[1:-1] *= 0.5
        v[0] = vpairs[0]
        v[-1] = vpairs[-1]
        # eq. 1: mu_r = sqrt(h^2 + v^2) (or log(1 + h^2 + v^2))
        mu = self.mu
        np.multiply(h, h, out=mu)
        np.multiply(v, v, out=tmp)
        mu += tmp
        if self.config.nearness_transform == "sqrt":
            np.sqrt(mu, out=mu)
        else:
            np.log1p(mu, out=mu)
        return mu
