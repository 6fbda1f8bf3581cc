"""Where does a step cross its damping law's limit? ``dt * mu_max`` over a mission and over the arm.

The limit is the law's own (``DampingLaw.stability_limit``: 2 for explicit damping, 2 N for N
explicit substeps, none for the implicit laws on their model).

``mu_max = max eig(M_breve^-1 D_breve)`` depends on the configuration (through M_breve) and on
the gains after the conditioning ramp (through D_breve). Two views:

* along a run: the logged ``dt_mu_max`` against time and ``s_min_G``;
* over sampled arm configurations: joint angles drawn uniformly in [-pi, pi) (seeded
  ``numpy.random.Generator``), bus at the identity, rates rebuilt with the spec's gains.

Both are tabulated against bins of ``s_min_G`` and drawn as one figure (Agg backend).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import eigh

from breve.control import CoordinatedController
from breve.control.digital import damping_law
from breve.dynamics import circumcentroidal
from breve.model import robot_from_spec

S_MIN_BINS = (0.0, 0.01, 0.025, 0.05, 0.1, 0.2, np.inf)


@dataclass(frozen=True)
class StabilitySamples:
    """Damping rates over a set of states.

    Attributes:
        source: "configurations" or "run".
        s_min_G: (n,) smallest singular value of Gamma.
        mu_max: (n,) fastest damping rate [1/s].
        dt: the step judged [s].
        damping: the spec's ``controller.damping``.
        limit: that law's stability limit on ``dt * mu`` (``DampingLaw.stability_limit``; inf for
            the implicit laws).
        t: (n,) time [s] for a run, None for sampled configurations.
    """

    source: str
    s_min_G: np.ndarray
    mu_max: np.ndarray
    dt: float
    damping: str
    limit: float
    t: np.ndarray | None = None

    @property
    def explicit(self) -> bool:
        """True when the law has a stability limit (it samples its damping explicitly)."""
        return bool(np.isfinite(self.limit))

    @property
    def dt_mu_max(self) -> np.ndarray:
        return self.dt * self.mu_max

    @property
    def critical_dt(self) -> np.ndarray:
        """The law's critical period per state [s] (``limit / mu_max``; inf without a limit)."""
        with np.errstate(divide="ignore"):
            return self.limit / self.mu_max

    def table(self) -> list[dict]:
        """One row per s_min_G bin: count, median and max dt*mu_max, min dt*, fraction above the law's limit."""
        rows = []
        for lo, hi in zip(S_MIN_BINS[:-1], S_MIN_BINS[1:]):
            m = (self.s_min_G >= lo) & (self.s_min_G < hi)
            if not m.any():
                continue
            x = self.dt_mu_max[m]
            rows.append({"s_min_G": f"[{lo:g}, {hi:g})", "n": int(m.sum()), "dt_mu_max_median": float(np.median(x)),
                         "dt_mu_max_max": float(x.max()), "critical_dt_min": float(self.critical_dt[m].min()),
                         "frac_above_limit": float((x > self.limit).mean())})
        return rows

    def summary(self) -> dict:
        above = self.dt_mu_max > self.limit
        out = {"source": self.source, "dt": self.dt, "n": int(len(self.mu_max)), "damping": self.damping,
               "stability_limit": self.limit, "dt_mu_max_max": float(self.dt_mu_max.max()),
               "critical_dt_min": float(self.critical_dt.min()), "frac_above_limit": float(above.mean()),
               "bins": self.table()}
        if self.t is not None and above.any():
            out["first_crossing_t"] = float(self.t[np.argmax(above)])
        return out


def sample_configurations(spec, n: int = 400, seed: int = 0, robot=None) -> StabilitySamples:
    """mu_max over ``n`` random arm configurations with the spec's gains (after the ramp)."""
    robot = robot or robot_from_spec(spec.robot)
    rng = np.random.default_rng(seed)
    ctrl = CoordinatedController.of(spec, robot)
    data = robot.create_data()
    s_min, mu = np.empty(n), np.empty(n)
    v = np.zeros(robot.nv)
    for i in range(n):
        q = robot.q_nominal.copy()
        q[7:] = rng.uniform(-np.pi, np.pi, robot.n_arm)
        dyn = circumcentroidal(robot, q, v, data)
        _, D, _ = ctrl.matrices_at(dyn)
        s_min[i] = dyn.s_min_G
        mu[i] = eigh(D, dyn.M_breve, eigvals_only=True)[-1] if not dyn.singular else np.inf
    keep = np.isfinite(mu)
    return StabilitySamples("configurations", s_min[keep], mu[keep], spec.controller.dt,
                            spec.controller.damping, damping_law(spec.controller).stability_limit)


def from_run(reader, dt: float) -> StabilitySamples:
    """The logged ``dt_mu_max`` of a run, as rates, judged against the run's own damping law."""
    from breve.spec import load_spec

    controller = load_spec(reader.spec).controller
    return StabilitySamples("run", np.asarray(reader.signal("s_min_G")), np.asarray(reader.signal("dt_mu_max")) / dt,
                            dt, controller.damping, damping_law(controller).stability_limit,
                            t=np.asarray(reader.signal("t")))


