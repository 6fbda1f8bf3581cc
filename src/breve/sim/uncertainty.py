"""Noise channels of one mission: camera pose, controller state, applied CoM force.

Five channels, each live only if the model is enabled **and** its standard deviation is > 0:

=====================  ==================================  =======================================
channel                draw per :meth:`Uncertainty.tick`   applied by
=====================  ==================================  =======================================
camera position        ``dp ~ N(0, s_p^2 I_3)`` [m]        ``camera_pose``: ``p' = p + dp`` (world)
camera angle           ``theta ~ N(0, s_a^2)`` [rad],      ``camera_pose``: ``R' = R Rot(k_C, theta)``
                       ``phi ~ U[0, 2 pi)``
state position         ``dp_c ~ N(0, s^2 I_3)`` [m]        ``state``: ``p_c' = p_c + dp_c``
state velocity         ``dv_c ~ N(0, s^2 I_3)`` [m/s]      ``state``: ``v_c' = v_c + dv_c``
CoM force              ``df ~ N(0, s^2 I_3)`` [N]          ``force``: ``f' = f + df``
=====================  ==================================  =======================================

Camera tilt: the rotation is Rodrigues' ``Rot(k, theta) = I + sin(theta) [k]x + (1 - cos(theta))
[k]x^2`` about the unit axis ``k_C = (cos phi, sin phi, 0)`` of the camera frame, which is
perpendicular to the optical axis (camera z): the optical axis is tilted by exactly ``|theta|``
in a uniformly random direction, with no roll about itself. Its RMS tilt is ``s_a``; each of the
two tilt components (about camera x and y) has standard deviation ``s_a / sqrt(2)``.

Timing (docs/design.md section 3, step 2): call :meth:`tick` once at the start of every control
step.
It draws that step's noise for every live channel in the fixed order of the table (so a seed
gives the same sequence whatever else the run does), and every accessor called during the step
reuses it (one draw per step, shared by every consumer). With no live channel ``tick`` draws
nothing at all: the Generator's state is untouched and a noise-free run is byte-identical to
one without this model. The force channel is meant to be applied *after* saturation, to the
force actually applied (actuation noise is not limited by the saturation).

Before the first tick, and for channels that are not live, the accessors return their inputs
unchanged (the very same objects).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from breve.carried import Carries
from breve.errors import SpecError

STD_FIELDS = ("camera_position_std", "camera_angle_std", "state_position_std", "state_velocity_std", "force_std")


@dataclass(frozen=True)
class UncertaintyConfig:
    """Uncertainty settings (the future ``uncertainty`` spec block mirrors these fields).

    Attributes:
        enabled: master switch; nothing is drawn when False.
        camera_position_std: camera position offset per world axis [m].
        camera_angle_std: camera optical-axis tilt angle [rad].
        state_position_std: CoM position offset per axis seen by the controller [m].
        state_velocity_std: CoM velocity offset per axis seen by the controller [m/s].
        force_std: applied CoM force offset per axis, after saturation [N].
    """

    enabled: bool = False
    camera_position_std: float = 0.0
    camera_angle_std: float = 0.0
    state_position_std: float = 0.0
    state_velocity_std: float = 0.0
    force_std: float = 0.0


@dataclass(frozen=True)
class NoiseSample:
    """The noise drawn by one tick (zeros for channels that are not live).

    Attributes:
        camera_dp_W: (3,) [m]; camera_tilt: angle theta [rad]; camera_tilt_axis_C: (3,) unit axis;
        dp_c: (3,) [m]; dv_c: (3,) [m/s]; df: (3,) [N].
    """

    camera_dp_W: np.ndarray
    camera_tilt: float
    camera_tilt_axis_C: np.ndarray
    dp_c: np.ndarray
    dv_c: np.ndarray
    df: np.ndarray


_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)
_NO_NOISE = NoiseSample(_ZERO3, 0.0, np.array([1.0, 0.0, 0.0]), _ZERO3, _ZERO3, _ZERO3)


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about the unit ``axis`` (3,), (3, 3)."""
    kx, ky, kz = (float(c) for c in axis)
    K = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


