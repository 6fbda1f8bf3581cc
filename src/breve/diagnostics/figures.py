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
- ``conditioning``: ``conditioning.png``: ``s_min_G`` (with the conditioning ramp's thresholds),
  ``s_min_J`` (with the reconstruction's Tikhonov onset) and the ramp ``gamma``, each on its own
  panel scaled to its own range;
- ``stability``: ``stability_number.png``: ``dt * mu_max`` with the run's damping law's limit and the
  region above it shaded;
- ``hardware``: ``bus_hardware.png``: on a bus with hardware, each wheel's momentum over its
  capacity, each thruster's on-time per period, and the propellant over its budget;
- ``bus_rate``: ``bus_rate_window.png``: ``omega_b`` over the diagnosis window and a ~60-step zoom
  with the diagnosed signal projected on its dominant direction (the period-2 alternation);
- ``lag1``: ``lag1_directions.png``: lag-1 correlation per SVD direction of the diagnosed signal;
- ``navigation``: ``navigation.png``: with ``navigation.enabled``, the attitude and CoM position
  estimates' errors per axis against the truth, inside the filters' own +-3 sigma bands.
"""

from __future__ import annotations

import io
import math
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
    "hardware": "bus_hardware.png",
    "bus_rate": "bus_rate_window.png",
    "lag1": "lag1_directions.png",
    "navigation": "navigation.png",
}
DPI = 100
ZOOM_STEPS = 60
_WIDE = (10.0, 4.6)   # 1000 x 460 px at 100 dpi
_COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown")
#: A conditioning signal whose range over the run is at most this fraction of its mean is called
#: essentially constant in its panel's title (the reference mission's s_min_G: 6.5e-5 on 0.0996).
CONSTANT_RELATIVE_RANGE = 1e-2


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


def _plain_number(value: float, _pos=None) -> str:
    """A tick value as a plain decimal (``0.0001``, ``3``, ``20``): no exponent, no ``10^k``."""
    return np.format_float_positional(float(value), precision=6, unique=True, trim="-")


def plain_log_ticks(axis) -> None:
    """Plain decimal tick labels on a log-scaled axis (``ax.xaxis`` or ``ax.yaxis``).

    Matplotlib's default labels a log axis ``10^k`` and, when it spans less than a decade, labels
    minor ticks ``3 x 10^0``. Here the major ticks are at 1, 2, 5 (or every integer, under a
    decade; also 1.5, 2.5, 3.5 under half a decade) times the powers of ten in view, labelled as
    plain decimals; minor ticks are unlabelled. Call it after the axis limits are final.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    decades = np.log10(hi / lo) if lo > 0 and np.isfinite(hi / lo) else np.inf
    if decades < 0.5:
        subs = (1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)
    elif decades < 1:
        subs = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)
    else:
        subs = (1.0, 2.0, 5.0) if decades <= 3 else (1.0,)
    axis.set_major_locator(LogLocator(base=10.0, subs=subs))
    axis.set_major_formatter(FuncFormatter(_plain_number))
    axis.set_minor_locator(LogLocator(base=10.0, subs=np.arange(2, 10) * 1.0))
    axis.set_minor_formatter(NullFormatter())


def _log_if_wide(ax, *ys: np.ndarray) -> bool:
    """Log y-scale (plain decimal ticks) when the positive values span more than two decades; the
    bottom is clipped at a tenth of the 1st percentile so an exact-zero start (t = 0) does not
    squash the plot. Returns whether the axis went log."""
    vals = np.concatenate([np.ravel(y) for y in ys])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size and vals.max() / vals.min() > 100:
        ax.set_yscale("log")
        ax.set_ylim(bottom=max(float(vals.min()), float(np.percentile(vals, 1)) / 10), top=float(vals.max()) * 2)
        plain_log_ticks(ax.yaxis)
        return True
    return False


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
    """``inspection (damping implicit, dt 0.03 s)``: the damping law as the spec names it
    (``controller.damping`` and its options); the manifest's step name only for a run that
    recorded no ``controller``."""
    m = reader.manifest
    name = m.get("name") or reader.path.name
    rec = m.get("controller") if isinstance(m.get("controller"), dict) else {}
    law = rec.get("damping") or _spec_get(reader, "controller", "damping")
    options = _spec_get(reader, "controller", "damping_options", default={}) or {}
    if law:
        opts = ", ".join(f"{k} {v}" for k, v in sorted(options.items())) if isinstance(options, dict) else ""
        what = f"damping {law}" + (f" ({opts})" if opts else "")
    else:
        what = str(m.get("integrator", "?"))
    return f"{name} ({what}, dt {m.get('dt', '?')} s)"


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


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x)


