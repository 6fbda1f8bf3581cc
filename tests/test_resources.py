"""Mission resources (breve.sim.resources): propellant and delta-v against the rocket equation,
wheel momentum against the integral of the wheel torque, and the logged values of a short
reference mission against an independent recomputation from its logged thrust."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import breve
from breve.runlog import RunReader
from breve.sim import _resources
from breve.sim.resources import G0, ResourceTracker
from tolerance import within

SPECS = Path(__file__).resolve().parents[1] / "specs"


def test_constant_thrust_follows_the_rocket_equation():
    m0, isp, dt, n = 15.68, 220.0, 0.03, 20_000
    tr = ResourceTracker(m0, isp, dt)
    f = np.array([0.0, 2.0, 0.0])  # one axis: per-axis impulse = |f| impulse
    for _ in range(n):
        tr.update(f, np.zeros(3), np.zeros(3))
    c = isp * G0
    m_p = 2.0 * n * dt / c                                   # dm/dt = -|f| / (Isp g0), constant
    within("propellant vs |f| t / (Isp g0)", abs(tr.propellant - m_p) / m_p, 1e-11, 4.3e-13)
    m1 = m0 - m_p
    within("delta-v vs Isp g0 ln(m0/m1)", abs(tr.delta_v - c * math.log(m0 / m1)) / tr.delta_v, 1e-12, 5.1e-15)
    m_p_rocket = m0 * (1.0 - math.exp(-tr.delta_v / c))
    within("propellant vs m0 (1 - exp(-dv / (Isp g0)))", abs(tr.propellant - m_p_rocket) / m_p, 1e-11, 4.3e-13)
    within("impulse = |f| t", abs(tr.impulse - 2.0 * n * dt) / tr.impulse, 1e-11, 5.1e-13)
    assert tr.impulse_axes == tr.impulse
    assert tr.record()["wheel_momentum_fraction"] == 0.0  # no capacity: nothing used of it


def test_diagonal_thrust_burns_per_axis():
    tr = ResourceTracker(10.0, 100.0, 0.1)
    tr.update(np.array([1.0, -1.0, 1.0]), np.zeros(3), np.zeros(3))
    within("per-axis impulse", abs(tr.impulse_axes - 0.3), 1e-15, 5.6e-17)
    within("norm impulse", abs(tr.impulse - 0.1 * math.sqrt(3.0)), 1e-15, 0.0)
    within("propellant from the per-axis impulse", abs(tr.propellant - 0.3 / (100.0 * G0)) / tr.propellant,
           1e-12, 1.8e-16)
    # delta-v from the norm, mass from the per-axis burn: (|f| / sum|f_i|) Isp g0 ln(m0 / m1)
    c = 100.0 * G0
    dv = c / math.sqrt(3.0) * -math.log1p(-0.3 / c / 10.0)
    within("delta-v of a diagonal burn", abs(tr.delta_v - dv) / dv, 1e-13, 0.0)
    within("delta-v ~ |f| dt / m0", abs(tr.delta_v - 0.1 * math.sqrt(3.0) / 10.0) / tr.delta_v, 3e-5, 1.5e-5)


def test_wheel_momentum_integrates_a_constant_torque_with_the_bus_at_rest():
    dt, n = 0.03, 1000
    tr = ResourceTracker(15.68, 220.0, dt)
    tau = np.array([0.01, -0.02, 0.005])
    for _ in range(n):
        tr.update(np.zeros(3), tau, np.zeros(3))
    h = tr.wheel_momentum_B
    within("h_w = -tau t", np.max(np.abs(h + tau * n * dt)) / np.max(np.abs(tau * n * dt)), 1e-12, 2.4e-15)
    assert tr.record()["wheel_momentum_max_axis"] == pytest.approx(0.02 * n * dt, rel=1e-12)
    assert tr.propellant == 0.0 and tr.delta_v == 0.0


def test_wheel_momentum_turns_with_a_spinning_bus():
    dt, n = 0.03, 10_000
    tr = ResourceTracker(15.68, 220.0, dt, wheel_capacity=0.05)
    tr.update(np.zeros(3), np.array([-0.3, 0.0, -0.4]), np.zeros(3))  # h_w = (0.009, 0, 0.012), |h| 0.015
    h0 = tr.wheel_momentum_B
    omega = np.array([0.2, -0.5, 1.3])  # |omega| dt = 0.042: the closed-form branch
    for _ in range(n):
        tr.update(np.zeros(3), np.zeros(3), omega)
    h = tr.wheel_momentum_B
    within("|h_w| conserved under zero torque", abs(np.linalg.norm(h) - np.linalg.norm(h0)) / np.linalg.norm(h0),
           1e-12, 8.6e-14)
    within("h_w . omega conserved", abs(h @ omega - h0 @ omega) / (np.linalg.norm(h0) * np.linalg.norm(omega)),
           1e-12, 3.3e-15)
    # dh/dt = -omega x h: h turns by -|omega| t about omega (Rodrigues)
    w = np.linalg.norm(omega)
    k, th = omega / w, -w * n * dt
    expect = h0 * math.cos(th) + np.cross(k, h0) * math.sin(th) + k * (k @ h0) * (1 - math.cos(th))
    within("h_w vs the rotated h_w(0)", np.linalg.norm(h - expect) / np.linalg.norm(h0), 1e-11, 1.6e-13)
    # the series branch (|omega| dt < 1e-2) against the same closed form
    slow = ResourceTracker(15.68, 220.0, dt)
    slow.wheel_momentum_B = h0
    omega_s = omega / 100.0
    for _ in range(n):
        slow.update(np.zeros(3), np.zeros(3), omega_s)
    th = -w / 100.0 * n * dt
    expect = h0 * math.cos(th) + np.cross(k, h0) * math.sin(th) + k * (k @ h0) * (1 - math.cos(th))
    within("h_w vs the rotated h_w(0), series branch", np.linalg.norm(slow.wheel_momentum_B - expect)
           / np.linalg.norm(h0), 1e-12, 8.4e-15)
    rec = tr.record()
    assert rec["wheel_momentum_fraction"] == pytest.approx(np.max(np.abs(h)) / 0.05, rel=1e-15)


def test_wheel_step_under_torque_and_rate_matches_a_fine_integration():
    dt = 0.03
    tau, omega = np.array([0.01, -0.02, 0.005]), np.array([0.4, 0.9, -1.1])
    h0 = np.array([0.01, 0.02, -0.03])
    h = _resources.wheel_step(h0, tau, omega, dt)
    x, m = h0.copy(), 2000  # RK4 at dt / 2000
    f = lambda y: -tau - np.cross(omega, y)  # noqa: E731
    for _ in range(m):
        s = dt / m
        k1 = f(x); k2 = f(x + s / 2 * k1); k3 = f(x + s / 2 * k2); k4 = f(x + s * k3)  # noqa: E702
        x = x + s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    within("exact wheel step vs fine RK4", np.linalg.norm(h - x) / np.linalg.norm(h0), 1e-13, 1.5e-15)


def test_short_reference_mission_logs_resources(tmp_path):
    result = breve.run(SPECS / "inspection_ideal.yaml", out=tmp_path / "run",
                       overrides=["simulation.duration=20", "simulation.termination=duration",
                                  "inspection.enabled=false"])
    assert result.status == "complete"
    log = RunReader(tmp_path / "run")
    f = np.asarray(log.signal("thrust_B"), dtype=float)
    t = np.asarray(log.signal("t"), dtype=float)
    dt = 0.03
    assert len(t) == len(f) == 666
    # independent recomputation: mass after each period from the per-axis burn, then
    # int |f| / m dt by the trapezoid rule on the mass at the period's ends
    c = 220.0 * G0
    m0 = breve.model.load_robot("ur3_box").mass
    m_end = m0 - np.cumsum(np.abs(f).sum(axis=1)) * dt / c
    m_start = np.concatenate([[m0], m_end[:-1]])
    fn = np.linalg.norm(f, axis=1)
    dv = np.cumsum(fn * dt * 0.5 * (1.0 / m_start + 1.0 / m_end))
    logged = np.asarray(log.signal("delta_v"), dtype=float)
    within("logged delta-v vs recomputed int |f|/m dt", np.max(np.abs(logged - dv)) / dv[-1], 1e-12, 8.8e-16)
    within("logged impulse vs sum |f| dt", abs(log.signal("impulse")[-1] - fn.sum() * dt) / (fn.sum() * dt),
           1e-12, 1.3e-16)
    within("logged propellant vs the per-axis burn", abs(log.signal("propellant")[-1] - (m0 - m_end[-1]))
           / (m0 - m_end[-1]), 1e-11, 5.1e-13)
    # the wheels: dh/dt = -tau - omega x h from the logged torque and rate (held over each
    # period), by RK4 at dt / 4
    tau = np.asarray(log.signal("wheel_torque_B"), dtype=float)
    omega = np.asarray(log.signal("omega_b"), dtype=float)
    h = np.asarray(log.signal("wheel_momentum_B"), dtype=float)
    x, err, s = np.zeros(3), 0.0, dt / 4
    for k in range(len(t)):
        f = lambda y, k=k: -tau[k] - np.cross(omega[k], y)  # noqa: E731
        for _ in range(4):
            k1 = f(x); k2 = f(x + s / 2 * k1); k3 = f(x + s / 2 * k2); k4 = f(x + s * k3)  # noqa: E702
            x = x + s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        err = max(err, np.max(np.abs(h[k] - x)))
    within("logged wheel momentum vs RK4 of the logged torque and rate", err / np.abs(h).max(), 1e-12, 3.2e-15)
    # -int tau dt alone misses the gyroscopic term by far more than that
    assert np.max(np.abs(h[-1] + tau.sum(axis=0) * dt)) > 0.01 * np.max(np.abs(h[-1]))
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    rows = {r["name"]: r for r in summary["scorecard"]["rows"]}
    for name, value in (("delta_v_total", logged[-1]), ("propellant_total", log.signal("propellant")[-1]),
                        ("impulse_total", log.signal("impulse")[-1]),
                        ("wheel_momentum_max", np.linalg.norm(h, axis=1).max())):
        assert rows[name]["status"] == "report"
        assert rows[name]["value"] == pytest.approx(float(value), rel=1e-12)
    cap = rows["wheel_momentum_capacity"]   # gated: under 1 (the short run's wheels are past it)
    assert cap["op"] == "<" and cap["limit"] == 1.0 and cap["status"] == ("pass" if cap["value"] < 1 else "fail")
    assert cap["value"] == pytest.approx(np.abs(h).max() / 0.05, rel=1e-12)
