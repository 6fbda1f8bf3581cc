"""The ripple doctor: the seed note's lines of evidence, and a verdict for a sampled-data world.

The seed note is summarised in docs/seed_diagnosis.md; this module is docs/design.md section 5.

Evidence, computed for any run directory from its own spec and logged states:

1. Data: the SVD directions of the logged signal over a window (lag-1 per direction, the seed's
   form) and *every* SVD direction of its per-step jumps ``x_k - x_(k-1)``
   (:func:`~breve.diagnostics.signals.jump_directions`). A direction ripples when its jumps
   alternate (lag-1 < -0.8), at an amplitude well above a decaying ring's (jump RMS > 0.02 of
   the signal's RMS) and persistently (in >= 70 % of ten sub-windows): sign alone is not
   evidence. The thresholds and the cases they were measured on are in ``signals.py``.
2. Theory: at the window's step of largest logged ``dt * mu_max``, the rebuilt damping rates,
   ``dt* = 2 / mu_max`` and the dominant eigenvalue of the discrete map of ``[x_tilde; e]`` for
   the run's damping law (and for the implicit law); which physical mode is the fastest (bus
   rate, camera translation, camera rotation) and how its rate ranges over the run and over
   sampled arm configurations (:mod:`breve.diagnostics.modes`).
3. Mode alignment: ``|cos|`` between the map's dominant eigenvector (velocity part) and each
   jump direction.
4. Per-step jumps; provenance: the rebuilt ``sigma_min(Gamma)`` against the logged ``s_min_G``.
5. The loop as flown (multibody plant; :mod:`breve.diagnostics.true_loop`): the closed-loop
   period map, actuator limits lifted, at three states of the window, read per multiplier
   (unstable, ring, resolved oscillation) and task; the worst state's map with half the control
   period (plant step kept), half the plant step, no delay and the implicit law; for an unstable
   mode the term that makes it (delay, posture, damping, stiffness: the map without the delay or
   without every stiffness) and the first period ``dt / N`` that is stable; the share of the
   window's periods with an actuator at its limit and the first limit of the run to give way;
   the log's spectral peaks (2-8 samples a period in the jumps, and near a resolved pair's period).

On the multibody plant the loop decides the verdict and the log confirms it or the text says
they disagree and why (:func:`classify_loop`): a multiplier outside the unit circle is a
sampled-data instability (period-2, an N-sample oscillation, or monotone) unless halving the
plant step alone removes it (a plant integration artefact); inside, a ring with an alternating
log is a decaying ring; a strong alternation with neither is the pulse modulation's when the
bus's fired force alternates with it, else the plant's; a lightly damped
resolved pair that the log shows and whose frequency holds at half the period is a
continuous-time oscillation; a diverged run gets the map before the divergence, the first limit
that gave way and the period that is stable. Where the law's own model (below) agrees, its
numbers stay in the text. On the reduced plant (the law's own model) the rules below decide.

Verdicts (``verdict.kind`` in the JSON, stable strings):

- ``sampled-data instability``: a direction ripples while the law samples its damping past its
  own stability limit at the control rate (``dt mu_max`` above ``DampingLaw.stability_limit``: 2
  explicit, 2 N for N explicit substeps; the map's dominant eigenvalue real and below -1). Under a
  zero-order hold the sampled damping gives exactly ``v+ = rho v`` per mode on the true robot
  (``rho = 1 - dt mu`` explicit): this law at this rate ripples on hardware.
  The reason gives the remedies with numbers: the control period that is stable, the damping
  that is stable at this rate, and what the implicit law would effectively fly.
- ``plant integration artefact``: a direction ripples while the law is stable at its rate: the
  controller is not the cause, the plant's integration is suspect (``--causal`` halves the plant
  step, which settles it); on the reduced plant, where the two steps are one, the reason names
  the experiment that separates them.
- ``pulse modulation``: a direction ripples while the loop as flown is stable with no ring, and
  the bus flies thrusters whose fired force alternates from period to period
  (:mod:`breve.diagnostics.pulses`): the minimum impulse bit's pulse train, which the period map
  (allocation smoothed) does not see; ``--causal`` reflies it with ``bus.allocation.modulation:
  none``.
- ``decaying ring``: the jumps alternate below the ripple's amplitude or persistence under a law
  whose multiplier is in (-1, 0) (explicit: ``1 < dt mu_max < 2``, multiplier ``1 - dt mu``).
- ``continuous-time oscillation``: the signal is rough at the step scale (dominant lag-1 < 0.5)
  without alternation: the closed loop's own motion or its inputs (noise channels).
- ``no ripple``: smooth at the step scale.
- ``diverged``: the run diverged; the field and step, and what the theory says about why.

The run's state (complete, incomplete, diverged, failed, interrupted) is named in the text and the JSON.

JSON form (:meth:`Diagnosis.to_json`, keys stable)::

    {"run_dir", "status", "signal", "integrator", "damping", "dt", "plant",
     "window": {"t0", "t1", "n_steps", "default"},
     "data": {"singular_values": [...], "lag1": [...], "std": [...], "dominant_lag1",
              "dominant_direction": [...],
              "jumps": {"singular_values": [...], "lag1": [...], "dominant_lag1",
                        "dominant_direction": [...]},
              "gamma_direction": {"index", "singular_value", "abs_cos"}},
     "directions": [{"index", "direction", "lag1", "jump_rms", "amplitude", "persistence",
                     "share", "ripples", "alignment"}, ...],
     "theory": {"step", "t", "s_min_G", "gamma", "mu": [...], "mu_max", "dt_mu_max",
                "critical_dt", "map": {"re", "im", "abs", "real"}, "map_imex": {...}},
     "mode": {"fastest": {"mu", "name", "shares", "gain"}, "over_run": {...},
              "over_configurations": {...}, "lever"},
     "remedies": null | {"critical_dt", "control_dt", "gain", "gain_now", "gain_stable",
                         "implicit_ratio", "implicit_rate"},
     "mode_alignment",
     "jump": {"mean", "median", "p99", "max"},
     "provenance": {"n_checked", "max_abs_diff_s_min_G"},
     "divergence": null | {...},
     "loop": null | {"readings", "worst", "saturation", "variants", "term", "remedy", "log_fast",
                     "log_slow"},
     "pulses": null | {"modulation", "axis", "lag1", "jump_rms", "thrust_rms", "modulated_share",
                       "alternates"},
     "verdict": {"kind", "reason"}}
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from breve.control.digital import damping_law
from breve.diagnostics import modes as _modes
from breve.diagnostics.pulses import pulse_evidence
from breve.diagnostics.signals import (
    MIN_WINDOW_SAMPLES,
    ROUNDING_AMPLITUDE,
    DirectionEvidence,
    JumpDirection,
    JumpStats,
    direction_evidence,
    jump_directions,
    jump_stats,
)
from breve.diagnostics.theory import StepTheory, theory_at
from breve.dynamics import circumcentroidal
from breve.errors import BreveError
from breve.model import robot_from_spec
from breve.runlog import open_run
from breve.spec import load_spec

SIGNALS = ("v_breve", "omega_b")
#: The verdict kinds (``verdict.kind`` in the JSON).
VERDICTS = ("sampled-data instability", "plant integration artefact", "pulse modulation", "decaying ring",
            "continuous-time oscillation", "no ripple", "diverged")
PERIOD2_LAG1 = -0.5
SMOOTH_LAG1 = 0.5
#: Logged states the theory is rebuilt at for a mode's rate range over a run, and arm
#: configurations sampled for its range over the workspace.
RUN_STATES = 40
CONFIGURATIONS = 200


class DiagnosisError(BreveError):
    """A run cannot be diagnosed (window outside the run or too short, unknown signal, unreadable run)."""


@dataclass(frozen=True)
class Remedies:
    """Numbers for a sampled-data instability (see :func:`remedies_for`).

    Attributes:
        critical_dt: the damping law's critical period for the fastest mode [s]
            (``DampingLaw.critical_period``: ``2 / mu_max`` explicit, ``2 N / mu_max`` for N
            explicit substeps): the law is stable on its model at a shorter period.
        control_dt: a round control period below it [s].
        gain, gain_now, gain_stable: the spec key of the fastest mode's damping gain, its value,
            and the value below which the mode is stable at this period (``gain_now * limit /
            (dt mu)`` with the law's stability limit; exact for a pure mode, approximate for a
            mixed one).
        implicit_ratio, implicit_rate: what ``controller.damping: implicit`` flies in that mode:
            ``1 / (1 + dt mu)`` of its rate, i.e. ``mu / (1 + dt mu)`` [1/s].
    """

    critical_dt: float
    control_dt: float
    gain: str
    gain_now: float | None
    gain_stable: float | None
    implicit_ratio: float
    implicit_rate: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)

    def text(self) -> str:
        gain = ""
        if self.gain_now is not None:
            gain = f"; or {self.gain} below about {self.gain_stable:.3g} (now {self.gain_now:g}) at this period"
        return (f"Remedies: a control period below dt* = {self.critical_dt:.4g} s (controller.dt = "
                f"{self.control_dt:g}, {1 / self.control_dt:.0f} Hz){gain}; or controller.damping: implicit, "
                f"stable at any period but flying this mode at {self.implicit_ratio:.3g}x its damping "
                f"({self.implicit_rate:.1f} 1/s), its stiffness and feed-forward scaled alike.")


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




@dataclass(frozen=True)
class Diagnosis:
    """Everything ``breve diagnose`` prints; see the module docstring for the JSON form."""

    run_dir: Path
    status: str
    signal: str
    integrator: str
    damping: str
    dt: float
    plant: dict
    window: tuple[float, float, int]
    default_window: bool
    data: DirectionEvidence
    jumps: DirectionEvidence
    directions: list[JumpDirection]
    alignments: list[float]
    gamma_direction: dict
    theory: StepTheory
    mode: dict
    remedies: Remedies | None
    mode_alignment: float
    jump: JumpStats
    provenance: dict
    divergence: dict | None
    verdict: str
    reason: str
    loop: object = None   # breve.diagnostics.true_loop.LoopEvidence, None on the reduced plant
    pulses: object = None  # breve.diagnostics.pulses.PulseEvidence, None on the idealised bus

    @property
    def ripples(self) -> list[JumpDirection]:
        """The jump directions that ripple (alternating, large, persistent)."""
        return [d for d in self.directions if d.ripples]

    def to_json(self) -> dict:
        th = self.theory
        return {
            "run_dir": str(self.run_dir),
            "status": self.status,
            "signal": self.signal,
            "integrator": self.integrator,
            "damping": self.damping,
            "dt": self.dt,
            "plant": self.plant,
            "window": {"t0": self.window[0], "t1": self.window[1], "n_steps": self.window[2],
                       "default": self.default_window},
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
            "directions": [d.as_dict() | {"alignment": a} for d, a in zip(self.directions, self.alignments)],
            "theory": {
                "step": th.step, "t": th.t, "s_min_G": th.s_min_G, "gamma": th.gamma,
                "mu": th.mu.tolist(), "mu_max": th.mu_max, "dt_mu_max": th.dt_mu_max,
                "critical_dt": th.critical_dt, "map": th.map_run.as_dict(), "map_imex": th.map_imex.as_dict(),
            },
            "mode": self.mode,
            "remedies": self.remedies.as_dict() if self.remedies else None,
            "mode_alignment": self.mode_alignment,
            "jump": self.jump.as_dict(),
            "provenance": self.provenance,
            "divergence": self.divergence,
            "loop": None if self.loop is None else self.loop.as_dict(),
            "pulses": None if self.pulses is None else self.pulses.as_dict(),
            "verdict": {"kind": self.verdict, "reason": self.reason},
        }

    def table(self) -> Table:
        th = self.theory
        plant = self.plant.get("model", "?") + (f" {self.plant['backend']}" if self.plant.get("backend") else "")
        t = Table(title=f"ripple evidence: {self.signal}, t in [{self.window[0]:.2f}, {self.window[1]:.2f}] s "
                        f"({self.window[2]} steps), {self.damping} damping at dt {self.dt:g} s, {plant} plant, "
                        f"run {self.status}")
        t.add_column("evidence")
        t.add_column("value", justify="right")
        t.add_column("reads")
        lag = self.data.dominant_lag1
        t.add_row("1. data: signal's dominant-direction lag-1", f"{lag:+.3f}",
                  "alternates" if lag < PERIOD2_LAG1 else ("smooth" if lag >= SMOOTH_LAG1 else "rough"))
        for d, a in zip(self.directions, self.alignments):
            if d.index > 2 and not d.ripples:
                continue
            t.add_row(f"   jump direction {d.index}: lag-1 / amplitude / persistence",
                      f"{d.lag1:+.3f} / {d.amplitude:.3g} / {d.persistence:.1f}",
                      ("RIPPLE" if d.ripples else ("alternates, weakly" if d.lag1 < PERIOD2_LAG1 else ""))
                      + f" (share {d.share:.2f}, |cos| with the map's mode {a:.2f})")
        t.add_row("   ripple direction in Gamma's terms (sigma)", f"{self.gamma_direction['singular_value']:.4g}",
                  f"|cos| {self.gamma_direction['abs_cos']:.2f} with Gamma direction {self.gamma_direction['index']}")
        t.add_row("2. theory: dt * mu_max", f"{th.dt_mu_max:.3f}", _law_reading(th, self.damping))
        ev = th.map_run.value
        t.add_row(f"   discrete map dominant eigenvalue ({self.integrator})", _fmt_complex(ev),
                  "real < -1: growing period-2" if th.map_run.is_real and ev.real < -1 else f"|.| = {abs(ev):.3f}")
        t.add_row("   same, implicit damping", _fmt_complex(th.map_imex.value), f"|.| = {abs(th.map_imex.value):.3f}")
        fast = self.mode.get("fastest", {})
        over_run, over_cfg = self.mode.get("over_run", {}), self.mode.get("over_configurations", {})
        t.add_row("   fastest damping mode", f"{fast.get('mu', float('nan')):.1f} 1/s", fast.get("name", ""))
        if over_run:
            t.add_row("   its rate over the run / over configurations",
                      f"{over_run['min']:.1f}-{over_run['max']:.1f} / {over_cfg.get('min', float('nan')):.1f}-"
                      f"{over_cfg.get('max', float('nan')):.1f}", self.mode.get("lever", ""))
        if self.loop is not None:
            ev = self.loop
            for rd in ev.readings:
                m = rd.dominant
                t.add_row(f"   loop as flown: period map at t = {rd.t:.2f} s (limits lifted)", f"{rd.radius:.4g}",
                          f"largest {_multiplier_text(m)}: {m.kind}, {m.task}"
                          + (f"; ring {rd.ring.z.real:+.3g} ({rd.ring.task})" if rd.ring is not None else ""))
            for v in ev.variants.values():
                t.add_row(f"   same state, {v.description}", "n/a" if v.radius is None else f"{v.radius:.4g}",
                          "" if v.dominant is None else f"{v.dominant.kind}, {v.dominant.task}")
            sat = ev.saturation
            t.add_row("   actuators at a limit in the window", f"{sat['share']:.0%}",
                      "" if sat["first"] is None else f"first: {sat['first']['what']} at t = {sat['first']['t']:.2f} s")
            if ev.log_fast is not None:
                t.add_row("   log: fastest oscillation of the jumps (2-8 samples)",
                          f"{ev.log_fast.period_samples:.2f} samples", f"{ev.log_fast.power_ratio:.3g}x its band's median")
        if self.pulses is not None:
            pu = self.pulses
            t.add_row(f"   thrusters' fired force: jumps' lag-1 (bus {'xyz'[pu.axis]}) / jump / RMS",
                      f"{pu.lag1:+.3f} / {pu.jump_rms:.3g} / {pu.thrust_rms:.3g} N",
                      ("alternates: the pulse modulation" if pu.alternates else "smooth")
                      + f" (modulation {pu.modulation}, residual in {pu.modulated_share:.0%} of periods)")
        t.add_row("3. mode alignment |cos|", f"{self.mode_alignment:.3f}",
                  "theory and data agree" if self.mode_alignment > 0.8 else "")
        t.add_row("4. per-step jump (mean / p99)", f"{self.jump.mean:.4g} / {self.jump.p99:.4g}", "")
        t.add_row("provenance: |s_min_G rebuilt - logged|", f"{self.provenance['max_abs_diff_s_min_G']:.1e}",
                  f"over {self.provenance['n_checked']} steps")
        if math.isinf(th.stability_limit):
            t.add_row("critical period dt*", "none", f"{self.damping} damping has no limit on its own model")
        else:
            t.add_row(f"critical period dt* = {th.stability_limit:g} / mu_max", f"{th.critical_dt:.5f} s",
                      f"at t = {th.t:.2f} s (mu_max {th.mu_max:.1f} 1/s)")
        t.add_row("verdict", self.verdict, "")
        return t

    def render(self, width: int = 120) -> str:
        buf = io.StringIO()
        console = Console(file=buf, width=width, record=False, force_terminal=False)
        console.print(self.table())
        console.print(f"verdict: {self.verdict}: {self.reason}", highlight=False)
        return buf.getvalue()


def _law_reading(th: StepTheory, damping: str) -> str:
    """What ``dt * mu_max`` means under the run's own law (its limit, its ringing onset)."""
    if th.past_limit:
        return f"> {th.stability_limit:g}: {damping} damping unstable (multiplier {th.multiplier:+.2f})"
    if math.isinf(th.stability_limit):
        return f"{damping} damping: no limit on its model (multiplier {th.multiplier:+.3f})"
    if th.dt_mu_max > th.ringing_limit:
        return f"in ({th.ringing_limit:g}, {th.stability_limit:g}): {damping} damping rings"
    return f"< {min(th.ringing_limit, th.stability_limit):g}: {damping} damping monotone"