class Uncertainty(Carries):
    """The noise model of one run.

    Args:
        config: an :class:`UncertaintyConfig` or any object with its attributes (``enabled`` and
            the five ``*_std``; a missing std counts as 0).
        rng: the run's ``numpy.random.Generator`` (the model draws only from it).

    Raises:
        SpecError: a standard deviation is negative or not finite (key ``uncertainty.<field>``).

    Attributes:
        n_ticks: ticks so far; n_draws: random numbers drawn so far.
        sample: this step's :class:`NoiseSample`.
    """

    CARRIED = ("rng", "n_ticks", "n_draws", "_R_tilt", "sample")   # the generator and the last draw

    def __init__(self, config, rng: np.random.Generator):
        stds = {}
        for name in STD_FIELDS:
            value = float(getattr(config, name, 0.0))
            if not (math.isfinite(value) and value >= 0.0):
                raise SpecError(f"must be a finite standard deviation >= 0, got {value}", key=f"uncertainty.{name}")
            stds[name] = value
        self.config = UncertaintyConfig(enabled=bool(getattr(config, "enabled", False)), **stds)
        self.rng = rng
        on = self.config.enabled
        self.live = {name: on and stds[name] > 0.0 for name in STD_FIELDS}
        self.any_live = any(self.live.values())
        self.n_ticks = 0
        self.n_draws = 0
        self.sample = _NO_NOISE
        self._R_tilt = None

    def tick(self) -> NoiseSample:
        """Draw this step's noise for every live channel (nothing when none is live)."""
        self.n_ticks += 1
        if not self.any_live:
            return self.sample
        c, live, rng = self.config, self.live, self.rng
        dp_W, tilt, axis, R_tilt = _ZERO3, 0.0, _NO_NOISE.camera_tilt_axis_C, None
        dp_c = dv_c = df = _ZERO3
        n = 0
        if live["camera_position_std"]:
            dp_W = c.camera_position_std * rng.standard_normal(3)
            n += 3
        if live["camera_angle_std"]:
            tilt = c.camera_angle_std * float(rng.standard_normal())
            phi = float(rng.uniform(0.0, 2.0 * math.pi))
            axis = np.array([math.cos(phi), math.sin(phi), 0.0])
            R_tilt = rodrigues(axis, tilt)
            n += 2
        if live["state_position_std"]:
            dp_c = c.state_position_std * rng.standard_normal(3)
            n += 3
        if live["state_velocity_std"]:
            dv_c = c.state_velocity_std * rng.standard_normal(3)
            n += 3
        if live["force_std"]:
            df = c.force_std * rng.standard_normal(3)
            n += 3
        self.n_draws += n
        self._R_tilt = R_tilt
        self.sample = NoiseSample(dp_W, tilt, axis, dp_c, dv_c, df)
        return self.sample

    def camera_pose(self, R_W_cam: np.ndarray, p_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(R', p') = (R_W_cam Rot(k_C, theta), p_W + dp_W): the perturbed camera pose."""
        if self._R_tilt is not None:
            R_W_cam = np.asarray(R_W_cam, dtype=float) @ self._R_tilt
        if self.live["camera_position_std"] and self.n_ticks:
            p_W = np.asarray(p_W, dtype=float) + self.sample.camera_dp_W
        return R_W_cam, p_W

    def state(self, p_c: np.ndarray, v_c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p_c + dp_c, v_c + dv_c): the CoM position [m] and velocity [m/s] the controller sees."""
        if self.live["state_position_std"] and self.n_ticks:
            p_c = np.asarray(p_c, dtype=float) + self.sample.dp_c
        if self.live["state_velocity_std"] and self.n_ticks:
            v_c = np.asarray(v_c, dtype=float) + self.sample.dv_c
        return p_c, v_c

    def force(self, f: np.ndarray) -> np.ndarray:
        """f + df: the CoM force actually applied [N]; call it on the *saturated* force."""
        df = self.force_offset
        return f if df is None else np.asarray(f, dtype=float) + df

    @property
    def force_offset(self) -> np.ndarray | None:
        """This step's actuation noise df (3,) [N] on the CoM force, or None when the channel is
        off (what :meth:`breve.control.digital.DigitalController.decide` takes)."""
        if self.live["force_std"] and self.n_ticks:
            return self.sample.df
        return None


__all__ = ["NoiseSample", "Uncertainty", "UncertaintyConfig", "rodrigues", "STD_FIELDS"]
