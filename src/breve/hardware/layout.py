"""The bus hardware as arrays: where each thruster pushes, what each wheel can give.

Thruster ``i`` at ``r_i`` (bus frame) pushing along the unit ``d_i`` with force ``F_i`` puts on
the bus, about the bus frame's origin, the wrench ``F_i [d_i; r_i x d_i]``. Per newton these are
the columns of ``B`` (6, n_t) (:attr:`BusHardware.wrench_per_newton`), so mean forces ``u``
(``0 <= u_i <= F_i`` over a period) give the mean wrench ``B u``. Pinocchio's free-flyer
generalized force is exactly this wrench (force and torque at the joint frame, in the bus frame).

Wheel ``j`` spins about the unit ``a_j`` (columns of ``A``, (3, n_w)) with rotor inertia
``J_j``; its absolute axial momentum ``h_j = J_j (a_j . omega + Omega_j)`` (``Omega_j`` its speed
relative to the bus) changes by its motor torque ``m_j``; the bus feels ``-A m`` and the
gyroscopic ``-omega x (A h)`` (see :mod:`breve.hardware`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from breve._kept import Kept
from breve.hardware.presets import reference_thrusters, reference_wheels
from breve.spec.bus_hardware import ThrusterSpec, WheelSpec

G0 = 9.80665  # standard gravity [m/s^2]


@dataclass(frozen=True)
class BusHardware:
    """The thrusters and wheels of one bus.

    Attributes:
        position_B, direction_B: (n_t, 3) thruster positions [m] and unit directions (bus frame).
        max_force: (n_t,) thrust while firing [N]; min_on_time: (n_t,) [s]; isp: (n_t,) [s].
        axis_B: (3, n_w) wheel spin axes (columns, unit); rotor_inertia: (n_w,) [kg m^2];
        max_speed: (n_w,) [rad/s]; max_torque: (n_w,) [N m].
    """

    position_B: np.ndarray
    direction_B: np.ndarray
    max_force: np.ndarray
    min_on_time: np.ndarray
    isp: np.ndarray
    axis_B: np.ndarray
    rotor_inertia: np.ndarray
    max_speed: np.ndarray
    max_torque: np.ndarray

    @property
    def n_thrusters(self) -> int:
        return self.max_force.shape[0]

    @property
    def n_wheels(self) -> int:
        return self.rotor_inertia.shape[0]

    @cached_property
    def wrench_per_newton(self) -> np.ndarray:
        """(6, n_t) bus wrench [N; N m] per newton of each thruster: ``[d_i; r_i x d_i]``
        (computed once: the plant reads it every period, and ``np.cross`` costs ~15 us; left
        writeable, as the compiled plant kernels were typed for, so none compiles twice)."""
        return np.vstack([self.direction_B.T, np.cross(self.position_B, self.direction_B).T])

    @property
    def capacity(self) -> np.ndarray:
        """(n_w,) momentum at the speed limit ``J Omega_max`` [N m s]."""
        return self.rotor_inertia * self.max_speed

    def wheel_speed(self, h: np.ndarray, omega_B: np.ndarray) -> np.ndarray:
        """(n_w,) rotor speeds relative to the bus [rad/s] from the absolute axial momenta ``h``
        (n_w,) [N m s] and the bus rate ``omega_B`` (3,) [rad/s]: ``h / J - a . omega``."""
        return h / self.rotor_inertia - self.axis_B.T @ omega_B

    def relative_momentum(self, h: np.ndarray, omega_B: np.ndarray) -> np.ndarray:
        """(n_w,) ``J Omega`` [N m s]: what the datasheet's capacity bounds."""
        return self.rotor_inertia * self.wheel_speed(h, omega_B)

    def rows(self) -> list[dict]:
        """One line per device for ``breve robot`` and ``breve check``."""
        out = []
        for i in range(self.n_thrusters):
            out.append({"device": f"thruster {i}", "where [m]": _vec(self.position_B[i]),
                        "direction": _vec(self.direction_B[i]),
                        "limit": f"{self.max_force[i]:g} N, on-time >= {1e3 * self.min_on_time[i]:g} ms, "
                                 f"Isp {self.isp[i]:g} s"})
        for j in range(self.n_wheels):
            out.append({"device": f"wheel {j}", "where [m]": "-", "direction": _vec(self.axis_B[:, j]),
                        "limit": f"{self.max_torque[j]:g} N m, {self.max_speed[j] * 30.0 / math.pi:g} rpm, "
                                 f"{self.capacity[j]:.4g} N m s (J {self.rotor_inertia[j]:.4g} kg m^2)"})
        return out


