"""Per-case metrics and the campaign's results table.

``results.parquet`` (and ``results.csv``, the same table) holds one row per case, in case order:

=====================  ==========================================================================
column                 meaning
=====================  ==========================================================================
``case_id``            stable case id
``<dotted.key>``       value of each varied key (JSON text when a column mixes types or lists)
``seed``               ``simulation.seed`` of the case
``status``             ``complete``, ``diverged``, ``failed`` (bad input / error) or ``lost``
                       (its workers kept dying)
``attempts``           attempts started (1 unless a worker died under it)
``resumed``            the case was already published and not run again
``wall_time_s``        wall time of the mission loop [s] (``RunResult.wall_time``)
``n_steps``            steps logged
``<gate name>``        value of each scorecard row (``camera_position_error_p99``, ...), in its unit;
                       a gate named like another column gets ``_gate`` appended (the default
                       ``dt_mu_max_peak`` gate, scored over the window, is ``dt_mu_max_peak_gate``)
``gates_passed``       every gated scorecard row passed
``dt_mu_max_peak``     peak of the logged ``dt_mu_max`` over the whole run (explicit damping is
                       stable below 2)
``ripple_lag1``        :func:`ripple_verdict`'s lag-1 coefficient over the last 40 % of the run
``ripple_verdict``     ``period-2``, ``smooth`` or ``n/a``
``spec_sha256``        hash of the resolved case spec
``error``              why a failed case failed
=====================  ==========================================================================
"""

from __future__ import annotations

import io
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from breve.diagnostics.signals import MIN_WINDOW_SAMPLES, jump_directions
from breve.diagnostics.signals import direction_evidence
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
from rich import box
from rich.console import Console
from rich.table import Table

from breve.campaign._files import fsync_dir
from breve.runlog import open_run

__all__ = ["ripple_verdict", "case_metrics", "results_table", "write_results", "read_results",
           "summary_table", "render_summary", "short_header", "PERIOD2_BELOW"]

#: A dominant-direction lag-1 coefficient below this reads as a period-2 ripple (R6 of
#: docs/reliability.md).
PERIOD2_BELOW = -0.5
_TAIL = 0.4


def ripple_verdict(run_dir: Path | str, window: tuple[float, float] | None = None) -> dict:
    """Period-2 test of one run on its logged reduced velocity ``v_breve``.

    Over the window (default: the last 40 % of the logged steps; else ``(t_start, t_end)`` [s],
    end exclusive) it applies the diagnostics' data-side detector
    (:func:`breve.diagnostics.jump_directions`): a period-2 when any SVD direction of the
    per-step jumps alternates at the ripple's amplitude and persistence; ``lag1`` is the
    signal's dominant direction's, ``jump_lag1`` the largest jump direction's. It needs only the
    log (no spec or model), so it also reads synthetic runs; ``breve diagnose`` adds the theory.

    Returns:
        ``{"lag1": float | nan, "jump_lag1": float (when computed), "verdict": "period-2" |
        "smooth" | "n/a", "dt_mu_max_peak": float | None, "n_window": int,
        "t_window": [t_first, t_last] | None}``; ``n/a`` when the window holds fewer than 4
        steps (``MIN_WINDOW_SAMPLES``) or no variation.
    """
    reader = open_run(run_dir)
    names = set(reader.signals())
    peak = float(np.max(reader.signal("dt_mu_max"))) if "dt_mu_max" in names and reader.n_steps else None
    out = {"lag1": math.nan, "verdict": "n/a", "dt_mu_max_peak": peak, "n_window": 0, "t_window": None}
    if "v_breve" not in names or reader.n_steps == 0:
        return out
    v = np.asarray(reader.signal("v_breve"), dtype=float).reshape(reader.n_steps, -1)
    t = reader.signal("t") if "t" in names else np.arange(reader.n_steps, dtype=float)
    if window is None:
        mask = np.arange(len(v)) >= int(math.floor((1.0 - _TAIL) * len(v)))
    else:
        mask = (t >= window[0]) & (t < window[1])
    X = v[mask]
    out["n_window"] = int(len(X))
    if len(X):
        out["t_window"] = [float(t[mask][0]), float(t[mask][-1])]
    if len(X) < MIN_WINDOW_SAMPLES or not np.any(X - X.mean(axis=0)):
        return out
    # The diagnostics' own detector (every jump direction), so campaign tables and
    # `breve diagnose` never disagree on the data.
    directions = jump_directions(X)
    out["lag1"], out["jump_lag1"] = direction_evidence(X).dominant_lag1, directions[0].lag1
    out["verdict"] = "period-2" if any(d.ripples for d in directions) else "smooth"
    return out


