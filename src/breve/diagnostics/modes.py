"""Which physical mode of the damping is past its limit, and whether the configuration matters.

The damping modes solve ``D_breve u = mu M_breve u`` (``breve.damping_laws.stability``). Each
mode shape ``u`` (nb,) lives in ``v_breve = [omega_B; nu_e+]``: for a 6-dof arm its blocks are
the bus rate (0:3), the camera's CoM-relative translation rate (3:6) and the camera's rotation
rate (6:9). A mode is named after the block holding most of its M-weighted energy
(``|M^1/2|`` is not needed: the blocks' kinetic shares ``u_b^T (M u)_b`` sum to ``u^T M u``).

The seed claimed the singularity enters through a light mode of M_breve near full extension,
which raises mu_max. Whether that holds for a robot and gains is measurable: the rate of the
mode past the limit, over the run's logged states and over sampled arm configurations. If it
barely moves, retuning near singularities will not help and the mode's gain is the lever.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh

from breve.control import CoordinatedController
from breve.dynamics import circumcentroidal

#: Mode names by block of ``v_breve`` (6-dof arm), and the gain that sets each one's damping.
BLOCKS = (("bus rate", slice(0, 3), "controller.base.gains.D"),
          ("camera translation", slice(3, 6), "controller.ee.gains.D_pos"),
          ("camera rotation", slice(6, 9), "controller.ee.gains.D_rot"))
#: The null-space block of a redundant arm (nb > 9). Its posture damping is applied through the
#: inertia, explicitly (breve.control.coordinated eq. 3), not through D_breve: its modes have
#: mu = 0 here, and the gain key names the posture's own damping.
NULL_BLOCK = ("null space", slice(9, None), "controller.arm.null_space.D")


def blocks_for(nb: int) -> tuple:
    """The named blocks of a reduced system of size ``nb`` (9: bus, camera; 10: and null space)."""
    return BLOCKS + (NULL_BLOCK,) if nb > 9 else BLOCKS


#: A mode whose rate varies less than this ratio (max / min) is configuration-independent.
CONFIGURATION_RATIO = 1.25


@dataclass(frozen=True)
class DampingModeShape:
    """One damping mode: rate [1/s], name, the kinetic share of each block, the gain key."""

    mu: float
    name: str
    shares: tuple[float, ...]
    gain_key: str

    def as_dict(self) -> dict:
        return {"mu": self.mu, "name": self.name, "shares": list(self.shares), "gain": self.gain_key}


def mode_shapes(M: np.ndarray, D: np.ndarray) -> list[DampingModeShape]:
    """The modes of ``M^-1 D``, fastest first, each named by its dominant block."""
    mus, U = eigh(D, M)
    blocks = blocks_for(M.shape[0])
    out = []
    for i in np.argsort(-mus):
        u = U[:, i]
        Mu = M @ u
        shares = np.array([float(u[b] @ Mu[b]) for _, b, _ in blocks])
        shares = np.clip(shares, 0.0, None)
        shares = shares / shares.sum() if shares.sum() > 0 else shares
        j = int(np.argmax(shares))
        out.append(DampingModeShape(max(float(mus[i]), 0.0), blocks[j][0], tuple(float(x) for x in shares),
                                    blocks[j][2]))
    return out


@dataclass(frozen=True)
class RateRange:
    """Range [1/s] of one named mode's fastest rate over a set of states."""

    name: str
    lo: float
    hi: float
    n: int

    @property
    def configuration_independent(self) -> bool:
        return self.lo > 0 and self.hi / self.lo < CONFIGURATION_RATIO

    def as_dict(self) -> dict:
        return {"name": self.name, "min": self.lo, "max": self.hi, "n": self.n,
                "configuration_independent": self.configuration_independent}


def _rates_by_name(spec, robot, states) -> dict[str, list[float]]:
    ctrl = CoordinatedController.of(spec, robot)
    data = robot.create_data()
    rates: dict[str, list[float]] = {name: [] for name, _, _ in blocks_for(robot.nv - 3)}
    for q, v in states:
        dyn = circumcentroidal(robot, q, v, data)
        if dyn.singular:
            continue
        _, D, _ = ctrl.matrices_at(dyn)
        best: dict[str, float] = {}
        for m in mode_shapes(dyn.M_breve, D):
            best[m.name] = max(best.get(m.name, 0.0), m.mu)
        for name, mu in best.items():
            rates[name].append(mu)
    return rates


def rate_range(spec, robot, states, name: str) -> RateRange:
    """Range of the fastest rate of mode ``name`` over ``(q, v)`` states."""
    r = _rates_by_name(spec, robot, states).get(name, [])
    return RateRange(name, min(r) if r else float("nan"), max(r) if r else float("nan"), len(r))


def sampled_configurations(robot, n: int, seed: int = 0):
    """``n`` random arm configurations (joints uniform in [-pi, pi], bus at rest), as (q, v)."""
    rng = np.random.default_rng(seed)
    v = np.zeros(robot.nv)
    for _ in range(n):
        q = robot.q_nominal.copy()
        q[7:] = rng.uniform(-np.pi, np.pi, robot.n_arm)
        yield q, v
