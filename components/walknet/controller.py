"""Walknet for HECTOR: decentralised swing/stance control with Cruse's coordination rules 1-3.

Transport-free and DART-free: :class:`WalknetController` maps (command, measured joint angles,
ground contacts) to joint targets once per control period (10 ms).

Frames
------
* **Body frame**: x forward, y left, z up, origin at the hind leg mounts (the URDF's ``body``
  link). Foot targets, stance velocities and the commanded twist live here.
* **Leg reference frame** (the frame of the public HECTOR parameters): origin at the leg's mount
  (its alpha joint origin), axes parallel to the body frame, y mirrored on the right side so that
  +y points outward for every leg. In it, the AEP of straight walking is at
  ``(aep_x, stance_width, -stance_height)`` and the PEP ``step_length`` further back.

Per leg
-------
Each leg has a *stance centre* ``c`` = mount + (aep_x - step_length / 2, +-stance_width,
-stance_height) and a *stance direction* ``d`` = the unit horizontal direction in which its foot
must move (body frame) for the body to follow the commanded twist, evaluated at ``c``:
``v_foot(c) = -(v + w x (c - r_ref))`` with ``v = (forward speed, 0, 0)``, ``w = (0, 0, turn
rate)`` and ``r_ref`` the twist reference point. The AEP is ``c - d L / 2`` and the PEP
``c + d L / 2`` (L = step length). For straight walking ``d = -x`` and the AEP/PEP are exactly
the public values; for turning and curves they rotate with the movement, so one mechanism walks,
curves and turns on the spot. The leg's *progress* is ``s = d . (p - c)`` of its measured foot
point ``p`` (forward kinematics of the joint angles): ``-L/2`` at the AEP, ``+L/2`` at the PEP.

* **Stance**: the foot target moves with ``v_foot(p) = -(v + w x (p - r_ref))`` (all stance
  feet move as one rigid body in the body frame, so the body follows the command), and its height
  is pulled towards ``-stance_height`` below the mount with gain ``height_gain``.
* **Stance -> swing** when ``s >= L/2 + shift`` (the PEP shifted by the coordination rules), or
  unconditionally when the foot is ``pep_extreme`` beyond its workspace (``|p - c| >= L/2 +
  pep_extreme``). Rule-1 neighbours never lift in the same control period.
* **Swing**: from the lift-off point to the (current) AEP in ``T = max(min_swing_time,
  distance / swing_speed)``, raised by ``swing_height`` along ``(1 - cos(2 pi phase)) / 2``
  (``swing_profile`` = 1: zero vertical speed at lift-off and touch-down, so the leg unloads and
  loads gradually; 0 = the older ``sin(pi phase)``), aiming ``touchdown_depth`` below the nominal
  stance height. If no contact has come by ``T``, the foot searches downwards at ``search_speed``
  for at most ``search_depth``.
* **Swing -> stance** on ground contact once the swing phase is at least ``touchdown_phase``, or
  when the search depth is exhausted. The stance target then starts at the measured foot point
  (``touchdown_adopt`` = 1), so the new stance leg takes up load only as the height controller
  pulls it to the stance height, instead of being pressed into the ground by the swing's aim.

Coordination rules (receiver ``i``, sender ``j``; weights in metres of PEP shift, positive =
later lift-off):

* **Rule 1** (inhibition): while ``j`` swings, the PEP of its anterior ipsilateral neighbour
  (``rule1_ipsilateral``), its posterior ipsilateral neighbour (``rule1_ipsilateral_backward``)
  and its contralateral neighbour (``rule1_contralateral``) is shifted posteriorly.
* **Rule 2** (excitation after touch-down): for ``rule2_duration`` after ``j`` touches down, the
  PEP of its anterior ipsilateral neighbour (``rule2_ipsilateral``) and its contralateral
  neighbour (``rule2_contralateral``) is shifted anteriorly.
* **Rule 3** (excitation as the sender approaches its PEP): while ``j`` is in stance and its
  progress exceeds ``rule3_onset`` (fraction of the step, 0 = AEP, 1 = PEP), the PEP of its
  posterior ipsilateral neighbour (``rule3_ipsilateral``) and its contralateral neighbour
  (``rule3_contralateral``) is shifted anteriorly in proportion to how far ``j`` is past the
  onset (full weight at ``j``'s PEP).

The sum of excitations is limited so that a leg always travels at least ``min_stance_fraction``
of the step in stance. With a swing of ~0.4 s, a tetrapod gait (two legs in swing at a time, four
on the ground) emerges at 0.2 m/s and a tripod-like gait at higher speed (shorter stance).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from components.robot.model import LEG_NAMES, RobotModel
from components.walknet.kinematics import N_LEGS, HexapodKinematics


def _param(default: float, unit: str, description: str) -> Any:
    return field(default=default, metadata={"unit": unit, "description": description})


@dataclass(frozen=True)
class WalknetParameters:
    """Walknet parameters (public HECTOR values where they exist; see the module docstring).

    Positions are in the leg reference frame (origin at the leg's alpha joint, body-parallel axes,
    +y outward) unless stated otherwise.
    """

    stance_height: float = _param(
        0.20, "m", "height of the foot point below the mount during stance (middle, hind legs)"
    )
    stance_height_front: float = _param(
        0.22, "m", "height of the foot point below the mount during stance (front legs)"
    )
    stance_width: float = _param(0.243, "m", "lateral (outward) distance foot point - mount")
    step_length: float = _param(0.16, "m", "distance AEP - PEP along the stance direction")
    aep_x_front: float = _param(0.12, "m", "AEP x (forward) of the front legs, leg frame")
    aep_x_middle: float = _param(0.08, "m", "AEP x (forward) of the middle legs, leg frame")
    aep_x_hind: float = _param(0.0, "m", "AEP x (forward) of the hind legs, leg frame")
    min_swing_time: float = _param(0.4, "s", "minimum duration of a swing movement")
    swing_speed: float = _param(0.4, "m/s", "mean horizontal foot speed of a swing")
    swing_height: float = _param(0.06, "m", "extra lift of the foot at mid-swing")
    swing_profile: float = _param(
        1.0, "1", "lift profile: 0 = sin(pi phase) (abrupt), 1 = (1 - cos(2 pi phase)) / 2 (smooth)"
    )
    touchdown_phase: float = _param(
        0.5, "1", "swing phase from which a ground contact ends the swing"
    )
    touchdown_adopt: float = _param(
        1.0,
        "1",
        "at touch-down the stance target starts at the measured foot (1) or the swing target (0)",
    )
    swing_lift_phase: float = _param(
        0.1, "1", "swing phase until which the foot moves with the ground (lift-off)"
    )
    swing_land_phase: float = _param(
        0.75, "1", "swing phase from which the foot moves with the ground (landing)"
    )
    touchdown_depth: float = _param(
        0.01, "m", "swing aims this far below the nominal stance height (ensures contact)"
    )
    search_speed: float = _param(0.15, "m/s", "downward search speed after a swing without contact")
    search_depth: float = _param(0.06, "m", "maximum downward search below the touch-down aim")
    height_gain: float = _param(4.0, "1/s", "stance height controller gain (first order)")
    pep_extreme: float = _param(
        0.05, "m", "workspace margin beyond L/2 from the stance centre: lift-off regardless"
    )
    min_stance_fraction: float = _param(
        0.3, "1", "minimum stance travel as a fraction of the step length (limits excitation)"
    )
    rule1_ipsilateral: float = _param(
        0.06, "m", "rule 1: PEP shift of the anterior ipsilateral leg while the sender swings"
    )
    rule1_ipsilateral_backward: float = _param(
        0.06, "m", "rule 1: PEP shift of the posterior ipsilateral leg while the sender swings"
    )
    rule1_contralateral: float = _param(
        0.06, "m", "rule 1: PEP shift of the contralateral leg while the sender swings"
    )
    rule2_ipsilateral: float = _param(
        0.04, "m", "rule 2: PEP shift (anterior) of the anterior ipsilateral leg after touch-down"
    )
    rule2_contralateral: float = _param(
        0.02, "m", "rule 2: PEP shift (anterior) of the contralateral leg after touch-down"
    )
    rule2_duration: float = _param(0.15, "s", "rule 2: how long the excitation lasts")
    rule3_ipsilateral: float = _param(
        0.05, "m", "rule 3: max PEP shift (anterior) of the posterior ipsilateral leg"
    )
    rule3_contralateral: float = _param(
        0.03, "m", "rule 3: max PEP shift (anterior) of the contralateral leg"
    )
    rule3_onset: float = _param(
        0.5, "1", "rule 3: sender's stance progress (0 = AEP, 1 = PEP) where excitation begins"
    )
    heading_gain: float = _param(
        1.0, "1/s", "heading hold: turn-rate correction per rad of heading error (0 = off)"
    )
    heading_error_limit: float = _param(
        0.3, "rad", "heading hold: bound of the integrated yaw-rate error"
    )
    heading_max: float = _param(0.2, "rad/s", "heading hold: bound of the turn-rate correction")
    twist_reference_x: float = _param(
        0.25, "m", "body-frame x of the point whose velocity the command sets (turn centre)"
    )
    max_linear_accel: float = _param(0.5, "m/s^2", "rate limit applied to the forward command")
    max_angular_accel: float = _param(2.0, "rad/s^2", "rate limit applied to the turn command")
    min_command_speed: float = _param(
        1e-3, "m/s", "foot speed below which a leg does not step (standing still)"
    )

    @classmethod
    def from_mapping(cls, values: dict[str, Any]) -> WalknetParameters:
        """Build from a (possibly partial) name -> value mapping; unknown names raise."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown walknet parameters {unknown}")
        return cls(**{k: float(v) for k, v in values.items()})

    def validate(self) -> None:
        """Raise ``ValueError`` listing every out-of-range value."""
        problems = []
        positive = (
            "stance_height",
            "stance_height_front",
            "stance_width",
            "step_length",
            "min_swing_time",
            "swing_speed",
            "search_speed",
        )
        for name in positive:
            if getattr(self, name) <= 0:
                problems.append(f"{name} must be > 0")
        if not 0.0 <= self.min_stance_fraction < 1.0:
            problems.append("min_stance_fraction must be in [0, 1)")
        if not 0.0 <= self.rule3_onset < 1.0:
            problems.append("rule3_onset must be in [0, 1)")
        if problems:
            raise ValueError("; ".join(problems))


