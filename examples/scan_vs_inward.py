"""Scenario: coverage against time for the inward and the scan camera aim on the reference satellite.

Four missions on the multibody plant, each to its end: the inward aim (``specs/inspection.yaml``)
and the scan aim (``specs/inspection_scan.yaml``, :mod:`breve.guidance.scan`), each on the
reference 5-turn helix and on the 3-turn helix the scan spec flies. It prints, per run, the time
coverage first reaches 0.99 (the coverage gate) and its fraction of the inward aim's on the
reference helix, the final coverage, the per-joint excursion, the keep-out minimum, the camera
and bus gates and s_min_J; then the cost of one re-plan (median wall time of the planner on the
reference geometry); and writes ``coverage_vs_time.png``.

Run it in the project's environment::

    .venv/bin/python examples/scan_vs_inward.py          # ~1.5 min: four missions

The runs and the figure go to ``runs/scan_vs_inward/<UTC time>/`` (under the spec's
``logging.out_dir``, which git ignores) unless ``--out DIR`` says where.
"""

from __future__ import annotations

import argparse
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

import breve
from breve.runlog import open_run
from breve.spec import load_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"
GATE = 0.99

#: (label, spec, overrides): the reference comparison first (its t99 is the denominator).
CASES = (
    ("inward, 5 turns", "inspection.yaml", []),
    ("scan, 5 turns", "inspection_scan.yaml", ["guidance.orbit.revolutions=5"]),
    ("inward, 3 turns", "inspection.yaml", ["guidance.orbit.revolutions=3"]),
    ("scan, 3 turns", "inspection_scan.yaml", []),
)


def first_time(t: np.ndarray, coverage: np.ndarray, level: float) -> float | None:
    """First logged time [s] at which ``coverage`` reaches ``level``, or None."""
    hit = np.flatnonzero(coverage >= level)
    return float(t[hit[0]]) if len(hit) else None


def summarize(label: str, result) -> dict:
    """The numbers the report quotes for one run."""
    reader = open_run(result.run_dir)
    t, cov, q = reader.signal("t"), reader.signal("coverage"), reader.signal("q")[:, 7:]
    card = result.scorecard
    return {
        "label": label, "t": t, "coverage": cov, "t99": first_time(t, cov, GATE), "final": float(cov[-1]),
        "t_end": float(t[-1]), "excursion_deg": np.degrees(q.max(axis=0) - q.min(axis=0)),
        "keep_out_min": card.row("keep_out_min").value,
        "pe_err_max": card.row("camera_position_error_max").value,
        "bus_err_max": card.row("bus_pointing_error_max").value,
        "s_min_J_min": float(reader.signal("s_min_J").min()),
        "passed": card.passed,
    }


def replan_cost(n: int = 50) -> tuple[float, int]:
    """(median wall time of one re-plan [ms], rays per re-plan) on the scan spec's geometry,
    the coverage half seen (the planner's work does not depend on what is seen)."""
    from breve.guidance import MissionGuidance
    from breve.inspection import CoverageMap, load_target
    from breve.inspection.camera import camera_from_spec

    spec = load_spec(SPECS / "inspection_scan.yaml")
    target = load_target(spec.target)
    g = MissionGuidance(target, spec.guidance)
    camera = camera_from_spec(spec)
    cover = CoverageMap(target)
    cover.mark_triangles(np.arange(0, len(target.triangle_areas), 2))
    g.attach_coverage(cover, camera, target)
    ref = g.reference_at(0.0, 0.3 * g.length, 0.1, 0.0)
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        g.scan.plan(ref.p_cd_W, ref.R_W_bd, g.r_cam, cover.counts)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times)), len(g.scan.candidates) * g.scan.camera.n_rays


def figure(rows: list[dict], path: Path) -> None:
    """Coverage against time, one line per run, the gate and each run's t99 marked."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8.0, 4.8))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    colours = ("#1f77b4", "#d62728", "#7fb2e0", "#f4a09c")
    for row, colour in zip(rows, colours):
        ax.plot(row["t"], row["coverage"], color=colour, lw=1.6,
                label=f"{row['label']}: " + (f"0.99 at {row['t99']:.0f} s" if row["t99"] else "never 0.99")
                + f", final {row['final']:.3f}")
        if row["t99"]:
            ax.axvline(row["t99"], color=colour, lw=0.8, ls=":")
    ax.axhline(GATE, color="k", lw=0.8, ls="--")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("coverage (area fraction seen)")
    ax.set_ylim(0.0, 1.01)
    ax.set_title("Reference satellite: inward vs scan camera aim")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def run(out_dir: Path) -> list[dict]:
    """Fly the four cases into ``out_dir``; their :func:`summarize` rows, in ``CASES`` order."""
    rows = []
    for label, spec, overrides in CASES:
        name = label.replace(", ", "_").replace(" ", "")
        rows.append(summarize(label, breve.run(SPECS / spec, out=out_dir / name, overrides=overrides)))
    return rows


def default_out_dir() -> Path:
    """``<logging.out_dir>/scan_vs_inward/<UTC time>``: ``runs/scan_vs_inward/...``."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
    return Path(load_spec(SPECS / "inspection.yaml").logging.out_dir) / "scan_vs_inward" / stamp


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="where to write (default: runs/scan_vs_inward/<UTC time>)")
    args = parser.parse_args()
    out = args.out or default_out_dir()
    rows = run(out)
    base = rows[0]["t99"]
    for r in rows:
        frac = f"{r['t99'] / base:.3f}" if r["t99"] and base else "-"
        t99 = "never" if r["t99"] is None else f"{r['t99']:.1f}"
        print(f"{r['label']:<16} t99 {t99:>6} s  fraction {frac:>5}  "
              f"final {r['final']:.4f} (end {r['t_end']:.0f} s)  gates {'PASS' if r['passed'] else 'FAIL'}")
        print(f"{'':<16} joint excursion [deg] {np.array2string(r['excursion_deg'], precision=1)}  "
              f"keep-out min {r['keep_out_min']:.3f} m  camera pos err max {r['pe_err_max']:.2e} m  "
              f"bus pointing err max {r['bus_err_max']:.3g} deg  s_min_J min {r['s_min_J_min']:.3f}")
    ms, rays = replan_cost()
    print(f"re-plan: {rays} rays (median {ms:.2f} ms wall on this machine)")
    figure(rows, out / "coverage_vs_time.png")
    print(f"figure: {out / 'coverage_vs_time.png'}")


if __name__ == "__main__":
    main()
