"""Reductions and the scorecard, against answers known in closed form."""

from __future__ import annotations

import json

import numpy as np
import pytest

from breve.metrics import Gate, MetricsError, compute_scorecard, per_step_scalar, reduce
from breve.runlog import RunWriter, open_run
from breve.spec.schema import GateSpec

RAMP = np.arange(101.0)   # 0, 1, ..., 100


@pytest.mark.parametrize("reduction, threshold, value", [
    ("mean", None, 50.0),
    ("rms", None, np.sqrt(np.mean(RAMP ** 2))),   # = sqrt(100 * 201 / 6) = 57.88...
    ("p99", None, 99.0),                         # linear interpolation: index 0.99 * 100 = 99
    ("max", None, 100.0),
    ("min", None, 0.0),
    ("final", None, 100.0),
    ("frac_below", 10.0, 10 / 101),              # strict: 0..9
    ("frac_above", 90.0, 10 / 101),              # strict: 91..100
    ("frac_below", 0.0, 0.0),
    ("frac_above", 100.0, 0.0),
])
def test_reductions_of_a_ramp(reduction, threshold, value):
    assert reduce(RAMP, reduction, threshold) == pytest.approx(value, rel=1e-15, abs=0)


def test_rms_closed_form_and_p99_interpolates():
    assert reduce(RAMP, "rms") == pytest.approx(np.sqrt(100 * 201 / 6), rel=1e-15)
    assert reduce(np.array([0.0, 10.0]), "p99") == pytest.approx(9.9, rel=1e-15)


def test_reduction_errors():
    with pytest.raises(MetricsError, match="empty window"):
        reduce(np.zeros(0), "mean")
    with pytest.raises(MetricsError, match="needs a threshold"):
        reduce(RAMP, "frac_below")
    with pytest.raises(MetricsError, match="unknown reduction 'median'"):
        reduce(RAMP, "median")


def test_vectors_are_reduced_on_their_norm():
    v = np.array([[3.0, 4.0], [6.0, 8.0], [0.0, 0.0]])
    np.testing.assert_array_equal(per_step_scalar(v), [5.0, 10.0, 0.0])
    np.testing.assert_array_equal(per_step_scalar(np.array([[-2.0], [3.0]])), [2.0, 3.0])
    m = np.ones((2, 3, 3))
    np.testing.assert_array_equal(per_step_scalar(m), [3.0, 3.0])   # Frobenius
    np.testing.assert_array_equal(per_step_scalar(np.array([-1.0, 2.0])), [-1.0, 2.0])   # scalar: as is
    card = compute_scorecard({"e": v}, None, [{"name": "e_max", "signal": "e", "reduction": "max"}], 0.0)
    assert card.row("e_max").value == 10.0


def _gate(**kw):
    base = {"name": "g", "signal": "x", "reduction": "max", "op": "<", "limit": 1.0, "unit": "m", "label": "x peak"}
    return {**base, **kw}


@pytest.mark.parametrize("op, limit, passed", [
    ("<", 5.0, False), ("<=", 5.0, True), (">", 5.0, False), (">=", 5.0, True),
    ("<", 5.0 + 1e-12, True), (">", 5.0 - 1e-12, True),
])
def test_gate_at_its_boundary_follows_its_op(op, limit, passed):
    x = np.array([0.0, 5.0, 1.0])
    card = compute_scorecard({"x": x}, None, [_gate(op=op, limit=limit)], 0.0)
    row = card.row("g")
    assert row.value == 5.0 and row.passed is passed and card.passed is passed
    assert row.status == ("pass" if passed else "fail")


def test_window_excludes_early_steps():
    t = np.arange(10) * 1.0                  # [s]
    x = np.where(t < 4, 100.0, t)            # a startup transient, then 4..9
    gates = [_gate(name="peak", reduction="max", op="<", limit=10.0),
             _gate(name="first", reduction="final"), _gate(name="mean", reduction="mean", op=None, limit=None)]
    card = compute_scorecard({"x": x, "t": t}, None, gates, window_start=4.0)   # t taken from signals
    assert card.row("peak").value == 9.0 and card.row("peak").passed
    assert card.row("first").value == 9.0
    assert card.row("mean").value == pytest.approx(6.5, rel=1e-15)
    assert card.row("mean").passed is None and card.row("mean").status == "report"
    w = card.window
    assert (w.start, w.n_steps, w.n_total, w.t_first, w.t_last) == (4.0, 6, 10, 4.0, 9.0)
    whole = compute_scorecard({"x": x}, t, gates, window_start=0.0)
    assert whole.row("peak").value == 100.0 and not whole.passed
    masked = compute_scorecard({"x": x}, None, gates, 0.0, mask=t >= 8)
    assert masked.row("mean").value == 8.5 and masked.window.start is None and masked.window.n_steps == 2


def test_missing_signal_is_na_not_a_crash():
    gates = [_gate(name="coverage", signal="coverage", reduction="final", op=">=", limit=0.95, unit=""),
             _gate(name="p99", signal="x", reduction="p99", op=None, limit=None)]
    card = compute_scorecard({"x": RAMP}, None, gates, 0.0)
    row = card.row("coverage")
    assert row.status == "n/a" and row.value is None and row.passed is None
    assert "coverage" in row.note and "not in the log" in row.note
    assert card.row("p99").value == 99.0
    # A gated n/a row does not pass: a misspelt signal cannot hide a failure.
    assert not card.passed and card.n_na == 1 and card.n_failed == 0
    assert "N/A" in card.render()


