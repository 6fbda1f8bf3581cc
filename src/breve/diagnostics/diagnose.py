"""The ripple doctor: the seed note's four lines of evidence, computed for any run directory.

1. Data: SVD of the logged signal over a window and lag-1 correlation per direction (the seed's
   form), and the same for its per-step jumps ``x_k - x_(k-1)`` (the period-2 detector of
   RELIABILITY R6: differencing removes the slow guidance motion that, over a long window, can
   out-weigh a ripple in the signal's own SVD, while a period-2 component survives doubled); the
   ripple direction (dominant direction of the jumps) and where it sits among Gamma's singular
   directions.
2. Theory: at the window's step of largest logged ``dt * mu_max``, the rebuilt damping rates, the
   critical step ``dt* = 2 / mu_max`` and the dominant eigenvalue of the 18x18 discrete map of
   ``[x_tilde; e]`` for the run's integrator (and for ``imex_euler``).
3. Mode alignment: ``|cos|`` between the map's dominant eigenvector (velocity part) and the
   ripple direction.
4. Per-step jump ``||v_k - v_(k-1)||``.
Provenance: the rebuilt ``sigma_min(Gamma)`` against the logged ``s_min_G``.

Verdict:
- ``discretisation artefact``: the motion alternates (the signal's dominant lag-1 < -0.5, or the
  signal is rough, lag-1 < 0.5, and its jumps' dominant lag-1 < -0.5) while ``dt * mu_max > 2``
  under an explicit damping law and the map's dominant eigenvalue is real and below -1: a
  period-2 of the damping sampled at the control period (the verdict's name predates the truth
  plant: on the multibody plant under a zero-order hold the same law ripples the same way, so
  it is the law at its rate, not the simulation);
- ``continuous-time oscillation``: the signal is rough at the step scale (lag-1 < 0.5) but the
  discrete map is stable (|eigenvalue| < 1, or damping implicit): the motion is the closed
  loop's own (or forced), and a smaller step will not remove it;
- ``no ripple``: the signal's dominant direction is smooth at the step scale (lag-1 >= 0.5);
  alternating jumps far below the motion (a decaying ringing) are noted, not flagged.

JSON form (:meth:`Diagnosis.to_json`, keys stable)::

    {"run_dir", "signal", "integrator", "dt",
     "window": {"t0", "t1", "n_steps"},
     "data": {"singular_values": [...], "lag1": [...], "std": [...], "dominant_lag1",
              "dominant_direction": [...],
              "jumps": {"singular_values": [...], "lag1": [...], "dominant_lag1",
                        "dominant_direction": [...]},
              "gamma_direction": {"index", "singular_value", "abs_cos"}},
     "theory": {"step", "t", "s_min_G", "gamma", "mu": [...], "mu_max", "dt_mu_max",
                "critical_dt", "map": {"re", "im", "abs", "real"}, "map_imex": {...}},
     "mode_alignment",
     "jump": {"mean", "median", "p99", "max"},
     "provenance": {"n_checked", "max_abs_diff_s_min_G"},
     "verdict": {"kind", "reason"}}
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from breve.diagnostics.signals import DirectionEvidence, JumpStats, direction_evidence, jump_stats
from breve.diagnostics.theory import StepTheory, theory_at
from breve.dynamics import circumcentroidal
from breve.errors import BreveError
from breve.control.digital import damping_law
from breve.model import load_robot
from breve.runlog import open_run
from breve.spec import load_spec

SIGNALS = ("v_breve", "omega_b")
VERDICTS = ("discretisation artefact", "continuous-time oscillation", "no ripple")
PERIOD2_LAG1 = -0.5
SMOOTH_LAG1 = 0.5


class DiagnosisError(BreveError):
    """A run cannot be diagnosed (no data in the window, unknown signal, unreadable run)."""


@dataclass(frozen=True)
class Diagnosis:
    """Everything ``breve diagnose`` prints; see the module docstring for the JSON form."""

    run_dir: Path
    signal: str
    integrator: str
    dt: float
    window: tuple[float, float, int]
    data: DirectionEvidence
    jumps: DirectionEvidence
    gamma_direction: dict
    theory: StepTheory
    mode_alignment: float
    jump: JumpStats
    provenance: dict
    verdict: str
    reason: str

    def to_json(self) -> dict:
        th = self.theory
        return {
            "run_dir": str(self.run_dir),
            "signal": self.signal,
            "integrator": self.integrator,
            "dt": self.dt,
            "window": {"t0": self.window[0], "t1": self.window[1], "n_steps": self.window[2]},
            "data": {
                "singular_values": self.data.singular_values.tolist(),
                "lag1": self.data.lag1.tolist(),
                "std": self.data.std.tolist(),
                "dominant_lag1": self.data.dominant_lag1,
                "dominant_direction": self.data.dominant_direction.tolist(),
                "jumps": {
                    "singular_values": self.jumps.singular_values.tolist(),
                    "lag1": self.jumps.lag1.tolist(),
                    "dominant_lag1": self.jumps.dominant_lag1,
                    "dominant_direction": self.jumps.dominant_direction.tolist(),
                },
                "gamma_direction": self.gamma_direction,
            },
            "theory": {
                "step": th.step, "t": th.t, "s_min_G": th.s_min_G, "gamma": th.gamma,
                "mu": th.mu.tolist(), "mu_max": th.mu_max, "dt_mu_max": th.dt_mu_max,
                "critical_dt": th.critical_dt, "map": th.map_run.as_dict(), "map_imex": th.map_imex.as_dict(),
            },
            "mode_alignment": self.mode_alignment,
            "jump": self.jump.as_dict(),
            "provenance": self.provenance,
            "verdict": {"kind": self.verdict, "reason": self.reason},
        }

    def table(self) -> Table:
        th = self.theory
        t = Table(title=f"ripple evidence: {self.signal}, t in [{self.window[0]:.2f}, {self.window[1]:.2f}] s, "
                        f"{self.integrator} at dt {self.dt:g} s")
        t.add_column("evidence")
        t.add_column("value", justify="right")
        t.add_column("reads")
        for label, lag in (("1. data: dominant-direction lag-1", self.data.dominant_lag1),
                           ("   per-step jumps: dominant-direction lag-1", self.jumps.dominant_lag1)):
            t.add_row(label, f"{lag:+.3f}",
                      "period-2" if lag < PERIOD2_LAG1 else ("smooth" if lag >= SMOOTH_LAG1 else "rough"))
        t.add_row("   ripple direction in Gamma's terms (sigma)", f"{self.gamma_direction['singular_value']:.4g}",
                  f"|cos| {self.gamma_direction['abs_cos']:.2f} with Gamma direction {self.gamma_direction['index']}")
        t.add_row("2. theory: dt * mu_max", f"{th.dt_mu_max:.3f}", "> 2: explicit damping unstable" if th.dt_mu_max > 2 else "< 2")
        ev = th.map_run.value
        t.add_row("   18x18 map dominant eigenvalue", _fmt_complex(ev),
                  "real < -1: growing period-2" if th.map_run.is_real and ev.real < -1 else f"|.| = {abs(ev):.3f}")
        t.add_row("   same, imex_euler", _fmt_complex(th.map_imex.value), f"|.| = {abs(th.map_imex.value):.3f}")
        t.add_row("3. mode alignment |cos|", f"{self.mode_alignment:.3f}", "theory and data agree" if self.mode_alignment > 0.8 else "")
        t.add_row("4. per-step jump (mean / p99)", f"{self.jump.mean:.4g} / {self.jump.p99:.4g}", "")
        t.add_row("provenance: |s_min_G rebuilt - logged|", f"{self.provenance['max_abs_diff_s_min_G']:.1e}",
                  f"over {self.provenance['n_checked']} steps")
        t.add_row("critical step dt* = 2 / mu_max", f"{th.critical_dt:.5f} s", f"at t = {th.t:.2f} s (mu_max {th.mu_max:.1f} 1/s)")
        t.add_row("verdict", self.verdict, "")
        return t

    def render(self, width: int = 110) -> str:
        buf = io.StringIO()
        console = Console(file=buf, width=width, record=False, force_terminal=False)
        console.print(self.table())
        console.print(f"verdict: {self.verdict}: {self.reason}")
        return buf.getvalue()


def _fmt_complex(z: complex) -> str:
    if abs(z.imag) <= 1e-9 * max(1.0, abs(z)):
        return f"{z.real:+.3f}"
    return f"{z.real:+.3f}{z.imag:+.3f}j"


def parse_window(text: str | None) -> tuple[float | None, float | None]:
    """``"T0:T1"`` (either side may be empty) -> (t0, t1); None -> (None, None)."""
    if text is None:
        return None, None
    try:
        a, b = text.split(":")
        return (float(a) if a.strip() else None, float(b) if b.strip() else None)
    except ValueError:
        raise DiagnosisError(f"--window must look like T0:T1 in seconds (e.g. 100:150), got {text!r}") from None


def _gamma_direction(dyn, direction: np.ndarray, signal: str) -> dict:
    """Where a data direction sits among Gamma's left singular directions (y-space)."""
    nv = dyn.Gamma.shape[0]
    d_y = np.zeros(nv)
    if signal == "v_breve":
        d_y[3:] = direction
    else:
        d_y[3:6] = direction
    U, s, _ = np.linalg.svd(dyn.Gamma)
    cos = np.abs(U.T @ d_y)
    i = int(np.argmax(cos))
    return {"index": i, "singular_value": float(s[i]), "abs_cos": float(cos[i])}


