"""The causal test: rerun a run's own spec in the experiments that separate a ripple's causes.

A ripple seen in a run has three candidate causes: the control law's rate (an explicit damping
sampled past ``dt* = 2 / mu_max``), the law's discretisation of its damping, and the plant's
integration. Each experiment reruns the run's own spec with one thing changed and is diagnosed
over the same window:

(a) ``rate``: the control period below dt* (:func:`causal_step`), the plant unchanged: on the
    multibody plant ``plant.dt`` is pinned to the original plant step and the new period is a
    whole multiple of it (if even one plant step is past dt*, the plant step becomes the new
    period, and the row says so). For an implicit law (or an infinite dt*) on the multibody plant
    the period is the first whose loop map is stable, or half the period; skipped on the reduced
    plant.
(b) ``implicit``: ``controller.damping: implicit`` at the same rate (skipped if the law already
    damps implicitly).
(c) ``plant_step``: the plant step halved, the controller unchanged (multibody plant only; on the
    reduced plant the plant step is the control step, and (d) is the experiment).
(d) ``multibody``: a reduced-plant run on the multibody plant (the true robot).
(e) ``delay``: ``controller.delay: 0`` (only for a run with a one-period delay).
(f) ``modulation``: ``bus.allocation.modulation: none`` (only for a run on bus hardware with the
    remainder modulation): the thrusters fire the on-times the allocation asks, below their
    minimum too, so the pulse train no longer quantises the law's force.

Beside each rerun's log the table gives the loop's own answer: the spectral radius of the
unsaturated period map (:mod:`breve.diagnostics.true_loop`) at the original's worst state of the
window with the experiment's change (multibody plant only), so that the map's prediction and the
rerun's log can be read side by side.

The evidence is compared along one fixed direction: the original's first rippling jump direction
(or its dominant one). Every rerun's per-step jumps over the window are projected on that same
vector, so their lag-1 (-1: alternating) and RMS are comparable across runs. A smooth signal
reads lag-1 near +1 and differenced white noise -0.5, so a ripple is *gone* when the projected
lag-1 rises above -0.5 or the jump RMS falls more than 100x (a decaying ring of a stable law
still alternates, at 1e-3 of the ripple's size), and *kept* when the lag-1 stays below -0.8 at
more than a tenth of the original's jump. The per-step jump is partly dt-scaled (a point of the
seed diagnosis, docs/seed_diagnosis.md), so at a faster rate the lag-1 and the rerun's own verdict
carry the weight.

Reruns go to ``<out>/<experiment>/`` (default ``out``: ``<run_dir>-causal``) and stop just after
the window; a finished rerun of the same resolved spec (same ``spec_sha256``) is reused, a stale
or interrupted one is replaced. The reruns' own StabilityWarnings are silenced (the table and
their diagnoses carry dt mu_max).
"""

from __future__ import annotations

import math
import shutil
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from breve.diagnostics.diagnose import PERIOD2_LAG1, Diagnosis, DiagnosisError, _radius, causal_step, diagnose
from breve.diagnostics.signals import RIPPLE_LAG1, lag1
from breve.runlog import RunLogError, open_run

#: The experiments, in order, with their table labels.
EXPERIMENTS = (("rate", "(a) rate"), ("implicit", "(b) implicit"), ("plant_step", "(c) plant step"),
               ("multibody", "(d) multibody"), ("delay", "(e) no delay"), ("modulation", "(f) no modulation"))
#: A ripple is gone when the projected jump RMS falls below this fraction of the original's ...
GONE_RATIO = 0.01
#: ... and kept when it stays above this fraction with the lag-1 below RIPPLE_LAG1.
KEPT_RATIO = 0.1

Progress = Callable[[float, int, str], None]


def _g(x: float) -> str:
    """A step for an override: short, and without float noise (3 * 0.015 -> '0.045')."""
    return f"{x:.10g}"


