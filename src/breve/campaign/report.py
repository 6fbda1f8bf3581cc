"""Comparison figures and a Markdown report of a finished campaign.

``campaign_report(campaign_dir)`` reads ``results.parquet`` and ``campaign.json`` and writes
into ``<campaign_dir>/figures/``:

* ``ripple_vs_dt.png`` (when ``controller.dt`` is an axis): the ripple test's lag-1 (of the
  deciding direction of the per-step jumps, read back from each case's log: :func:`ripple_evidence`)
  with the doctor's ripple side (below ``RIPPLE_LAG1``) shaded, the bus pointing error p99 and the
  peak ``dt * mu_max`` against dt, one line per combination of the other axes, each case marked
  by its ripple verdict;
* ``metrics_vs_<key>.png`` for every axis key: one panel per distinct metric (scorecard values,
  ``dt_mu_max_peak``, ``ripple_lag1``), its unit from the cases' scorecard rows in the y label,
  one series per combination of the other keys (replicates averaged, each case a dot): lines
  along a numeric key, separate points at the ticks of a categorical one;

and ``<campaign_dir>/report.md`` with the results table, the failures and the figures. Figures are
drawn on matplotlib's Agg canvas directly (no pyplot, no global backend change).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from breve.campaign._files import read_json
from breve.campaign.execute import CASES_DIR
from breve.campaign.results import read_results, ripple_verdict
from breve.campaign.spec import key_labels
from breve.diagnostics.figures import plain_log_ticks
from breve.diagnostics.signals import RIPPLE_AMPLITUDE, RIPPLE_LAG1, RIPPLE_PERSISTENCE, jump_directions
from breve.errors import BreveError

#: The axis a ripple-against-step figure is drawn over (the controller's period).
DT_KEY = "controller.dt"

__all__ = ["campaign_report"]

_META = ("case_id", "seed", "status", "attempts", "resumed", "wall_time_s", "n_steps", "gates_passed",
         "ripple_verdict", "spec_sha256", "error")


def _figure(n_panels: int, width: float = 5.0, height: float = 3.4):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cols = min(n_panels, 3)
    rows = math.ceil(n_panels / cols)
    fig = Figure(figsize=(width * cols, height * rows), layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, cols, i + 1) for i in range(n_panels)]
    return fig, axes


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)


def _finite_rows(rows, key):
    return [r for r in rows if _is_number(r.get(key))]


_STYLES = [("o", "-"), ("s", "--"), ("^", ":"), ("D", "-."), ("v", "-"), ("P", "--")]


def _style(i: int) -> dict:
    marker, ls = _STYLES[i % len(_STYLES)]
    return {"marker": marker, "ls": ls}


def _plain_y(ax) -> None:
    """Plain decimal y tick labels: no ``1e-5 + 1.0758`` offset, no ``10^k`` on a log axis."""
    from matplotlib.ticker import ScalarFormatter

    if ax.get_yscale() == "log":
        plain_log_ticks(ax.yaxis)
    else:
        fmt = ScalarFormatter(useOffset=False)
        fmt.set_scientific(False)
        ax.yaxis.set_major_formatter(fmt)


def _finish_axes(ax, xs: list, ys: list) -> None:
    """Ticks at the values when they are few; log y when a positive metric spans > 100x; plain
    decimal y labels either way."""
    xs = sorted({x for x in xs if _is_number(x)})
    if 0 < len(xs) <= 8:
        ax.set_xticks(xs, [f"{x:g}" for x in xs])
    ys = [y for y in ys if _is_number(y)]
    if ys and min(ys) > 0 and max(ys) / min(ys) > 100:
        ax.set_yscale("log")
    _plain_y(ax)


# ---- what each column measures -----------------------------------------------------------------

@dataclass(frozen=True)
class MetricInfo:
    """What a results column measures (from the cases' scorecard rows or their specs' gates).

    Attributes:
        column: the results table's column.
        unit: unit of the value (``""``: dimensionless or a fraction, drawn as ``[-]``).
        label: the scorecard's label (``""`` if none).
        identity: (signal, reduction, threshold): two columns with the same identity are one
            metric (e.g. ``dt_mu_max_peak`` and the scorecard's ``dt_mu_max_peak_gate``).
        note: where it is reduced over, when that differs from the scored window.
    """

    column: str
    unit: str
    label: str = ""
    identity: tuple = ()
    note: str = ""

    @property
    def unit_text(self) -> str:
        return f"[{self.unit or '-'}]"

    @property
    def ylabel(self) -> str:
        """The signal and reduction with the unit, e.g. ``pe_err p99 [m]``."""
        what = " ".join(str(p) for p in self.identity[:2] if p) or self.column.replace("_", " ")
        return f"{what} {self.unit_text}"


#: The table's derived columns (:mod:`breve.campaign.results`): whole-run values, not scorecard rows.
DERIVED: dict[str, MetricInfo] = {
    "dt_mu_max_peak": MetricInfo("dt_mu_max_peak", "", "peak dt * mu_max over the whole run",
                                 ("dt_mu_max", "max", None), "whole run"),
    "ripple_lag1": MetricInfo("ripple_lag1", "", "lag-1 of v_breve's dominant direction, last 40 % of the run",
                              ("v_breve", "lag-1", None), "last 40 % of the run"),
}


def _gate_rows(case_dir: Path) -> list[dict]:
    """Scorecard rows of a case (``summary.json``), else the gates of its resolved spec."""
    for name, pick in (("summary.json", lambda d: (d.get("scorecard") or {}).get("rows")),
                       ("spec.json", lambda d: (d.get("metrics") or {}).get("gates"))):
        path = case_dir / name
        if path.is_file():
            try:
                rows = pick(read_json(path))
            except (OSError, ValueError):
                continue
            if rows:
                return list(rows)
    return []


def metric_infos(campaign_dir: Path, rows: list[dict]) -> dict[str, MetricInfo]:
    """Column -> :class:`MetricInfo` for the results' scorecard and derived columns.

    Units come from the cases' scorecard rows (``cases/<id>/summary.json``), else from the gates
    of their resolved specs, else from the default gates (:class:`breve.spec.schema.MetricsSpec`);
    a gate named like a derived column is the table's ``<name>_gate``.
    """
    columns = set(rows[0]) if rows else set()
    gates: dict[str, dict] = {}
    for r in rows:
        for g in _gate_rows(Path(campaign_dir) / CASES_DIR / str(r.get("case_id"))):
            gates.setdefault(g.get("name"), g)
    from breve.spec.schema import MetricsSpec

    for g in MetricsSpec().gates:
        gates.setdefault(g.name, g.model_dump())
    out = dict(DERIVED)
    for name, g in gates.items():
        col = f"{name}_gate" if f"{name}_gate" in columns else name
        ws = g.get("window_start")
        out[col] = MetricInfo(col, str(g.get("unit") or ""), str(g.get("label") or ""),
                              (g.get("signal"), g.get("reduction"), g.get("threshold")),
                              "whole log" if ws == 0 else "")
    return out


def _distinct(metrics: list[str], infos: dict[str, MetricInfo]) -> list[str]:
    """One column per metric: a scorecard column measuring what a derived column measures (same
    signal, reduction and threshold) is dropped for the derived one."""
    derived = {infos[m].identity for m in metrics if m in DERIVED and m in infos}
    out, seen = [], set()
    for m in metrics:
        ident = infos[m].identity if m in infos and infos[m].identity else ("column", m)
        if (m not in DERIVED and ident in derived) or ident in seen:
            continue
        seen.add(ident)
        out.append(m)
    return out


def _key_unit(key: str) -> str | None:
    """The unit in a spec field's description (``control period [s]`` -> ``s``), or None."""
    try:
        from breve.spec.schema import MissionSpec

        model, field = MissionSpec, None
        for part in key.split("."):
            field = model.model_fields[part]
            model = field.annotation
        m = re.search(r"\[([^\]]+)\]", field.description or "")
        return m.group(1) if m else None
    except (AttributeError, KeyError, TypeError):
        return None


def _axis_label(key: str) -> str:
    unit = _key_unit(key)
    return f"{key} [{unit}]" if unit else key


# ---- ripple against the step ---------------------------------------------------------------------

#: Marker style per ripple verdict (the doctor's: ``breve.campaign.results.ripple_verdict``).
VERDICT_STYLE = {"period-2": {"color": "crimson", "marker": "X", "s": 70},
                 "smooth": {"color": "tab:green", "marker": "o", "s": 36},
                 "n/a": {"color": "0.5", "marker": "s", "s": 30}}


def ripple_evidence(campaign_dir: Path, rows: list[dict]) -> dict[str, dict]:
    """Case id -> the ripple test's deciding jump direction, read back from each case's log.

    Over :func:`ripple_verdict`'s window (the last 40 % of the run) the doctor's detector
    (:func:`breve.diagnostics.jump_directions`) calls a period-2 when a jump direction has lag-1
    below ``RIPPLE_LAG1``, amplitude above ``RIPPLE_AMPLITUDE`` and persistence at least
    ``RIPPLE_PERSISTENCE``. The direction reported is the rippling one with the lowest lag-1, or
    the largest jump direction when none ripples: ``{"lag1", "amplitude", "persistence",
    "ripples"}`` ([-] each). Cases without a readable log (or with too few steps) are left out.
    """
    import numpy as np

    from breve.runlog import open_run

    out = {}
    for r in rows:
        case_dir = Path(campaign_dir) / CASES_DIR / str(r.get("case_id"))
        try:
            verdict = ripple_verdict(case_dir)
            if verdict["t_window"] is None or verdict["verdict"] == "n/a":
                continue
            reader = open_run(case_dir)
            t = np.asarray(reader.signal("t"), dtype=float)
            v = np.asarray(reader.signal("v_breve"), dtype=float).reshape(reader.n_steps, -1)
        except (OSError, ValueError, KeyError, BreveError):
            continue
        t0, t1 = verdict["t_window"]
        directions = jump_directions(v[(t >= t0) & (t <= t1)])
        rippling = [d for d in directions if d.ripples]
        d = min(rippling, key=lambda x: x.lag1) if rippling else directions[0]
        out[r["case_id"]] = {"lag1": d.lag1, "amplitude": d.amplitude, "persistence": d.persistence,
                             "ripples": d.ripples}
    return out


def _why_not(ev: dict) -> str:
    """Why an alternating direction is not a ripple (the doctor's other two tests)."""
    if ev["amplitude"] <= RIPPLE_AMPLITUDE:
        return f"ring: amplitude {ev['amplitude']:.2g} <= {RIPPLE_AMPLITUDE:g}"
    if ev["persistence"] < RIPPLE_PERSISTENCE:
        return f"not sustained: persistence {ev['persistence']:.2g} < {RIPPLE_PERSISTENCE:g}"
    return ""


def _verdict_points(ax, rows: list[dict], ys: dict[str, float], done: set[str]) -> None:
    """Each case's point in its verdict's style, above the lines (legend once per verdict)."""
    for verdict, style in VERDICT_STYLE.items():
        pts = [(r[DT_KEY], ys[r["case_id"]]) for r in rows
               if (r.get("ripple_verdict") or "n/a") == verdict and r["case_id"] in ys and _is_number(r.get(DT_KEY))]
        if pts:
            label = f"{verdict} (the doctor's verdict)" if verdict not in done else "_nolegend_"
            ax.scatter([p[0] for p in pts], [p[1] for p in pts], zorder=4, edgecolors="black", linewidths=0.5,
                       label=label, **style)
            done.add(verdict)


def _ripple_plot(rows: list[dict], axis_keys: Sequence[str], evidence: dict[str, dict],
                 infos: dict[str, MetricInfo] | None = None):
    """The ripple-against-dt figure (a Figure, or None without a ``controller.dt`` axis).

    Panels against dt [s], one line per combination of the other axes, each case marked by the
    doctor's ripple verdict: the deciding jump direction's lag-1 (:func:`ripple_evidence`) with
    the ripple side, lag-1 < ``RIPPLE_LAG1``, shaded and labelled; the bus pointing error p99;
    the peak ``dt * mu_max`` with the explicit limit 2.
    """
    if DT_KEY not in axis_keys:
        return None
    infos = infos or {}
    others = [k for k in axis_keys if k != DT_KEY]   # one line per combination of these
    labels = key_labels(others)
    lag = {cid: ev["lag1"] for cid, ev in evidence.items()}
    panels = [("lag1", "lag-1 of the deciding jump direction [-]", lag),
              ("bus_pointing_error_p99", "bus pointing error p99 "
               + (infos["bus_pointing_error_p99"].unit_text if "bus_pointing_error_p99" in infos else "[deg]"), None),
              ("dt_mu_max_peak", "peak dt * mu_max, whole run [-]", None)]
    panels = [(k, label, vals if vals is not None else {r["case_id"]: r[k] for r in rows if _is_number(r.get(k))})
              for k, label, vals in panels]
    panels = [p for p in panels if p[2]]
    if not panels:
        return None
    fig, axes = _figure(len(panels), 5.4, 3.8)
    groups: dict[Any, list[dict]] = defaultdict(list)
    for r in rows:
        groups[", ".join(f"{labels[k]}={r.get(k)}" for k in others) or "all cases"].append(r)
    done: set[str] = set()
    for ax, (key, label, vals) in zip(axes, panels):
        for i, (name, members) in enumerate(groups.items()):
            pts = sorted((r[DT_KEY], vals[r["case_id"]]) for r in members
                         if r["case_id"] in vals and _is_number(r.get(DT_KEY)))
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], ls=_style(i)["ls"], color=f"C{i}", lw=1.2,
                        label=str(name), zorder=2)
        _verdict_points(ax, rows, vals, done)
        _finish_axes(ax, [r.get(DT_KEY) for r in rows], [] if key == "lag1" else list(vals.values()))
        if key == "lag1":
            ax.set_ylim(-1.08, 1.08)
            ax.axhspan(-1.08, RIPPLE_LAG1, color="crimson", alpha=0.12, lw=0, zorder=0,
                       label=f"ripple side: lag-1 < {RIPPLE_LAG1:g}")
            ax.axhline(RIPPLE_LAG1, color="crimson", ls="--", lw=1, zorder=1)
            # The two sides named in the right margin, level with them (data y, axes x).
            side = ax.get_yaxis_transform()
            ax.text(1.01, (RIPPLE_LAG1 - 1.08) / 2, "ripple", transform=side, fontsize=8, color="crimson",
                    va="center", ha="left", rotation=90)
            ax.text(1.01, (RIPPLE_LAG1 + 1.08) / 2, "no ripple", transform=side, fontsize=8, color="0.25",
                    va="center", ha="left", rotation=90)
            x_max = max((r[DT_KEY] for r in rows if _is_number(r.get(DT_KEY))), default=None)
            n_notes = 0
            for r in rows:
                ev = evidence.get(r["case_id"])
                if ev and not ev["ripples"] and ev["lag1"] < RIPPLE_LAG1 and _is_number(r.get(DT_KEY)):
                    right = r[DT_KEY] == x_max
                    n_notes += 1
                    ax.annotate(_why_not(ev), (r[DT_KEY], ev["lag1"]), xytext=(-6 if right else 6, 9 * n_notes),
                                textcoords="offset points", fontsize=6.5, color="0.25",
                                ha="right" if right else "left")
            missing = sum(r["case_id"] not in evidence for r in rows)
            ax.set_title(f"ripple test on the per-step jumps of v_breve: lag-1 < {RIPPLE_LAG1:g}, and a "
                         f"period-2\nwhen also amplitude > {RIPPLE_AMPLITUDE:g} and persistence >= "
                         f"{RIPPLE_PERSISTENCE:g}" + (f"\n({missing} case(s) without a readable log left out)"
                                                      if missing else ""), fontsize=8.5)
        if key == "dt_mu_max_peak":
            ax.axhline(2.0, color="0.5", ls="--", lw=1, label="explicit stability limit 2")
        ax.set_xlabel(_axis_label(DT_KEY))
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.18), ncol=2, frameon=False)
    fig.suptitle("ripple, pointing and stability number against the step")
    return fig