def hardware_lines(hw: BusHardware, propellant_mass: float | None = None) -> list[str]:
    """The bus hardware as text lines (``breve robot``, ``breve check``)."""
    lines = [f"bus hardware: {hw.n_thrusters} thrusters, {hw.n_wheels} reaction wheels"
             + ("" if propellant_mass is None else f", propellant budget {propellant_mass:g} kg")]
    for row in hw.rows():
        lines.append(f"  {row['device']:<12} at {row['where [m]']:<26} along {row['direction']:<22} {row['limit']}")
    return lines


def _vec(v) -> str:
    return "(" + ", ".join(f"{x:+.4g}" for x in v) + ")"


def thruster_specs(value) -> list[ThrusterSpec]:
    """``bus.thrusters`` as a list of :class:`ThrusterSpec` (the preset expanded)."""
    if value == "reference":
        return [ThrusterSpec(**t) for t in reference_thrusters()]
    return list(value)


def wheel_specs(value) -> list[WheelSpec]:
    """``bus.wheels`` as a list of :class:`WheelSpec` (the preset expanded)."""
    if value == "reference":
        return [WheelSpec(**w) for w in reference_wheels()]
    return list(value)


def bus_hardware(bus_spec) -> BusHardware | None:
    """The :class:`BusHardware` of a spec's ``bus`` section, or None on the idealised bus.

    Raises:
        ValueError: the thrusters cannot produce every force and torque with non-negative
            thrust (their wrench columns do not positively span R^6), or the wheels do not span
            the three bus axes.
    """
    if not bus_spec.enabled:
        return None
    th, wh = thruster_specs(bus_spec.thrusters), wheel_specs(bus_spec.wheels)
    d = np.array([t.direction for t in th], dtype=float)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a = np.array([w.axis for w in wh], dtype=float)
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    hw = BusHardware(
        position_B=np.array([t.position for t in th], dtype=float), direction_B=d,
        max_force=np.array([t.max_force for t in th]), min_on_time=np.array([t.min_on_time for t in th]),
        isp=np.array([t.isp for t in th]), axis_B=np.ascontiguousarray(a.T),
        rotor_inertia=np.array([w.rotor_inertia for w in wh]),
        max_speed=np.array([w.max_speed_rpm * math.pi / 30.0 for w in wh]),
        max_torque=np.array([w.max_torque for w in wh]))
    if np.linalg.matrix_rank(hw.axis_B) < 3:
        raise ValueError("bus.wheels: the spin axes must span the three bus axes (at least three wheels, "
                         "not coplanar)")
    if not positively_spanning(hw.wrench_per_newton):
        raise ValueError("bus.thrusters: the set cannot make every bus force and torque with one-way thrust "
                         "(add thrusters opposite the ones given, or offset pairs so they make torques)")
    return hw


#: :func:`positively_spanning`'s verdicts by the matrix's bytes (a linear program each, ~1.5 ms: a
#: campaign's cases mostly share one thruster set).
_SPANNING: Kept[bool] = Kept(8)


def positively_spanning(B: np.ndarray) -> bool:
    """Whether non-negative combinations of the columns of ``B`` (6, n) reach every wrench: ``B``
    has rank 6 and some strictly positive ``u`` has ``B u = 0`` (a strictly positive null vector)."""
    B = np.ascontiguousarray(B, dtype=float)
    return _SPANNING.get((B.shape, B.tobytes()), lambda: _positively_spanning(B))


def _positively_spanning(B: np.ndarray) -> bool:
    if np.linalg.matrix_rank(B) < B.shape[0]:
        return False
    from scipy.optimize import linprog

    n = B.shape[1]
    # maximise t subject to B u = 0, u >= t, u <= 1: positive spanning iff t > 0
    c = np.zeros(n + 1)
    c[-1] = -1.0
    A_ub = np.hstack([-np.eye(n), np.ones((n, 1))])
    res = linprog(c, A_ub=A_ub, b_ub=np.zeros(n), A_eq=np.hstack([B, np.zeros((6, 1))]), b_eq=np.zeros(6),
                  bounds=[(0.0, 1.0)] * n + [(None, 1.0)], method="highs")
    return bool(res.status == 0 and -res.fun > 1e-9)