#: Candidate causal steps [s], tried from the largest down.
NICE_STEPS = (0.025, 0.02, 0.015, 0.01, 0.0075, 0.005, 0.0025, 0.002, 0.001, 0.0005)


def causal_step(critical_dt: float, margin: float = 0.9) -> float:
    """The largest step of :data:`NICE_STEPS` below ``margin * dt*``."""
    for dt in NICE_STEPS:
        if dt < margin * critical_dt:
            return dt
    return margin * critical_dt


def remedies_for(th: StepTheory, dt: float, gain: str, gain_now: float | None) -> Remedies:
    """The numbers of :class:`Remedies` for the fastest mode of ``th`` at control period ``dt``."""
    mu = th.mu_max
    factor = th.stability_limit / (dt * mu) if mu > 0 else math.inf
    return Remedies(
        critical_dt=th.critical_dt, control_dt=causal_step(th.critical_dt), gain=gain, gain_now=gain_now,
        gain_stable=None if gain_now is None else gain_now * factor,
        implicit_ratio=1.0 / (1.0 + dt * mu), implicit_rate=mu / (1.0 + dt * mu),
    )


def classify(directions: list[JumpDirection], signal_lag1: float, th: StepTheory, *, explicit: bool,
             law: str = "", plant: str = "multibody", status: str = "complete", divergence: dict | None = None,
             mode_name: str = "", remedies: Remedies | None = None) -> tuple[str, str]:
    """(verdict kind, reason) from the evidence (see the module docstring).

    Args:
        directions: every jump direction of the window (:func:`jump_directions`).
        signal_lag1: lag-1 of the signal's own dominant direction.
        th: the rebuilt theory at the window's stiffest step.
        explicit: the run's damping law samples its damping explicitly.
        law: its name, for the text; plant: ``"multibody"`` or ``"reduced"``.
        status: the run's state; divergence: the manifest's divergence record, if any.
        mode_name: the fastest damping mode's physical name; remedies: their numbers.
    """
    ev = th.map_run.value
    # The law's own facts (DampingLaw.stability_limit, ringing_limit, amplification): 2, 1 and
    # 1 - dt mu for explicit damping, 2 N, N (odd N) and (1 - dt mu / N)^N for N substeps.
    growing = th.past_limit and abs(ev) > 1.0
    unstable_law = growing and th.map_run.is_real and ev.real < -1.0       # a growing period-2
    monotone_growth = growing and not unstable_law                         # past the limit, not alternating
    ringing_law = th.ringing_limit + 1e-9 < th.dt_mu_max <= th.stability_limit  # 1.0000000000000002 does not ring
    limit = f"{th.stability_limit:g}"
    rho = f"{th.multiplier:+.2f}"
    ripples = [d for d in directions if d.ripples]
    mode = f"the {mode_name} mode" if mode_name else "the fastest damping mode"
    rates = f"dt * mu_max = {th.dt_mu_max:.2f}"
    fix = f" {remedies.text()}" if remedies else ""
    if status == "diverged":
        record = divergence or {}
        where = record.get("message", "no divergence record")
        if record.get("field") and not where.startswith(f"{record['field']}["):
            where = f"{record['field']}: {where}"  # a message that does not name its field
        if unstable_law or monotone_growth:
            kind = "a growing period-2" if unstable_law else "a monotone growth (not period-2)"
            why = (f"The theory explains it: {mode} has {rates} > {limit}, the limit of controller.damping: "
                   f"{law}, a multiplier {rho} per period (map eigenvalue {_fmt_complex(ev)}), {kind} that "
                   f"no actuator limit held.{fix}")
        else:
            why = (f"The sampled damping does not explain it ({rates}"
                   f"{', damping implicit' if not explicit else ''}; map |eigenvalue| {abs(ev):.3f}): look at "
                   "the inputs, the references and the plant.")
        return "diverged", f"the run diverged ({where}). {why}"
    if ripples:
        r = ripples[0]
        seen = (f"jump direction {r.index} alternates (lag-1 {r.lag1:+.3f}) at {r.amplitude:.2g} of the signal's "
                f"RMS in {r.persistence:.0%} of the window")
        if unstable_law:
            reduced_note = ""
            if plant == "reduced":
                reduced_note = (" On the reduced plant the controller's step is also the robot's, so this run "
                                "alone cannot tell the law from the simulation: --causal reruns it on the "
                                "multibody plant, where a sampled law that ripples here ripples too.")
            return "sampled-data instability", (
                f"{seen}, and {mode} has {rates} > {limit}, the limit of controller.damping: {law} "
                f"(multiplier {rho} per period): the discrete map's dominant eigenvalue {ev.real:+.2f} is "
                f"real and below -1. Under a zero-order hold the sampled damping gives v+ = rho v per mode "
                f"on the true robot, so this law at "
                f"this control rate ripples on hardware; only its continuous-time form is stable.{reduced_note}{fix}")
        if plant == "reduced":
            experiment = ("on the reduced plant the plant's step is the control step: rerun on the multibody "
                          "plant (--causal, experiment (d)) to separate the two")
        else:
            experiment = "halving plant.dt with the controller unchanged (--causal, experiment (c)) settles it"
        return "plant integration artefact", (
            f"{seen}, but the law {law} is stable at its rate ({rates}"
            f"{', damping implicit' if not explicit else ''}; map |eigenvalue| {abs(ev):.3f} < 1): the "
            f"controller does not make this alternation; the plant's integration is suspect: {experiment}.")
    alternating = [d for d in directions if d.lag1 < PERIOD2_LAG1 and d.amplitude > ROUNDING_AMPLITUDE]
    if ringing_law and alternating:
        d = alternating[0]
        return "decaying ring", (
            f"jump direction {d.index} alternates (lag-1 {d.lag1:+.3f}) but at {d.amplitude:.2g} of the "
            f"signal's RMS and in {d.persistence:.0%} of the window, a ring, not a ripple: {mode} has "
            f"{rates} in ({th.ringing_limit:g}, {limit}) under controller.damping: {law}, a multiplier {rho} "
            "in (-1, 0) that decays every period.")
    if unstable_law or monotone_growth:
        return "no ripple", (
            f"the window shows no ripple (signal lag-1 {signal_lag1:+.2f}), though {mode} has {rates} > {limit} "
            f"under controller.damping: {law} (map eigenvalue {ev.real:+.2f}): the mode is not excited in this "
            "signal or window; try --signal v_breve or a later --window.")
    if signal_lag1 < SMOOTH_LAG1:
        return "continuous-time oscillation", (
            f"the motion is rough at the step scale (signal lag-1 {signal_lag1:+.2f}) without alternation, "
            f"and the sampled law is stable ({rates}{', damping implicit' if not explicit else ''}): the "
            "closed loop's own motion or its inputs (noise channels, references); a shorter period will not remove it.")
    note = ""
    if alternating:
        d = alternating[0]
        note = (f" Jump direction {d.index} alternates weakly (lag-1 {d.lag1:+.2f}, {d.amplitude:.2g} of the "
                "signal's RMS): noise or a ring far below the motion, not a ripple.")
    return "no ripple", (f"the signal is smooth at the step scale (lag-1 {signal_lag1:+.2f}); {rates}"
                         f"{' (damping implicit)' if not explicit else ''}.{note}")


