"""The plant interface: what every plant takes and returns over one control period.

A plant advances its own state over the control period under the command the controller holds
and returns a :class:`PlantRecord`: the new state, what was applied, which actuators were at a
limit, how many plant steps it took and how many joint-stop events, and its own diagnostics under
named keys (logged as they are). The mission loop reads only this record, whatever the plant.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True, slots=True)
class PlantRecord:
    """One control period of a plant.

    Attributes:
        q, v: (nq,), (nv,) the state at the end of the period.
        tau_applied: (nv,) the generalized force held on the robot [N, N m]: thrust (bus axes),
            bus torque, joint torques.
        F_applied: (nb,) the reduced wrench that force makes (``F_breve``'s coordinates).
        thrust_saturated, wheel_saturated: (3,) bus axes whose thrust / wheel torque was at its
            limit; joint_saturated, speed_limited: (n,) arm joints at their torque limit / held
            below their rated speed.
        substeps: plant steps taken over the period; limit_stopped: joint-stop events.
        diagnostics: the plant's own signals for the run log, ``{name: value}`` (empty for most).
        wheels: (n_w,) the reaction wheels' absolute axial momenta at the period's end [N m s]
            (what the controller measures next period), or None on a bus without wheel state.
    """

    q: np.ndarray
    v: np.ndarray
    tau_applied: np.ndarray
    F_applied: np.ndarray
    thrust_saturated: np.ndarray
    wheel_saturated: np.ndarray
    joint_saturated: np.ndarray
    speed_limited: np.ndarray
    substeps: int
    limit_stopped: int
    diagnostics: dict = field(default_factory=dict)
    wheels: np.ndarray | None = None


class Plant(Protocol):
    """What the mission loop, the period map and the benchmarks need of a plant."""

    name: str              # "multibody" or "reduced"
    backend: str           # "pinocchio", "mujoco", or "" (the reduced plant)
    integrator_name: str   # the plant's own integrator ("rk4", "euler", "implicitfast"; "")

    def advance(self, q: np.ndarray, v: np.ndarray, dyn, decision, dt: float) -> PlantRecord:
        """Advance the state ``(q, v)`` over one control period ``dt`` [s] under ``decision``
        (a :class:`~breve.control.digital.Decision`: its held command; ``dyn`` the robot's
        circumcentroidal terms at ``(q, v)``)."""
        ...

    # Optional: what the plant carries from one period to the next, for checkpoints (``breve run
    # --resume``) and the period map: ``carried_state() -> dict`` and ``load_carried_state(dict)``
    # (:class:`breve.carried.Carries`). A plant without them flies; its runs write no checkpoint.


def held_record(q: np.ndarray, v: np.ndarray, held, substeps: int, limit_stopped: int) -> PlantRecord:
    """The record of a plant that applies the held command as it is (the multibody plants: the
    controller's command with its limits already applied)."""
    return PlantRecord(q, v, held.tau, held.F_breve, held.thrust_saturated, held.wheel_saturated,
                       held.joint_saturated, held.speed_limited, substeps, limit_stopped)