@dataclass(frozen=True)
class Experiment:
    """One rerun of the causal test (or a row saying why it was not run).

    Attributes:
        name: ``rate``, ``implicit``, ``plant_step`` or ``multibody`` (also the rerun's folder).
        overrides: the ``key=value`` overrides over the run's spec (without the stop time).
        description: what changed, for the table.
        diagnosis: the rerun's diagnosis over the original's window; None when not run, or when
            it diverged too early to be diagnosed (``status`` says which).
        note: why it was skipped, or what else the reader should know (e.g. the plant step changed too).
        lag1: lag-1 of the rerun's jumps projected on the original's ripple direction.
        jump_rms: RMS of that projection (signal units per step).
        run_dir: the rerun's directory; reused: it was found finished and not run again.
        status: the rerun's state (``complete``, ``diverged``), None when not run.
        map_radius: the spectral radius of the loop as flown under the experiment's change, at
            the original's worst state of the window (:mod:`breve.diagnostics.true_loop`: the
            unsaturated period map at its operating point); None on the reduced plant or where it
            could not be taken.
    """

    name: str
    overrides: list[str]
    description: str
    diagnosis: Diagnosis | None
    note: str = ""
    lag1: float = math.nan
    jump_rms: float = math.nan
    run_dir: Path | None = None
    reused: bool = False
    status: str | None = None
    map_radius: float | None = None

    @property
    def label(self) -> str:
        return dict(EXPERIMENTS).get(self.name, self.name)

    @property
    def skipped(self) -> bool:
        """Not run (a row saying why)."""
        return self.status is None


