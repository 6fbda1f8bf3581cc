"""The report of ``breve tune``: what ``controller.gains: auto`` gives a spec's robot at its period.

Per task the asked rate, the rate flown (lowered to what the period resolves, with the reason),
the rate per period under the damping law and the rate the true loop delivers (the closed-loop
period map at the start); the map's radius along the planned path; the actuator demand under the
nominal pose errors (:mod:`breve.control.tuning`). Kept out of :mod:`breve.control.tuning`
because it prepares the mission (the tuning is read by the law itself).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class TuneReport:
    """What ``breve tune`` prints and decides.

    Attributes:
        lines: the report, one line each.
        delivered: every task's rate within 10 % on the true loop; stable: the period map along the
            path below 1; saturates: an actuator past its limit under a nominal error.
        spec: the spec at ``controller.gains: auto``; rates: its flown rates per task.
    """

    lines: tuple[str, ...]
    delivered: bool
    stable: bool
    saturates: bool
    spec: object
    rates: dict

    @property
    def passed(self) -> bool:
        return self.delivered and self.stable and not self.saturates

    def write(self, path: str | Path) -> Path:
        """Write the spec with the automatic gains and the flown rates as YAML (atomically)."""
        from breve.spec import dump_spec

        c = self.spec.controller
        out = self.spec.model_copy(update={"controller": c.model_copy(
            update={"rates": c.rates.model_copy(update=dict(self.rates))})})
        path = Path(path)
        tmp = path.with_name(path.name + ".partial")
        tmp.write_text(dump_spec(out))
        tmp.replace(path)
        return path


def tune_report(given, robot, target) -> TuneReport:
    """The report for the validated spec ``given`` on ``robot`` and ``target`` (module docstring)."""
    from breve.control import tuning
    from breve.diagnostics.period_map import path_period_maps, start_period_map, unstable, untaken
    from breve.dynamics import circumcentroidal
    from breve.damping_laws import get_damping_law
    from breve.sim.loop import prepare
    from breve.spec import load_spec

    lines = [f"breve tune: {given.name}, robot {robot.name} (n = {robot.n_arm}, {robot.mass:.4g} kg), "
             f"controller.dt {given.controller.dt:g} s ({1 / given.controller.dt:.3g} Hz), "
             f"{given.controller.damping} damping"]
    if given.controller.gains == "spec":
        setup = prepare(given, robot, target)
        dyn = circumcentroidal(robot, setup.q0, setup.v0)
        _, D = setup.controller.law.matrices(dyn.M_breve, dyn.oMcam.rotation)
        mu = tuning.modal_rates(dyn.M_breve, D)
        cap = tuning.rate_cap(setup.controller.damping, given.controller.dt)
        past = int(np.sum(mu > cap))
        lines.append(f"the spec's own gains (controller.gains: spec) on this robot: damping rates eig(M^-1 D) at the "
                     f"start from {mu.min():.4g} to {mu.max():.4g} 1/s (dt mu up to {given.controller.dt * mu.max():.4g}); "
                     f"{past} of {mu.size} past the {cap:.4g} 1/s this period delivers within "
                     f"{100 * tuning.RATE_TOLERANCE:.0f} %")
    auto = given.model_copy(update={"controller": given.controller.model_copy(update={"gains": "auto"})})
    auto = load_spec(json.loads(auto.model_dump_json()))  # validated again, as a file would be
    setup = prepare(auto, robot, target)
    rates = setup.controller.law.rates
    pmap, why = untaken(start_period_map, auto, setup, robot)
    true_rates = tuning.task_rates_from_map(pmap) if pmap is not None else {}
    lines.append(f"controller.gains: auto (damping ratio {rates.damping_ratio:g}); rates [1/s]:")
    lines.append(f"  {'task':<16}{'asked':>9}{'flown':>9}{'per period':>12}{'true loop':>11}")
    delivered = True
    n_null = robot.n_arm - 6
    for task in tuning.TASKS:
        if task == "null" and n_null == 0:
            continue
        flown = rates.delivered[task]
        law = setup.controller.damping if task != "null" else get_damping_law("explicit_euler")  # the posture's
        per = tuning.effective_rate(law, flown, rates.dt)
        true = true_rates.get(tuning.MAP_TASKS[task], float("nan"))
        ok = abs(true / flown - 1.0) <= tuning.RATE_TOLERANCE if np.isfinite(true) else False
        delivered &= ok
        lines.append(f"  {task.replace('_', ' '):<16}{rates.asked[task]:>9.4g}{flown:>9.4g}{per:>12.4g}"
                     f"{true:>11.4g}{'' if ok else '  (not within 10 %)'}")
    for text in rates.lines():
        lines.append(f"  {text}")
    if why:
        lines.append(f"the closed-loop period map could not be taken at the start: {why}")
        delivered = False
    along, why_along = untaken(path_period_maps, auto, setup, robot)
    stable = along is not None and not unstable(along.radius[along.worst])
    lines.append(along.line() if along is not None else f"the period map along the path could not be taken: {why_along}")
    margins = tuning.actuator_margins(setup, robot)
    saturates = any(m >= 1.0 for m in margins.values())
    lines.append(f"nominal pose errors (bus {np.rad2deg(tuning.NOMINAL_BUS_TURN):g} deg, CoM "
                 f"{100 * tuning.NOMINAL_COM_OFFSET:g} cm, one at a time): largest demand over limit "
                 + ", ".join(f"{k} {v:.3g}" for k, v in margins.items()) + (" (saturates)" if saturates else ""))
    if saturates:  # the stiffness, which the errors load, goes with the rate squared
        scale = 0.9 / max(margins.values()) ** 0.5
        lines.append(f"  to keep them within the limits at these errors, scale controller.rates by {scale:.2g} (the "
                     "stiffness goes with the rate squared), or give the actuators more authority")
    return TuneReport(tuple(lines), delivered, stable, saturates, auto, dict(rates.delivered))
