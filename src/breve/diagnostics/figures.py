"""Figures of a run report: one PNG per function, drawn from a run directory's logged signals.

Each ``*_figure(reader, out_dir[, diagnosis])`` draws one :class:`matplotlib.figure.Figure` (no
pyplot: no global figure state, nothing leaks between calls, any backend the caller configured is
left alone; the PNG is rendered by Agg), writes it to ``out_dir / FILE_NAMES[key]`` atomically
(temp name, ``os.replace``) and returns that path. A figure whose signals the run did not log, or
whose run has too few steps, raises :class:`FigureUnavailable` with a one-line reason instead; the
report shows that reason in the figure's place.

Figures (key: file name):

- ``pose_errors``: ``pose_errors.png``: camera position error ``pe_err`` and CoM error ``pc_err``
  [m] vs time;
- ``pointing``: ``pointing.png``: ``z_b_err_deg`` and ``z_e_err_deg`` [deg] vs time;
- ``coverage``: ``coverage.png``: ``coverage`` vs time (only runs that log it);
- ``conditioning``: ``conditioning.png``: ``s_min_G`` and ``s_min_J`` with the ramp ``gamma`` on
  a twin axis;
- ``stability``: ``stability_number.png``: ``dt * mu_max`` with the explicit limit 2 and the
  region above it shaded;
- ``bus_rate``: ``bus_rate_window.png``: ``omega_b`` over the diagnosis window and a ~60-step zoom
  with the diagnosed signal projected on its dominant direction (the period-2 alternation);
- ``lag1``: ``lag1_directions.png``: lag-1 correlation per SVD direction of the diagnosed signal.
"""

from __future__ import annotations

import io
import os
import secrets
from collections.abc import Callable
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from breve.diagnostics.diagnose import PERIOD2_LAG1, SMOOTH_LAG1, Diagnosis
from breve.errors import BreveError

#: Figure key -> file name (deterministic; the report links these names).
FILE_NAMES: dict[str, str] = {
    "pose_errors": "pose_errors.png",
    "pointing": "pointing.png",
    "coverage": "coverage.png",
    "conditioning": "conditioning.png",
    "stability": "stability_number.png",
    "actuators": "actuator_margin.png",
    "bus_rate": "bus_rate_window.png",
    "lag1": "lag1_directions.png",
}
DPI = 100
ZOOM_STEPS = 60
_WIDE = (10.0, 4.6)   # 1000 x 460 px at 100 dpi
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")


class FigureUnavailable(BreveError):
    """A figure cannot be drawn for this run (a signal is missing, or too few steps)."""


# ---- helpers -----------------------------------------------------------------------------------

def _new_figure(size=_WIDE) -> Figure:
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, out_dir: Path, key: str) -> Path:
    """Render ``fig`` to PNG and publish it at ``out_dir / FILE_NAMES[key]`` atomically."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    # No timestamp or software version in the file: the same run draws the same bytes.
    fig.savefig(buf, format="png", dpi=DPI, metadata={"Software": None})
    path = out_dir / FILE_NAMES[key]
    atomic_write(path, buf.getvalue())
    return path


def atomic_write(path: Path, data: bytes) -> None:
    """Publish ``data`` at ``path`` atomically: a hidden temp file in the same folder, fsync,
    ``os.replace``. A reader (or a crash) sees the old file or the new one, never half of one."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _need(reader, *names: str) -> dict[str, np.ndarray]:
    """The named signals as float arrays, or FigureUnavailable naming the missing ones."""
    have = set(reader.signals())
    missing = [n for n in names if n not in have]
    if missing:
        raise FigureUnavailable(f"the run did not log {', '.join(repr(n) for n in missing)}")
    if reader.n_steps < 2:
        raise FigureUnavailable(f"the run has {reader.n_steps} published steps; nothing to plot")
    return {n: np.asarray(reader.signal(n), dtype=float) for n in names}


def _spec_get(reader, *keys, default=None):
    obj = reader.spec
    for k in keys:
        if not isinstance(obj, dict) or k not in obj:
            return default
        obj = obj[k]
    return obj