@dataclass(frozen=True)
class CausalResult:
    """The original diagnosis, the direction compared along, and the experiments.

    Attributes:
        original: the run's own diagnosis.
        direction: (d,) the unit vector every run's jumps are projected on.
        direction_index: its index among the original's jump directions; rippling: whether it ripples.
        lag1, jump_rms: the original's projected lag-1 and jump RMS (its own direction's numbers).
        experiments: (a) to (e), skipped ones included (``diagnosis`` None).
    """

    original: Diagnosis
    direction: np.ndarray
    direction_index: int
    rippling: bool
    lag1: float
    jump_rms: float
    experiments: list[Experiment] = field(default_factory=list)

    def experiment(self, name: str) -> Experiment:
        for e in self.experiments:
            if e.name == name:
                return e
        raise KeyError(name)

    def ratio(self, e: Experiment) -> float:
        """The rerun's projected jump RMS over the original's."""
        return e.jump_rms / self.jump_rms if self.jump_rms > 0 else math.nan

    @property
    def subject(self) -> str | None:
        """What the experiments try to remove: ``"divergence"`` (the run diverged), ``"ripple"``
        (a jump direction ripples), or None (nothing)."""
        if self.original.status == "diverged":
            return "divergence"
        if self.rippling:
            return "ripple"
        # the loop as flown grows a mode that is not a persistent period-2 (a delayed loop's
        # oscillation of a few samples, a cycle the limits hold): compared by its jump RMS
        return "instability" if self.original.verdict == "sampled-data instability" else None

    def outcome(self, e: Experiment) -> str:
        """``gone``, ``kept``, ``changed`` (neither), ``diverged`` (a rippling run's rerun diverged),
        ``skipped``, or ``n/a`` (the original has nothing to remove) for one experiment."""
        if e.skipped:
            return "skipped"
        diverged = e.status == "diverged" or e.diagnosis is None
        if self.subject == "divergence":
            if diverged:
                return "kept"
            return "changed" if e.diagnosis.ripples else "gone"
        if diverged:
            return "diverged"
        if self.subject is None:
            return "n/a"
        r = self.ratio(e)
        if self.subject == "instability":
            if r < GONE_RATIO and e.diagnosis.verdict != "sampled-data instability":
                return "gone"
            return "kept" if r > KEPT_RATIO else "changed"
        if (e.lag1 > PERIOD2_LAG1 or r < GONE_RATIO) and not e.diagnosis.ripples:
            return "gone"
        if e.lag1 < RIPPLE_LAG1 and r > KEPT_RATIO:
            return "kept"
        return "changed"

    def shows(self, e: Experiment) -> str:
        """What the experiment shows, in words."""
        out = self.outcome(e)
        if out == "skipped":
            return e.note
        if out == "diverged":
            record = (e.diagnosis.divergence if e.diagnosis is not None else None) or {}
            return "the rerun diverged: " + record.get("message", e.note or "see its diagnosis")
        if out == "n/a":
            return f"the original does not ripple; the rerun reads {e.diagnosis.verdict}"
        noun, verb = {"divergence": ("divergence", "diverges"), "instability": ("growing oscillation", "grows")}.get(
            self.subject, ("ripple", "ripples"))
        ring = ""
        if out == "gone" and self.subject == "ripple" and e.lag1 < RIPPLE_LAG1:
            ring = f" (what still alternates is {self.ratio(e):.1g}x the ripple's jump)"
        text = {
            ("rate", "gone"): f"{noun} gone at the shorter period: the loop's rate is the cause",
            ("rate", "kept"): f"{noun} survives a stable rate: not the law's rate",
            ("implicit", "gone"): f"{noun} gone: the sampled (explicit) damping is the cause",
            ("implicit", "kept"): f"{noun} survives implicit damping: not the damping's discretisation",
            ("plant_step", "gone"): f"{noun} gone at half the plant step: a plant integration artefact",
            ("plant_step", "kept"): f"{verb} at half the plant step too: not the plant's integration",
            ("multibody", "kept"): (f"{verb} on the multibody plant too: real for the law at this rate, "
                                    "not the seed's simulation"),
            ("multibody", "gone"): ("gone on the multibody plant: an artefact of the reduced plant (the "
                                    "seed's simulation), not of the law"),
            ("delay", "gone"): f"{noun} gone without the delay: the computation delay is the cause",
            ("delay", "kept"): f"{verb} without the delay too: not the delay",
            ("modulation", "gone"): (f"{noun} gone without the pulse modulation: the thrusters' minimum impulse "
                                     "bit is the cause"),
            ("modulation", "kept"): f"{verb} without the pulse modulation too: not the pulse train",
        }.get((e.name, out))
        if text is not None:
            return text + ring
        if self.subject == "divergence":
            return f"no longer diverges, but ripples (verdict {e.diagnosis.verdict})"
        return f"ripple changed, neither gone nor kept (lag-1 {e.lag1:+.2f}, jump {self.ratio(e):.2g}x the original's)"

    @property
    def conclusion(self) -> str:
        """One line derived from the experiments' outcomes."""
        if self.subject is None:
            return (f"no ripple in the original window (verdict: {self.original.verdict}): the experiments "
                    "have nothing to separate")
        noun = self.subject
        phrase = {"rate": "a faster rate", "implicit": "implicit damping", "plant_step": "halving the plant step",
                  "multibody": "the multibody plant (the true robot)", "delay": "removing the delay",
                  "modulation": "firing without the pulse modulation"}
        out = {e.name: self.outcome(e) for e in self.experiments}
        gone = [n for n, o in out.items() if o == "gone"]
        kept = [n for n, o in out.items() if o == "kept"]
        if out.get("plant_step") == "gone":
            head = "plant integration artefact"
        elif out.get("modulation") == "gone":
            head = "pulse modulation (the thrusters' minimum impulse bit), not the law nor the plant"
        elif out.get("delay") == "gone" and out.get("plant_step") != "gone":
            head = "sampled-data instability of the delayed loop" + (", diverging" if noun == "divergence" else "")
        elif out.get("multibody") == "gone":
            head = "an artefact of the reduced plant (the seed's simulation), not of the law"
        elif any(n in gone for n in ("rate", "implicit")) and "diverged" not in out.values():
            head = "sampled-data instability of the law at its rate" + (", diverging" if noun == "divergence" else "")
        elif not gone:
            head = f"no experiment removes the {noun}: neither the law's rate, its damping nor the plant step"
        else:
            head = "mixed evidence"
        parts = []
        if gone:
            parts.append("removed " + " and ".join(("on " if n == "multibody" else "by ") + phrase[n] for n in gone))
        if kept:
            parts.append("unchanged " + " and ".join(("on " if n == "multibody" else "by ") + phrase[n] for n in kept))
        others = [f"{dict(EXPERIMENTS)[n]} {o}" for n, o in out.items() if o in ("changed", "diverged")]
        if others:
            parts.append(", ".join(others))
        return head + (": " + ", ".join(parts) if parts else "")

    def rows(self) -> list[tuple[str, str, str, str, str, str, str]]:
        """(experiment, what changed, map radius, lag-1, jump amplitude, verdict, what it shows) per
        row, the original first."""
        o = self.original
        plant = o.plant.get("model", "?")
        radius = "" if o.loop is None else _radius_text(o.loop.worst.radius)
        rows = [("original", f"as flown: {o.damping} damping, dt {o.dt:g} s, {plant} plant"
                 + (f" (step {o.plant['dt']:g} s)" if plant == "multibody" and o.plant.get("dt") else ""),
                 radius, f"{self.lag1:+.3f}", f"{self.jump_rms:.3g}", o.verdict,
                 f"diverged at t = {o.window[1]:.3g} s" if self.subject == "divergence" else
                 "the loop's growing mode (compared by its jump RMS)" if self.subject == "instability" else
                 f"jump direction {self.direction_index}" + (" ripples" if self.rippling else " (no ripple)"))]
        for e in self.experiments:
            what = e.description + (f"; {e.note}" if e.note and not e.skipped else "")
            r = "" if e.map_radius is None else _radius_text(e.map_radius)
            if e.skipped:
                rows.append((e.label, what, r, "", "", "not run", e.note))
                continue
            if e.diagnosis is None:
                rows.append((e.label, what, r, "", "", "diverged", self.shows(e)))
                continue
            rows.append((e.label, what, r, f"{e.lag1:+.3f}", f"{e.jump_rms:.3g} ({self.ratio(e):.2g}x)",
                         e.diagnosis.verdict, self.shows(e)))
        return rows

    def to_json(self) -> dict:
        o = self.original
        return {
            "signal": o.signal,
            "window": {"t0": o.window[0], "t1": o.window[1]},
            "direction": {"index": self.direction_index, "vector": self.direction.tolist(),
                          "rippling": self.rippling},
            "original": {"run_dir": str(o.run_dir), "lag1": self.lag1, "jump_rms": self.jump_rms,
                         "verdict": o.verdict, "map_radius": None if o.loop is None else o.loop.worst.radius},
            "experiments": [{
                "name": e.name, "label": e.label, "overrides": e.overrides, "description": e.description,
                "note": e.note, "run": not e.skipped, "reused": e.reused,
                "run_dir": None if e.run_dir is None else str(e.run_dir),
                "status": e.status,
                "lag1": _num(e.lag1), "jump_rms": _num(e.jump_rms),
                "jump_ratio": None if e.skipped else _num(self.ratio(e)),
                "outcome": self.outcome(e), "shows": self.shows(e), "map_radius": e.map_radius,
                "verdict": None if e.diagnosis is None else e.diagnosis.verdict,
                "diagnosis": None if e.diagnosis is None else e.diagnosis.to_json(),
            } for e in self.experiments],
            "conclusion": self.conclusion,
        }


