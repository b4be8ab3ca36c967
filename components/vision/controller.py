"""Stages (c) and (d) of the vision block: collision avoidance direction and active gaze.

Angles are in radians, azimuth/heading positive to the left (counter-clockwise seen from above,
like yaw), 0 straight ahead along the optical axis / body heading.

(c) From the nearness map ``mu_r`` (rows = elevation, columns = azimuth):

* ``m(phi) = mean over elevation of mu_r`` for every azimuth column;
* ``normalisation`` (:data:`NORMALISATIONS`): ``"none"`` (the paper) or ``"minmax"``, m(phi)
  mapped per frame onto [0, 1] by its minimum and maximum (as the first author's later code,
  hgmeyer/BIVAC ``EMD.py``, does before its COMANV sum). ``"minmax"`` makes CAN independent of
  the nearness map's absolute scale (texture contrast, intensity units, filter discretisation):
  CAN then lies in [0, 1] (``"mean"``), so n0 means a fraction of the most-near column's
  weight, and the paper's n0 = 0..20 no longer spans a regime change.
* ``comanv_azimuth`` (:data:`COMANV_AZIMUTHS`): the angle phi each receptor column stands for
  in eq. 2. ``"camera"``: its viewing azimuth (+-86.25 deg for the 116 x 1.5 deg array).
  ``"stretched"``: its azimuth times 2 pi / theta, i.e. the forward field of view spread over a
  full circle, as if the array were the panoramic eye of Bertrand et al. 2015 (BIVAC's
  ``EMD.py``: ``azimuth = linspace(pi, -pi, n_columns)``, "assuming 360 degree"; +-178.4 deg
  here). With it, side walls (camera azimuth beyond +-45 deg) point COMANV backwards, so their
  opposite vector points ahead (CAD ~ 0), while an object ahead points COMANV forwards and its
  opposite vector makes a hard turn. COMANV and CAD are then in that stretched frame; eq. 3's
  ``theta / (2 pi)`` (``"opposite_scaled"``) maps the opposite vector back into the field of
  view.
* ``COMANV = s * sum_phi m(phi) (cos phi, sin phi)`` (eq. 2), where the paper writes
  ``s = 1/n`` (n = azimuth elements). The ``reduction`` option picks the reading:
  ``"mean"`` (s = 1/n, the paper's text, the default) or ``"sum"`` (s = 1). They differ by
  the constant factor n = 116, i.e. they are the same model with n0 rescaled. With the
  zero-order-hold filters of :mod:`components.vision.emd`, 10-bit intensities (std 205
  counts) and a 2 cycles/m texture, ``"mean"`` puts the paper's n0 = 12 between 3 m and 2 m
  from the single cylinder's centre, where avoidance must start (README, "The eq. 2
  reading and the measured CAN scale"; DESIGN.md section 6, whose probe used a lossier
  high-pass discretisation).
* ``CAD_fov`` (eq. 3), "the inverse of the COMANV vector, scaled to the horizontal field of
  view theta of the photoreceptor array" (theta = 174 deg), psi = atan2(COMANV_y, COMANV_x).
  The text admits more than one formula; ``cad_reading`` picks one (:data:`CAD_READINGS`):

  - ``"negated_scaled"``: ``CAD = -psi * 2 pi / theta``, the printed formula read literally
    (the COMANV angle reflected about the optical axis, the array's half-field stretched onto
    a half turn). An object straight ahead gives CAD ~ 0 (no turn) however near it is, one at
    the edge of the view a turn of ~180 deg.
  - ``"opposite_scaled"``: ``CAD = wrap(psi + pi) * theta / (2 pi)``: the opposite vector
    -COMANV (the "inverse" vector; CAD is the direction opposite to COMANV in Bertrand et al.
    2015, the model the paper implements), its full-circle angle compressed into the field of
    view. An object just left of straight ahead gives a turn of nearly theta/2 = 87 deg to the
    right, one at the side a milder turn (45 deg at the edge of the view); exactly ahead the
    sign is decided by the map's small left/right asymmetry.
  - ``"opposite"``: ``CAD = wrap(psi + pi)``: the opposite vector without scaling (Bertrand et
    al.'s panoramic formula; for a forward field of view it means turning ~180 deg away from
    an object ahead).

  With camera azimuths every phi lies in (-theta/2, theta/2), so COMANV_x >= 0 and in every
  reading a nearness centroid to the left (COMANV_y > 0) gives CAD_fov < 0, a turn to the
  right. With stretched azimuths phi spans nearly (-pi, pi): the opposite readings still turn
  away from a centroid to the left; ``"negated_scaled"`` there reflects an angle of up to pi
  and stretches it again (up to 2 pi before gamma's wrap), so it is not a meaningful pairing.
* ``CAN = |COMANV|`` (eq. 4), in the units of mu_r ((10-bit counts)^2).
* ``W(CAN) = 1 / (1 + (CAN / n0)^-g)`` (eq. 6), with W(0) = 0 and, for n0 = 0 and CAN > 0,
  W = 1 (the limits of eq. 6), computed as a logistic in ``g ln(CAN / n0)`` (no overflow).
* ``gamma = W CAD_fov + (1 - W) alpha`` (eq. 5), alpha = goal direction relative to the body
  heading, wrapped to (-pi, pi]. If |alpha| > theta / 2 (goal outside the array's view), CAN
  is set to 0, so gamma = alpha (paper; ``goal_outside_view: "can_zero"``, the default).
  ``"keep_can"`` leaves CAN as measured there (a control-loop candidate of the reproduction
  study: turning towards a goal behind the robot ignores what is in the way).

(d) Active gaze (:class:`ActiveGaze`): translation phase of ``translation_frames`` frames at
``forward_speed`` with no turning, while collecting gamma; the heading target is the body yaw
at the last translation frame plus the average heading of the last ``averaging_frames``
frames. "While averaging the heading direction gamma" leaves open what is averaged;
``averaging`` picks it (:data:`AVERAGINGS`): ``"gamma_circular"`` (the circular mean of
gamma), ``"gamma_arithmetic"`` (the plain mean of gamma in (-pi, pi]), or ``"comanv"`` (the
mean COMANV vector of the window, then eqs. 3-6 once with the last frame's alpha; with the
opposite-vector readings a head-on obstacle makes the per-frame CAD flip between about +87 and
-87 deg, which a mean of gamma cancels and a mean vector does not; the default, chosen by
docs/reproduction.md). Then a rotation phase on the spot: turn rate
``clip(turn_gain * wrap(target - yaw), +-max_turn_rate)`` until
``|wrap(target - yaw)| < centre_tolerance``, then the next translation phase starts at that
same frame. Circular mean = ``atan2(mean sin gamma, mean cos gamma)``: equal to the arithmetic
mean for the usual small spreads, and correct across +-pi.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from components.world import wrap_angle

TRANSLATION = 0
ROTATION = 1
REDUCTIONS = ("sum", "mean")
#: readings of eq. 3 (module docstring)
CAD_READINGS = ("negated_scaled", "opposite_scaled", "opposite")
#: what the active gaze averages over the last frames of a translation (module docstring)
AVERAGINGS = ("gamma_circular", "gamma_arithmetic", "comanv")
#: the azimuth each receptor column has in eq. 2 (module docstring)
COMANV_AZIMUTHS = ("camera", "stretched")
#: per-frame normalisation of the elevation-mean nearness before eq. 2 (module docstring)
NORMALISATIONS = ("none", "minmax")
#: what happens to CAN while the goal lies outside the array's view (module docstring)
GOAL_OUTSIDE_VIEW = ("can_zero", "keep_can")


def weight(can: float, threshold: float, gain: float) -> float:
    """W(CAN) of eq. 6: 1 / (1 + (CAN / n0)^-g); W(0) = 0, W = 1 for n0 = 0 < CAN, W(n0) = 0.5."""
    if not can > 0.0:
        return 0.0
    if not threshold > 0.0:
        return 1.0
    z = gain * math.log(can / threshold)  # W = logistic(z)
    if z >= 0.0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def collision_avoidance_direction(
    comanv_x: float, comanv_y: float, fov: float, reading: str
) -> float:
    """CAD_fov [rad, + left] of eq. 3 from COMANV, in one of :data:`CAD_READINGS`; ``fov``
    is the array's horizontal field of view theta [rad]."""
    psi = math.atan2(comanv_y, comanv_x)
    if reading == "negated_scaled":
        return -psi * (2.0 * math.pi / fov)
    opposite = wrap_angle(psi + math.pi)
    if reading == "opposite_scaled":
        return opposite * (fov / (2.0 * math.pi))
    if reading == "opposite":
        return opposite
    raise ValueError(f"cad_reading must be one of {CAD_READINGS}, got {reading!r}")