def case_metrics(run_dir: Path | str) -> dict:
    """The table's per-run fields read back from a run directory (status, steps, scorecard, ripple)."""
    reader = open_run(run_dir)
    summary = reader.summary or {}
    card = summary.get("scorecard") or {}
    ripple = ripple_verdict(run_dir)
    return {
        "status": reader.status,
        "n_steps": reader.n_steps,
        "t_end": summary.get("t_end"),
        "wall_time_s": summary.get("wall_time_s"),
        "scorecard": {row["name"]: row["value"] for row in card.get("rows", [])},
        "gates_passed": card.get("passed"),
        "dt_mu_max_peak": ripple["dt_mu_max_peak"],
        "ripple": ripple,
    }


# --------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------


def _column(values: list[Any]) -> pa.Array:
    """One column; mixed kinds or nested values become JSON text, an all-null column float64."""
    present = [v for v in values if v is not None]
    kinds = {type(v) for v in present}
    if not present:
        return pa.array(values, type=pa.float64())
    if kinds <= {bool}:
        return pa.array(values, type=pa.bool_())
    if kinds <= {int}:
        return pa.array(values, type=pa.int64())
    if kinds <= {int, float}:
        return pa.array([None if v is None else float(v) for v in values], type=pa.float64())
    if kinds <= {str}:
        return pa.array(values, type=pa.string())
    return pa.array([None if v is None else json.dumps(v) for v in values], type=pa.string())


def results_table(records: Sequence[Mapping], axis_keys: Sequence[str]) -> pa.Table:
    """The results table (columns documented in :mod:`breve.campaign.results`) of case records."""
    gates: list[str] = []
    for rec in records:
        for name in (rec.get("scorecard") or {}):
            if name not in gates:
                gates.append(name)
    cols: dict[str, list] = {"case_id": [r["case_id"] for r in records]}
    for key in axis_keys:
        cols[key] = [r["values"].get(key) for r in records]
    cols["seed"] = [r.get("seed") for r in records]
    for name in ("status", "attempts", "resumed", "wall_time_s", "n_steps"):
        cols[name] = [r.get(name) for r in records]
    derived = ("gates_passed", "dt_mu_max_peak", "ripple_lag1", "ripple_verdict", "spec_sha256", "error")
    for gate in gates:   # a gate named like a derived column keeps its value as <name>_gate
        cols[f"{gate}_gate" if gate in derived or gate in cols else gate] = [
            (r.get("scorecard") or {}).get(gate) for r in records]
    cols["gates_passed"] = [r.get("gates_passed") for r in records]
    cols["dt_mu_max_peak"] = [r.get("dt_mu_max_peak") for r in records]
    cols["ripple_lag1"] = [_finite((r.get("ripple") or {}).get("lag1")) for r in records]
    cols["ripple_verdict"] = [(r.get("ripple") or {}).get("verdict") for r in records]
    cols["spec_sha256"] = [r.get("spec_sha256") for r in records]
    cols["error"] = [(r.get("error") or {}).get("message") for r in records]
    for name in list(cols):
        if name in ("seed",) and any(v is not None and v >= 2**63 for v in cols[name]):
            cols[name] = [None if v is None else str(v) for v in cols[name]]
    return pa.table({name: _column(values) for name, values in cols.items()})