def _radius_text(r: float) -> str:
    return _radius(r) + (" UNSTABLE" if r > 1.0 + 1e-7 else "")


def _num(x: float) -> float | None:
    """A float for JSON: None for NaN (not run, or not diagnosable)."""
    return None if x != x else float(x)


def _projected(run_dir: Path, signal: str, t0: float, t1: float, u: np.ndarray) -> tuple[float, float]:
    """(lag-1, RMS) of a run's per-step jumps over [t0, t1] projected on ``u`` (mean removed, as
    :func:`~breve.diagnostics.signals.jump_directions` does)."""
    reader = open_run(run_dir)
    t = reader.signal("t")
    eps = 1e-9 * max(1.0, abs(float(t[-1])))
    X = reader.signal(signal)[(t >= t0 - eps) & (t <= t1 + eps)]
    if len(X) < 3:
        return math.nan, math.nan
    J = np.diff(X, axis=0)
    p = (J - J.mean(axis=0)) @ u
    return lag1(p), float(np.sqrt(np.mean(p ** 2)))


def _rerun(spec_dict: dict, out: Path, overrides: list[str], progress: Callable[[float, float], None] | None
           ) -> tuple[Path, bool]:
    """Run (or reuse a finished run of the same resolved spec) into ``out``; (run_dir, reused)."""
    import breve
    from breve.spec import load_spec, spec_hash

    want = spec_hash(load_spec(spec_dict, overrides))
    if out.exists():
        try:
            reader = open_run(out)
        except RunLogError:
            reader = None
        if reader is not None:
            if reader.status in ("complete", "diverged") and reader.manifest.get("spec_sha256") == want:
                return out, True
            shutil.rmtree(out)  # our own rerun, interrupted or of another spec: redo it
        elif any(out.iterdir()):
            raise DiagnosisError(f"{out} exists, is not empty and is not a breve run: cannot rerun into it "
                                 "(remove it or pick another output folder)")
    from breve.sim.loop import StabilityWarning
    from breve.sim.preflight import PreflightWarning

    with warnings.catch_warnings():
        # The reruns that keep the explicit law past dt* warn by design (in the loop and, before
        # it, in the preflight breve.run shares with breve check); their diagnoses say it.
        warnings.simplefilter("ignore", StabilityWarning)
        warnings.simplefilter("ignore", PreflightWarning)
        result = breve.run(spec_dict, out=out, overrides=overrides, progress=progress)
    result.raise_if_interrupted()   # SIGTERM ends the causal test, as SIGINT does (breve.run raised)
    return out, False