@dataclass(frozen=True)
class ControllerConfig:
    """Eqs. 2-6. gain g [1], threshold n0 [mu_r units], fov theta [rad], eq. 2 reduction,
    eq. 2 azimuths, per-frame normalisation, eq. 3 reading."""

    gain: float = 1.0
    threshold: float = 12.0
    fov: float = math.radians(174.0)
    reduction: str = "mean"
    cad_reading: str = "opposite_scaled"
    comanv_azimuth: str = "stretched"
    normalisation: str = "none"
    goal_outside_view: str = "can_zero"

    def __post_init__(self) -> None:
        if self.gain < 0:
            raise ValueError("gain must be >= 0")
        if self.threshold < 0:
            raise ValueError("threshold must be >= 0")
        if not 0 < self.fov <= 2 * math.pi:
            raise ValueError("fov must be in (0, 2 pi] rad")
        for name, choices in (
            ("reduction", REDUCTIONS),
            ("cad_reading", CAD_READINGS),
            ("comanv_azimuth", COMANV_AZIMUTHS),
            ("normalisation", NORMALISATIONS),
            ("goal_outside_view", GOAL_OUTSIDE_VIEW),
        ):
            value = getattr(self, name)
            if value not in choices:
                raise ValueError(f"{name} must be one of {choices}, got {value!r}")


