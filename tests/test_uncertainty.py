"""Uncertainty channels: nothing drawn when off, right spreads when on, reproducible, shared per step."""

from __future__ import annotations

import copy
import math
from types import SimpleNamespace

import numpy as np
import pytest

from breve.errors import SpecError
from breve.sim.uncertainty import STD_FIELDS, Uncertainty, UncertaintyConfig, rodrigues
from tolerance import within

N = 20000
STDS = dict(camera_position_std=0.01, camera_angle_std=0.02, state_position_std=0.003,
            state_velocity_std=0.0005, force_std=0.4)


def _state(rng: np.random.Generator):
    return copy.deepcopy(rng.bit_generator.state)


@pytest.mark.parametrize("config", [
    UncertaintyConfig(enabled=False, **STDS),          # stds set, master switch off
    UncertaintyConfig(enabled=True),                   # switch on, every std 0
    SimpleNamespace(enabled=False),                    # a spec-like object with missing fields
])
def test_no_live_channel_draws_nothing(config):
    rng = np.random.default_rng(123)
    before = _state(rng)
    unc = Uncertainty(config, rng)
    R, p, f = np.eye(3), np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.0, -0.2])
    p_c, v_c = np.zeros(3), np.ones(3)
    for _ in range(5000):
        unc.tick()
        assert unc.camera_pose(R, p) == (R, p) and unc.camera_pose(R, p)[0] is R
        out = unc.state(p_c, v_c)
        assert out[0] is p_c and out[1] is v_c
        assert unc.force(f) is f
    assert rng.bit_generator.state == before
    assert unc.n_ticks == 5000 and unc.n_draws == 0 and not unc.any_live


def test_only_live_channels_draw():
    rng = np.random.default_rng(7)
    unc = Uncertainty(UncertaintyConfig(enabled=True, force_std=0.5), rng)
    p = np.zeros(3)
    for _ in range(100):
        unc.tick()
    assert unc.n_draws == 300                               # three normals per tick, nothing else
    assert unc.camera_pose(np.eye(3), p)[1] is p           # other channels pass inputs through
    # The stream is exactly the force channel's: the same Generator draws the same numbers.
    ref = np.random.default_rng(7)
    for _ in range(99):
        ref.standard_normal(3)
    assert np.array_equal(unc.sample.df, 0.5 * ref.standard_normal(3))


def _draws(seed: int, n: int = N, **stds):
    unc = Uncertainty(UncertaintyConfig(enabled=True, **stds), np.random.default_rng(seed))
    z = np.array([0.0, 0.0, 1.0])
    R0, p0, v0, f0 = np.eye(3), np.zeros(3), np.zeros(3), np.zeros(3)
    out = {k: [] for k in ("dp_cam", "tilt", "tilt_signed", "dp_c", "dv_c", "df", "roll_axis_z")}
    for _ in range(n):
        s = unc.tick()
        R, p = unc.camera_pose(R0, p0)
        p_c, v_c = unc.state(p0, v0)
        out["dp_cam"].append(p)
        out["tilt"].append(math.acos(min(1.0, float(R[:, 2] @ z))))
        out["tilt_signed"].append(s.camera_tilt)
        out["roll_axis_z"].append(s.camera_tilt_axis_C[2])
        out["dp_c"].append(p_c)
        out["dv_c"].append(v_c)
        out["df"].append(unc.force(f0))
    return {k: np.asarray(v) for k, v in out.items()}, unc