def period2_detected(lag: float, jump_lag: float | None = None) -> bool:
    """The data-side period-2 test shared by :func:`classify` and campaign results.

    The signal's dominant lag-1 below -0.5, or the signal rough (lag-1 < 0.5) and its per-step
    jumps' dominant lag-1 below -0.5 (a ripple sharing the window with slow motion).
    """
    return lag < PERIOD2_LAG1 or (lag < SMOOTH_LAG1 and jump_lag is not None and jump_lag < PERIOD2_LAG1)


def classify(lag: float, th: StepTheory, implicit: bool, integrator: str,
             jump_lag: float | None = None) -> tuple[str, str]:
    """(verdict, reason) from the data's lag-1 and the theory (see the module docstring).

    Args:
        lag: lag-1 of the signal's dominant direction (the seed's detector).
        th: the rebuilt theory at the window's stiffest step.
        implicit: whether the run's integrator treats the damping implicitly.
        integrator: its name, for the message.
        jump_lag: lag-1 of the per-step jumps' dominant direction. It decides only when the
            signal itself is rough (lag < 0.5): there a period-2 in the jumps is a ripple mixed
            with slow motion. When the signal is smooth, alternating jumps are a ringing far
            below the motion (explicit Euler at 1 < dt mu < 2 rings with rho = 1 - dt mu), not
            a ripple.
    """
    ev = th.map_run.value
    unstable_map = abs(ev) > 1.0
    period2_map = th.dt_mu_max > 2.0 and not implicit and th.map_run.is_real and ev.real < -1.0
    rough = lag < SMOOTH_LAG1
    period2 = period2_detected(lag, jump_lag)
    shown = f"lag-1 {lag:+.2f}" + (f", per-step jumps {jump_lag:+.2f}" if jump_lag is not None else "")
    fix = (f"Remove it with a control period below dt* = {th.critical_dt:.4f} s, or with "
           "controller.damping: implicit (stable at any dt, but it flies a lower effective damping).")
    if period2 and period2_map:
        return VERDICTS[0], (
            f"the motion alternates every step ({shown}) and dt * mu_max = {th.dt_mu_max:.2f} > 2 under "
            f"{integrator}, whose damping is explicit: the discrete map's dominant eigenvalue "
            f"{ev.real:+.2f} is real and below -1, a growing period-2 that the actuator limits bound "
            f"into a limit cycle. Under a zero-order hold the sampled damping gives v+ = (1 - dt mu) v "
            f"per mode on the true robot too (the multibody plant reproduces it): it is the law at its "
            f"control rate, not the simulation; only the continuous-time law is stable. {fix}"
        )
    if rough and period2_map:
        return VERDICTS[0], (
            f"the discrete map of {integrator} at dt * mu_max = {th.dt_mu_max:.2f} > 2 has the real "
            f"eigenvalue {ev.real:+.2f} < -1 (a growing period-2) and the data are rough ({shown}) "
            f"without a clean period-2: other motion shares the window. The theory is decisive; "
            f"narrow --window to where the ripple is developed to see the data say so too. {fix}"
        )
    if rough:
        why = "damping is implicit" if implicit else f"dt * mu_max = {th.dt_mu_max:.2f}"
        return VERDICTS[1], (
            f"the motion is rough at the step scale ({shown}) but the discretisation does not explain "
            f"it ({why}; map |eigenvalue| {abs(ev):.3f}{', unstable' if unstable_map else ' < 1'}): "
            "look at the closed loop or its inputs."
        )
    note = ""
    if jump_lag is not None and jump_lag < PERIOD2_LAG1:
        note = (f" The per-step jumps alternate ({jump_lag:+.2f}) at an amplitude far below the motion: "
                f"a decaying ringing (rho = 1 - dt mu < 0 for 1 < dt mu < 2), not a ripple.")
    return VERDICTS[2], (
        f"the dominant direction is smooth at the step scale ({shown}); "
        f"dt * mu_max = {th.dt_mu_max:.2f}{' (damping implicit)' if implicit else ''}.{note}"
    )