@dataclass(frozen=True)
class Heading:
    """The result of stage (c) for one frame (angles in rad, CAN in mu_r units)."""

    comanv: tuple[float, float]
    can_measured: float  # |COMANV| before the goal-outside-the-view rule
    can: float  # CAN used in eq. 5 (0 when the goal is outside the view)
    cad: float
    w: float
    alpha: float
    gamma: float


class DirectionController:
    """Stage (c): nearness map -> COMANV, CAD_fov, CAN, W and gamma (see module docstring)."""

    def __init__(self, azimuth: np.ndarray, config: ControllerConfig | None = None):
        self.config = config if config is not None else ControllerConfig()
        azimuth = np.asarray(azimuth, dtype=np.float64)
        if self.config.comanv_azimuth == "stretched":  # the field of view spread over 2 pi
            azimuth = azimuth * (2.0 * math.pi / self.config.fov)
        #: the angle [rad, + left] each receptor column stands for in eq. 2
        self.comanv_azimuth = azimuth
        scale = 1.0 if self.config.reduction == "sum" else 1.0 / azimuth.size
        # rows of the projection: (cos phi, sin phi) * s, float32 to match the map
        self._projection = (np.stack([np.cos(azimuth), np.sin(azimuth)]) * scale).astype(np.float32)
        self._column_mean = np.empty(azimuth.size, np.float32)

    def comanv(self, nearness: np.ndarray) -> tuple[float, float]:
        """Eq. 2 on a nearness map (rows = elevation, columns = azimuth)."""
        column = self._column_mean
        np.mean(nearness, axis=0, out=column)
        if self.config.normalisation == "minmax":  # per frame onto [0, 1]; a flat map is 0
            column -= column.min()
            peak = column.max()
            if peak > 0.0:
                column /= peak
        x, y = self._projection @ column
        return float(x), float(y)

    def __call__(self, nearness: np.ndarray, alpha: float) -> Heading:
        cx, cy = self.comanv(nearness)
        return self.heading(cx, cy, alpha)

    def heading(self, cx: float, cy: float, alpha: float) -> Heading:
        """Eqs. 3-6 for a COMANV (cx, cy) and goal direction alpha [rad]."""
        cfg = self.config
        can_measured = math.hypot(cx, cy)
        cad = collision_avoidance_direction(cx, cy, cfg.fov, cfg.cad_reading)
        outside = abs(alpha) > cfg.fov / 2.0 and cfg.goal_outside_view == "can_zero"
        can = 0.0 if outside else can_measured
        w = weight(can, cfg.threshold, cfg.gain)
        gamma = wrap_angle(w * cad + (1.0 - w) * alpha)
        return Heading((cx, cy), can_measured, can, cad, w, alpha, gamma)