def _finite(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def write_results(table: pa.Table, out_dir: Path) -> tuple[Path, Path]:
    """Write ``results.parquet`` and ``results.csv`` into ``out_dir`` (each temp + rename)."""
    out_dir = Path(out_dir)
    parquet, csv = out_dir / "results.parquet", out_dir / "results.csv"
    for path, write in ((parquet, lambda p: pq.write_table(table, p)),
                        (csv, lambda p: pacsv.write_csv(table, p))):
        tmp = path.with_name(f".{path.name}.tmp")
        write(tmp)
        tmp.replace(path)
    fsync_dir(out_dir)
    return parquet, csv


def read_results(campaign_dir: Path | str) -> list[dict]:
    """Rows of ``results.parquet`` as dicts, in case order."""
    return pq.read_table(Path(campaign_dir) / "results.parquet").to_pylist()


# --------------------------------------------------------------------------------------------
# The printed summary
# --------------------------------------------------------------------------------------------

_STATUS_STYLE = {"complete": "green", "diverged": "yellow", "failed": "red", "lost": "red"}

#: Words of gate names shortened in the printed table's headers ("error" is dropped).
_ABBREV = {"camera": "cam", "position": "pos", "pointing": "point", "coverage": "cov", "fraction": "frac",
           "singular": "sing", "orientation": "orient", "velocity": "vel", "maximum": "max",
           "minimum": "min", "error": "", "err": ""}
#: Last words of gate names that go on the header's second line (the reduction).
_REDUCTIONS = frozenset({"p99", "p95", "p90", "p50", "max", "min", "mean", "rms", "final", "frac", "peak"})
#: Columns of the results table the printed summary does not show (or shows folded into another).
_NOT_PRINTED = frozenset({"case_id", "seed", "status", "attempts", "resumed", "wall_time_s", "n_steps",
                          "gates_passed", "dt_mu_max_peak", "ripple_lag1", "ripple_verdict", "spec_sha256",
                          "error", "dt_mu_max_peak_gate"})


def _fmt(value: Any, digits: int = 3) -> str:
    """A short cell: ``digits`` significant digits (no exponent from 1e-4 up to 1e5)."""
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        if value == 0:
            return "0"
        if abs(value) >= 10 ** digits:
            return f"{value:.0f}" if abs(value) < 1e5 else f"{value:.{digits - 1}e}"
        return f"{value:.{digits}g}"
    return str(value)


def short_header(name: str) -> str:
    """A compact two-line header for a gate column (``camera_position_error_p99`` ->
    ``cam pos`` over ``p99``)."""
    words = [w for w in (_ABBREV.get(w, w) for w in name.split("_")) if w]
    if not words:
        return name
    if len(words) > 1 and words[-1] in _REDUCTIONS:
        return f"{' '.join(words[:-1])}\n{words[-1]}"
    return " ".join(words)


def _header_width(header: str) -> int:
    return max(len(line) for line in header.splitlines())


def summary_table(rows: Iterable[Mapping], axis_keys: Sequence[str], title: str = "campaign",
                  digits: int = 3, width: int | None = None) -> Table:
    """A compact rich table of results rows (as from :func:`read_results`), for a terminal.

    One row per case: its id (never wrapped; it holds the axis values, so they get no columns of
    their own), status, mission wall time, ripple verdict and lag-1, the run's peak ``dt mu_max``
    and the scorecard rows under short headers, with ``digits`` significant digits. With
    ``width``, scorecard columns are kept, in scorecard order, while the table fits that many
    columns; the caption names those left out. The full table, every column at full precision,
    is ``results.csv`` / ``results.parquet``.
    """
    rows = list(rows)
    skip = {*_NOT_PRINTED, *axis_keys}
    gates = [k for k in (rows[0] if rows else {}) if k not in skip]
    headers = [short_header(g) for g in gates]
    headers = [h if headers.count(h) == 1 else g.replace("_", " ") for g, h in zip(gates, headers)]
    columns = [[_fmt(row.get(g), digits) for row in rows] for g in gates]

    fixed = [("case", [r["case_id"] for r in rows]),
             ("status", [_status_text(r) for r in rows]),
             ("wall\n[s]", [_fmt(r.get("wall_time_s"), 2) for r in rows]),
             ("ripple", [_fmt(r.get("ripple_verdict")) for r in rows]),
             ("lag-1", [_lag(r.get("ripple_lag1")) for r in rows]),
             ("dt*mu\npeak", [_fmt(r.get("dt_mu_max_peak"), digits) for r in rows])]
    # Columns are one space apart (the box's blank vertical line); a gate column is as narrow as
    # its values, its header wrapping at spaces.
    used = sum(max([_header_width(h), *map(len, cells)]) for h, cells in fixed) + len(fixed) - 1
    shown, left_out = [], []
    for i, (gate, header) in enumerate(zip(gates, headers)):
        cap = max([max(len(w) for w in header.split()), *map(len, columns[i])])
        need = min(cap, max([_header_width(header), *map(len, columns[i])])) + 1
        if width is not None and (left_out or used + need > width):
            left_out.append(gate)
            continue
        used += need
        shown.append((i, header, cap))

    table = Table(title=title, box=box.SIMPLE_HEAD, padding=0, show_edge=False, caption_justify="left")
    table.add_column("case", no_wrap=True, min_width=max([len(r["case_id"]) for r in rows] or [4]))
    table.add_column("status", no_wrap=True)
    table.add_column("wall\n[s]", justify="right")
    table.add_column("ripple", no_wrap=True)
    table.add_column("lag-1", justify="right", no_wrap=True)
    table.add_column("dt*mu\npeak", justify="right")
    for _, header, cap in shown:
        table.add_column(header, justify="right", max_width=cap)
    for j, row in enumerate(rows):
        style = _STATUS_STYLE.get(row["status"], "white")
        table.add_row(fixed[0][1][j], f"[{style}]{fixed[1][1][j]}[/]", *(cells[j] for _, cells in fixed[2:]),
                      *(columns[i][j] for i, _, _ in shown))
    notes = [*(["* resumed (run in an earlier session)"] if any(r.get("resumed") for r in rows) else []),
             *(["xN: N attempts"] if any((r.get("attempts") or 1) > 1 for r in rows) else []),
             *([f"not shown (see results.csv): {', '.join(left_out)}"] if left_out else [])]
    table.caption = "; ".join(notes) or None
    return table


def _status_text(row: Mapping) -> str:
    text = row["status"]
    if (row.get("attempts") or 1) > 1:
        text += f" x{row['attempts']}"
    return text + ("*" if row.get("resumed") else "")


def _lag(value: Any) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:+.2f}"


def render_summary(rows: Iterable[Mapping], axis_keys: Sequence[str], title: str = "campaign",
                   width: int = 120) -> str:
    """:func:`summary_table` as plain text, for a terminal ``width`` columns wide."""
    console = Console(record=True, width=width, file=io.StringIO(), color_system=None)
    console.print(summary_table(rows, axis_keys, title, width=width))
    return console.export_text()
