"""Walknet logic without physics: ports, stance movement, swing/stance transitions, rule 1."""

from __future__ import annotations

import numpy as np
import pytest

from components.robot import model as robot_model
from components.sdk.protocol import resolve_parameters
from components.walknet.component import Walknet
from components.walknet.controller import WalknetController, WalknetParameters

DT = 0.01


def controller(**overrides) -> WalknetController:
    return WalknetController(WalknetParameters(**overrides), robot_model.hector())


def test_description_ports_and_period():
    d = Walknet.describe()
    assert d.period_ns == 10_000_000 and not d.feedthrough
    assert d.inputs["command"].shape == (2,)
    assert d.inputs["joint_angles"].shape == (18,)
    assert d.inputs["foot_contacts"].dtype == "bool"
    assert d.outputs["joint_targets"].shape == (18,)
    assert d.outputs["swing"].shape == (6,)
    params = resolve_parameters(d, {})
    assert params["step_length"] == 0.16 and params["stance_height_front"] == 0.22
    assert params["aep_x_front"] == 0.12 and params["min_swing_time"] == 0.4


def test_stance_feet_move_with_the_negative_body_twist():
    c = controller(max_linear_accel=1e9, max_angular_accel=1e9)
    q = c.standing_targets()
    c.step(DT, np.zeros(2), q, np.ones(6, bool))
    before = c.target.copy()
    v, w = 0.2, 0.3
    c.step(DT, np.array([v, w]), q, np.ones(6, bool))
    assert not c.swing.any()
    r = before[:, :2] - c.ref
    expected = np.stack((-v + w * r[:, 1], -w * r[:, 0]), axis=1)
    np.testing.assert_allclose((c.target[:, :2] - before[:, :2]) / DT, expected, atol=1e-9)


def test_leg_at_pep_swings_to_the_aep_and_lands_on_contact():
    c = controller()
    q = c.standing_targets()
    c.step(DT, np.zeros(2), q, np.ones(6, bool))
    # Put L2's foot 1 mm behind its PEP, everything else at the centres.
    feet = c.center.copy()
    feet[2, 0] -= c.half_step + 0.001
    angles, _ = c.kin.inverse(feet)
    _, swing = c.step(DT, np.array([0.1, 0.0]), angles.reshape(-1), np.ones(6, bool))
    assert swing.tolist() == [False, False, True, False, False, False]
    no_contact = np.ones(6, bool)
    no_contact[2] = False
    heights = []
    for _ in range(round(c.swing_duration[2] / DT) - 1):
        _, swing = c.step(DT, np.array([0.1, 0.0]), angles.reshape(-1), no_contact)
        heights.append(c.target[2, 2])
        assert swing[2]
    assert max(heights) > c.center[2, 2] + 0.03  # the foot was lifted
    # Near the end of the swing the foot is about at its AEP (ahead of the centre).
    assert c.target[2, 0] > c.center[2, 0] + 0.05
    _, swing = c.step(DT, np.array([0.1, 0.0]), angles.reshape(-1), np.ones(6, bool))
    assert not swing[2]


def test_rule1_neighbour_in_swing_delays_lift_off():
    c = controller()
    q = c.standing_targets()
    c.step(DT, np.zeros(2), q, np.ones(6, bool))
    c.swing[3] = True  # R2, the contralateral neighbour of L2, is swinging
    c.swing_duration[3] = 10.0
    feet = c.center.copy()
    feet[2, 0] -= c.half_step + 0.001  # L2 just past its unshifted PEP
    angles, _ = c.kin.inverse(feet)
    _, swing = c.step(DT, np.array([0.1, 0.0]), angles.reshape(-1), np.ones(6, bool))
    assert not swing[2]
    feet[2, 0] -= c.p.rule1_contralateral  # past the rule-1 shifted PEP
    angles, _ = c.kin.inverse(feet)
    _, swing = c.step(DT, np.array([0.1, 0.0]), angles.reshape(-1), np.ones(6, bool))
    assert swing[2]


def test_standing_still_never_swings():
    w = Walknet()
    w.setup(resolve_parameters(Walknet.describe(), {}), 0, 0)
    q = w.controller.standing_targets()
    for k in range(100):
        out = w.step(k * 10_000_000, 10_000_000, {"joint_angles": q})
        assert not out["swing"].any()
    np.testing.assert_allclose(out["joint_targets"], q, atol=1e-9)


def test_invalid_parameters_are_rejected():
    with pytest.raises(ValueError, match="step_length"):
        controller(step_length=-0.1)