def _multiplier_text(m) -> str:
    return f"{m.z.real:+.4g}" if m.real else f"{m.z.real:+.4g}{m.z.imag:+.4g}i (|.| {m.modulus:.4g})"


def _saturation_text(sat: dict) -> str:
    if sat["share"] <= 0.0:
        return ""
    first = sat["first"]
    what = "" if first is None else f"; the first to give way: {first['what']} at t = {first['t']:.2f} s"
    return (f" The actuators are at a limit in {sat['share']:.0%} of the window's periods{what}: the map judges "
            "the unsaturated loop (limits lifted), the log shows the saturated one.")


def _radius(r: float) -> str:
    """A spectral radius to the digits that tell it from 1."""
    text = f"{r:.4g}"
    return text if text != "1" else f"{r:.6f}"


def _remedy_text(ev, explicit: bool, dt: float) -> str:
    r = ev.remedy or {}
    out = []
    if "divisor" in r:
        out.append(f"controller.dt = {r['controller_dt']:.4g} s (1/{r['divisor']} of the period, plant step "
                   f"{r['plant_dt']:.4g} s) makes the map stable (radius {_radius(r['radius'])})")
    g = r.get("gain")
    if g is not None:
        value = g["value"] if not isinstance(g["value"], list) else g["value"][0]
        out.append(f"{g['key']} at {g['factor']:g}x ({value:.4g}) makes it stable at this period (radius "
                   f"{_radius(g['radius'])})")
    if ev.term == "posture" and g is None:
        # the posture loop is explicit whatever controller.damping: 1 - dt D_N, stable below 2 / dt
        out.append(f"controller.arm.null_space.D below {2.0 / dt:.4g} 1/s (the posture damping is sampled "
                   "explicitly: multiplier 1 - dt D)")
    imp = ev.variants.get("implicit")
    if explicit and imp is not None and imp.radius is not None:
        out.append(f"controller.damping: implicit at this period gives radius {_radius(imp.radius)}")
    return (" Remedy: " + "; ".join(out) + ".") if out else " No period down to 1/10 of this one makes the map stable."