def test_enabled_channels_have_the_right_spread():
    d, unc = _draws(2024, **STDS)
    assert unc.n_draws == N * (3 + 2 + 3 + 3 + 3)
    for key, std, measured in [("dp_cam", STDS["camera_position_std"], 2.6e-3),
                               ("dp_c", STDS["state_position_std"], 5.5e-3),
                               ("dv_c", STDS["state_velocity_std"], 6.9e-3),
                               ("df", STDS["force_std"], 1.0e-2)]:
        x = d[key]
        assert x.shape == (N, 3)
        # Sampling error of a std from N draws is ~1/sqrt(2N) = 0.5 %: "a few percent" is >5 sigma.
        within(f"{key} std per axis", np.abs(x.std(axis=0) / std - 1).max(), 0.03, measured)
        within(f"{key} mean per axis", np.abs(x.mean(axis=0)).max() / std, 0.05, 9.1e-3)
        within(f"{key} axis correlation", np.abs(np.corrcoef(x.T)[np.triu_indices(3, 1)]).max(), 0.05, 1.4e-2)
    # The optical axis is tilted by exactly |theta| (the turn axis is perpendicular to it), and
    # theta ~ N(0, s_a): its RMS is s_a.
    sa = STDS["camera_angle_std"]
    within("tilt equals |theta|", np.abs(d["tilt"] - np.abs(d["tilt_signed"])).max(), 3e-10, 2.7e-11)
    assert np.all(d["roll_axis_z"] == 0.0)
    within("tilt RMS", abs(math.sqrt(np.mean(d["tilt"] ** 2)) / sa - 1), 0.03, 2.1e-4)


def test_reproducible_from_the_seed_and_shared_within_a_step():
    a, _ = _draws(99, n=500, **STDS)
    b, _ = _draws(99, n=500, **STDS)
    c, _ = _draws(100, n=500, **STDS)
    for key in a:
        assert np.array_equal(a[key], b[key])
    assert not np.array_equal(a["df"], c["df"])
    unc = Uncertainty(UncertaintyConfig(enabled=True, **STDS), np.random.default_rng(5))
    R, p = np.eye(3), np.array([0.5, 0.0, 0.0])
    unc.tick()
    def snapshot():
        (Rn, pn), (p_c, v_c) = unc.camera_pose(R, p), unc.state(p, p)
        return np.concatenate([Rn.ravel(), pn, p_c, v_c, unc.force(p)])

    first = snapshot()
    assert np.array_equal(first, snapshot())                # every consumer of a step sees one draw
    assert not np.array_equal(first, np.concatenate([R.ravel(), p, p, p, p]))
    unc.tick()
    assert not np.array_equal(snapshot(), first)            # a new step, a new draw


def test_force_noise_is_added_to_the_given_saturated_force():
    unc = Uncertainty(UncertaintyConfig(enabled=True, force_std=0.3), np.random.default_rng(1))
    f_sat = np.array([2.0, -2.0, 0.5])                      # whatever saturation produced
    assert unc.force(f_sat) is f_sat                        # before the first tick: unchanged
    unc.tick()
    out = unc.force(f_sat)
    assert np.array_equal(out, f_sat + unc.sample.df) and np.all(unc.sample.df != 0)
    assert np.array_equal(f_sat, [2.0, -2.0, 0.5])          # input not modified


def test_camera_pose_perturbation_is_a_rotation():
    unc = Uncertainty(UncertaintyConfig(enabled=True, camera_angle_std=0.3), np.random.default_rng(3))
    R0 = rodrigues(np.array([0.0, 0.6, 0.8]), 1.1)
    ortho = proper = tilt = 0.0
    for _ in range(200):
        unc.tick()
        R, _ = unc.camera_pose(R0, np.zeros(3))
        ortho = max(ortho, np.abs(R.T @ R - np.eye(3)).max())
        proper = max(proper, abs(np.linalg.det(R) - 1))
        # Body-frame tilt: in the original camera frame the perturbed optical axis has z
        # component cos(theta).
        tilt = max(tilt, abs((R0.T @ R)[2, 2] - math.cos(unc.sample.camera_tilt)))
    within("perturbed pose orthonormal", ortho, 5e-15, 4.4e-16)
    within("perturbed pose proper", proper, 5e-15, 4.4e-16)
    within("tilt in the camera frame", tilt, 3e-15, 2.2e-16)


@pytest.mark.parametrize("name", STD_FIELDS)
def test_bad_std_is_a_spec_error(name):
    for value in (-0.1, float("nan"), float("inf")):
        with pytest.raises(SpecError) as info:
            Uncertainty(SimpleNamespace(enabled=True, **{name: value}), np.random.default_rng())
        assert info.value.key == f"uncertainty.{name}"
