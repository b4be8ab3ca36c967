"""Stage (b): high-pass, horizontal/vertical correlation EMDs, mu_r (eq. 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from components.vision.emd import EMDArray, EMDConfig
from components.vision.retina import Retina

DT = 0.05
N = 116
ANGLES = np.degrees(Retina().azimuth)  # +86.25 .. -86.25 deg, index 0 = left / top


def grating(axis: str, speed_deg_s: float, frames: int, wavelength=15.0, mean=500.0, amp=200.0):
    """Receptor frames of a sine grating drifting at ``speed`` towards +angle on ``axis``."""
    for k in range(frames):
        shift = speed_deg_s * DT * k
        profile = mean + amp * np.sin(2 * np.pi * (ANGLES - shift) / wavelength)
        if axis == "azimuth":  # varies along columns, drifts in azimuth
            yield np.broadcast_to(profile[None, :], (N, N)).astype(np.float32)
        else:  # varies along rows, drifts in elevation
            yield np.broadcast_to(profile[:, None], (N, N)).astype(np.float32)


def run(frames, settle=10):
    emd = EMDArray((N, N))
    h, v, mu = [], [], []
    for k, x in enumerate(frames):
        emd.step(x, DT)
        if k >= settle:
            h.append(emd.h.copy())
            v.append(emd.v.copy())
            mu.append(emd.mu.copy())
    return np.mean(h, axis=0), np.mean(v, axis=0), np.mean(mu, axis=0), emd


def test_opposite_directions_give_opposite_signs():
    h_left, v_left, _, _ = run(grating("azimuth", +30.0, 40))
    h_right, _, _, _ = run(grating("azimuth", -30.0, 40))
    assert h_left.mean() > 0  # motion towards +azimuth (left) -> h > 0
    assert h_right.mean() < 0
    assert np.all(h_left[:, 5:-5] > 0) and np.all(h_right[:, 5:-5] < 0)
    assert abs(h_left.mean() + h_right.mean()) < 1e-3 * abs(h_left.mean())
    assert np.max(np.abs(v_left)) == 0.0  # a purely horizontal pattern drives no vertical EMD


def test_vertical_detectors_respond_to_vertical_motion():
    h_up, v_up, _, _ = run(grating("elevation", +30.0, 40))
    _, v_down, _, _ = run(grating("elevation", -30.0, 40))
    assert v_up.mean() > 0 and v_down.mean() < 0  # up (towards row 0) -> v > 0
    assert np.all(v_up[5:-5] > 0)
    assert abs(v_up.mean() + v_down.mean()) < 1e-3 * v_up.mean()
    assert np.max(np.abs(h_up)) == 0.0


def test_mu_is_the_length_of_h_and_v():
    rng = np.random.default_rng(1)
    emd = EMDArray((N, N))
    for _ in range(5):
        emd.step(rng.uniform(0, 1023, (N, N)).astype(np.float32), DT)
    assert np.allclose(emd.mu, np.hypot(emd.h, emd.v), rtol=1e-5)
    assert np.any(emd.h != 0) and np.any(emd.v != 0)


def test_static_image_gives_zero_once_transients_decay():
    emd = EMDArray((N, N))
    moving = list(grating("azimuth", 30.0, 20))
    for x in moving:
        emd.step(x, DT)
    moving_level = float(emd.mu.mean())
    after = [float(emd.step(moving[-1], DT).max()) for _ in range(15)]
    # after the motion stops, hp decays as a_hp^k = 0.082^k and the delayed signal as ~0.24^k,
    # so mu falls by ~0.02 per frame; stated bound: below 1e-8 of the moving level by frame 10
    assert moving_level > 1e3
    assert after[10] < 1e-8 * moving_level
    # a switch between two unrelated still images is no motion either: the temporal step is the
    # same at every receptor, so both half-detectors cancel (to float rounding)
    rng = np.random.default_rng(2)
    fresh = EMDArray((N, N))
    fresh.step(rng.uniform(0, 1023, (N, N)).astype(np.float32), DT)
    still = rng.uniform(0, 1023, (N, N)).astype(np.float32)
    switch = [float(fresh.step(still, DT).max()) for _ in range(5)]
    assert max(switch) < 1e-6 * moving_level
    # and a scene static from the first frame on never responds
    static = EMDArray((N, N))
    assert all(static.step(still, DT).max() == 0.0 for _ in range(5))


@pytest.mark.parametrize("dt", [0.05, 0.01])
def test_filters_are_the_exact_zoh_discretisation(dt):
    emd = EMDArray((2, 2), EMDConfig(tau_hp=0.02, tau_lp=0.035))
    a_hp, a_lp = math.exp(-dt / 0.02), math.exp(-dt / 0.035)
    emd.step(np.zeros((2, 2), np.float32), dt)
    hp, lp = [], []
    for _ in range(6):
        emd.step(np.full((2, 2), 100.0, np.float32), dt)  # a step of 100 counts
        hp.append(float(emd.hp[0, 0]))
        lp.append(float(emd.lp[0, 0]))
    expected_hp = [100.0 * a_hp**k for k in range(6)]
    expected_lp = [0.0]
    for k in range(1, 6):  # ZOH low-pass: lags one frame, sees hp[k-1]
        expected_lp.append(a_lp * expected_lp[-1] + (1 - a_lp) * expected_hp[k - 1])
    assert np.allclose(hp, expected_hp, rtol=1e-5)
    assert np.allclose(lp, expected_lp, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("dt", [0.05, 0.01])
def test_recursive_filters_are_the_backward_euler_forms(dt):
    emd = EMDArray((2, 2), EMDConfig(tau_hp=0.02, tau_lp=0.035, discretisation="recursive"))
    a_hp, a_lp = 0.02 / (0.02 + dt), 0.035 / (0.035 + dt)
    emd.step(np.zeros((2, 2), np.float32), dt)
    hp, lp = [], []
    for _ in range(6):
        emd.step(np.full((2, 2), 100.0, np.float32), dt)
        hp.append(float(emd.hp[0, 0]))
        lp.append(float(emd.lp[0, 0]))
    expected_hp = [100.0 * a_hp ** (k + 1) for k in range(6)]  # a (hp + x[k] - x[k-1])
    expected_lp, previous = [], 0.0
    for k in range(6):  # with feedthrough: lp[k] = a lp[k-1] + (1 - a) hp[k]
        previous = a_lp * previous + (1 - a_lp) * expected_hp[k]
        expected_lp.append(previous)
    assert np.allclose(hp, expected_hp, rtol=1e-5)
    assert np.allclose(lp, expected_lp, rtol=1e-5)


def test_recursive_filters_detect_motion_with_the_same_signs_on_a_smaller_scale():
    zoh_h, _, zoh_mu, _ = run(grating("azimuth", +30.0, 40))
    emd = EMDArray((N, N), EMDConfig(discretisation="recursive"))
    h = []
    for k, x in enumerate(grating("azimuth", +30.0, 40)):
        emd.step(x, DT)
        if k >= 10:
            h.append(emd.h.copy())
    recursive_h = np.mean(h, axis=0)
    assert np.all(recursive_h[:, 5:-5] > 0)  # leftward motion -> h > 0, as with ZOH
    ratio = recursive_h.mean() / zoh_h.mean()
    assert (
        0.02 < ratio < 0.1
    )  # ~1/20 here: a different absolute scale of mu_r (hence of what n0 means)


def test_log1p_transform_is_log_of_one_plus_the_squared_outputs():
    rng = np.random.default_rng(2)
    frames = [rng.uniform(0, 1023, (N, N)).astype(np.float32) for _ in range(5)]
    plain, logged = EMDArray((N, N)), EMDArray((N, N), EMDConfig(nearness_transform="log1p"))
    for frame in frames:
        plain.step(frame, DT)
        logged.step(frame, DT)
    assert np.array_equal(logged.h, plain.h) and np.array_equal(logged.v, plain.v)
    assert np.allclose(logged.mu, np.log1p(plain.h**2 + plain.v**2), rtol=1e-5)
    # a monotone transform of eq. 1: the same ordering of receptors, a compressed range
    assert np.allclose(logged.mu, np.log1p(plain.mu.astype(np.float64) ** 2), rtol=1e-4)
    assert logged.mu.max() / np.median(logged.mu) < plain.mu.max() / np.median(plain.mu)
    with pytest.raises(ValueError, match="nearness_transform must be one of"):
        EMDConfig(nearness_transform="log")