def _log_agrees(ev, m, directions) -> tuple[bool, str]:
    """Whether the log shows the map's mode ``m`` (a multiplier of the worst state), and how."""
    from breve.diagnostics.true_loop import SAME_PERIOD

    if m.real and m.z.real < 0:
        alt = [d for d in directions if d.lag1 < PERIOD2_LAG1 and d.amplitude > ROUNDING_AMPLITUDE]
        if alt:
            d = alt[0]
            return True, (f"the log alternates (jump direction {d.index}: lag-1 {d.lag1:+.3f}, {d.amplitude:.2g} of "
                          f"the signal's RMS, persistent in {d.persistence:.0%} of the window)")
        return False, "the log does not alternate"
    peak = ev.log_fast if m.period_samples <= 8.0 else ev.log_slow
    if peak is not None and abs(peak.period_samples / m.period_samples - 1.0) <= SAME_PERIOD:
        return True, (f"the log oscillates at {peak.period_samples:.1f} samples a period ({peak.power_ratio:.3g}x "
                      "its band's median power)")
    seen = "no peak" if peak is None else f"its strongest peak at {peak.period_samples:.1f} samples"
    return False, f"the log does not show {m.period_samples:.1f} samples a period ({seen})"


def classify_loop(ev, directions: list[JumpDirection], signal_lag1: float, *, explicit: bool,
                  status: str, divergence: dict | None, old: tuple[str, str],
                  noisy: bool = False, pulses=None) -> tuple[str, str]:
    """(verdict kind, reason) from the true loop (:func:`breve.diagnostics.true_loop.loop_evidence`),
    confirmed or contradicted by the log; ``old`` is :func:`classify`'s reading (the law's own
    model), kept where the two agree so that its numbers stay in the text; ``noisy``: the run
    drew navigation or actuation noise (``uncertainty.enabled``), a reason the log may not show
    a mode; ``pulses``: the fired force's alternation on bus hardware
    (:class:`~breve.diagnostics.pulses.PulseEvidence`, None on the idealised bus)."""
    from breve.diagnostics.period_map import unstable
    from breve.diagnostics.true_loop import PEAK_RATIO, SAME_FREQUENCY, SAME_PERIOD

    w, m = ev.worst, ev.worst.dominant
    where = (f"the loop as flown (its period map at t = {w.t:.2f} s, actuator limits lifted) has spectral radius "
             f"{_radius(w.radius)}, its largest multiplier {_multiplier_text(m)} in the {m.task}")
    sat = _saturation_text(ev.saturation)
    growing = m.kind == "unstable"
    term = {"damping": ", made by the sampled damping (it stays with every stiffness off)",
            "stiffness": ", made by the stiffness (gone with every stiffness off)",
            "delay": ", made by the computation delay (gone with controller.delay 0)",
            "posture": ", of the null-space posture loop"}.get(ev.term or "", "")
    ripples = [d for d in directions if d.ripples]
    if status == "diverged":
        record = divergence or {}
        place = record.get("message", "no divergence record")
        if record.get("field") and not place.startswith(f"{record['field']}["):
            place = f"{record['field']}: {place}"
        first = ev.saturation["first"]
        gave = ("" if first is None else
                f" The first limit to give way: {first['what']} at t = {first['t']:.2f} s (step {first['step']}).")
        if growing:
            law_part = ""
            if old[1].find("The theory explains it") >= 0:
                law_part = " " + old[1][old[1].find("The theory explains it"):]
            return "diverged", (f"the run diverged ({place}). Before it, {where}: {m.shape()} growing "
                                f"{m.modulus:.3g}x per period{term}, a sampled-data instability of the true loop."
                                f"{_remedy_text(ev, explicit, w.dominant.dt)}{gave}{law_part}")
        return "diverged", (f"the run diverged ({place}). Before it {where}, stable: the sampled loop does not "
                            f"explain it; look at the inputs, the references and the plant.{gave}")
    if growing:
        h, half = ev.variants.get("half_plant_step"), ev.variants.get("half_period")
        if (h is not None and h.radius is not None and not unstable(h.radius)
                and half is not None and half.radius is not None and unstable(half.radius)):
            return "plant integration artefact", (
                f"{where}, past 1, but {_radius(h.radius)} with the plant step halved, while half the control "
                f"period leaves it at {_radius(half.radius)}: the plant's integration makes it, not the controller.{sat}")
        agrees, seen = _log_agrees(ev, m, directions)
        text = (f"{where}: {m.shape()} growing {m.modulus:.3g}x per period{term}, a sampled-data instability of "
                f"the true loop; {seen}")
        if not agrees:
            cause = ("the limits hold a cycle the linear map does not see" if ev.saturation["share"] > 0.05 else
                     "the noise channels (uncertainty.*) drive the log more than this mode" if noisy else
                     "the mode is not excited in this signal or window (try --signal, or a later --window)")
            text += f": the log and the map disagree ({cause})"
        if old[0] == "sampled-data instability":   # the law's own model says the same: keep its numbers
            return "sampled-data instability", f"{old[1]} The loop as flown agrees: {text}.{sat}"
        return "sampled-data instability", f"{text}.{sat}{_remedy_text(ev, explicit, w.dominant.dt)}"
    alternating = [d for d in directions if d.lag1 < PERIOD2_LAG1 and d.amplitude > ROUNDING_AMPLITUDE]
    ring = w.ring
    if ring is not None and alternating:
        d = alternating[0]
        strength = ("a ring, not a ripple" if not d.ripples else
                    "strong because the ring decays slowly, yet it decays")
        value = f"{ring.z.real:+.2f}" if ring.real else _multiplier_text(ring)
        return "decaying ring", (
            f"jump direction {d.index} alternates (lag-1 {d.lag1:+.3f}) at {d.amplitude:.2g} of the signal's RMS "
            f"in {d.persistence:.0%} of the window, {strength}: {where}, stable, with a multiplier {value} in "
            f"(-1, 0) in the {ring.task} (|.| {ring.modulus:.3g}), which decays every period.{sat}")
    if ripples:
        h, half = ev.variants.get("half_plant_step"), ev.variants.get("half_period")
        both = ", ".join(f"{label} {_radius(v.radius)}" for label, v in
                         (("with the plant step halved", h), ("at half the control period", half))
                         if v is not None and v.radius is not None)
        moved = h is not None and h.radius is not None and abs(h.radius - w.radius) > 1e-3 * max(w.radius, 1.0)
        settle = ("the map moves with the plant step" if moved else
                  "the map does not move with the plant step, so it does not settle this: --causal halves the "
                  "plant step in the log")
        r = ripples[0]
        if pulses is not None and pulses.alternates:
            modulation = (f"the modulation (bus.allocation.modulation: {pulses.modulation}) left a torque residual in "
                          f"{pulses.modulated_share:.0%} of the periods" if pulses.modulation != "none" else
                          "the allocation itself switches them (bus.allocation.modulation: none)")
            return "pulse modulation", (
                f"jump direction {r.index} alternates (lag-1 {r.lag1:+.3f}) at {r.amplitude:.2g} of the signal's RMS in "
                f"{r.persistence:.0%} of the window, but {where}, stable, with no ring: the controller's sampling does "
                f"not make this alternation. The thrusters fire in pulses and the force they fire alternates from "
                f"period to period (lag-1 {pulses.lag1:+.2f} on the bus {'xyz'[pulses.axis]} axis, jumps of "
                f"{pulses.jump_rms:.2g} N against {pulses.thrust_rms:.2g} N RMS; {modulation}): the pulse train "
                f"quantises the law's force to the minimum impulse bit, which the map (allocation smoothed) does not "
                f"see. --causal reflies the window without the modulation and with the plant step halved.{sat}")
        return "plant integration artefact", (
            f"jump direction {r.index} alternates (lag-1 {r.lag1:+.3f}) at {r.amplitude:.2g} of the signal's RMS in "
            f"{r.persistence:.0%} of the window, but {where}, stable, with no ring ({both}): the controller's "
            f"sampling does not make this alternation; the plant's integration is suspect ({settle}).{sat}")
    osc, half = w.oscillation, ev.variants.get("half_period")
    if osc is not None and ev.log_slow is not None and ev.log_slow.power_ratio >= PEAK_RATIO and \
            abs(ev.log_slow.period_samples / osc.period_samples - 1.0) <= SAME_PERIOD:
        f2 = None if half is None or half.oscillation is None else half.oscillation.frequency_hz
        if f2 is not None and abs(f2 / osc.frequency_hz - 1.0) <= SAME_FREQUENCY:
            return "continuous-time oscillation", (
                f"the log oscillates at {ev.log_slow.period_samples:.1f} samples a period ({ev.log_slow.power_ratio:.3g}x "
                f"its band's median power), and {where}, stable, with a lightly damped pair in the {osc.task}: "
                f"{osc.frequency_hz:.4g} Hz, damping ratio {osc.damping_ratio:.3g} ({osc.period_samples:.1f} samples "
                f"a period); at half the control period the pair is at {f2:.4g} Hz, the same motion: the closed "
                f"loop's own oscillation in continuous time (its stiffness against its damping), which a shorter "
                f"period will not remove.{sat}")
    if old[0] == "continuous-time oscillation" or (signal_lag1 < SMOOTH_LAG1 and old[0] != "no ripple"):
        return "continuous-time oscillation", f"{old[1]} {where[0].upper() + where[1:]}, stable."
    return "no ripple", f"{old[1]} {where[0].upper() + where[1:]}, stable.{sat}"