def _window_start(reader) -> float | None:
    ws = _spec_get(reader, "metrics", "window_start")
    return float(ws) if isinstance(ws, (int, float)) else None


def _mark_scored_window(ax, reader, t: np.ndarray) -> None:
    ws = _window_start(reader)
    if ws is not None and t.size and t[0] < ws < t[-1]:
        ax.axvspan(t[0], ws, color="0.85", alpha=0.5, lw=0, label=f"before the scored window (t < {ws:g} s)")


def _log_if_wide(ax, *ys: np.ndarray) -> None:
    """Log y-scale when the positive values span more than two decades; the bottom is clipped at
    a tenth of the 1st percentile so an exact-zero start (t = 0) does not squash the plot."""
    vals = np.concatenate([np.ravel(y) for y in ys])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size and vals.max() / vals.min() > 100:
        ax.set_yscale("log")
        ax.set_ylim(bottom=max(float(vals.min()), float(np.percentile(vals, 1)) / 10), top=float(vals.max()) * 2)


def _legend(ax, handles=None, below: bool = False) -> None:
    """Legend outside the axes (right, or below), so it never hides data."""
    if below:   # a figure legend: the constrained layout makes room for it under the x label
        if handles is None:
            handles, _ = ax.get_legend_handles_labels()
        ax.figure.legend(handles=handles, loc="outside lower center", ncol=3, fontsize=8)
    else:
        kw = {} if handles is None else {"handles": handles}
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=8, **kw)


def _run_label(reader) -> str:
    m = reader.manifest
    name = m.get("name") or reader.path.name
    return f"{name} ({m.get('integrator', '?')}, dt {m.get('dt', '?')} s)"


# ---- time-series figures -----------------------------------------------------------------------

def _two_series_figure(reader, out_dir: Path, key: str, series: tuple[tuple[str, str, str, str], ...],
                       ylabel: str, title: str) -> Path:
    """Two logged scalars vs time, the pre-window span shaded; ``series`` is (signal, label,
    colour, line style) per curve."""
    s = _need(reader, "t", *(name for name, *_ in series))
    t = s["t"]
    fig = _new_figure()
    ax = fig.add_subplot()
    _mark_scored_window(ax, reader, t)
    for name, label, color, ls in series:
        ax.plot(t, s[name], lw=1.0, color=color, ls=ls, label=label)
    _log_if_wide(ax, *(s[name] for name, *_ in series))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(f"{title}: {_run_label(reader)}")
    ax.grid(True, alpha=0.3)
    _legend(ax, below=True)
    return _save(fig, out_dir, key)


def pose_errors_figure(reader, out_dir: Path) -> Path:
    """Camera position error ``pe_err`` and CoM error ``pc_err`` [m] vs time."""
    return _two_series_figure(reader, out_dir, "pose_errors", (
        ("pe_err", "camera position error pe_err", _COLORS[0], "-"),
        ("pc_err", "CoM position error pc_err", _COLORS[1], "--"),
    ), "position error [m]", "pose errors")


def pointing_figure(reader, out_dir: Path) -> Path:
    """Bus pointing error ``z_b_err_deg`` and camera axis error ``z_e_err_deg`` [deg] vs time."""
    return _two_series_figure(reader, out_dir, "pointing", (
        ("z_b_err_deg", "bus pointing error z_b_err_deg", _COLORS[2], "-"),
        ("z_e_err_deg", "camera axis error z_e_err_deg", _COLORS[4], "--"),
    ), "pointing error [deg]", "pointing errors")


