"""Comparison figures and a Markdown report of a finished campaign.

``campaign_report(campaign_dir)`` reads ``results.parquet`` and ``campaign.json`` and writes
into ``<campaign_dir>/figures/``:

* ``ripple_vs_dt.png`` (when ``controller.dt`` is an axis): the ripple lag-1 coefficient, the bus
  pointing error p99 and the peak ``dt * mu_max`` against dt, one line per combination of the
  other axes, e.g. per integrator (the seed's causal test: lag-1 flips from about -1 to +1 below
  ``dt* = 2/mu_max`` or under IMEX);
* ``metrics_vs_<key>.png`` for every axis key: every scorecard value, ``dt_mu_max_peak`` and the
  lag-1 against that key, one line per combination of the other keys (replicates averaged, each
  case a dot);

and ``<campaign_dir>/report.md`` with the results table, the failures and the figures. Figures are
drawn on matplotlib's Agg canvas directly (no pyplot, no global backend change).
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from breve.campaign._files import read_json
from breve.campaign.results import PERIOD2_BELOW, read_results
from breve.campaign.spec import key_labels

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


def _finish_axes(ax, xs: list, ys: list) -> None:
    """Ticks at the values when they are few; log y when a positive metric spans > 100x."""
    xs = sorted({x for x in xs if _is_number(x)})
    if 0 < len(xs) <= 8:
        ax.set_xticks(xs, [f"{x:g}" for x in xs])
    ys = [y for y in ys if _is_number(y)]
    if ys and min(ys) > 0 and max(ys) / min(ys) > 100:
        ax.set_yscale("log")


def _ripple_figure(rows: list[dict], axis_keys: Sequence[str], path: Path) -> Path | None:
    if DT_KEY not in axis_keys:
        return None
    others = [k for k in axis_keys if k != DT_KEY]   # one line per combination of these
    labels = key_labels(others)
    panels = [("ripple_lag1", "ripple lag-1 coefficient"),
              ("bus_pointing_error_p99", "bus pointing error p99 [deg]"),
              ("dt_mu_max_peak", "peak dt * mu_max")]
    panels = [(k, label) for k, label in panels if any(_is_number(r.get(k)) for r in rows)]
    if not panels:
        return None
    fig, axes = _figure(len(panels))
    groups: dict[Any, list[dict]] = defaultdict(list)
    for r in rows:
        groups[", ".join(f"{labels[k]}={r.get(k)}" for k in others) or "all cases"].append(r)
    for ax, (key, label) in zip(axes, panels):
        for i, (name, members) in enumerate(groups.items()):
            pts = sorted((r[DT_KEY], r[key]) for r in _finite_rows(members, key)
                         if _is_number(r.get(DT_KEY)))
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], label=str(name), **_style(i))
        _finish_axes(ax, [r.get(DT_KEY) for r in rows],
                     [] if key == "ripple_lag1" else [r.get(key) for r in rows])
        if key == "ripple_lag1":
            ax.axhline(PERIOD2_BELOW, color="0.5", ls="--", lw=1, label=f"period-2 below {PERIOD2_BELOW}")
            ax.set_ylim(-1.05, 1.05)
        if key == "dt_mu_max_peak":
            ax.axhline(2.0, color="0.5", ls="--", lw=1, label="explicit stability limit 2")
        ax.set_xlabel("dt [s]")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle("ripple, pointing and stability number against the step")
    fig.savefig(path, dpi=110)
    return path


def _metric_figure(rows: list[dict], axis_keys: Sequence[str], key: str, metrics: list[str], path: Path) -> Path | None:
    metrics = [m for m in metrics if any(_is_number(r.get(m)) for r in rows)]
    if not metrics:
        return None
    others = [k for k in axis_keys if k != key]
    labels = key_labels(others)
    xs = list(dict.fromkeys(r.get(key) for r in rows))
    numeric = all(_is_number(x) for x in xs)
    position = {x: (x if numeric else i) for i, x in enumerate(xs)}
    fig, axes = _figure(len(metrics), 4.2, 3.0)
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[tuple(r.get(k) for k in others)].append(r)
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
            line = ax.plot([position[x] for x in order], [sum(by_x[x]) / len(by_x[x]) for x in order],
                           ls=style["ls"], label=label)[0]
            for x in order:
                ax.plot([position[x]] * len(by_x[x]), by_x[x], style["marker"], color=line.get_color(), ms=4)
        if numeric:
            _finish_axes(ax, xs, [] if metric == "ripple_lag1" else [r.get(metric) for r in rows])
        else:
            ax.set_xticks(range(len(xs)), [str(x) for x in xs], rotation=20, fontsize=8)
        ax.set_xlabel(key)
        ax.set_title(metric.replace("_", " "), fontsize=9)
        ax.grid(True, alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    if labels and len(labels) <= 12:
        axes[0].legend(fontsize=7)
    fig.suptitle(f"metrics against {key}")
    fig.savefig(path, dpi=100)
    return path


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
                 and k not in ("dt_mu_max_peak", "ripple_lag1")]
    metrics = [*gate_cols, "dt_mu_max_peak", "ripple_lag1"]
    figures = []
    ripple = _ripple_figure(rows, axis_keys, fig_dir / "ripple_vs_dt.png")
    if ripple:
        figures.append(ripple)
    for key in axis_keys:
        fig = _metric_figure(rows, axis_keys, key, metrics, fig_dir / f"metrics_vs_{_slug(key)}.png")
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