def test_empty_window_and_non_finite_window():
    t = np.arange(5.0)
    empty = compute_scorecard({"x": t}, t, [_gate()], window_start=10.0)
    assert empty.row("g").status == "n/a" and "no step" in empty.row("g").note and empty.window.n_steps == 0
    bad = compute_scorecard({"x": np.array([0.0, np.nan])}, None, [_gate(), _gate(name="r", op=None, limit=None)], 0.0)
    assert bad.row("g").status == "fail" and bad.row("g").value is None and not bad.passed
    assert bad.row("r").status == "n/a"
    json.dumps(bad.to_json(), allow_nan=False)


def test_gate_specs_and_dicts_are_accepted_and_checked():
    spec = GateSpec(name="near_singular", signal="s", reduction="frac_below", threshold=0.025,
                    op="<=", limit=0.5, unit="", label="fraction near singular")
    s = np.array([0.01, 0.02, 0.03, 0.04])
    card = compute_scorecard({"s": s}, None, [spec, Gate("s_min", "s", "max")], 0.0)
    assert card.row("near_singular").value == 0.5 and card.row("near_singular").passed
    assert card.row("s_min").value == 0.04
    for bad, match in [
        (_gate(reduction="median"), "unknown reduction"),
        (_gate(reduction="frac_below"), "needs a finite threshold"),
        (_gate(op="=="), "op must be one of"),
        (_gate(limit=None), "both op and limit"),
        ({**_gate(), "treshold": 1.0}, "unknown keys"),
        ({"name": "g", "signal": "x"}, "missing"),
    ]:
        with pytest.raises(MetricsError, match=match):
            compute_scorecard({"x": s}, None, [bad], 0.0)


def test_length_mismatch_and_missing_time_raise():
    with pytest.raises(MetricsError, match="has 3 steps, the window has 4"):
        compute_scorecard({"x": np.zeros(3)}, np.arange(4.0), [_gate()], 0.0)
    with pytest.raises(MetricsError, match="needs a time"):
        compute_scorecard({"x": np.zeros(3)}, None, [_gate()], 1.0)


def test_json_is_stable_and_documented():
    t = np.arange(4.0)
    gates = [_gate(name="peak", op="<=", limit=3.0), _gate(name="cov", signal="coverage", op=None, limit=None)]
    card = compute_scorecard({"x": t, "t": t}, None, gates, window_start=1.0)
    expected = {
        "passed": True, "n_gated": 1, "n_failed": 0, "n_na": 1,
        "window": {"start": 1.0, "n_steps": 3, "n_total": 4, "t_first": 1.0, "t_last": 3.0},
        "rows": [
            {"name": "peak", "label": "x peak", "signal": "x", "reduction": "max", "threshold": None,
             "value": 3.0, "unit": "m", "op": "<=", "limit": 3.0, "passed": True, "status": "pass", "note": "",
             "window_start": 1.0},
            {"name": "cov", "label": "x peak", "signal": "coverage", "reduction": "max", "threshold": None,
             "value": None, "unit": "m", "op": None, "limit": None, "passed": None, "status": "n/a",
             "note": "signal 'coverage' is not in the log", "window_start": None},
        ],
    }
    assert card.to_json() == expected
    text = json.dumps(card.to_json(), allow_nan=False)
    assert text == json.dumps(compute_scorecard({"x": t, "t": t}, None, gates, 1.0).to_json(), allow_nan=False)
    assert list(card.to_json()) == ["passed", "n_gated", "n_failed", "n_na", "window", "rows"]


def test_render_and_table():
    card = compute_scorecard({"x": RAMP}, None, [_gate(op="<", limit=200.0)], 0.0)
    text = card.render()
    assert "x peak" in text and "100" in text and "< 200" in text and "PASS" in text
    assert card.to_table().row_count == 1


def test_scorecard_from_a_run_reader(tmp_path):
    dt = 0.5
    with RunWriter(tmp_path / "run", {"dt": dt}, {}, segment_steps=7) as w:
        for k in range(20):
            w.append({"t": k * dt, "pe_err": np.array([0.0, 0.0, k / 100]), "s_min_J": 0.01 * k})
    run = open_run(tmp_path / "run")
    gates = [GateSpec(name="camera_position_error_p99", signal="pe_err", reduction="p99", op="<", limit=0.2,
                      unit="m", label="camera position error, 99th percentile"),
             GateSpec(name="near_singular_fraction", signal="s_min_J", reduction="frac_below", threshold=0.025,
                      unit="", label="fraction of steps with s_min_J below 0.025"),
             GateSpec(name="coverage", signal="coverage", reduction="final", unit="")]
    card = compute_scorecard(run, None, gates, window_start=5.0)   # t from the run's "t" signal
    assert card.window.n_steps == 10 and card.window.t_first == 5.0
    # p99 over k = 10..19 of k/100: 0.10 + 0.99 * 0.09
    assert card.row("camera_position_error_p99").value == pytest.approx(0.1891, rel=1e-12)
    assert card.row("near_singular_fraction").value == 0.0
    assert card.row("coverage").status == "n/a"
    assert card.passed   # the n/a row is report-only