def coverage_figure(reader, out_dir: Path) -> Path:
    """Inspection coverage vs time (runs that log a ``coverage`` signal)."""
    s = _need(reader, "t", "coverage")
    t, c = s["t"], s["coverage"].reshape(len(s["t"]), -1)
    percent = np.nanmax(c) <= 1.0 + 1e-9
    c = 100.0 * c if percent else c
    fig = _new_figure()
    ax = fig.add_subplot()
    for j in range(c.shape[1]):
        label = "coverage" if c.shape[1] == 1 else f"coverage[{j}]"
        ax.plot(t, c[:, j], lw=1.2, color=_COLORS[j % len(_COLORS)], label=label)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("surface covered [%]" if percent else "coverage [as logged]")
    if percent:
        ax.set_ylim(0, 100)
    ax.set_title(f"coverage growth: {_run_label(reader)} (final {c[-1].max():.3g}{'%' if percent else ''})")
    ax.grid(True, alpha=0.3)
    _legend(ax, below=True)
    return _save(fig, out_dir, "coverage")


def conditioning_figure(reader, out_dir: Path) -> Path:
    """``s_min_G`` and ``s_min_J`` vs time, the conditioning ramp ``gamma`` on a twin axis."""
    s = _need(reader, "t", "s_min_G", "s_min_J", "gamma")
    t = s["t"]
    fig = _new_figure()
    ax = fig.add_subplot()
    lines = ax.plot(t, s["s_min_G"], lw=1.0, color=_COLORS[0], label="s_min(Gamma) s_min_G")
    lines += ax.plot(t, s["s_min_J"], lw=1.0, color=_COLORS[1], label="s_min(J_e) s_min_J")
    cond = _spec_get(reader, "controller", "conditioning", default={}) or {}
    for key, ls in (("low", ":"), ("high", "-.")):
        if isinstance(cond.get(key), (int, float)):
            lines.append(ax.axhline(cond[key], color="0.4", ls=ls, lw=0.9,
                                    label=f"ramp {key} = {cond[key]:g} (on s_min_G)"))
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("smallest singular value [-]")
    ax.grid(True, alpha=0.3)
    ax2 = ax.twinx()
    lines += ax2.plot(t, s["gamma"], lw=1.2, color=_COLORS[3], alpha=0.8, label="conditioning ramp gamma")
    ax2.set_ylabel("gamma [-]", color=_COLORS[3])
    ax2.set_ylim(-0.05, 1.1)
    ax2.tick_params(axis="y", colors=_COLORS[3])
    ax.set_title(f"conditioning: {_run_label(reader)}")
    _legend(ax2, handles=lines, below=True)
    return _save(fig, out_dir, "conditioning")


def stability_figure(reader, out_dir: Path, implicit_damping: bool | None = None) -> Path:
    """``dt * mu_max`` vs time, the explicit-damping limit 2 and the region above it shaded."""
    s = _need(reader, "t", "dt_mu_max")
    t, x = s["t"], s["dt_mu_max"]
    fig = _new_figure()
    ax = fig.add_subplot()
    ax.plot(t, x, lw=1.0, color=_COLORS[0], label="dt * mu_max (logged each step)")
    top = max(2.5, float(np.nanmax(x)) * 1.15)
    ax.axhspan(2.0, top, color="crimson", alpha=0.12, lw=0, label="dt * mu_max > 2: explicit damping unstable")
    ax.axhline(2.0, color="crimson", lw=1.2, label="explicit limit dt * mu_max = 2")
    ax.set_ylim(0.0, top)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("dt * mu_max [-]")
    note = ""
    if implicit_damping is True:
        note = "\n(damping implicit: the limit does not apply)"
    elif implicit_damping is False and np.nanmax(x) > 2:
        note = f"\n({np.mean(x > 2):.0%} of steps past the limit)"
    ax.set_title(f"damping stability number: {_run_label(reader)}{note}")
    ax.grid(True, alpha=0.3)
    _legend(ax, below=True)
    return _save(fig, out_dir, "stability")