def _ripple_figure(rows: list[dict], axis_keys: Sequence[str], path: Path,
                   evidence: dict[str, dict] | None = None, infos: dict[str, MetricInfo] | None = None) -> Path | None:
    """Write :func:`_ripple_plot` to ``path``; None when the campaign has no ``controller.dt`` axis."""
    fig = _ripple_plot(rows, axis_keys, evidence or {}, infos)
    if fig is None:
        return None
    fig.savefig(path, dpi=110)
    return path


# ---- every metric against each axis --------------------------------------------------------------

def _metric_plot(rows: list[dict], axis_keys: Sequence[str], key: str, metrics: list[str],
                 infos: dict[str, MetricInfo] | None = None):
    """Every metric against one axis key (a Figure, or None when no metric has a value).

    One panel per distinct metric (:func:`_distinct`), its unit in the y label; replicates
    averaged, each case a small dot, one series per combination of the other keys. A numeric
    key is a numeric axis with lines through the means; a categorical one (e.g.
    ``controller.damping``) puts each value at its own tick and draws the series' means as
    separate points, side by side, with no line between categories.
    """
    infos = infos or {}
    metrics = _distinct([m for m in metrics if any(_is_number(r.get(m)) for r in rows)], infos)
    if not metrics:
        return None
    others = [k for k in axis_keys if k != key]
    labels = key_labels(others)
    xs = list(dict.fromkeys(r.get(key) for r in rows))
    numeric = all(_is_number(x) for x in xs)
    position = {x: (x if numeric else i) for i, x in enumerate(xs)}
    fig, axes = _figure(len(metrics), 4.2, 3.1)
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[tuple(r.get(k) for k in others)].append(r)
    n_groups = len(groups)
    for ax, metric in zip(axes, metrics):
        for i, (gkey, members) in enumerate(groups.items()):
            label = ", ".join(f"{labels[k]}={v}" for k, v in zip(others, gkey)) or "all cases"
            by_x: dict[Any, list[float]] = defaultdict(list)
            for r in _finite_rows(members, metric):
                by_x[r.get(key)].append(r[metric])
            if not by_x:
                continue
            order = sorted(by_x, key=lambda x: position[x])
            style = _style(i)
            means = [sum(by_x[x]) / len(by_x[x]) for x in order]
            if numeric:
                ax.plot([position[x] for x in order], means, ls=style["ls"], color=f"C{i}", label=label)
                pos = [position[x] for x in order]
            else:   # side by side within each category, no line between categories
                shift = 0.3 * (i - (n_groups - 1) / 2) / max(1, n_groups - 1) if n_groups > 1 else 0.0
                pos = [position[x] + shift for x in order]
                ax.scatter(pos, means, marker=style["marker"], s=40, color=f"C{i}", edgecolors="black",
                           linewidths=0.4, label=label, zorder=3)
            for p, x in zip(pos, order):
                ax.scatter([p] * len(by_x[x]), by_x[x], marker=style["marker"], s=12, color=f"C{i}", zorder=3,
                           label="_nolegend_")
        if numeric:
            _finish_axes(ax, xs, [] if metric == "ripple_lag1" else [r.get(metric) for r in rows])
        else:
            ax.set_xticks(range(len(xs)), [str(x) for x in xs], rotation=20, fontsize=8)
            ax.set_xlim(-0.5, len(xs) - 0.5)
            _plain_y(ax)
        info = infos.get(metric)
        ax.set_xlabel(_axis_label(key))
        ax.set_ylabel(info.ylabel if info else f"{metric.replace('_', ' ')} [unit unknown]", fontsize=8)
        note = f" ({info.note})" if info and info.note else ""
        ax.set_title(metric.replace("_", " ") + note, fontsize=9)
        ax.grid(True, alpha=0.3)
    handles, labels_ = axes[0].get_legend_handles_labels()
    if labels_ and len(labels_) <= 12:
        axes[0].legend(fontsize=7)
    fig.suptitle(f"metrics against {_axis_label(key)}")
    return fig