def _gain_value(spec, key: str) -> float | None:
    """The scalar value of a gain key (None for a per-axis list that is not uniform)."""
    node = spec
    for part in key.split("."):
        node = getattr(node, part)
    if isinstance(node, list):
        return float(node[0]) if len(set(node)) == 1 else None
    return float(node)


def window_end(t: np.ndarray, dt: float, duration: float | None = None) -> float:
    """The latest time [s] a window over logged times ``t`` may end at: the end of the last logged
    step, ``t[-1] + dt``, or the mission's ``duration`` when the loop ran to it. The loop runs
    ``floor(duration / dt)`` whole periods, so when ``dt`` does not divide the duration its last
    step starts less than two periods before it (a 150 s run at dt 0.0051 s: last step at
    149.991 s), and ``--window 100:150`` names the run's duration."""
    end = float(t[-1]) + dt
    if duration is not None and end < duration < float(t[-1]) + 2.0 * dt * (1.0 + 1e-9):
        end = float(duration)
    return end


def check_window(run_dir: str | Path, window: tuple[float | None, float | None]) -> tuple[np.ndarray, bool]:
    """The diagnosis window of a run directory as ``breve diagnose`` takes it: (mask over its logged
    steps, whether it is the default window). The one check of a window (``breve diagnose``,
    ``breve report`` before it writes anything).

    Raises:
        DiagnosisError: a window reversed, outside the run (past :func:`window_end`) or with fewer
            than the steps a diagnosis needs (the message gives the run's time span).
    """
    reader = open_run(Path(run_dir))
    return _run_window(reader, load_spec(reader.spec), window, Path(run_dir))


