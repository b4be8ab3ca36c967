"""Vectorised analytic leg kinematics of HECTOR, derived from the robot description.

One source of truth: every constant here is computed from the URDF through
:mod:`components.robot.model` (joint origins, axes, limits, foot point). Nothing about
the geometry is typed in by hand.

Frames and units: positions are in the **body frame** (x forward, y left, z up, origin at the
hind leg mounts, as in the URDF) in metres; joint angles are in radians, in the canonical
``JOINT_NAMES`` order (leg-major L1 R1 L2 R2 L3 R3, joints alpha/beta/gamma within a leg).

Structure assumed (and checked when the model is built): each leg is a revolute chain
alpha -> beta -> gamma where the beta and gamma axes are parallel. Then beta and gamma move the
foot in a plane perpendicular to their common axis, and alpha turns that plane. Inverse
kinematics is closed-form:

1. alpha: the target, seen from the alpha joint frame, must lie in the beta/gamma plane after
   turning back by alpha. That is ``A cos(alpha) + B sin(alpha) = C``; the branch is chosen once
   (at the standing posture) and kept.
2. beta, gamma: a planar two-link problem (law of cosines), knee branch chosen once so that the
   knee is up at the standing posture.

All per-step work is a handful of numpy operations on (6,)-(6, 7, 3) arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from components.robot.model import RobotModel

N_LEGS = 6


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class KinematicsReport:
    """How well the closed-form model reproduces the reference FK of the robot model."""

    max_fk_error_m: float  # fast FK vs robot_model FK over random joint samples [m]


class HexapodKinematics:
    """Forward and inverse kinematics of the six legs, all legs at once.

    Build with :meth:`from_robot_model`. ``forward`` maps joint angles (6, 3) [rad] to foot points
    (6, 3) [m, body frame]; ``inverse`` maps foot points to joint angles, clipped to the URDF
    joint limits.
    """

    def __init__(self, model: RobotModel):
        self.model = model
        legs = model.legs
        if len(legs) != N_LEGS:
            raise ValueError(f"expected {N_LEGS} legs, got {len(legs)}")
        self.lower = np.array([leg.lower for leg in legs])  # (6, 3) [rad]
        self.upper = np.array([leg.upper for leg in legs])  # (6, 3) [rad]
        self.mount = np.array([leg.mount for leg in legs])  # (6, 3) alpha joint origin [m]

        t0 = np.zeros((N_LEGS, 3))
        r0 = np.zeros((N_LEGS, 3, 3))
        m_ik = np.zeros((N_LEGS, 7, 3))  # projections of p_A needed by IK (in alpha frame)
        fk_p = np.zeros((N_LEGS, 3, 3))  # FK basis vectors, body frame: rows g = (b', e1, e2)
        fk_q = np.zeros((N_LEGS, 3, 3))
        fk_s = np.zeros((N_LEGS, 3, 3))
        a_u = np.zeros(N_LEGS)
        plane_d = np.zeros(N_LEGS)
        a_e1 = np.zeros(N_LEGS)
        a_e2 = np.zeros(N_LEGS)
        e1_b = np.zeros(N_LEGS)
        e2_b = np.zeros(N_LEGS)
        len1 = np.zeros(N_LEGS)
        len2 = np.zeros(N_LEGS)
        theta0 = np.zeros(N_LEGS)
        for k, leg in enumerate(legs):
            j0, j1, j2 = leg.joints
            t0[k] = j0.origin[:3, 3]
            r0[k] = j0.origin[:3, :3]
            a = _unit(j0.axis)
            # Coxa frame (alpha joint frame rotated by alpha): beta joint origin and axis.
            b = j1.origin[:3, 3]
            r1 = j1.origin[:3, :3]
            u = _unit(r1 @ j1.axis)
            c = b + r1 @ j2.origin[:3, 3]
            u_gamma = _unit(r1 @ j2.origin[:3, :3] @ j2.axis)
            if np.linalg.norm(np.cross(u, u_gamma)) > 1e-9:
                raise ValueError(f"leg {leg.name}: beta and gamma axes are not parallel")
            f0 = c + r1 @ j2.origin[:3, :3] @ leg.foot
            l1 = c - b
            l1 = l1 - (u @ l1) * u
            l2 = f0 - c
            l2 = l2 - (u @ l2) * u
            if np.linalg.norm(l1) < 1e-9 or np.linalg.norm(l2) < 1e-9:
                raise ValueError(f"leg {leg.name}: degenerate femur/tibia in the joint plane")
            e1 = _unit(l1)
            e2 = np.cross(u, e1)
            len1[k] = np.linalg.norm(l1)
            len2[k] = np.linalg.norm(l2)
            theta0[k] = np.arctan2(l2 @ e2, l2 @ e1)
            a_u[k] = a @ u
            plane_d[k] = u @ f0
            a_e1[k] = a @ e1
            a_e2[k] = a @ e2
            e1_b[k] = e1 @ b
            e2_b[k] = e2 @ b
            # IK projections of the target p_A (alpha frame): rows
            # 0: a, 1: u_perp, 2: a x u, 3: e1_perp, 4: a x e1, 5: e2_perp, 6: a x e2.
            rows = [
                a,
                u - (a @ u) * a,
                np.cross(a, u),
                e1 - (a @ e1) * a,
                np.cross(a, e1),
                e2 - (a @ e2) * a,
                np.cross(a, e2),
            ]
            # p_A = R0^T (p - t0), so row . p_A = (R0 row) . (p - t0).
            m_ik[k] = np.array([r0[k] @ row for row in rows])
            # FK: foot in coxa frame = b' + x1 e1 + x2 e2, with b' = b + (u.(f0 - b)) u.
            b_prime = b + (u @ (f0 - b)) * u
            for g, vec in enumerate((b_prime, e1, e2)):
                fk_p[k, g] = r0[k] @ ((a @ vec) * a)
                fk_q[k, g] = r0[k] @ (vec - (a @ vec) * a)
                fk_s[k, g] = r0[k] @ np.cross(a, vec)
        self._t0 = t0
        self._m_ik = m_ik
        self._m_ik_t0 = np.einsum("kij,kj->ki", m_ik, t0)
        self._fk_p, self._fk_q, self._fk_s = fk_p, fk_q, fk_s
        self._a_u, self._plane_d = a_u, plane_d
        self._a_e1, self._a_e2, self._e1_b, self._e2_b = a_e1, a_e2, e1_b, e2_b
        self._len1, self._len2, self._theta0 = len1, len2, theta0
        self._cos_num = len1**2 + len2**2
        self._cos_den = 2.0 * len1 * len2
        self._fk_w = np.ones((N_LEGS, 3))
        self._q_buf = np.zeros((N_LEGS, 3))
        # Branches, chosen at the standing posture of the robot model.
        self._alpha_sign = np.ones(N_LEGS)
        self._knee_sign = np.ones(N_LEGS)
        standing_q = model.standing_posture().reshape(N_LEGS, 3)
        standing_p = self.forward(standing_q)
        best_err = np.full(N_LEGS, np.inf)
        signs = (1.0, -1.0)
        chosen_alpha = np.ones(N_LEGS)
        chosen_knee = np.ones(N_LEGS)
        for sa in signs:
            for sk in signs:
                self._alpha_sign[:] = sa
                self._knee_sign[:] = sk
                q, _ = self.inverse(standing_p)
                err = np.abs(q - standing_q).max(axis=1)
                better = err < best_err
                best_err[better] = err[better]
                chosen_alpha[better] = sa
                chosen_knee[better] = sk
        self._alpha_sign = chosen_alpha
        self._knee_sign = chosen_knee
        if np.any(best_err > 1e-6):
            raise ValueError(f"closed-form IK does not reproduce the standing posture: {best_err}")

    @classmethod
    def from_robot_model(cls, model: RobotModel) -> HexapodKinematics:
        """Build from a parsed robot description (:func:`robot_model.parse_urdf`)."""
        return cls(model)

    def forward(self, q: np.ndarray) -> np.ndarray:
        """Foot points (6, 3) [m, body frame] for joint angles (6, 3) or (18,) [rad]."""
        q = np.asarray(q, dtype=float).reshape(N_LEGS, 3)
        q1 = q[:, 1]
        q12 = q1 + q[:, 2]
        q12 += self._theta0
        w = self._fk_w
        w[:, 1] = self._len1 * np.cos(q1) + self._len2 * np.cos(q12)
        w[:, 2] = self._len1 * np.sin(q1) + self._len2 * np.sin(q12)
        basis = self._fk_q * np.cos(q[:, 0])[:, None, None]
        basis += self._fk_s * np.sin(q[:, 0])[:, None, None]
        basis += self._fk_p
        out = (w[:, None, :] @ basis)[:, 0, :]
        out += self._t0
        return out

    def inverse(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint angles (6, 3) [rad] placing the feet at ``p`` (6, 3) [m, body frame].

        Returns ``(q, reachable)``: ``q`` clipped to the joint limits; ``reachable`` (6,) bool is
        False where the target was outside the leg's reach or its joint limits (then ``q`` is the
        nearest clipped solution: the foot goes as far towards the target as the leg allows).
        """
        d = (self._m_ik @ p[:, :, None])[:, :, 0]
        d -= self._m_ik_t0
        d0 = d[:, 0]
        big_a = d[:, 1]
        big_b = d[:, 2]
        ratio = self._plane_d - self._a_u * d0
        ratio /= np.sqrt(big_a * big_a + big_b * big_b) + 1e-300
        reachable = np.abs(ratio) <= 1.0
        np.minimum(np.maximum(ratio, -1.0, out=ratio), 1.0, out=ratio)
        q = self._q_buf
        alpha = q[:, 0]
        np.arctan2(big_b, big_a, out=alpha)
        alpha += self._alpha_sign * np.arccos(ratio)
        alpha[alpha > np.pi] -= 2.0 * np.pi
        alpha[alpha < -np.pi] += 2.0 * np.pi
        ca = np.cos(alpha)
        sa = np.sin(alpha)
        x1 = self._a_e1 * d0 + ca * d[:, 3] + sa * d[:, 4] - self._e1_b
        x2 = self._a_e2 * d0 + ca * d[:, 5] + sa * d[:, 6] - self._e2_b
        cos_t = x1 * x1 + x2 * x2
        cos_t -= self._cos_num
        cos_t /= self._cos_den
        reachable &= np.abs(cos_t) <= 1.0
        np.minimum(np.maximum(cos_t, -1.0, out=cos_t), 1.0, out=cos_t)
        theta = self._knee_sign * np.arccos(cos_t)
        gamma = q[:, 2]
        np.subtract(theta, self._theta0, out=gamma)
        gamma[gamma > np.pi] -= 2.0 * np.pi
        gamma[gamma < -np.pi] += 2.0 * np.pi
        beta = q[:, 1]
        np.arctan2(x2, x1, out=beta)
        beta -= np.arctan2(self._len2 * np.sin(theta), self._len1 + self._len2 * cos_t)
        beta[beta > np.pi] -= 2.0 * np.pi
        beta[beta < -np.pi] += 2.0 * np.pi
        clipped = np.minimum(np.maximum(q, self.lower), self.upper)
        reachable &= (clipped == q).all(axis=1)
        return clipped, reachable

    def check(self, samples: int = 200, seed: int = 0) -> KinematicsReport:
        """Compare the fast FK against the robot model's reference FK on random joint angles."""
        rng = np.random.default_rng(seed)
        worst = 0.0
        for _ in range(samples):
            q = rng.uniform(self.lower, self.upper)
            reference = self.model.forward_kinematics(q.reshape(-1))
            worst = max(worst, float(np.abs(self.forward(q) - reference).max()))
        return KinematicsReport(max_fk_error_m=worst)
