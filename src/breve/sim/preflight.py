"""Preflight: what a spec predictably gets wrong, said before it runs (``breve check``).

These are warnings, not errors: the spec is valid and will run, but its outcome is predictable
from the spec and the initial state alone:

* an explicit damping law with ``dt * mu`` past 2 in a mode at the initial state: that mode's
  sampled damping multiplies its error by ``1 - dt mu < -1`` every period (a period-2 ripple that
  only the actuator limits can bound; far past 2, a divergence);
* a mission that ends before the scoring window starts: no step is scored, the gated rows read
  n/a and the scorecard fails;
* an orbit that cannot complete within ``simulation.duration`` at the reference's speed profile:
  coverage is judged on a partial sweep.
"""

from __future__ import annotations

import numpy as np


#: Past this ``dt * mu`` an explicit mode grows so fast (|1 - dt mu| > 9 per period) that the
#: actuator limits cannot hold it: the reference mission's gains with explicit damping (camera
#: rotation at 33.5) diverge within 1.5 s.
DIVERGENT_DT_MU = 10.0


def preflight_warnings(spec, setup, robot) -> list[str]:
    """Warnings for a prepared mission (``breve.sim.loop.prepare``), each one line."""
    from breve.diagnostics.modes import mode_shapes
    from breve.sim.loop import initial_damping

    out: list[str] = []
    c = spec.controller
    if not setup.integrator.implicit_damping:
        for m in mode_shapes(*initial_damping(setup, robot)):
            dt_mu = c.dt * m.mu
            if dt_mu <= 2.0:
                break
            fate = ("diverge within seconds" if dt_mu > DIVERGENT_DT_MU else
                    "ripple at the control rate (a period-2 bounded only by the actuator limits)")
            out.append(f"controller.damping {c.damping!r}: the {m.name} mode has dt * mu = {dt_mu:.2f} > 2 at the "
                       f"initial state (multiplier {1 - dt_mu:+.2f} per period): expect it to {fate}; stable below "
                       f"controller.dt = {2 / m.mu:.4g} s, with {m.gain_key} below {2 / dt_mu:.3g}x its value, or with "
                       "controller.damping: implicit")
    start = spec.metrics.window_start
    if spec.simulation.duration <= start:
        out.append(f"simulation.duration ({spec.simulation.duration:g} s) ends before metrics.window_start "
                   f"({start:g} s): no step is scored, gated rows read n/a and the scorecard fails")
    g = setup.guidance
    s, v = g.helix.s_table, g.v_table
    t_orbit = float(np.sum(np.diff(s) / v[:-1])) + 0.5 * spec.guidance.startup.ramp_time
    if spec.simulation.termination == "orbit_complete" and spec.simulation.duration < t_orbit:
        out.append(f"the orbit needs about {t_orbit:.0f} s at the reference's speed profile but "
                   f"simulation.duration is {spec.simulation.duration:g} s: the sweep ends early and coverage is "
                   "judged on part of it")
    return out