def _run_window(reader, spec, window, run_dir: Path) -> tuple[np.ndarray, bool]:
    # A diverged run is judged on whatever it logged before the guard stopped it.
    minimum = 3 if reader.status == "diverged" else MIN_WINDOW_SAMPLES
    return _window(reader.signal("t"), window, spec.metrics.window_start, run_dir, minimum,
                   dt=spec.controller.dt, duration=spec.simulation.duration)


def _window(t: np.ndarray, window: tuple[float | None, float | None], window_start: float, run_dir: Path,
            minimum: int = MIN_WINDOW_SAMPLES, dt: float | None = None, duration: float | None = None):
    """(mask, default?) of the window; DiagnosisError naming the run's span on a bad one. ``dt``
    (default: the logged step) and ``duration`` set where a window may end (:func:`window_end`)."""
    span = f"the run spans [{t[0]:.6g}, {t[-1]:.6g}] s ({len(t)} steps)" if len(t) else "the run logged no step"
    if len(t) < minimum:
        raise DiagnosisError(f"{run_dir}: only {len(t)} logged steps, fewer than the {minimum} a "
                             f"diagnosis needs ({span})")
    if window == (None, None):
        t1 = float(t[-1])
        t0 = 0.5 * (min(window_start, t1) + t1)  # the later half of the scored window
        mask = (t >= t0) & (t <= t1)
        if mask.sum() < minimum:  # a run shorter than the scored window: all of it
            mask = np.ones(len(t), dtype=bool)
        return mask, True
    t0 = float(t[0]) if window[0] is None else float(window[0])
    t1 = float(t[-1]) if window[1] is None else float(window[1])
    if not t0 < t1:
        raise DiagnosisError(f"--window {t0:g}:{t1:g} is empty or reversed (T0 must be below T1); {span}")
    # A window may start one period before the first logged step and end at the run's duration.
    period = float(np.median(np.diff(t))) if dt is None else float(dt)
    eps = period * 1e-9
    end = window_end(t, period, duration)
    if t0 < t[0] - period - eps or t1 > end + eps:
        raise DiagnosisError(f"--window {t0:g}:{t1:g} reaches outside the run: {span}, and a window may end "
                             f"at t = {end:.6g} s at the latest (its duration)")
    mask = (t >= t0) & (t <= t1)
    if mask.sum() < minimum:
        raise DiagnosisError(f"--window {t0:g}:{t1:g} holds {int(mask.sum())} steps, fewer than the "
                             f"{minimum} a diagnosis needs; {span}")
    return mask, False