def _diagnose_rerun(run_dir: Path, t0: float, t1: float, signal: str) -> tuple[Diagnosis | None, str]:
    """The rerun's diagnosis over [t0, t1], clipped to its span if it ended early (diverged);
    None with the reason when too little of it is logged to diagnose."""
    try:
        return diagnose(run_dir, (t0, t1), signal), ""
    except DiagnosisError:
        t = open_run(run_dir).signal("t")
        if len(t) == 0:
            return None, "it logged no step"
        end = float(t[-1])
        where = "inside" if end > t0 else "before"
        try:
            window = (t0, end) if end > t0 else (None, None)
            return diagnose(run_dir, window, signal), f"it ends at t = {end:.3g} s, {where} the window"
        except DiagnosisError:
            return None, f"it ends at t = {end:.3g} s ({len(t)} steps), too short to diagnose"


def _plan(original: Diagnosis, spec_dict: dict) -> list[tuple[str, list[str], str, str]]:
    """(name, overrides, description, note) per experiment; overrides None: not run."""
    from breve.control.digital import damping_law
    from breve.sim.plants import default_plant_step, plant_step
    from breve.spec import load_spec

    spec = load_spec(spec_dict)
    law = damping_law(spec.controller)
    reduced = spec.plant.model == "reduced"
    dt = spec.controller.dt
    h0 = float(original.plant.get("dt") or plant_step(spec))
    dt_star = original.theory.critical_dt
    plan = []

    # (a) the rate
    loop = getattr(original, "loop", None)   # the true loop's evidence (multibody plant)
    if (law.implicit_damping or not math.isfinite(dt_star)) and loop is not None:
        # the law's own model has no limit; the loop as flown may: its first stable period, or half
        found = (loop.remedy or {}).get("controller_dt")
        new = found if found is not None else dt / 2
        h = new / math.ceil(new / h0 - 1e-9)
        why = "the first period whose loop map is stable" if found is not None else "half the period"
        plan.append(("rate", [f"controller.dt={_g(new)}", f"plant.dt={_g(h)}"],
                     f"controller.dt {dt:g} -> {new:.4g} s ({why}; plant step {h:.4g} s)", ""))
    elif law.implicit_damping:
        plan.append(("rate", None, "controller.dt below dt*", f"skipped: the law (controller.damping: "
                     f"{spec.controller.damping}) damps implicitly, stable at any rate"))
    elif not math.isfinite(dt_star):
        plan.append(("rate", None, "controller.dt below dt*", "skipped: dt* is infinite (no damping mode)"))
    else:
        target = causal_step(dt_star)
        mu = original.theory.mu_max
        if dt <= target:
            plan.append(("rate", None, "controller.dt below dt*",
                         f"skipped: the period {dt:g} s is already below dt* = {dt_star:.4g} s "
                         f"(dt mu_max = {original.theory.dt_mu_max:.2f})"))
        elif reduced:
            plan.append(("rate", [f"controller.dt={_g(target)}"],
                         f"controller.dt {dt:g} -> {target:g} s (dt* = {dt_star:.4g} s, dt mu_max "
                         f"{dt * mu:.2f} -> {target * mu:.2f})", ""))
        else:
            n = int(math.floor(target / h0 + 1e-9))
            note, plant_kept = "", True
            if n >= 1:
                new, h = n * h0, h0
            elif h0 < dt_star:
                new, h = h0, h0
                note = f"one plant step per period: the only whole multiple of {h0:g} s below dt*"
            else:
                new, h, plant_kept = target, target, False
                note = (f"the plant step changed too ({h0:g} -> {target:g} s): one plant step of the original "
                        f"is past dt* = {dt_star:.4g} s")
            plan.append(("rate", [f"controller.dt={_g(new)}", f"plant.dt={_g(h)}"],
                         f"controller.dt {dt:g} -> {new:g} s (dt* = {dt_star:.4g} s, dt mu_max "
                         f"{dt * mu:.2f} -> {new * mu:.2f})" + (f", plant step {h0:g} s kept" if plant_kept else ""),
                         note))

    # (b) the damping law
    if law.implicit_damping:
        plan.append(("implicit", None, "controller.damping: implicit",
                     f"skipped: the law (controller.damping: {spec.controller.damping}) already damps implicitly"))
    else:
        plan.append(("implicit", ["controller.damping=implicit", "controller.damping_options={}"],
                     f"controller.damping {spec.controller.damping} -> implicit, dt {dt:g} s", ""))

    # (c) the plant step
    if reduced:
        plan.append(("plant_step", None, "plant step halved",
                     "not run: on the reduced plant the plant step is the control step; (d) separates them"))
    else:
        plan.append(("plant_step", [f"plant.dt={_g(h0 / 2)}"],
                     f"plant.dt {h0:g} -> {h0 / 2:g} s, controller unchanged", ""))

    # (d) the true robot
    if reduced:
        plan.append(("multibody", ["plant.model=multibody"], f"plant.model reduced -> multibody (plant step "
                     f"{default_plant_step(dt):g} s), controller unchanged", ""))
    else:
        backend = original.plant.get("backend") or "pinocchio"
        plan.append(("multibody", None, "plant.model: multibody",
                     f"not run: the run is on the multibody plant already ({backend})"))

    # (e) the delay
    if spec.controller.delay:
        plan.append(("delay", ["controller.delay=0"], "controller.delay 1 -> 0, the rest unchanged", ""))

    # (f) the pulse modulation of the bus hardware
    if spec.bus.enabled and spec.bus.allocation.modulation != "none":
        plan.append(("modulation", ["bus.allocation.modulation=none"],
                     f"bus.allocation.modulation {spec.bus.allocation.modulation} -> none (on-times fired as the "
                     "allocation asks, below the minimum too)", ""))
    return plan


