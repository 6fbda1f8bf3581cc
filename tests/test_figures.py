"""Report and stability figures read through their matplotlib objects (issue 14): the conditioning
panels scaled to their own range with the controller's thresholds, plain tick labels on log axes,
and the run drawn above the sampled configurations."""

from __future__ import annotations

import math

from pathlib import Path

import numpy as np
import pytest
from matplotlib.lines import Line2D

import breve
from breve.control import conditioning_ramp
from breve.diagnostics.figures import CONSTANT_RELATIVE_RANGE, conditioning_figure, conditioning_plot
from breve.runlog import RunWriter, open_run
from breve.sim.loop import StabilityWarning

SPECS = Path(__file__).resolve().parents[1] / "specs"
SHORT = ["simulation.duration=20", "simulation.termination=duration"]
COND = {"low": 0.01, "high": 0.05, "floor": 0.2}


@pytest.fixture(scope="module")
def legacy(tmp_path_factory):
    """20 s of the legacy explicit mission (dt mu_max 3.86 from the first step), ~1.5 s."""
    with pytest.warns(StabilityWarning):
        return open_run(breve.run(SPECS / "legacy_explicit.yaml", out=tmp_path_factory.mktemp("fig") / "legacy",
                                  overrides=SHORT).run_dir)


def _synthetic_conditioning(path: Path):
    """A run whose s_min_G sweeps 0.005 -> 0.105 -> 0.005 over 40 s, across both ramp thresholds;
    s_min_J = 0.8 s_min_G + 0.01 crosses the Tikhonov onset 0.025."""
    spec = {"name": "sweep", "controller": {"conditioning": COND, "reconstruction": {"onset": 0.025}},
            "plant": {"model": "reduced"}}
    with RunWriter(path, spec, {"name": "sweep", "dt": 0.1, "integrator": "explicit_euler"}) as w:
        for k in range(400):
            t = 0.1 * k
            g = 0.005 + 0.05 * (1.0 - np.cos(2.0 * np.pi * t / 40.0))
            w.append({"t": t, "s_min_G": g, "s_min_J": 0.8 * g + 0.01,
                      "gamma": conditioning_ramp(g, COND["low"], COND["high"], COND["floor"])})
    return open_run(path)


def _hlines(ax) -> dict[str, float]:
    """Label -> y of the horizontal lines of an axes."""
    return {ln.get_label(): float(ln.get_ydata()[0]) for ln in ax.get_lines()
            if len(set(np.ravel(ln.get_ydata()))) == 1 and len(ln.get_ydata()) == 2}


def test_conditioning_panels_each_scaled_to_their_own_range_and_say_when_constant(legacy, tmp_path):
    fig = conditioning_plot(legacy)
    fig.canvas.draw()   # tick labels are set at draw time
    ax_g, ax_j, ax_r = fig.axes
    assert [a.get_ylabel() for a in fig.axes] == ["s_min_G [-]", "s_min_J [-]", "gamma [-]"]
    for ax, name in ((ax_g, "s_min_G"), (ax_j, "s_min_J")):
        x = np.asarray(legacy.signal(name))
        lo, hi = float(x.min()), float(x.max())
        # Measured over these 20 s: s_min_G 0.09959, range 4.7e-6 (0.0048 % of it).
        assert hi - lo < CONSTANT_RELATIVE_RANGE * x.mean()
        y0, y1 = ax.get_ylim()
        assert y0 <= lo and hi <= y1
        assert y1 - y0 == pytest.approx(1.3 * (hi - lo), rel=1e-6)   # 15 % padding each side, no more
        d = fig.breve_data[name]
        assert d["constant"] and d["range"] == pytest.approx(hi - lo, rel=1e-12)
        assert "essentially constant" in ax.get_title("left") and f"range {hi - lo:.2g}" in ax.get_title("left")
        assert "off scale, below the view" in ax.get_title("left")   # the thresholds, 0.05 and below
        ticks = [t.get_text() for t in ax.yaxis.get_ticklabels() if t.get_text()]
        assert len(ticks) >= 3 and all(0.099 < float(t) < 0.1 for t in ticks)   # plain decimals, no offset
        assert ax.yaxis.get_offset_text().get_text() == ""
    assert _hlines(ax_g) == {"ramp high 0.05": 0.05, "ramp low 0.01": 0.01}
    assert _hlines(ax_j) == {"Tikhonov onset 0.025": 0.025}
    assert fig.breve_data["s_min_G"]["levels_off_scale"] == ["ramp high", "ramp low"]
    assert "gamma = 1 throughout" in ax_r.get_title("left")
    assert conditioning_figure(legacy, tmp_path) == tmp_path / "conditioning.png"


def test_conditioning_thresholds_in_view_when_the_signal_crosses_them(tmp_path):
    fig = conditioning_plot(_synthetic_conditioning(tmp_path / "sweep"))
    ax_g, ax_j, ax_r = fig.axes
    assert fig.breve_data["s_min_G"]["levels_shown"] == ["ramp high", "ramp low"]
    assert fig.breve_data["s_min_J"]["levels_shown"] == ["Tikhonov onset"]
    for ax, levels in ((ax_g, (0.01, 0.05)), (ax_j, (0.025,))):
        y0, y1 = ax.get_ylim()
        assert all(y0 < v < y1 for v in levels)
        assert "essentially constant" not in ax.get_title("left") and "off scale" not in ax.get_title("left")
    assert "from 0.005 to 0.105" in ax_g.get_title("left")
    # gamma < 1 wherever s_min_G < 0.05: 187 of the 400 samples.
    assert "gamma below 1 on 46.8% of steps, down to 0.2" in ax_r.get_title("left")
    assert any(isinstance(ln, Line2D) and ln.get_label() == "ramp floor 0.2" for ln in ax_r.get_lines())