def _metric_figure(rows: list[dict], axis_keys: Sequence[str], key: str, metrics: list[str], path: Path,
                   infos: dict[str, MetricInfo] | None = None) -> Path | None:
    """Write :func:`_metric_plot` to ``path``; None when no metric has a value."""
    fig = _metric_plot(rows, axis_keys, key, metrics, infos)
    if fig is None:
        return None
    fig.savefig(path, dpi=100)
    return path


def metric_columns(rows: list[dict], axis_keys: Sequence[str]) -> list[str]:
    """The results columns drawn against each axis: the scorecard's, then the derived ones."""
    gates = [k for k in (rows[0] if rows else {}) if k not in _META and k not in axis_keys and k not in DERIVED]
    return [*gates, *DERIVED]


def _markdown_table(rows: list[dict], columns: list[str]) -> str:
    def cell(v):
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in columns) + " |" for r in rows]
    return "\n".join(lines)


def campaign_report(campaign_dir: Path | str) -> list[Path]:
    """Write the comparison figures and ``report.md`` of a campaign folder.

    Returns:
        The PNG paths written (``figures/*.png``) followed by the ``report.md`` path.
    """
    campaign_dir = Path(campaign_dir)
    manifest = read_json(campaign_dir / "campaign.json")
    axis_keys = list(manifest.get("axis_keys", []))
    rows = read_results(campaign_dir)
    fig_dir = campaign_dir / "figures"
    fig_dir.mkdir(exist_ok=True)

    gate_cols = [k for k in (rows[0] if rows else {}) if k not in _META and k not in axis_keys
                 and k not in DERIVED]
    metrics = metric_columns(rows, axis_keys)
    figures = []
    infos = metric_infos(campaign_dir, rows)
    evidence = ripple_evidence(campaign_dir, rows) if DT_KEY in axis_keys else {}
    ripple = _ripple_figure(rows, axis_keys, fig_dir / "ripple_vs_dt.png", evidence, infos)
    if ripple:
        figures.append(ripple)
    for key in axis_keys:
        fig = _metric_figure(rows, axis_keys, key, metrics, fig_dir / f"metrics_vs_{_slug(key)}.png", infos)
        if fig:
            figures.append(fig)

    camp = manifest.get("campaign", {})
    n_ok = sum(r["status"] == "complete" for r in rows)
    lines = [f"# Campaign `{manifest.get('name')}`", ""]
    if camp.get("description"):
        lines += [camp["description"].strip(), ""]
    prov = manifest.get("provenance", {})
    overrides = ", ".join(f"`{o}`" for o in camp.get("overrides", [])) or "none"
    lines += [f"- base: `{camp.get('base')}`; overrides: {overrides}",
              f"- axes: {', '.join(f'`{k}`' for k in axis_keys) or 'none'}; {len(rows)} cases, {n_ok} complete",
              f"- entropy: {manifest.get('entropy')} ({manifest.get('entropy_source')})",
              f"- breve {prov.get('breve')}, git {prov.get('git_revision')}",
              "", "## Results", ""]
    columns = ["case_id", *axis_keys, "status", "attempts", "wall_time_s", "ripple_lag1", "ripple_verdict",
               "dt_mu_max_peak", *gate_cols]
    lines += [_markdown_table(rows, columns), ""]
    failed = [r for r in rows if r["status"] != "complete"]
    if failed:
        lines += ["## Failures", ""]
        lines += [f"- `{r['case_id']}`: {r['status']} after {r.get('attempts')} attempt(s): {r.get('error') or ''}"
                  for r in failed]
        lines.append("")
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{p.stem}](figures/{p.name})\n" for p in figures]
    report = campaign_dir / "report.md"
    report.write_text("\n".join(lines), encoding="utf-8")
    return [*figures, report]