def diagnose(run_dir: str | Path, window: tuple[float | None, float | None] = (None, None),
             signal: str = "v_breve", provenance_steps: int = 200) -> Diagnosis:
    """Diagnose a run directory from its own resolved spec and logged states.

    Args:
        run_dir: a breve run directory (complete, diverged or incomplete).
        window: (t0, t1) [s]; default the later half of the scored window (from the midpoint
            of ``metrics.window_start`` and the last logged time, to the end): a ripple that
            grows into a limit cycle is judged on its developed part, not its onset.
        signal: ``"v_breve"`` (9-dim reduced velocity) or ``"omega_b"`` (bus rate).
        provenance_steps: number of evenly spaced steps whose s_min_G is rebuilt and compared.

    Raises:
        DiagnosisError: unknown signal, empty window, or an unreadable run.
    """
    if signal not in SIGNALS:
        raise DiagnosisError(f"--signal must be one of {', '.join(SIGNALS)}, got {signal!r}")
    run_dir = Path(run_dir)
    reader = open_run(run_dir)
    spec = load_spec(reader.spec)
    robot = load_robot(spec.robot.model, bus_frame=spec.robot.bus_frame, ee_frame=spec.robot.ee_frame,
                       camera_frame=spec.robot.camera_frame)
    t = reader.signal("t")
    if len(t) < 3:
        raise DiagnosisError(f"{run_dir}: only {len(t)} logged steps; nothing to diagnose")
    t1 = float(t[-1]) if window[1] is None else window[1]
    t0 = 0.5 * (min(spec.metrics.window_start, t1) + t1) if window[0] is None else window[0]
    mask = (t >= t0) & (t <= t1)
    if mask.sum() < 3:
        t0 = float(t[0])  # short runs: fall back to the whole log rather than fail
        mask = t <= t1
    if mask.sum() < 3:
        raise DiagnosisError(f"{run_dir}: fewer than 3 logged steps in the window [{t0}, {t1}] s")
    idx = np.flatnonzero(mask)
    X = reader.signal(signal)[mask]
    data = direction_evidence(X)
    jumps = direction_evidence(np.diff(X, axis=0))

    q, v = reader.signal("q"), reader.signal("v")
    k = int(idx[np.argmax(reader.signal("dt_mu_max")[mask])])
    th = theory_at(spec, robot, q[k], v[k], k, float(t[k]))
    dyn = circumcentroidal(robot, q[k], v[k])
    gamma_dir = _gamma_direction(dyn, jumps.dominant_direction, signal)

    theory_dir = th.map_run.velocity_direction
    if signal == "omega_b":
        theory_dir = theory_dir[:3] / max(np.linalg.norm(theory_dir[:3]), 1e-300)
    alignment = float(abs(theory_dir @ jumps.dominant_direction))

    logged = reader.signal("s_min_G")
    check = np.unique(np.linspace(0, len(t) - 1, min(provenance_steps, len(t))).astype(int))
    diff = max(abs(circumcentroidal(robot, q[i], v[i]).s_min_G - float(logged[i])) for i in check)

    integrator = damping_law(spec.controller)
    verdict, reason = classify(data.dominant_lag1, th, integrator.implicit_damping, integrator.name,
                               jump_lag=jumps.dominant_lag1)
    return Diagnosis(
        run_dir=run_dir, signal=signal, integrator=integrator.name, dt=spec.controller.dt,
        window=(float(t[idx[0]]), float(t[idx[-1]]), int(mask.sum())), data=data, jumps=jumps,
        gamma_direction=gamma_dir, theory=th, mode_alignment=alignment, jump=jump_stats(X),
        provenance={"n_checked": int(len(check)), "max_abs_diff_s_min_G": float(diff)},
        verdict=verdict, reason=reason,
    )