def _neighbour_matrices(p: WalknetParameters) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rule weight matrices W[receiver, sender] [m] for legs in LEG_NAMES order."""
    w1 = np.zeros((N_LEGS, N_LEGS))
    w2 = np.zeros((N_LEGS, N_LEGS))
    w3 = np.zeros((N_LEGS, N_LEGS))
    for i in range(N_LEGS):
        contra = i ^ 1
        w1[i, contra] = p.rule1_contralateral
        w2[i, contra] = p.rule2_contralateral
        w3[i, contra] = p.rule3_contralateral
        posterior = i + 2  # leg behind i on the same side (sender for rules 1, 2)
        if posterior < N_LEGS:
            w1[i, posterior] = p.rule1_ipsilateral
            w2[i, posterior] = p.rule2_ipsilateral
        anterior = i - 2  # leg in front of i on the same side (sender for rules 1b, 3)
        if anterior >= 0:
            w1[i, anterior] = p.rule1_ipsilateral_backward
            w3[i, anterior] = p.rule3_ipsilateral
    return w1, w2, w3


def _smoothstep(x: np.ndarray) -> np.ndarray:
    """3 x^2 - 2 x^3 of x clipped to [0, 1] (in place on ``x``)."""
    np.minimum(np.maximum(x, 0.0, out=x), 1.0, out=x)
    return x * x * (3.0 - 2.0 * x)


class WalknetController:
    """The Walknet state machine for six legs; call :meth:`step` once per control period."""

    def __init__(self, parameters: WalknetParameters, model: RobotModel):
        if tuple(leg.name for leg in model.legs) != LEG_NAMES:
            raise ValueError(f"robot model legs must be {LEG_NAMES}")
        parameters.validate()
        self.p = parameters
        self.kin = HexapodKinematics.from_robot_model(model)
        p = parameters
        mount = self.kin.mount
        side = np.array([1.0 if name.startswith("L") else -1.0 for name in LEG_NAMES])
        segment = np.array([int(name[1]) - 1 for name in LEG_NAMES])
        aep_x = np.array([p.aep_x_front, p.aep_x_middle, p.aep_x_hind])[segment]
        height = np.where(segment == 0, p.stance_height_front, p.stance_height)
        self.side = side
        self.height = height  # (6,) stance height below the mount [m]
        self.center = np.stack(
            (
                mount[:, 0] + aep_x - 0.5 * p.step_length,
                mount[:, 1] + side * p.stance_width,
                mount[:, 2] - height,
            ),
            axis=1,
        )  # (6, 3) stance centres, body frame [m]
        self.ref = np.array([p.twist_reference_x, 0.0])
        self.half_step = 0.5 * p.step_length
        self.w1, self.w2, self.w3 = _neighbour_matrices(p)
        self.rule1_neighbours = self.w1 > 0
        self.min_threshold = -self.half_step + p.min_stance_fraction * p.step_length
        self.extreme_radius = self.half_step + p.pep_extreme
        self._extreme2 = self.extreme_radius**2
        self._cx = self.center[:, 0].copy()
        self._cy = self.center[:, 1].copy()
        self._ground = mount[:, 2] - height  # stance foot height in the body frame [m]
        self._aim_z = self._ground - p.touchdown_depth  # swing touch-down aim [m]
        self._rule3_onset = -self.half_step + p.rule3_onset * p.step_length
        self._rule3_scale = 1.0 / (self.half_step - self._rule3_onset)
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """All legs in stance at their stance centres, standing still."""
        self.target = self.center.copy()  # (6, 3) commanded foot points [m, body frame]
        self.swing = np.zeros(N_LEGS, dtype=bool)
        self.swing_time = np.zeros(N_LEGS)  # time since lift-off [s]
        self.swing_duration = np.full(N_LEGS, self.p.min_swing_time)  # planned [s]
        self.lift_point = self.center.copy()  # (6, 3) [m]
        self.since_touchdown = np.full(N_LEGS, 1e9)  # [s]
        self.direction = np.tile(np.array([-1.0, 0.0]), (N_LEGS, 1))  # (6, 2) stance direction
        self.aep = self.center[:, :2] - self.direction * self.half_step  # (6, 2) [m]
        self.ground_velocity = np.zeros((N_LEGS, 2))  # stance foot velocity at the centres [m/s]
        self.swing_offset = np.zeros((N_LEGS, 2))  # ground-speed matching offset of a swing [m]
        self.moving = np.zeros(N_LEGS, dtype=bool)  # legs whose foot speed exceeds the minimum
        self._direction_command: tuple[float, float] | None = None
        self.command = [0.0, 0.0]  # rate-limited [forward m/s, turn rad/s]
        self.progress = np.zeros(N_LEGS)  # last stance progress s [m]
        self.initialised = False
        self.heading_error = 0.0  # integrated commanded - measured yaw rate [rad]
        self.q_target, _ = self.kin.inverse(self.target)

    def standing_targets(self) -> np.ndarray:
        """Joint targets (18,) [rad] of the nominal standing posture (feet at the centres)."""
        q, _ = self.kin.inverse(self.center)
        return q.reshape(-1)

    def _update_direction(self, v: float, w: float) -> None:
        """Stance direction and AEP at the centres: v_foot(c) = -(v + w x (c - ref))."""
        rel_c = self.center[:, :2] - self.ref
        vc_x = -v + w * rel_c[:, 1]
        vc_y = -w * rel_c[:, 0]
        speed_c = np.sqrt(vc_x * vc_x + vc_y * vc_y)
        moving = speed_c > self.p.min_command_speed
        inv = 1.0 / np.maximum(speed_c, 1e-12)
        self.direction[moving, 0] = vc_x[moving] * inv[moving]
        self.direction[moving, 1] = vc_y[moving] * inv[moving]
        self.moving = moving
        self.aep = self.center[:, :2] - self.direction * self.half_step
        self.ground_velocity = np.stack((vc_x, vc_y), axis=1)  # (6, 2) at the centres [m/s]
        self._direction_command = (v, w)

    # ------------------------------------------------------------------- step
    def step(
        self,
        dt: float,
        command: np.ndarray,
        joint_angles: np.ndarray,
        contacts: np.ndarray,
        yaw_rate: float = math.nan,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Advance by ``dt`` [s].

        ``command`` (2,) = [forward speed m/s, turn rate rad/s CCW], ``joint_angles`` (18,) [rad]
        measured, ``contacts`` (6,) bool, ``yaw_rate`` [rad/s] the measured body yaw rate (a
        gyroscope; NaN = not available: no heading hold). Returns (joint targets (18,) [rad],
        swing (6,) bool).
        """
        p = self.p
        measured = self.kin.forward(joint_angles)
        if not self.initialised:
            # Start from the measured posture (keeps per-trial initial variability), bounded to the
            # workspace around the stance centres.
            margin = np.array([self.extreme_radius, self.extreme_radius, 0.05])
            self.target = np.clip(measured, self.center - margin, self.center + margin)
            self.initialised = True

        # Rate-limited command (plain floats: cheaper than numpy for two numbers).
        cmd = self.command
        dv = p.max_linear_accel * dt
        dw = p.max_angular_accel * dt
        v = cmd[0] + min(max(float(command[0]) - cmd[0], -dv), dv)
        w = cmd[1] + min(max(float(command[1]) - cmd[1], -dw), dw)
        cmd[0], cmd[1] = v, w
        if yaw_rate == yaw_rate and p.heading_gain > 0.0:  # not NaN: heading hold
            # Integral of (commanded - measured) yaw rate = heading error w.r.t. the commanded
            # course; a proportional correction of it turns the body back onto the course.
            error = self.heading_error + (w - float(yaw_rate)) * dt
            limit = p.heading_error_limit
            self.heading_error = min(max(error, -limit), limit)
            w += min(max(p.heading_gain * self.heading_error, -p.heading_max), p.heading_max)
        last = self._direction_command
        if last is None or last[0] != v or abs(last[1] - w) > 1e-3:
            self._update_direction(v, w)
        direction = self.direction

        # Progress of the measured feet along the stance direction [m].
        rel_x = measured[:, 0] - self._cx
        rel_y = measured[:, 1] - self._cy
        s = rel_x * direction[:, 0] + rel_y * direction[:, 1]
        self.progress = s
        swing = self.swing
        stance = ~swing
        swing_f = swing.astype(float)
        stance_f = 1.0 - swing_f

        # Coordination rules -> PEP shift [m] (positive = later lift-off).
        shift = self.w1 @ swing_f
        recent = stance_f * (self.since_touchdown < p.rule2_duration)
        shift -= self.w2 @ recent
        rule3 = (s - self._rule3_onset) * self._rule3_scale
        np.minimum(np.maximum(rule3, 0.0, out=rule3), 1.0, out=rule3)
        rule3 *= stance_f
        shift -= self.w3 @ rule3
        shift += self.half_step
        threshold = np.maximum(shift, self.min_threshold)

        moving_stance = stance & self.moving
        extreme = moving_stance & (rel_x * rel_x + rel_y * rel_y >= self._extreme2) & (s > 0.0)
        want = moving_stance & ((s >= threshold) | extreme)
        if want.any():
            self._lift_off(want, extreme, s - threshold)
            swing_f = swing.astype(float)
            stance_f = 1.0 - swing_f

        # Swing movement.
        self.swing_time += dt * swing_f
        self.since_touchdown += dt * stance_f
        tgt = self.target
        if swing.any():
            self._swing_update(dt, contacts, measured)
            swing_f = swing.astype(float)
            stance_f = 1.0 - swing_f

        # Stance movement: v_foot = -(v + w x (p - ref)) for legs in stance after this period's
        # transitions, plus the height controller.
        k = dt * stance_f
        rx = tgt[:, 0] - self.ref[0]
        tgt[:, 0] += k * (w * (tgt[:, 1] - self.ref[1]) - v)
        tgt[:, 1] -= k * (w * rx)
        tgt[:, 2] += (k * p.height_gain) * (self._ground - tgt[:, 2])

        q, _ = self.kin.inverse(tgt)
        self.q_target = q
        return q.reshape(-1), swing.copy()

    def _lift_off(self, want: np.ndarray, extreme: np.ndarray, urgency: np.ndarray) -> None:
        """Start swings; of rule-1 neighbours wanting to lift together only the most urgent does
        (a leg at its workspace limit always may)."""
        candidates = np.flatnonzero(want)
        if len(candidates) > 1:
            accepted = []
            order = candidates[np.argsort(-urgency[candidates])]
            busy = self.swing.copy()
            for i in order:
                if extreme[i] or not np.any(busy & self.rule1_neighbours[i]):
                    accepted.append(int(i))
                    busy[i] = True
        else:
            accepted = [int(candidates[0])]
        p = self.p
        for i in accepted:
            self.swing[i] = True
            self.swing_time[i] = 0.0
            self.lift_point[i] = self.target[i]
            self.swing_offset[i] = 0.0
            gap = self.aep[i] - self.target[i, :2]
            distance = float(np.hypot(gap[0], gap[1]))
            self.swing_duration[i] = max(p.min_swing_time, distance / p.swing_speed)

    def _swing_update(self, dt: float, contacts: np.ndarray, measured: np.ndarray) -> None:
        """Move the swinging feet along their trajectories; end swings on touch-down.

        Horizontally the foot goes from the lift-off point to the AEP between phase
        ``swing_lift_phase`` and ``swing_land_phase``; before and after it moves with the ground
        (the stance velocity) so that it leaves and meets the ground without scuffing, aiming
        ahead of the AEP by the distance the ground moves during the landing part.
        """
        p = self.p
        swing = self.swing
        t = self.swing_time
        duration = self.swing_duration
        phase = t / duration
        lift = self.lift_point
        matching = (phase < p.swing_lift_phase) | (phase > p.swing_land_phase)
        self.swing_offset += self.ground_velocity * (dt * matching)[:, None]
        span = p.swing_land_phase - p.swing_lift_phase
        horizontal = _smoothstep((phase - p.swing_lift_phase) * (1.0 / span))
        aim = self.aep - self.ground_velocity * (duration * (1.0 - p.swing_land_phase))[:, None]
        z = lift[:, 2] + (self._aim_z - lift[:, 2]) * _smoothstep(phase)
        ph = np.minimum(phase, 1.0)
        bump = (1.0 - p.swing_profile) * np.sin(np.pi * ph)
        bump += p.swing_profile * 0.5 * (1.0 - np.cos(2.0 * np.pi * ph))
        z += p.swing_height * bump
        search = np.minimum(p.search_speed * np.maximum(t - duration, 0.0), p.search_depth)
        z -= search
        tgt = self.target
        sel = swing[:, None]
        xy = lift[:, :2] + (aim - lift[:, :2]) * horizontal[:, None]
        xy += self.swing_offset
        np.copyto(tgt[:, :2], xy, where=sel)
        np.copyto(tgt[:, 2], z, where=swing)
        down = contacts & (phase >= p.touchdown_phase)
        down |= search >= p.search_depth
        down &= swing
        if down.any():
            swing[down] = False
            self.since_touchdown[down] = 0.0
            if p.touchdown_adopt > 0.0:
                a = p.touchdown_adopt
                tgt[down] = (1.0 - a) * tgt[down] + a * measured[down]