def actuator_figure(reader, out_dir: Path) -> Path:
    """Held reaction-wheel torque and thruster force per bus axis vs time, against their limits
    (``controller.base.torque_limit``, ``thrust_limit``), with the whole-log margin in the title."""
    s = _need(reader, "t", "wheel_torque_B", "thrust_B")
    t = s["t"]
    base = _spec_get(reader, "controller", "base", default={}) or {}
    fig = _new_figure((10.0, 6.4))
    axes = fig.subplots(2, 1, sharex=True)
    titles = []
    for ax, (name, key, unit, what) in zip(axes, (("wheel_torque_B", "torque_limit", "N m", "wheel torque"),
                                                   ("thrust_B", "thrust_limit", "N", "thrust"))):
        x = np.abs(s[name].reshape(len(t), -1))
        for j, axis in enumerate("xyz"[:x.shape[1]]):
            ax.plot(t, x[:, j], lw=0.9, color=_COLORS[j], label=f"|{what} {axis}|")
        limit = base.get(key)
        peak = float(np.nanmax(x)) if x.size else float("nan")
        if isinstance(limit, (int, float)):
            ax.axhline(limit, color="crimson", lw=1.2, label=f"limit {limit:g} {unit} (controller.base.{key})")
            titles.append(f"{what} peak {peak:.3g} {unit} = {peak / limit:.2f} of its limit")
        else:
            titles.append(f"{what} peak {peak:.3g} {unit} (no limit)")
        ax.set_ylabel(f"|{what}| per bus axis [{unit}]")
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel("time t [s]")
    axes[0].set_title(f"held actuator commands: {_run_label(reader)}\n" + "; ".join(titles))
    return _save(fig, out_dir, "actuators")


# ---- diagnosis figures -------------------------------------------------------------------------

def _window_index(t: np.ndarray, diagnosis: Diagnosis) -> np.ndarray:
    t0, t1, _ = diagnosis.window
    return np.flatnonzero((t >= t0) & (t <= t1))


def bus_rate_figure(reader, out_dir: Path, diagnosis: Diagnosis) -> Path:
    """``omega_b`` over the diagnosis window, a ~60-step zoom, and the projection on the dominant
    direction (mean removed) over the zoom, where a period-2 ripple alternates sign every step."""
    s = _need(reader, "t", "omega_b", diagnosis.signal)
    t, w = s["t"], s["omega_b"]
    idx = _window_index(t, diagnosis)
    if idx.size < 3:
        raise FigureUnavailable("fewer than 3 logged steps in the diagnosis window")
    X = s[diagnosis.signal][idx].reshape(idx.size, -1)
    d = diagnosis.data.dominant_direction
    proj = (X - X.mean(axis=0)) @ d
    zoom = idx[-ZOOM_STEPS:]
    pz = proj[-len(zoom):]
    tz = t[zoom]

    fig = _new_figure((10.0, 8.4))
    ax_full, ax_zoom, ax_proj = fig.subplots(3, 1)
    for j in range(3):
        ax_full.plot(t[idx], w[idx, j], lw=0.7, color=_COLORS[j], label=f"omega_b[{'xyz'[j]}]")
        ax_zoom.plot(tz, w[zoom, j], lw=0.8, marker=".", ms=4, color=_COLORS[j], label=f"omega_b[{'xyz'[j]}]")
    ax_full.axvspan(tz[0], tz[-1], color="gold", alpha=0.3, lw=0, label=f"zoom ({len(zoom)} steps)")
    fig.suptitle(f"bus rate and period-2 test: {_run_label(reader)}")
    ax_full.set_title(f"omega_b over the diagnosis window t in [{diagnosis.window[0]:.2f}, "
                      f"{diagnosis.window[1]:.2f}] s")
    ax_zoom.set_title(f"zoom on the last {len(zoom)} steps of the window")
    for ax in (ax_full, ax_zoom):
        ax.set_ylabel("omega_b [rad/s]")
        ax.grid(True, alpha=0.3)
        _legend(ax)
    lag = diagnosis.data.dominant_lag1
    unit = "rad/s" if diagnosis.signal == "omega_b" else "mixed units: rad/s, m/s"
    ax_proj.plot(tz, pz, lw=0.9, marker="o", ms=3.5, color="crimson" if lag < PERIOD2_LAG1 else _COLORS[0],
                 label=f"{diagnosis.signal} . d1")
    if diagnosis.signal == "v_breve" and np.linalg.norm(d[:3]) > 0.05:
        db = d[:3] / np.linalg.norm(d[:3])
        wb = w[idx] - w[idx].mean(axis=0)
        ax_proj.plot(tz, (wb @ db)[-len(zoom):], lw=0.8, ls="--", color="0.35",
                     label=f"omega_b . d1[:3] / {np.linalg.norm(d[:3]):.2f}\n(d1's bus-rate part)")
    ax_proj.axhline(0.0, color="0.5", lw=0.6)
    ax_proj.set_title(f"projection on the dominant direction d1 (mean removed), lag-1 {lag:+.2f}: "
                      + ("alternates every step" if lag < PERIOD2_LAG1 else
                         "smooth at the step scale" if lag >= SMOOTH_LAG1 else "rough at the step scale"))
    ax_proj.set_xlabel("time t [s]")
    ax_proj.set_ylabel(f"projection [{unit}]")
    ax_proj.grid(True, alpha=0.3)
    _legend(ax_proj)
    return _save(fig, out_dir, "bus_rate")