@dataclass(frozen=True)
class GazeConfig:
    """Active gaze (paper sec. 2.3 (d)).

    forward_speed [m/s], translation_frames and averaging_frames [frames], turn_gain [1/s],
    max_turn_rate [rad/s], centre_tolerance [rad].
    """

    forward_speed: float = 0.2
    translation_frames: int = 80
    averaging_frames: int = 60
    turn_gain: float = 2.0
    max_turn_rate: float = 0.4
    centre_tolerance: float = math.radians(2.0)
    averaging: str = "comanv"

    def __post_init__(self) -> None:
        if self.averaging not in AVERAGINGS:
            raise ValueError(f"averaging must be one of {AVERAGINGS}, got {self.averaging!r}")
        if self.translation_frames < 1:
            raise ValueError("translation_frames must be >= 1")
        if not 1 <= self.averaging_frames <= self.translation_frames:
            raise ValueError("averaging_frames must be in 1..translation_frames")
        if self.turn_gain <= 0 or self.max_turn_rate <= 0:
            raise ValueError("turn_gain and max_turn_rate must be > 0")
        if self.centre_tolerance <= 0:
            raise ValueError("centre_tolerance must be > 0 rad")


class ActiveGaze:
    """Stage (d): alternate translation and on-the-spot rotation phases (module docstring).

    :meth:`step` takes this frame's :class:`Heading` and body yaw and returns
    ``(forward speed [m/s], turn rate [rad/s, + = counter-clockwise], phase)``. With
    ``averaging="comanv"`` it needs the :class:`DirectionController` that evaluates eqs. 3-6 on
    the window's mean COMANV; :attr:`averaged` is the heading that set the last target.
    """

    def __init__(
        self, config: GazeConfig | None = None, controller: DirectionController | None = None
    ):
        self.config = config if config is not None else GazeConfig()
        if self.config.averaging == "comanv" and controller is None:
            raise ValueError("averaging 'comanv' needs the DirectionController (eqs. 3-6)")
        self.controller = controller
        self.phase = TRANSLATION
        self.frames_in_phase = 0
        self.target_yaw = 0.0
        self.gamma_mean = 0.0
        self.averaged: Heading | None = None
        self._window: deque[Heading] = deque(maxlen=self.config.averaging_frames)

    def set_frames(self, translation_frames: int, averaging_frames: int) -> None:
        """New frame counts (a new camera period): the window keeps its latest headings; a
        translation already past the new length ends at its next frame."""
        self.config = replace(
            self.config, translation_frames=translation_frames, averaging_frames=averaging_frames
        )
        self._window = deque(self._window, maxlen=averaging_frames)

    def yaw_error(self, yaw: float) -> float:
        return wrap_angle(self.target_yaw - yaw)

    def _average(self) -> float:
        """The window's average heading [rad] (``averaging``)."""
        window = self._window
        if self.config.averaging == "comanv":
            cx = sum(h.comanv[0] for h in window) / len(window)
            cy = sum(h.comanv[1] for h in window) / len(window)
            self.averaged = self.controller.heading(cx, cy, window[-1].alpha)
            return self.averaged.gamma
        self.averaged = window[-1]
        if self.config.averaging == "gamma_arithmetic":
            return sum(h.gamma for h in window) / len(window)
        sin_mean = sum(math.sin(h.gamma) for h in window) / len(window)
        cos_mean = sum(math.cos(h.gamma) for h in window) / len(window)
        return math.atan2(sin_mean, cos_mean)

    def step(self, heading: Heading, yaw: float) -> tuple[float, float, int]:
        cfg = self.config
        if self.phase == ROTATION:
            error = self.yaw_error(yaw)
            if abs(error) >= cfg.centre_tolerance:
                self.frames_in_phase += 1
                rate = min(max(cfg.turn_gain * error, -cfg.max_turn_rate), cfg.max_turn_rate)
                return 0.0, rate, ROTATION
            self.phase = TRANSLATION  # centred: this frame starts the next translation
            self.frames_in_phase = 0
            self._window.clear()
        self.frames_in_phase += 1
        self._window.append(heading)
        if self.frames_in_phase >= cfg.translation_frames:
            self.gamma_mean = self._average()
            self.target_yaw = wrap_angle(yaw + self.gamma_mean)
            self.phase = ROTATION  # from the next frame on
            self.frames_in_phase = 0
        return cfg.forward_speed, 0.0, TRANSLATION