def diagnose(run_dir: str | Path, window: tuple[float | None, float | None] = (None, None),
             signal: str = "v_breve", provenance_steps: int = 200,
             configurations: int = CONFIGURATIONS, with_loop: bool = True) -> Diagnosis:
    """Diagnose a run directory from its own resolved spec and logged states.

    Args:
        run_dir: a breve run directory (complete, diverged, interrupted or incomplete).
        window: (t0, t1) [s], either may be None for the run's start or end; default (both None)
            the later half of the scored window (from the midpoint of ``metrics.window_start``
            and the last logged time to the end; all of a run shorter than that): a ripple that
            grows into a limit cycle is judged on its developed part, not its onset.
        signal: ``"v_breve"`` (reduced velocity) or ``"omega_b"`` (bus rate).
        provenance_steps: number of evenly spaced steps whose s_min_G is rebuilt and compared.
        configurations: arm configurations sampled for the fastest mode's rate range.
        with_loop: read the true loop (:mod:`breve.diagnostics.true_loop`: the period map at
            states of the window, with its variants) and let it decide the verdict; multibody
            plant only (the reduced plant is the law's own model, which the theory reads exactly).

    Raises:
        DiagnosisError: unknown signal; a window reversed, outside the run or with fewer than
            :data:`~breve.diagnostics.signals.MIN_WINDOW_SAMPLES` steps (the message gives the
            run's time span); an unreadable run.
    """
    if signal not in SIGNALS:
        raise DiagnosisError(f"--signal must be one of {', '.join(SIGNALS)}, got {signal!r}")
    run_dir = Path(run_dir)
    reader = open_run(run_dir)
    spec = load_spec(reader.spec)
    robot = robot_from_spec(spec.robot)
    t = reader.signal("t")
    status = reader.status
    minimum = 3 if status == "diverged" else MIN_WINDOW_SAMPLES   # as _run_window takes it
    mask, default = _run_window(reader, spec, window, run_dir)
    idx = np.flatnonzero(mask)
    X = reader.signal(signal)[mask]
    data = direction_evidence(X)
    jumps = direction_evidence(np.diff(X, axis=0)) if len(X) > 3 else data
    directions = jump_directions(X, minimum)

    q, v = reader.signal("q"), reader.signal("v")
    k = int(idx[np.argmax(reader.signal("dt_mu_max")[mask])])
    th = theory_at(spec, robot, q[k], v[k], k, float(t[k]))
    dyn = circumcentroidal(robot, q[k], v[k])
    theory_dir = th.map_run.velocity_direction
    if signal == "omega_b":
        theory_dir = theory_dir[:3] / max(np.linalg.norm(theory_dir[:3]), 1e-300)
    alignments = [float(abs(theory_dir @ d.direction)) for d in directions]
    lead = next((d for d in directions if d.ripples), directions[0])
    gamma_dir = _gamma_direction(dyn, lead.direction, signal)

    law = damping_law(spec.controller)
    fastest = _modes.mode_shapes(th.M_breve, th.D_breve)[0]
    picks = np.unique(np.linspace(0, len(t) - 1, min(RUN_STATES, len(t))).astype(int))
    over_run = _modes.rate_range(spec, robot, [(q[i], v[i]) for i in picks], fastest.name)
    over_cfg = _modes.rate_range(spec, robot, _modes.sampled_configurations(robot, configurations), fastest.name)
    if over_cfg.configuration_independent:
        lever = (f"configuration-independent over {over_cfg.n} sampled configurations: its gain "
                 f"({fastest.gain_key}) is the lever, not retuning near singularities")
    else:
        lever = (f"varies {over_cfg.hi / over_cfg.lo:.2f}x over {over_cfg.n} sampled configurations: the "
                 "configuration matters (derating near singularities is a lever as well as the gain)")
    mode = {"fastest": fastest.as_dict(), "over_run": over_run.as_dict(),
            "over_configurations": over_cfg.as_dict(), "lever": lever}
    explicit = not law.implicit_damping
    remedies = (remedies_for(th, spec.controller.dt, fastest.gain_key, _gain_value(spec, fastest.gain_key))
                if th.past_limit else None)  # the law's own limit (none for the implicit laws)

    logged = reader.signal("s_min_G")
    check = np.unique(np.linspace(0, len(t) - 1, min(provenance_steps, len(t))).astype(int))
    diff = max(abs(circumcentroidal(robot, q[i], v[i]).s_min_G - float(logged[i])) for i in check)

    divergence = reader.manifest.get("error") if status == "diverged" else None
    plant = dict(reader.manifest.get("plant") or {"model": spec.plant.model})
    verdict, reason = classify(directions, data.dominant_lag1, th, explicit=explicit, law=spec.controller.damping,
                               plant=plant.get("model", spec.plant.model), status=status, divergence=divergence,
                               mode_name=fastest.name, remedies=remedies)
    loop, loop_note = None, None
    pulses = pulse_evidence(reader, spec, idx)
    if with_loop and plant.get("model", spec.plant.model) != "reduced":
        # the true loop decides (its period map); the law's model stays as evidence beside it
        from breve.diagnostics.period_map import untaken
        from breve.diagnostics.true_loop import loop_evidence

        loop, loop_note = untaken(loop_evidence, reader.spec, reader, idx, X, status == "diverged")
        if loop is not None:
            verdict, reason = classify_loop(loop, directions, data.dominant_lag1, explicit=explicit,
                                            status=status, divergence=divergence,
                                            old=(verdict, reason), noisy=bool(spec.uncertainty.enabled),
                                            pulses=pulses)
        else:
            reason += f" (The loop's period map could not be taken: {loop_note}.)"
    if status == "incomplete":
        reason += (f" The run is incomplete (its writer was killed, or it is still running): {reader.n_steps} "
                   "published steps were diagnosed.")
    elif status == "interrupted":
        stop = reader.interrupt or {}
        at = f" at t = {stop['t']:.1f} s" if isinstance(stop.get("t"), (int, float)) else ""
        reason += (f" The run was interrupted by {stop.get('signal', 'a signal')}{at} (step {stop.get('step', '?')}): "
                   f"{reader.n_steps} published steps were diagnosed.")
    elif status == "failed":
        failure = (reader.error or {}).get("message")
        reason += f" The run failed{f' ({failure})' if failure else ''}: {reader.n_steps} published steps were diagnosed."
    if reader.corrupt_segments:   # the reader returned the intact prefix only
        reason += f" Corrupt segments: {reader.coverage_note}; the steps read were diagnosed."
    if default and mask.all() and t[-1] < spec.metrics.window_start:
        reason += " (The run ends before the scored window: the whole log was diagnosed.)"
    return Diagnosis(
        run_dir=run_dir, status=status, signal=signal, integrator=law.name, damping=spec.controller.damping,
        dt=spec.controller.dt, plant=plant, window=(float(t[idx[0]]), float(t[idx[-1]]), int(mask.sum())),
        default_window=default, data=data, jumps=jumps, directions=directions, alignments=alignments,
        gamma_direction=gamma_dir, theory=th, mode=mode, remedies=remedies,
        mode_alignment=alignments[lead.index], jump=jump_stats(X),
        provenance={"n_checked": int(len(check)), "max_abs_diff_s_min_G": float(diff)},
        divergence=divergence, verdict=verdict, reason=reason, loop=loop, pulses=pulses,
    )
