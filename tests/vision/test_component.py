"""The Vision component: description, parameters, and the active-gaze phases (stage d)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.sdk.protocol import Causality, resolve_parameters, set_up
from components.vision.component import Vision
from components.world import Goal, World

DT_NS = 50_000_000
DT = DT_NS / 1e9


def pose(x=0.0, y=0.0, yaw=0.0):
    return np.array([x, y, 0.3, 0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])


def test_description():
    d = Vision.describe()
    assert d.period_ns == 50_000_000 and d.feedthrough
    assert d.inputs["image"].shape == (400, 400) and d.inputs["image"].dtype == "uint16"
    assert d.inputs["image"].kind == "image" and d.inputs["body_pose"].kind == "pose"
    assert d.outputs["command"].shape == (2,)
    assert d.outputs["nearness"].shape == (116, 116) and d.outputs["nearness"].dtype == "float32"
    assert d.outputs["phase"].dtype == "int32"
    for name in ("gamma", "cad", "can", "w", "alpha"):
        assert d.outputs[name].shape == () and d.outputs[name].dtype == "float64"
    p = resolve_parameters(d, {})
    assert p["gain"] == 1.0 and p["threshold"] == 12.0
    assert (p["translation_s"], p["averaging_s"], p["translation_frames"]) == (4.0, 3.0, 0)
    assert p["tau_hp"] == 0.02 and p["tau_lp"] == 0.035 and p["comanv_reduction"] == "mean"
    # the defaults chosen by the reproduction study (docs/reproduction.md)
    assert (p["cad_reading"], p["averaging"], p["filters"]) == ("opposite_scaled", "comanv", "zoh")
    assert p["comanv_azimuth"] == "stretched"
    assert (p["nearness_transform"], p["nearness_normalisation"]) == ("sqrt", "none")
    assert p["nearness_source"] == "emd"
    custom = Vision.describe({"lens_width": 640, "lens_height": 480, "n_receptors": 60})
    assert custom.inputs["image"].shape == (480, 640)
    assert custom.outputs["nearness"].shape == (60, 60)
    assert all(v.causality is Causality.PARAMETER for v in d.parameters.values())


def test_bad_parameters_are_named():
    with pytest.raises(ValueError, match="comanv_reduction"):
        set_up(Vision(), {"comanv_reduction": "median"}, 0, 0, None)
    with pytest.raises(ValueError, match="unknown parameter 'gian'"):
        set_up(Vision(), {"gian": 2.0}, 0, 0, None)


def run_closed_loop(vision, frames, yaw0=0.0, position_of=None):
    """Feed a static image and a body yaw that follows the commanded turn rate (one frame
    later). position_of(k) gives the body (x, y) at frame k (default origin)."""
    image = np.full((400, 400), 500, np.uint16)
    yaw, log = yaw0, []
    for k in range(frames):
        x, y = position_of(k) if position_of else (0.0, 0.0)
        out = vision.step(k * DT_NS, DT_NS, {"image": image, "body_pose": pose(x, y, yaw)})
        log.append({**{n: np.asarray(v).copy() for n, v in out.items()}, "yaw": yaw})
        yaw += float(out["command"][1]) * DT
    return log


def test_phases_averaging_window_and_centring():
    vision = Vision()
    set_up(vision, {}, 0, 0, World(goal=Goal((10.0, 0.0))))
    # alpha = +40 deg for the first 20 translation frames, +10 deg for the last 60
    tan40, tan10 = math.tan(math.radians(40)), math.tan(math.radians(10))

    def position_of(k):
        return (0.0, -10.0 * (tan40 if k < 20 else tan10))

    log = run_closed_loop(vision, 200, position_of=position_of)
    phases = np.array([int(e["phase"]) for e in log])
    # exactly 80 frames of translation at [0.2 m/s, 0], then rotation
    assert np.all(phases[:80] == 0) and phases[80] == 1
    assert all(np.allclose(e["command"], [0.2, 0.0]) for e in log[:80])
    assert math.degrees(float(log[20]["gamma"])) == pytest.approx(10.0)  # static: gamma = alpha
    # the average covers the last 60 frames only (all +10 deg; with all 80 it would be 17.5)
    assert math.degrees(float(log[80]["gamma_mean"])) == pytest.approx(10.0, abs=1e-9)
    rotation = np.flatnonzero(phases[80:] == 0)
    end = 80 + int(rotation[0])  # first frame of the next translation
    assert end > 81
    assert np.all(phases[80:end] == 1)
    turn = np.array([e["command"][1] for e in log[80:end]])
    assert np.all(turn > 0) and np.all(turn <= 0.4 + 1e-12)  # left, clipped to max_turn_rate
    assert all(e["command"][0] == 0.0 for e in log[80:end])  # on the spot
    # rotation ended because the target (yaw at frame 80 + 10 deg) was centred within 2 deg
    target = float(log[79]["yaw"]) + math.radians(10.0)
    assert abs(float(log[end]["yaw"]) - target) < math.radians(2.0)
    assert abs(float(log[end - 1]["yaw"]) - target) >= math.radians(2.0)
    # the next translation is again 80 frames; the goal is then ~ahead (|mean gamma| < 2 deg),
    # so its rotation phase ends at once and frame end + 80 already starts translation no. 3
    assert np.all(phases[end : end + 80] == 0)
    assert float(log[end + 78]["gamma_mean"]) == pytest.approx(math.radians(10.0))
    assert abs(float(log[end + 79]["gamma_mean"])) < math.radians(2.0)  # new mean at frame 80
    assert phases[end + 80] == 0


def test_turns_right_for_negative_heading():
    vision = Vision()
    set_up(vision, {"max_turn_rate": 0.3}, 0, 0, World(goal=Goal((10.0, -10.0))))
    log = run_closed_loop(vision, 140)
    assert math.degrees(float(log[80]["gamma_mean"])) == pytest.approx(-45.0)
    turn = np.array([e["command"][1] for e in log[80:] if int(e["phase"]) == 1])
    assert turn.size > 0 and np.all(turn < 0) and turn.min() >= -0.3 - 1e-12
    assert turn[0] == pytest.approx(-0.3)  # 2/s * 45 deg is clipped


def test_goal_outside_view_means_can_zero_in_the_component():
    vision = Vision()
    set_up(vision, {}, 0, 0, World(goal=Goal((-10.0, 1.0))))  # behind the robot
    rng = np.random.default_rng(0)
    base = rng.integers(100, 900, (400, 400)).astype(np.uint16)
    for k in range(6):  # a moving image so that the measured CAN is large
        image = np.roll(base, k, axis=1)
        out = vision.step(k * DT_NS, DT_NS, {"image": image, "body_pose": pose()})
    assert float(out["can_measured"]) > 0.0
    assert float(out["can"]) == 0.0 and float(out["w"]) == 0.0
    assert float(out["gamma"]) == pytest.approx(float(out["alpha"]))
    assert abs(float(out["alpha"])) > math.radians(170)
    assert out["nearness"].dtype == np.float32 and out["nearness"].shape == (116, 116)


def test_averaging_readings_over_a_flipping_head_on_obstacle():
    """Per-frame CAD flipping between about -87 and +87 deg (opposite reading, obstacle almost
    straight ahead, the left side nearer by 4 % on every other frame and the right by 3 % on
    the others): a mean of gamma cancels it, the mean COMANV keeps the (left) side."""
    from components.vision.controller import (
        ActiveGaze,
        ControllerConfig,
        DirectionController,
        GazeConfig,
    )
    from components.vision.retina import Retina

    azimuth = Retina().azimuth
    controller = DirectionController(
        azimuth, ControllerConfig(gain=1.0, threshold=0.0, cad_reading="opposite_scaled")
    )
    left_heavy = np.zeros((116, 116), np.float32)
    left_heavy[:, 38], left_heavy[:, 77] = 52.0, 50.0
    right_heavy = left_heavy[:, ::-1].copy()
    right_heavy[:, 38], right_heavy[:, 77] = 50.0, 51.5
    maps = [left_heavy, right_heavy] * 30
    targets = {}
    for averaging in ("gamma_circular", "gamma_arithmetic", "comanv"):
        gaze = ActiveGaze(
            GazeConfig(translation_frames=60, averaging_frames=60, averaging=averaging),
            controller,
        )
        for nearness in maps:
            gaze.step(controller(nearness, 0.0), 0.0)
        assert gaze.phase == 1  # the translation ended at frame 60
        targets[averaging] = math.degrees(gaze.gamma_mean)
    per_frame = [math.degrees(controller(m, 0.0).cad) for m in (left_heavy, right_heavy)]
    assert per_frame[0] < -80 and per_frame[1] > 80
    assert targets["gamma_arithmetic"] == pytest.approx((per_frame[0] + per_frame[1]) / 2)
    assert abs(targets["gamma_arithmetic"]) < 1.0 and abs(targets["gamma_circular"]) < 1.0
    assert targets["comanv"] < -80  # the mean vector is left-heavy: a hard right turn
    with pytest.raises(ValueError, match="needs the DirectionController"):
        ActiveGaze(GazeConfig(averaging="comanv"))


def test_reading_parameters_are_validated_and_reach_the_pipeline():
    vision = Vision()
    set_up(
        vision,
        {"cad_reading": "opposite_scaled", "averaging": "comanv", "filters": "recursive"},
        0,
        0,
        None,
    )
    assert vision.controller.config.cad_reading == "opposite_scaled"
    assert vision.gaze.config.averaging == "comanv"
    assert vision.emd.config.discretisation == "recursive"
    vision = Vision()
    set_up(
        vision,
        {
            "comanv_azimuth": "stretched",
            "nearness_transform": "log1p",
            "nearness_normalisation": "minmax",
        },
        0,
        0,
        None,
    )
    assert vision.controller.config.comanv_azimuth == "stretched"
    assert vision.controller.config.normalisation == "minmax"
    assert vision.emd.config.nearness_transform == "log1p"
    for name, bad in (
        ("cad_reading", "inverse"),
        ("averaging", "median"),
        ("filters", "tustin"),
        ("comanv_azimuth", "panoramic"),
        ("nearness_transform", "log"),
        ("nearness_normalisation", "zscore"),
    ):
        with pytest.raises(ValueError, match=f"parameter '{name}' must be one of"):
            set_up(Vision(), {name: bad}, 0, 0, None)


def test_the_renderers_10_bit_counts_reach_the_emds_unscaled_and_other_depths_are_scaled():
    """At the default bit depth the factor is exactly 1.0 (the closed loop's frames go in as
    they are: the same nearness, bit for bit, as the stages run by hand); a uint8 frame and a
    12-bit uint16 frame of the same scene give the same map up to their quantisation."""
    from components.vision.component import intensity_factors
    from components.vision.emd import EMDArray
    from components.vision.retina import Retina

    assert intensity_factors({})["uint16"] == 1.0
    rng = np.random.default_rng(4)
    texture = rng.integers(100, 900, (400, 400 + 20))
    frames = [texture[:, k : k + 400].astype(np.uint16) for k in range(0, 20, 2)]
    retina, emd = Retina(), EMDArray((116, 116))
    by_hand = [emd.step(retina(f), DT).copy() for f in frames]
    maps = {}
    for label, parameters, make in (
        ("10-bit", {}, lambda f: f),
        ("12-bit", {"bit_depth": 12}, lambda f: np.round(f * (4095 / 1023)).astype(np.uint16)),
        ("8-bit", {}, lambda f: np.round(f * (255 / 1023)).astype(np.uint8)),
    ):
        vision = Vision()
        set_up(vision, parameters, 0, 0, None)
        maps[label] = [
            vision.step(k * DT_NS, DT_NS, {"image": make(f), "body_pose": pose()})["nearness"]
            for k, f in enumerate(frames)
        ]
    assert all(np.array_equal(a, b) for a, b in zip(maps["10-bit"], by_hand, strict=True))
    mean = {label: float(np.mean(m[-1])) for label, m in maps.items()}
    assert mean["12-bit"] == pytest.approx(mean["10-bit"], rel=0.002)
    assert mean["8-bit"] == pytest.approx(mean["10-bit"], rel=0.05)