#: Drawing order of the map: the sampled configurations under the limit line, the run on top.
CONFIGURATION_ZORDER = 2
RUN_ZORDER = 4


def stability_map_plot(samples: list[StabilitySamples]):
    """The stability map as a :class:`~matplotlib.figure.Figure` (Agg canvas, not saved).

    Left: ``dt * mu_max`` [-] against ``s_min_G`` [-] on log axes with plain decimal ticks,
    the sampled configurations as small grey dots and a run's states on top of them
    (:data:`RUN_ZORDER` above :data:`CONFIGURATION_ZORDER`, orange crosses), the law's limit as a
    line (none for an implicit law). Right, for a run: ``dt * mu_max`` against time [s], the part
    past the limit shaded red; under an implicit law, the part past 2 shaded grey (stable, but
    the law flies less than a third of the specified damping rate there).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from breve.diagnostics.figures import plain_log_ticks

    run = next((s for s in samples if s.t is not None), None)
    fig = Figure(figsize=(12, 4.6) if run is not None else (7.5, 4.6), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2 if run is not None else 1, squeeze=False)[0]
    ax = axes[0]
    for s in samples:
        if s.t is None:
            ax.scatter(s.s_min_G, s.dt_mu_max, s=8, color="0.55", alpha=0.5, marker="o", lw=0,
                       zorder=CONFIGURATION_ZORDER, label=f"sampled configurations ({len(s.mu_max)})")
        else:
            ax.scatter(s.s_min_G, s.dt_mu_max, s=22, color="tab:orange", alpha=0.9, marker="x", lw=1.0,
                       zorder=RUN_ZORDER, label=f"this run ({len(s.mu_max)} steps)")
    limit = samples[0].limit
    shown = limit if np.isfinite(limit) else 2.0   # the level the figure keeps in view
    if np.isfinite(limit):
        ax.axhline(limit, color="crimson", lw=1.2, zorder=CONFIGURATION_ZORDER + 1,
                   label=f"{samples[0].damping} limit dt mu = {limit:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.autoscale_view()
    y0, y1 = ax.get_ylim()
    ax.set_ylim(min(y0, 0.9 * shown), max(y1, 1.1 * shown))   # the limit stays in view
    plain_log_ticks(ax.xaxis)
    plain_log_ticks(ax.yaxis)
    ax.set_xlabel("s_min(Gamma) [-]")
    ax.set_ylabel(f"dt * mu_max [-]  (dt = {samples[0].dt:g} s)")
    ax.set_title("damping stability number vs conditioning")
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=3, frameon=False)
    if run is not None:
        ax2 = axes[1]
        ax2.plot(run.t, run.dt_mu_max, lw=0.8, color="tab:orange", label="this run")
        if run.explicit:
            ax2.axhline(run.limit, color="crimson", lw=1.2, label=f"{run.damping} limit dt mu = {run.limit:g}")
            ax2.fill_between(run.t, run.limit, run.dt_mu_max, where=run.dt_mu_max > run.limit, color="crimson",
                             alpha=0.2, label=f"past the {run.damping} limit")
        else:  # stable there: the number says how much of the specified damping the law gives up
            ax2.fill_between(run.t, 2.0, run.dt_mu_max, where=run.dt_mu_max > 2.0, color="0.6", alpha=0.25,
                             label=f"past 2: stable ({run.damping}), damping lost")
        ax2.set_xlabel("t [s]")
        ax2.set_ylabel("dt * mu_max [-]")
        ax2.set_title("along the mission")
        ax2.grid(True, alpha=0.3)
        ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.16), ncol=2, frameon=False)
    return fig


def stability_figure(samples: list[StabilitySamples], path: Path) -> Path:
    """Write :func:`stability_map_plot` of ``samples`` to ``path`` (PNG, temp name then rename)."""
    fig = stability_map_plot(samples)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png")
    tmp.replace(path)
    return path


def period_map_figure(along, path: Path) -> Path:
    """The closed-loop period map's spectral radius [-] along the planned path
    (:func:`breve.diagnostics.period_map.path_period_maps`) against the fraction of the path, one
    marker per point coloured by the task of its largest multiplier, the unit circle's 1 as a
    line; written to ``path`` (PNG, temp name then rename)."""
    return _radius_figure(100 * along.fraction, along.radius, along.task, "planned path [%]",
                          "the loop as flown, along the path (closed-loop period map)", path)


def flown_period_map_figure(flown, path: Path) -> Path:
    """As :func:`period_map_figure`, on the states of a run re-flown
    (:func:`breve.diagnostics.flown_maps.flown_period_maps`) against the mission time [s]."""
    return _radius_figure(flown.t, flown.radius, flown.task, "t [s]",
                          "the loop on its flown states (closed-loop period map)", path)


def _radius_figure(x: np.ndarray, radius: np.ndarray, task, xlabel: str, title: str, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.0, 3.6), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    for name in dict.fromkeys(task):
        idx = [i for i, t in enumerate(task) if t == name]
        ax.plot(x[idx], radius[idx], "o", ms=4, label=name)
    ax.axhline(1.0, color="crimson", lw=1.0, label="1: unstable above")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("spectral radius of the period map")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    fig.savefig(tmp, format="png")
    tmp.replace(path)
    return path