def _plain_ticks(axis) -> None:
    """Plain decimal tick labels (no offset, no ``1e-5 + 0.0996`` or ``3 x 10^0``) on a linear axis."""
    from matplotlib.ticker import ScalarFormatter

    fmt = ScalarFormatter(useOffset=False)
    fmt.set_scientific(False)
    axis.set_major_formatter(fmt)


def _level_panel(ax, t: np.ndarray, x: np.ndarray, name: str, color: str,
                 levels: list[tuple[float, str, str]]) -> dict:
    """One conditioning signal on its own axis, scaled to its own range.

    ``levels`` are (value, label, line style) thresholds the controller applies to it. A level
    within one signal range of the data is drawn inside the view; one further away would squash
    the signal to a flat line, so it is drawn off the view and named in a note at the panel's
    edge instead. Returns the panel's data (see :func:`conditioning_plot`).
    """
    finite = x[np.isfinite(x)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (float("nan"),) * 2
    mean = float(finite.mean()) if finite.size else float("nan")
    span = hi - lo
    constant = bool(finite.size) and span <= CONSTANT_RELATIVE_RANGE * max(abs(mean), 1e-300)
    ax.plot(t, x, lw=1.1, color=color, label=name)
    v_lo, v_hi = lo, hi
    shown, off = [], []
    for value, label, ls in levels:
        near = np.isfinite(span) and lo - span <= value <= hi + span and not constant
        if near:
            v_lo, v_hi = min(v_lo, value), max(v_hi, value)
            shown.append(label)
        else:
            off.append((value, label))
        ax.axhline(value, color="0.35", ls=ls, lw=1.0, label=f"{label} {value:g}")
    if np.isfinite(v_lo):
        pad = 0.15 * (v_hi - v_lo) if v_hi > v_lo else max(1e-3 * abs(mean), 1e-12)
        ax.set_ylim(v_lo - pad, v_hi + pad)
    _plain_ticks(ax.yaxis)
    notes = []
    below = [(v, lab) for v, lab in off if v < lo]
    above = [(v, lab) for v, lab in off if v > hi]
    if below:
        notes.append("off scale, below the view: " + ", ".join(f"{lab} {v:g}" for v, lab in below)
                     + f"; the signal stays {lo - max(v for v, _ in below):.3g} above")
    if above:
        notes.append("off scale, above the view: " + ", ".join(f"{lab} {v:g}" for v, lab in above)
                     + f"; the signal stays {min(v for v, _ in above) - hi:.3g} below")
    if constant:
        rel = 100.0 * span / abs(mean) if mean else 0.0
        title = f"{name}: essentially constant at {mean:.5g} (range {span:.2g}, {rel:.2g} % of it)"
    else:
        title = f"{name}: from {lo:.4g} to {hi:.4g} (range {span:.3g})"
    ax.set_title("\n".join([title, *notes]), fontsize=9, loc="left")
    ax.grid(True, alpha=0.3)
    _legend(ax)
    return {"min": lo, "max": hi, "range": span, "constant": constant,
            "levels_shown": shown, "levels_off_scale": [lab for _, lab in off]}


def conditioning_plot(reader) -> Figure:
    """The conditioning figure of a run, as a :class:`~matplotlib.figure.Figure` (not saved).

    Three panels sharing the time axis [s]: ``s_min_G`` (smallest singular value of Gamma [-])
    with the conditioning ramp's ``low``/``high`` thresholds (``controller.conditioning``),
    ``s_min_J`` (smallest singular value of the arm Jacobian J_e [-]) with the reconstruction's
    Tikhonov onset (``controller.reconstruction.onset``; the reduced plant applies it), and the
    ramp ``gamma`` [-] with its floor. Each singular value is scaled to its own range; a
    threshold far outside it is named at the panel's edge; a signal whose range is below
    :data:`CONSTANT_RELATIVE_RANGE` of its mean is called essentially constant in its title.

    ``fig.breve_data`` holds, per signal (``"s_min_G"``, ``"s_min_J"``), the min, max, range,
    whether it is essentially constant and which thresholds are in view / off scale.
    """
    s = _need(reader, "t", "s_min_G", "s_min_J", "gamma")
    t = s["t"]
    cond = _spec_get(reader, "controller", "conditioning", default={}) or {}
    rec = _spec_get(reader, "controller", "reconstruction", default={}) or {}
    plant = _spec_get(reader, "plant", "model")
    g_levels = [(float(cond[k]), f"ramp {k}", ls) for k, ls in (("high", "-."), ("low", ":"))
                if _is_number(cond.get(k))]
    j_levels = []
    if _is_number(rec.get("onset")):
        j_levels.append((float(rec["onset"]), "Tikhonov onset", "-."))
    fig = _new_figure((10.0, 8.2))
    ax_g, ax_j, ax_r = fig.subplots(3, 1, sharex=True)
    data = {"s_min_G": _level_panel(ax_g, t, s["s_min_G"], "s_min(Gamma) s_min_G", _COLORS[0], g_levels),
            "s_min_J": _level_panel(ax_j, t, s["s_min_J"], "s_min(J_e) s_min_J", _COLORS[1], j_levels)}
    ax_g.set_ylabel("s_min_G [-]")
    ax_j.set_ylabel("s_min_J [-]")
    # Where the thresholds come from, under the panels' legends.
    ax_g.text(1.01, 0.0, "gains scaled by gamma below ramp high,\nfloor at ramp low\n(controller.conditioning)",
              transform=ax_g.transAxes, fontsize=7.5, va="bottom", color="0.3")
    applies = "" if plant in (None, "reduced") else f"\n(the {plant} plant does not\nreconstruct: not applied)"
    ax_j.text(1.01, 0.0, "arm row Tikhonov-damped below\nthe onset (controller.\nreconstruction.onset)" + applies,
              transform=ax_j.transAxes, fontsize=7.5, va="bottom", color="0.3")
    gamma = s["gamma"]
    ax_r.plot(t, gamma, lw=1.2, color=_COLORS[3], label="conditioning ramp gamma")
    if _is_number(cond.get("floor")):
        ax_r.axhline(cond["floor"], color="0.35", ls=":", lw=1.0, label=f"ramp floor {cond['floor']:g}")
    ax_r.set_ylim(-0.05, 1.1)
    ax_r.set_ylabel("gamma [-]")
    ax_r.set_xlabel("time t [s]")
    g_min = float(np.nanmin(gamma))
    if g_min >= 1.0:
        note = "gamma = 1 throughout: the gains are never scaled down"
    else:
        note = f"gamma below 1 on {np.mean(gamma < 1.0):.1%} of steps, down to {g_min:.3g}"
    ax_r.set_title(f"conditioning ramp gamma(s_min_G): {note}", fontsize=9, loc="left")
    ax_r.grid(True, alpha=0.3)
    _legend(ax_r)
    fig.suptitle(f"conditioning: {_run_label(reader)}")
    fig.breve_data = data
    return fig


def conditioning_figure(reader, out_dir: Path) -> Path:
    """Write :func:`conditioning_plot` of the run to ``out_dir / conditioning.png``; returns the path."""
    return _save(conditioning_plot(reader), out_dir, "conditioning")


def run_damping_law(reader):
    """The damping law a run flew (``controller.damping`` of its own spec), or None if its spec
    cannot be read as a mission spec (a log written by hand)."""
    from breve.control.digital import damping_law
    from breve.errors import BreveError
    from breve.spec import load_spec

    try:
        return damping_law(load_spec(reader.spec).controller)
    except (BreveError, TypeError, ValueError):
        return None


def stability_plot(reader, law=None) -> Figure:
    """The damping stability figure of a run, as a :class:`~matplotlib.figure.Figure` (not saved).

    ``dt * mu_max`` [-] vs time [s] against the run's damping law's own stability limit
    (``law``, default the run's: :func:`run_damping_law`), the region above it shaded: 2 for
    explicit damping, 2 N for N explicit substeps; the implicit laws have none on their model
    (nothing shaded, the title says so). When the logged values span more than two decades (e.g.
    near a singularity) the y axis is logarithmic with plain decimal ticks (:func:`plain_log_ticks`).
    """
    s = _need(reader, "t", "dt_mu_max")
    t, x = s["t"], s["dt_mu_max"]
    law = run_damping_law(reader) if law is None else law
    limit = law.stability_limit if law is not None else math.inf
    damping = (reader.spec.get("controller") or {}).get("damping", "the run's")
    fig = _new_figure()
    ax = fig.add_subplot()
    ax.plot(t, x, lw=1.0, color=_COLORS[0], label="dt * mu_max (logged each step)", zorder=3)
    top = max(2.5 if math.isinf(limit) else 1.25 * limit, float(np.nanmax(x)) * 1.15)
    pos = x[np.isfinite(x) & (x > 0)]
    wide = bool(pos.size) and float(pos.max()) / float(pos.min()) > 100
    bottom = min(1.0, float(pos.min()) / 2) if wide else 0.0
    if math.isfinite(limit):
        ax.axhspan(limit, top, color="crimson", alpha=0.12, lw=0,
                   label=f"dt * mu_max > {limit:g}: {damping} damping unstable")
        ax.axhline(limit, color="crimson", lw=1.2, label=f"{damping} limit dt * mu_max = {limit:g}")
    if wide:
        ax.set_yscale("log")
    ax.set_ylim(bottom, top)
    if wide:
        plain_log_ticks(ax.yaxis)
    ax.set_xlabel("time t [s]")
    ax.set_ylabel("dt * mu_max [-]")
    if law is None:
        note = "\n(damping law unknown: no limit drawn)"
    elif math.isinf(limit):
        note = f"\n({damping} damping: no stability limit on its model)"
    else:
        note = f"\n({np.mean(x > limit):.0%} of steps past the limit)" if np.nanmax(x) > limit else ""
    ax.set_title(f"damping stability number: {_run_label(reader)}{note}")
    ax.grid(True, alpha=0.3)
    _legend(ax, below=True)
    return fig


def stability_figure(reader, out_dir: Path, law=None) -> Path:
    """Write :func:`stability_plot` of the run to ``out_dir / stability_number.png``; returns the path."""
    return _save(stability_plot(reader, law), out_dir, "stability")


def actuator_plot(reader) -> Figure:
    """Held reaction-wheel torque and thruster force per bus axis vs time, against their limits
    (``controller.base.torque_limit``, ``thrust_limit``, both per axis), with the whole-log
    per-axis peak and margin in the title. The scorecard's ``wheel_torque_max`` is the peak of the
    norm over the three axes instead (between 1 and sqrt(3) times the per-axis peak): the title
    says "per-axis peak" so the two are not mistaken for one another."""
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
            ax.axhline(limit, color="crimson", lw=1.2, label=f"limit {limit:g} {unit} per axis (controller.base.{key})")
            titles.append(f"{what} per-axis peak {peak:.3g} {unit} = {peak / limit:.2f} of its limit")
        else:
            titles.append(f"{what} per-axis peak {peak:.3g} {unit} (no limit)")
        ax.set_ylabel(f"|{what}| per bus axis [{unit}]")
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel("time t [s]")
    axes[0].set_title(f"held actuator commands: {_run_label(reader)}\n" + "; ".join(titles))
    return fig


def actuator_figure(reader, out_dir: Path) -> Path:
    """Write :func:`actuator_plot` of the run to ``out_dir / actuator_margin.png``; returns the path."""
    fig = actuator_plot(reader)
    return _save(fig, out_dir, "actuators")


def hardware_plot(reader) -> Figure:
    """A bus with hardware (``bus.thrusters``, ``bus.wheels``) over the mission: each wheel's
    momentum ``J Omega`` over its capacity (the gate's 1 drawn), each thruster's firing (its
    on-time over the period, one row per thruster), and the propellant burnt over the budget."""
    s = _need(reader, "t", "wheel_momentum", "thruster_on_time", "wheel_momentum_fraction", "propellant_fraction")
    t = s["t"]
    dt = float(t[1] - t[0]) if t.size > 1 else 1.0
    wheels = _spec_get(reader, "bus", "wheels", default=None)
    from breve.hardware.layout import wheel_specs

    capacity = np.array([w.capacity for w in wheel_specs(_wheel_value(wheels))])
    h = s["wheel_momentum"].reshape(len(t), -1) / capacity
    on = s["thruster_on_time"].reshape(len(t), -1) / dt
    fig = _new_figure((10.0, 8.0))
    ax_h, ax_on, ax_p = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": (1.2, 1.4, 0.8)})
    for j in range(h.shape[1]):
        ax_h.plot(t, h[:, j], lw=0.9, color=_COLORS[j % len(_COLORS)], label=f"wheel {j}")
    for level in (-1.0, 1.0):
        ax_h.axhline(level, color="crimson", lw=1.2)
    peak = float(np.nanmax(np.abs(h))) if h.size else float("nan")
    ax_h.set_ylabel("J Omega / capacity")
    ax_h.set_title(f"bus hardware: {_run_label(reader)}\nwheels at most {peak:.3g} of their capacity (gate 1, red); "
                   f"thrusters' duty up to {float(np.nanmax(on.mean(axis=0))):.2f}")
    ax_h.grid(True, alpha=0.3)
    _legend(ax_h)
    ax_on.imshow(on.T, aspect="auto", interpolation="nearest", cmap="Greys", vmin=0.0, vmax=1.0,
                 extent=(float(t[0]), float(t[-1]) + dt, on.shape[1] - 0.5, -0.5))
    ax_on.set_ylabel("thruster (on-time / period)")
    ax_p.plot(t, s["propellant_fraction"], lw=1.0, color="tab:purple")
    ax_p.set_ylabel("propellant / budget")
    ax_p.grid(True, alpha=0.3)
    ax_p.set_xlabel("time t [s]")
    return fig


def _wheel_value(wheels):
    """``bus.wheels`` as the manifest's spec holds it ('reference' or a list of dicts)."""
    from breve.spec.bus_hardware import WheelSpec

    if wheels is None:
        raise FigureUnavailable("the run's bus has no wheels (bus.wheels)")
    return wheels if wheels == "reference" else [WheelSpec(**w) for w in wheels]


def hardware_figure(reader, out_dir: Path) -> Path:
    """Write :func:`hardware_plot` of the run to ``out_dir / bus_hardware.png``; returns the path."""
    return _save(hardware_plot(reader), out_dir, "hardware")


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
def navigation_figure(reader, out_dir: Path) -> Path:
    """The navigation estimates' errors (truth less estimate) per axis with the filters' +-3 sigma:
    attitude [arcsec] per bus axis, CoM position [mm] per world axis (runs with navigation)."""
    s = _need(reader, "t", "nav_attitude_error_B_deg", "nav_attitude_sigma_deg", "nav_position_error_W",
              "nav_position_sigma")
    t = s["t"]
    fig = _new_figure((10.0, 6.4))
    panels = (("nav_attitude_error_B_deg", "nav_attitude_sigma_deg", 3600.0, "attitude error [arcsec]", "bus"),
              ("nav_position_error_W", "nav_position_sigma", 1000.0, "CoM position error [mm]", "world"))
    axes = fig.subplots(2, 1, sharex=True)
    for ax, (err_name, sig_name, scale, ylabel, frame) in zip(axes, panels):
        e = s[err_name].reshape(len(t), 3) * scale
        sig = s[sig_name].reshape(len(t), 3) * scale
        inside = float(np.mean(np.abs(e) <= 3.0 * sig))
        for j, axis in enumerate("xyz"):
            color = _COLORS[j]
            ax.fill_between(t, -3.0 * sig[:, j], 3.0 * sig[:, j], color=color, alpha=0.12, lw=0)
            ax.plot(t, e[:, j], lw=0.8, color=color, label=f"{axis} ({frame})")
        ax.set_ylabel(ylabel)
        ax.set_title(f"{ylabel.split(' [')[0]}: {100 * inside:.1f} % of samples inside +-3 sigma (bands)")
        ax.grid(True, alpha=0.3)
        _legend(ax)
    axes[-1].set_xlabel("time t [s]")
    fig.suptitle(f"navigation estimates against the truth: {_run_label(reader)}")
    return _save(fig, out_dir, "navigation")


FIGURES: dict[str, tuple[Callable[..., Path], bool]] = {
    "pose_errors": (pose_errors_figure, False),
    "pointing": (pointing_figure, False),
    "coverage": (coverage_figure, False),
    "conditioning": (conditioning_figure, False),
    "stability": (stability_figure, False),
    "actuators": (actuator_figure, False),
    "hardware": (hardware_figure, False),
    "bus_rate": (bus_rate_figure, True),
    "lag1": (lag1_figure, True),
    "navigation": (navigation_figure, False),
}

__all__ = [
    "DPI",
    "FIGURES",
    "FILE_NAMES",
    "FigureUnavailable",
    "ZOOM_STEPS",
    "actuator_figure",
    "actuator_plot",
    "atomic_write",
    "bus_rate_figure",
    "conditioning_figure",
    "conditioning_plot",
    "hardware_figure",
    "hardware_plot",
    "coverage_figure",
    "lag1_figure",
    "plain_log_ticks",
    "pointing_figure",
    "pose_errors_figure",
    "stability_figure",
    "stability_plot",
    "run_damping_law",
]