def _map_loop(original: Diagnosis, spec_dict: dict):
    """The original's true loop (:class:`breve.diagnostics.true_loop.TrueLoop`), or None where the
    doctor took no map (the reduced plant, or a map that could not be taken)."""
    if original.loop is None:
        return None
    from breve.diagnostics.period_map import untaken
    from breve.diagnostics.true_loop import TrueLoop

    loop, _ = untaken(TrueLoop, spec_dict, open_run(original.run_dir))
    return loop


def _map_radius(loop, original: Diagnosis, overrides: list[str]) -> float | None:
    """The unsaturated map's radius at the original's worst state under ``overrides`` (None when
    there is no loop, the experiment changes the plant's model, or the map cannot be taken)."""
    if loop is None or any(o.startswith("plant.model=") for o in overrides):
        return None
    from breve.diagnostics.true_loop import variant

    v = variant(loop, original.loop.worst.step, "experiment", list(overrides), "")
    return v.radius


def causal(run_dir: str | Path, window: tuple[float | None, float | None] = (None, None),
           signal: str = "v_breve", out: str | Path | None = None, progress: Progress | None = None
           ) -> CausalResult:
    """Diagnose ``run_dir``, rerun its spec in experiments (a)-(f), diagnose each over the same window.

    Args:
        run_dir: the run to explain.
        window, signal: as for :func:`~breve.diagnostics.diagnose.diagnose`.
        out: the reruns' parent folder (default ``<run_dir>-causal``).
        progress: called as ``progress(done, total, name)``: ``done`` (a float) reruns finished of
            ``total`` reruns, ``name`` the experiment under way (``"done"`` at the end).

    Returns:
        :class:`CausalResult`; see the module docstring for the experiments and how they are read.
    """
    run_dir = Path(run_dir)
    original = diagnose(run_dir, window, signal)
    spec = open_run(run_dir).spec
    t0, t1 = original.window[0], original.window[1]
    base = Path(out) if out is not None else run_dir.with_name(run_dir.name + "-causal")
    lead = next((d for d in original.directions if d.ripples), original.directions[0])
    u = lead.direction
    lag0, rms0 = _projected(run_dir, signal, t0, t1, u)

    plan = _plan(original, spec)
    total = sum(1 for _, ov, _, _ in plan if ov is not None)
    stop = [f"simulation.duration={_g(t1 + 2 * original.dt)}", "simulation.termination=duration"]
    experiments = []
    done = 0
    loop = _map_loop(original, spec)
    for name, overrides, description, note in plan:
        if overrides is None:
            experiments.append(Experiment(name, [], description, None, note))
            continue
        radius = _map_radius(loop, original, overrides)
        if progress is not None:
            progress(float(done), total, name)
        step = None if progress is None else (lambda f, _t, n=name, k=done: progress(k + min(f, 1.0), total, n))
        base.mkdir(parents=True, exist_ok=True)
        rdir, reused = _rerun(spec, base / name, [*overrides, *stop], step)
        d, clipped = _diagnose_rerun(rdir, t0, t1, signal)
        lag, rms = (math.nan, math.nan) if d is None else _projected(rdir, signal, d.window[0], d.window[1], u)
        if clipped:
            note = f"{note}; {clipped}" if note else clipped
        experiments.append(Experiment(name, list(overrides), description, d, note, lag, rms, rdir, reused,
                                      open_run(rdir).status, radius))
        done += 1
    if progress is not None:
        progress(float(total), total, "done")
    return CausalResult(original=original, direction=u, direction_index=lead.index, rippling=lead.ripples,
                        lag1=lag0, jump_rms=rms0, experiments=experiments)
