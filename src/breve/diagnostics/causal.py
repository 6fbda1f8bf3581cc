"""The causal test: rerun a run's own spec below dt* and with implicit damping, compare evidence.

A smooth signal reads lag-1 = +1 at any step, so the flip of the dominant direction's lag-1
from about -1 to about +1 is the dt-independent proof; the drop of the per-step jump is partly
dt-scaled and only corroborates (the seed note's point).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from breve.diagnostics.diagnose import Diagnosis, diagnose
from breve.runlog import RunLogError, open_run

#: Candidate causal steps [s], tried from the largest down.
NICE_STEPS = (0.025, 0.02, 0.015, 0.01, 0.0075, 0.005, 0.0025, 0.002, 0.001, 0.0005)


def causal_step(critical_dt: float, margin: float = 0.9) -> float:
    """The largest step of :data:`NICE_STEPS` below ``margin * dt*``."""
    for dt in NICE_STEPS:
        if dt < margin * critical_dt:
            return dt
    return margin * critical_dt


@dataclass(frozen=True)
class CausalResult:
    """The original diagnosis and its two reruns (same spec, same window)."""

    original: Diagnosis
    below: Diagnosis
    imex: Diagnosis
    dt_below: float

    @property
    def flipped(self) -> bool:
        """True when the original ripples and both reruns are smooth."""
        return self.original.data.dominant_lag1 < -0.5 and min(
            self.below.data.dominant_lag1, self.imex.data.dominant_lag1) > 0.5

    def to_json(self) -> dict:
        return {
            "dt_below": self.dt_below,
            "flipped": self.flipped,
            "columns": {name: _column(d) for name, d in
                        (("original", self.original), ("below_dt_star", self.below), ("imex_euler", self.imex))},
        }

    def rows(self) -> list[tuple[str, str, str, str]]:
        cols = [_column(d) for d in (self.original, self.below, self.imex)]
        fmt = {"dominant_lag1": "{:+.3f}", "dt_mu_max": "{:.3f}", "map_eigenvalue": "{}",
               "dominant_std": "{:.3g}", "jump_mean": "{:.3g}", "verdict": "{}"}
        return [(k, *(fmt[k].format(c[k]) for c in cols)) for k in fmt]


def _column(d: Diagnosis) -> dict:
    ev = d.theory.map_run.value
    return {
        "run_dir": str(d.run_dir), "integrator": d.integrator, "dt": d.dt,
        "dominant_lag1": d.data.dominant_lag1, "dt_mu_max": d.theory.dt_mu_max,
        "map_eigenvalue": f"{ev.real:+.3f}" if d.theory.map_run.is_real else f"{ev.real:+.3f}{ev.imag:+.3f}j",
        "dominant_std": float(d.data.std[0]), "jump_mean": d.jump.mean, "verdict": d.verdict,
    }


def _rerun(spec_dict: dict, out: Path, overrides: list[str]) -> Path:
    """Run (or reuse a finished) rerun into ``out``."""
    import breve

    try:
        if open_run(out).status in ("complete", "diverged"):
            return out
    except RunLogError:
        pass
    breve.run(spec_dict, out=out, overrides=overrides)
    return out


def causal(run_dir: str | Path, window: tuple[float | None, float | None] = (None, None),
           signal: str = "v_breve", out: str | Path | None = None) -> CausalResult:
    """Diagnose ``run_dir``, rerun it below dt* and with ``imex_euler``, diagnose both reruns.

    Reruns go to ``out`` (default ``<run_dir>-causal/``), are reused if already finished, and
    stop at the end of the diagnosed window.
    """
    run_dir = Path(run_dir)
    original = diagnose(run_dir, window, signal)
    spec = open_run(run_dir).spec
    t0, t1 = original.window[0], original.window[1]
    base = Path(out) if out is not None else run_dir.with_name(run_dir.name + "-causal")
    base.mkdir(parents=True, exist_ok=True)
    dt_below = causal_step(original.theory.critical_dt)
    stop = [f"simulation.duration={t1 + 2 * original.dt:.6g}", "simulation.termination=duration"]
    below_dir = _rerun(spec, base / "below_dt_star", [f"controller.dt={dt_below}", *stop])
    imex_dir = _rerun(spec, base / "imex_euler", ["controller.damping=implicit", "controller.damping_options={}", *stop])
    return CausalResult(
        original=original,
        below=diagnose(below_dir, (t0, t1), signal),
        imex=diagnose(imex_dir, (t0, t1), signal),
        dt_below=dt_below,
    )