def lag1_figure(reader, out_dir: Path, diagnosis: Diagnosis) -> Path:
    """Bar chart of the lag-1 correlation per SVD direction; bars below -0.5 highlighted."""
    ev = diagnosis.data
    lag = np.asarray(ev.lag1, dtype=float)
    n = lag.size
    fig = _new_figure()
    ax = fig.add_subplot()
    colors = ["crimson" if x < PERIOD2_LAG1 else ("tab:green" if x >= SMOOTH_LAG1 else "tab:gray") for x in lag]
    bars = ax.bar(np.arange(n), lag, color=colors, edgecolor="black", lw=0.5)
    ax.axhline(PERIOD2_LAG1, color="crimson", ls="--", lw=1.0, label=f"period-2 threshold {PERIOD2_LAG1:+.1f}")
    ax.axhline(SMOOTH_LAG1, color="tab:green", ls="--", lw=1.0, label=f"smooth threshold {SMOOTH_LAG1:+.1f}")
    ax.axhline(0.0, color="0.3", lw=0.6)
    for b, x in zip(bars, lag):
        ax.annotate(f"{x:+.2f}", (b.get_x() + b.get_width() / 2, x), xytext=(0, 3 if x >= 0 else -11),
                    textcoords="offset points", ha="center", fontsize=8)
    ax.set_xticks(np.arange(n), [f"d{i + 1}\nstd {ev.std[i]:.2g}" for i in range(n)], fontsize=8)
    ax.set_ylim(-1.15, 1.15)
    ax.set_xlabel("SVD direction of the window (largest singular value first); std of each projection in signal units")
    ax.set_ylabel("lag-1 correlation coefficient [-]")
    ax.set_title(f"lag-1 per direction of {diagnosis.signal}, t in [{diagnosis.window[0]:.2f}, "
                 f"{diagnosis.window[1]:.2f}] s: {diagnosis.verdict}")
    ax.grid(True, axis="y", alpha=0.3)
    _legend(ax, below=True)
    return _save(fig, out_dir, "lag1")


#: Figure key -> (function, needs the diagnosis). Report order.
FIGURES: dict[str, tuple[Callable[..., Path], bool]] = {
    "pose_errors": (pose_errors_figure, False),
    "pointing": (pointing_figure, False),
    "coverage": (coverage_figure, False),
    "conditioning": (conditioning_figure, False),
    "stability": (stability_figure, False),
    "actuators": (actuator_figure, False),
    "bus_rate": (bus_rate_figure, True),
    "lag1": (lag1_figure, True),
}

__all__ = [
    "DPI",
    "FIGURES",
    "FILE_NAMES",
    "FigureUnavailable",
    "ZOOM_STEPS",
    "actuator_figure",
    "atomic_write",
    "bus_rate_figure",
    "conditioning_figure",
    "coverage_figure",
    "lag1_figure",
    "pointing_figure",
    "pose_errors_figure",
    "stability_figure",
]