# --------------------------------------------------------------------------------------------
# Stability: plain decimal ticks on log axes, the run above the configurations
# --------------------------------------------------------------------------------------------


def _tick_texts(axis) -> list[str]:
    """Every non-empty tick label (major and minor) of a drawn axis."""
    return [t.get_text() for t in [*axis.get_ticklabels(), *axis.get_ticklabels(minor=True)] if t.get_text()]


def _assert_plain(axis) -> list[float]:
    texts = _tick_texts(axis)
    for text in texts:
        assert "\\times" not in text and "^" not in text and "$" not in text and "e" not in text, texts
    return [float(t.replace("\u2212", "-")) for t in texts]


def test_stability_map_plain_log_ticks_and_the_run_on_top(legacy):
    from breve.diagnostics.stability_map import StabilitySamples, from_run, stability_map_plot

    rng = np.random.default_rng(3)
    s_min = 10.0 ** rng.uniform(-5, -1, 300)
    # Under a decade of dt mu (2.2-3.9, as the legacy map): matplotlib labelled this "3 x 10^0".
    configs = StabilitySamples("configurations", s_min, rng.uniform(2.2, 3.9, 300) / 0.03, 0.03, "explicit", 2.0)
    run = from_run(legacy, 0.03)
    fig = stability_map_plot([configs, run])
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
    xs, ys = _assert_plain(ax.xaxis), _assert_plain(ax.yaxis)
    assert {0.0001, 0.001, 0.01, 0.1} <= set(xs)
    assert {2.0, 2.5, 3.0, 3.5} <= set(ys)   # 0.34 decades in view
    by_label = {c.get_label().split(" (")[0]: c for c in ax.collections}
    conf, mine = by_label["sampled configurations"], by_label["this run"]
    limit = next(ln for ln in ax.get_lines() if ln.get_label().startswith("explicit limit"))
    assert mine.get_zorder() > limit.get_zorder() > conf.get_zorder()
    assert not np.allclose(mine.get_facecolor()[0], conf.get_facecolor()[0])   # a distinct colour
    assert len(mine.get_paths()[0].vertices) != len(conf.get_paths()[0].vertices)   # and marker
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert f"this run ({legacy.n_steps} steps)" in legend and "sampled configurations (300)" in legend


def test_stability_map_says_past_two_is_stable_under_implicit_damping(legacy):
    """The legacy run (explicit damping) shades its states past dt mu = 2 as past the limit; the
    same trace under an implicit law is shaded as stable there (it loses damping, not stability),
    and the run says which law it flew."""
    import dataclasses

    from breve.diagnostics.stability_map import from_run, stability_map_plot

    run = from_run(legacy, 0.03)
    assert run.damping == "explicit" and run.explicit
    assert run.limit == 2.0   # the law's own limit (DampingLaw.stability_limit)
    implicit = dataclasses.replace(run, damping="implicit", limit=math.inf)
    # three explicit substeps: limit 6, which the legacy trace (peak 3.86) stays under
    substeps = dataclasses.replace(run, damping="explicit_substeps", limit=6.0)
    labels, lines = {}, {}
    for name, samples in (("explicit", run), ("implicit", implicit), ("substeps", substeps)):
        ax = stability_map_plot([samples]).axes[1]
        labels[name] = [c.get_label() for c in ax.collections if c.get_paths()]   # shaded somewhere
        lines[name] = [ln.get_label() for ln in ax.get_lines() if "limit" in ln.get_label()]
    assert labels["explicit"] == ["past the explicit limit"]
    assert labels["implicit"] == ["past 2: stable (implicit), damping lost"]
    assert labels["substeps"] == [] and lines["substeps"] == ["explicit_substeps limit dt mu = 6"]
    assert lines["implicit"] == []   # no limit drawn for a law that has none on its model


def test_report_stability_figure_log_axis_only_when_wide_with_plain_ticks(legacy, tmp_path):
    from breve.diagnostics.figures import stability_plot

    fig = stability_plot(legacy)
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.get_yscale() == "linear" and "100% of steps past the limit" in ax.get_title()
    with RunWriter(tmp_path / "wide", {"name": "wide"}, {"name": "wide", "dt": 0.03}) as w:
        for k in range(300):   # dt mu from 0.05 to 50: three decades (a pass near a singularity)
            w.append({"t": 0.03 * k, "dt_mu_max": 0.05 * 10.0 ** (3.0 * k / 299)})
    fig = stability_plot(open_run(tmp_path / "wide"))
    fig.canvas.draw()
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    ys = _assert_plain(ax.yaxis)
    assert {0.1, 1.0, 10.0} <= set(ys)   # 3.4 decades in view: a tick per decade
    assert ax.get_ylim()[0] == pytest.approx(0.025) and ax.get_ylim()[1] == pytest.approx(57.5)
