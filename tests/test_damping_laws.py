"""breve.damping_laws: one shared suite over every registered integrator (R5, R6 of docs/reliability.md).

Every test named ``test_*(name)`` runs for each name in ``LAW_NAMES``; integrator-specific
facts (the seed's regime table for explicit Euler, IMEX = backward Euler, ...) are written against
the declared traits (``order``, ``implicit_damping``, ``stability_limit``) or in a per-name
table that must cover the registry, so a new integrator cannot slip past the suite.

Residuals are relative unless said otherwise; each bound is written next to the value measured
when it was set (max over the cases of the test, worst integrator).
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
import scipy.linalg as sla
from tolerance import within

from breve.errors import SpecError
from breve.damping_laws import (
    LAW_NAMES,
    ReducedDynamics,
    critical_step,
    get_damping_law,
    max_damping_rate,
    register,
    stability_number,
)
from breve.damping_laws.base import DampingLaw

NB = 9
SEED_DT_MU = 3.84  # dt mu_max at the nominal dt = 0.03 s, near-singular step (docs/seed_diagnosis.md)
SEED_MU = 128.0  # mu_max there [1/s] (dt* = 2 / 128 = 0.0156 s)


# -- problem factories ------------------------------------------------------------------------------


def _orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.standard_normal((n, n)))
    return Q * np.sign(np.diag(R))


def _spd(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    """Random SPD (n, n) with eigenvalues log-spread over exactly [lo, hi] (cond = hi / lo)."""
    eig = np.sort(10.0 ** rng.uniform(np.log10(lo), np.log10(hi), n))
    eig[0], eig[-1] = lo, hi
    Q = _orthogonal(rng, n)
    A = (Q * eig) @ Q.T
    return 0.5 * (A + A.T)


def _linear_system(seed: int = 5):
    """(M, D, K) of the 9-dof test problem: cond(M) = 1e4, D and K SPD (cond 10)."""
    rng = np.random.default_rng(seed)
    return _spd(rng, NB, 1.0, 1e4), _spd(rng, NB, 1.0, 10.0), _spd(rng, NB, 1.0, 10.0)


def _mu(M: np.ndarray, D: np.ndarray) -> np.ndarray:
    """Generalized eigenvalues of D u = mu M u, ascending (independent of the package's LAPACK call)."""
    return sla.eigh(D, M, eigvals_only=True)


def _damped(M, D, v, v_des=None, f=None, S=None) -> ReducedDynamics:
    zero = np.zeros(M.shape[0])
    return ReducedDynamics(M=M, D=D, f_explicit=zero if f is None else f, v=v,
                           v_des=zero if v_des is None else v_des, S=S)


def _one_step_matrix(integ: DampingLaw, M, D, dt) -> np.ndarray:
    """Damping-only one-step matrix P (e+ = P e), built by stepping the unit vectors."""
    eye = np.eye(M.shape[0])
    return np.column_stack([integ.step(_damped(M, D, eye[:, i]), dt) for i in range(M.shape[0])])


def _m_norm(M, e) -> float:
    return float(np.sqrt(e @ M @ e))


def _lag1(x: np.ndarray) -> float:
    """Lag-1 correlation ``corr(x_k, x_{k+1})`` (Pearson: each window with its own mean and norm).

    For a geometric sequence ``x_{k+1} = rho x_k`` it is ``sign(rho)`` exactly: +1 for a
    monotone or smooth signal, -1 for any sign alternation, decaying, undamped or growing. The
    textbook ACF estimator (one mean, lag-0 variance in the denominator) reads about rho for
    |rho| < 1 and about 1/rho for |rho| > 1 (-0.35 at the seed's rho = -2.84), so a "> -0.5"
    period-2 detector built on it would let a growing ripple through.
    """
    a, b = x[:-1] - x[:-1].mean(), x[1:] - x[1:].mean()
    return float(a @ b / math.sqrt((a @ a) * (b @ b)))


def _order_fit(dts, errors) -> tuple[float, np.ndarray]:
    """Log-log slope of error vs dt and the error ratios of successive halvings."""
    slope = np.polyfit(np.log(dts), np.log(errors), 1)[0]
    return float(slope), np.asarray(errors[:-1]) / np.asarray(errors[1:])


def _sweep_targets() -> np.ndarray:
    return np.logspace(-3.0, 6.0, 37)  # dt mu_max; 0.25-decade grid, never exactly 2 or 2N


# -- R5 of docs/reliability.md: convergence order --------------------------------------------------------

LEVELS = [32 * 2**j for j in range(6)]  # steps over T: 5 halvings


@pytest.mark.parametrize("name", LAW_NAMES)
def test_convergence_order_split_linear_system(name):
    """M y' = -D y - K y: D through the integrator, f_explicit = -K y re-evaluated each step (S = K).

    Reference expm(-M^-1 (D + K) T) y0. The log-log slope over 5 halvings is the declared order
    within 0.1, and every halving's error ratio lies in Drake's [2^p / 4, 4 2^p].
    """
    M, D, K = _linear_system()
    y0 = np.random.default_rng(6).standard_normal(NB)
    T = 1.0
    y_ref = sla.expm(-np.linalg.solve(M, D + K) * T) @ y0
    integ = get_damping_law(name)
    dts, errors = [], []
    for n in LEVELS:
        dt, y = T / n, y0
        for _ in range(n):
            y = integ.step(_damped(M, D, y, f=-K @ y, S=K), dt)
        dts.append(dt)
        errors.append(np.linalg.norm(y - y_ref) / np.linalg.norm(y_ref))
    slope, ratios = _order_fit(dts, errors)
    p = integ.order
    within(f"{name}: |order - {p}| (split system)", abs(slope - p), 0.1, measured=7.1e-3)
    assert np.all((ratios >= 2**p / 4) & (ratios <= 4 * 2**p)), f"{name}: halving ratios {ratios}"


@pytest.mark.parametrize("name", LAW_NAMES)
def test_convergence_order_closed_loop(name):
    """x' = e, M e' = -D e - K x stepped as in the controller: e+ = step(f = -K x, S = K), x+ = x + dt e+.

    This is the problem ``implicit_pd`` is built for (S is the derivative of -f_explicit in x).
    """
    M, D, K = _linear_system()
    rng = np.random.default_rng(7)
    x0, e0 = rng.standard_normal(NB), rng.standard_normal(NB)
    T = 2.0
    A_c = np.block([[np.zeros((NB, NB)), np.eye(NB)],
                    [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    z_ref = sla.expm(A_c * T) @ np.concatenate([x0, e0])
    integ = get_damping_law(name)
    dts, errors = [], []
    for n in LEVELS:
        dt, x, e = T / n, x0, e0
        for _ in range(n):
            e = integ.step(_damped(M, D, e, f=-K @ x, S=K), dt)
            x = x + dt * e
        dts.append(dt)
        errors.append(np.linalg.norm(np.concatenate([x, e]) - z_ref) / np.linalg.norm(z_ref))
    slope, ratios = _order_fit(dts, errors)
    p = integ.order
    within(f"{name}: |order - {p}| (closed loop)", abs(slope - p), 0.1, measured=2.5e-2)
    assert np.all((ratios >= 2**p / 4) & (ratios <= 4 * 2**p)), f"{name}: halving ratios {ratios}"


# -- one step against an exact oracle --------------------------------------------------------------
#
# The oracle solves each method's textbook form in exact rational arithmetic (the float inputs are
# exact binary fractions), so it carries no rounding and no conditioning. A float LU solve of the
# textbook form is not a usable reference at 1e-14 here: with cond(M) = 1e4 it is off by up to
# 7e-14 of |v| at small dt, while the increment form (M + dt D) dv = dt r the package solves is
# off by 4e-17 there (its error scales with |dv|, not |v|).


def _fr(x) -> np.ndarray:
    return np.vectorize(Fraction, otypes=[object])(np.asarray(x, dtype=float))


def _exact_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = A^-1 b for SPD A, Gaussian elimination without pivoting on object arrays of Fractions."""
    n = len(b)
    a = np.column_stack([A, b])
    for k in range(n):
        for i in range(k + 1, n):
            a[i, k:] = a[i, k:] - (a[i, k] / a[k, k]) * a[k, k:]
    x = np.empty(n, dtype=object)
    for i in reversed(range(n)):
        x[i] = (a[i, n] - a[i, i + 1:n] @ x[i + 1:]) / a[i, i]
    return x


def _exact_reference_step(name: str, sys: ReducedDynamics, dt: float) -> np.ndarray:
    """Each method's defining equation, solved exactly, rounded once to float."""
    M, D, f, v, vd = (_fr(a) for a in (sys.M, sys.D, sys.f_explicit, sys.v, sys.v_des))
    S = _fr(np.zeros_like(sys.M) if sys.S is None else sys.S)
    h = Fraction(dt)
    e = v - vd
    if name == "explicit_euler":  # M (v+ - v) = dt (f - D e)
        out = v + _exact_solve(M, h * (f - D @ e))
    elif name == "imex_euler":  # M (e+ - e) = dt (f - D e+): backward Euler in the damping
        out = vd + _exact_solve(M + h * D, M @ e + h * f)
    elif name == "implicit_pd":  # M (e+ - e) = dt (f - D e+ - dt S e+)
        out = vd + _exact_solve(M + h * D + h * h * S, M @ e + h * f)
    elif name == "explicit_euler_substeps":  # 10 forward Euler substeps, f frozen
        out = v
        for _ in range(10):  # each substep exact, rounded (exact throughout is 10x slower)
            out = _fr([float(x) for x in out + _exact_solve(M, (h / 10) * (f - D @ (out - vd)))])
    else:
        raise KeyError(f"no reference step for {name!r}: add one")
    return np.array([float(x) for x in out])


def test_reference_table_covers_registry():
    for name in LAW_NAMES:
        _exact_reference_step(name, _damped(np.eye(2), np.eye(2), np.ones(2)), 0.1)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_step_matches_exact_reference(name):
    """Full split (f_explicit, v_des, S all non-zero), dt mu_max from 1e-2 to 1e3 (the stable range
    only, for explicit methods). Error relative to the state scale max(|v|, |v+|)."""
    M, D, K = _linear_system()
    rng = np.random.default_rng(8)
    integ = get_damping_law(name)
    mu_max = _mu(M, D)[-1]
    worst = 0.0
    for dt_mu in (1e-2, 0.5, 1.5, 10.0, 1e3):
        if dt_mu >= integ.stability_limit:
            continue
        f, v, vd = rng.standard_normal((3, NB))
        sys = _damped(M, D, v, v_des=vd, f=f, S=K)
        got, ref = integ.step(sys, dt_mu / mu_max), _exact_reference_step(name, sys, dt_mu / mu_max)
        worst = max(worst, np.linalg.norm(got - ref) / max(np.linalg.norm(v), np.linalg.norm(ref)))
    # forward error of a solve with cond(M) = 1e4: eps cond(M) = 2.2e-12 is the scale
    within(f"{name}: step vs exact reference", worst, 1e-12, measured=1.4e-13)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_damping_only_imex_is_backward_euler(name):
    """MuJoCo-style equivalence: with damping only (no stiffness; a constant feed-forward allowed),
    an integrator with ``implicit_damping`` is fully implicit (backward) Euler,

        (M + dt D) v+ = M v + dt (f + D v_des),

    at every dt mu_max in [1e-3, 1e6]: its v+ satisfies that equation to a normwise backward
    error of 1e-14 (independent of conditioning), and is within 1e-13 of its exact solution
    (cond(M + dt D) up to 1e4 here)."""
    integ = get_damping_law(name)
    if not integ.implicit_damping:
        pytest.skip(f"{name} treats the damping explicitly (its one-step form: test_step_matches_exact_reference)")
    M, D, _ = _linear_system()
    rng = np.random.default_rng(9)
    mu_max = _mu(M, D)[-1]
    worst_backward, worst_forward = 0.0, 0.0
    for dt_mu in np.logspace(-3, 6, 10):
        dt = dt_mu / mu_max
        for f in (np.zeros(NB), rng.standard_normal(NB)):
            v, vd = rng.standard_normal((2, NB))
            got = integ.step(_damped(M, D, v, v_des=vd, f=f), dt)
            A, b = M + dt * D, M @ v + dt * (f + D @ vd)
            backward = np.linalg.norm(A @ got - b) / (np.linalg.norm(A, 2) * np.linalg.norm(got) + np.linalg.norm(b))
            h = Fraction(dt)
            exact = _exact_solve(_fr(M) + h * _fr(D), _fr(M) @ _fr(v) + h * (_fr(f) + _fr(D) @ _fr(vd)))
            exact = np.array([float(x) for x in exact])
            forward = np.linalg.norm(got - exact) / max(np.linalg.norm(v), np.linalg.norm(exact))
            worst_backward, worst_forward = max(worst_backward, backward), max(worst_forward, forward)
    within(f"{name}: backward error in the backward Euler equation", worst_backward, 1e-14, measured=1.8e-16)
    within(f"{name}: |v+ - backward Euler (exact)|", worst_forward, 1e-13, measured=2.7e-14)


# -- R6 of docs/reliability.md: stability sweep ----------------------------------------------------------


def _sweep(name: str):
    """37 points dt mu_max in [1e-3, 1e6], random M, D (cond up to 1e4 each), damping only, 200 steps.

    Returns per point (target, spectral radius, max_k ||e_{k+1}||_M / ||e_k||_M, log growth).
    The state is renormalised every step (the map is linear, so the ratios are unchanged) to keep
    1e6^200 and 1e-6^200 in range.
    """
    rng = np.random.default_rng(10)
    integ = get_damping_law(name)
    rows = []
    for target in _sweep_targets():
        M = _spd(rng, NB, 1.0, 10.0 ** rng.uniform(0.0, 4.0))
        D = _spd(rng, NB, 1.0, 10.0 ** rng.uniform(0.0, 4.0))
        dt = target / _mu(M, D)[-1]
        radius = np.abs(np.linalg.eigvals(_one_step_matrix(integ, M, D, dt))).max()
        vd = rng.standard_normal(NB)
        e = rng.standard_normal(NB)
        e /= _m_norm(M, e)
        max_ratio, log_growth = 0.0, 0.0
        for _ in range(200):
            e_next = integ.step(_damped(M, D, vd + e, v_des=vd), dt) - vd
            ratio = _m_norm(M, e_next)  # ||e||_M = 1
            max_ratio, log_growth = max(max_ratio, ratio), log_growth + math.log(ratio)
            e = e_next / ratio
        rows.append((target, radius, max_ratio, log_growth))
    return integ, rows


@pytest.mark.parametrize("name", LAW_NAMES)
def test_stability_sweep(name):
    """Below the declared ``stability_limit`` (inf with implicit damping): spectral radius < 1 and
    ||e_{k+1}||_M <= ||e_k||_M (1 + 1e-12) at every one of the 200 steps. Above it (negative
    control; explicit Euler above dt mu_max = 2): spectral radius > 1 and ||e||_M grows."""
    integ, rows = _sweep(name)
    stable = [r for r in rows if r[0] < integ.stability_limit]
    unstable = [r for r in rows if r[0] >= integ.stability_limit]
    if integ.implicit_damping:
        assert len(stable) == len(rows), f"{name} declares implicit damping but a finite stability limit"
    for target, radius, _, _ in stable:
        assert radius < 1.0, f"{name}: spectral radius {radius} >= 1 at dt mu_max = {target:.3g}"
    for target, radius, _, log_growth in unstable:
        assert radius > 1.0, f"{name}: spectral radius {radius} <= 1 at dt mu_max = {target:.3g} (should be unstable)"
        assert log_growth > 0.0, f"{name}: ||e||_M did not grow at dt mu_max = {target:.3g}"
    if stable:  # max over every step of every stable point; negative = contraction
        within(f"{name}: max_k ||e_k+1||_M / ||e_k||_M - 1 (stable points)", max(r[2] for r in stable) - 1.0,
               1e-12, measured=-1.8e-7)
    print(f"[sweep] {name}: {len(stable)} stable, {len(unstable)} unstable; "
          f"max ratio - 1 = {max((r[2] - 1 for r in stable), default=float('nan')):.2e}, "
          f"max radius (stable) = {max((r[1] for r in stable), default=float('nan')):.12f}, "
          f"min radius (unstable) = {min((r[1] for r in unstable), default=float('nan')):.4g}")


def test_explicit_euler_negative_control():
    """Explicit Euler is flagged unstable at every sweep point with dt mu_max > 2 (23 of 37) and
    stable at every point below (14 of 37): the seed's boundary, from the sweep itself."""
    integ, rows = _sweep("explicit_euler")
    assert integ.stability_limit == 2.0
    above = [r for r in rows if r[0] > 2.0]
    below = [r for r in rows if r[0] < 2.0]
    assert len(above) == 23 and len(below) == 14
    assert all(r[1] > 1.0 and r[3] > 0.0 for r in above)
    assert all(r[1] < 1.0 for r in below)
    # just above the boundary (dt mu_max = 10^0.5 = 3.16): radius = dt mu_max - 1 to rounding
    target, radius = above[0][0], above[0][1]
    within("explicit_euler: radius - (dt mu_max - 1) at 3.16", abs(radius - (target - 1.0)), 1e-12, measured=2.7e-15)


# -- the seed's regime table on the scalar damping mode ---------------------------------------------


def _scalar_sequence(integ: DampingLaw, dt_mu: float, n: int = 40) -> np.ndarray:
    """e_k for e' = -mu e at mu = 128 1/s, m = 2/128 (the seed's light mode), e_0 = 1."""
    m = 2.0 / SEED_MU
    M, D = np.array([[m]]), np.array([[m * SEED_MU]])
    dt = dt_mu / SEED_MU
    e = [np.ones(1)]
    for _ in range(n):
        e.append(integ.step(_damped(M, D, e[-1]), dt))
    return np.concatenate(e)


def test_seed_regime_table_explicit_euler():
    """dt mu = 0.5 / 1.5 / 2.0 / 3.84: monotone decay / decaying alternation / undamped period 2 /
    growing period 2, rho = 1 - dt mu, lag-1 correlation +1 / < 0 / -1 / -1."""
    integ = get_damping_law("explicit_euler")
    worst_rho = 0.0
    for dt_mu in (0.5, 1.5, 2.0, SEED_DT_MU):
        e = _scalar_sequence(integ, dt_mu)
        rho = e[1:] / e[:-1]
        worst_rho = max(worst_rho, np.abs(rho - (1.0 - dt_mu)).max())
        flips = np.all(np.sign(e[1:]) == -np.sign(e[:-1]))
        if dt_mu == 0.5:
            assert np.all(e > 0) and np.all(np.diff(e) < 0), "monotone decay expected"
            assert _lag1(e) > 0.999
        elif dt_mu == 1.5:
            assert flips and np.all(np.diff(np.abs(e)) < 0), "decaying sign alternation expected"
            assert _lag1(e) < 0.0
        elif dt_mu == 2.0:
            assert flips, "period 2 expected"
            within("explicit_euler dt mu = 2: max | |e_k| - 1 |", np.abs(np.abs(e) - 1.0).max(), 1e-13, measured=0.0)
            within("explicit_euler dt mu = 2: |lag-1 + 1|", abs(_lag1(e) + 1.0), 1e-12, measured=0.0)
        else:
            assert flips and np.all(np.diff(np.abs(e)) > 0), "growing period 2 expected"
            within("explicit_euler dt mu = 3.84: |lag-1 + 1|", abs(_lag1(e) + 1.0), 1e-12, measured=2.2e-16)
    within("explicit_euler: measured rho - (1 - dt mu)", worst_rho, 1e-13, measured=4.4e-16)


def test_seed_regime_table_imex_euler():
    """At the same dt mu, IMEX Euler gives rho = 1 / (1 + dt mu) in (0, 1): monotone, lag-1 > 0."""
    integ = get_damping_law("imex_euler")
    worst_rho = 0.0
    for dt_mu in (0.5, 1.5, 2.0, SEED_DT_MU):
        e = _scalar_sequence(integ, dt_mu)
        rho = e[1:] / e[:-1]
        worst_rho = max(worst_rho, np.abs(rho - 1.0 / (1.0 + dt_mu)).max())
        assert np.all(e > 0) and np.all(np.diff(e) < 0), f"monotone decay expected at dt mu = {dt_mu}"
        assert _lag1(e) > 0.999
    within("imex_euler: measured rho - 1/(1 + dt mu)", worst_rho, 1e-13, measured=2.2e-16)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_amplification_matches_one_step_ratio(name):
    """amplification(mu, dt) = e+/e on e' = -mu e, from dt mu = 1e-3 to 1e6 (absolute error for
    |rho| <= 1, relative above); the sign pattern of 40 steps follows sign(rho) (lag-1 correlation)."""
    integ = get_damping_law(name)
    m = 2.0 / SEED_MU
    M, D = np.array([[m]]), np.array([[m * SEED_MU]])
    worst = 0.0
    for dt_mu in (1e-3, 0.5, 1.5, 2.0, SEED_DT_MU, 10.0, 1e3, 1e6):
        dt = dt_mu / SEED_MU
        rho = integ.amplification(SEED_MU, dt)
        ratio = integ.step(_damped(M, D, np.ones(1)), dt)[0]
        worst = max(worst, abs(ratio - rho) / max(1.0, abs(rho)))
    within(f"{name}: amplification vs one-step ratio", worst, 1e-13, measured=2.2e-16)
    for dt_mu in (0.5, 1.5, 2.0, SEED_DT_MU):
        rho = integ.amplification(SEED_MU, dt_mu / SEED_MU)
        assert math.copysign(1.0, _lag1(_scalar_sequence(integ, dt_mu))) == math.copysign(1.0, rho)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_amplification_diagonalises_damping_only_step(name):
    """On the 9-dof damping-only problem the one-step matrix is V diag(rho(mu_i)) V^T M with
    D V = M V diag(mu), V^T M V = I: amplification() is the whole story mode by mode."""
    integ = get_damping_law(name)
    M, D, _ = _linear_system()
    mu, V = sla.eigh(D, M)
    worst = 0.0
    for dt_mu in (0.1, 1.5, SEED_DT_MU, 100.0):
        dt = dt_mu / mu[-1]
        P = _one_step_matrix(integ, M, D, dt)
        P_modes = (V * integ.amplification(mu, dt)) @ V.T @ M
        worst = max(worst, np.linalg.norm(P - P_modes) / np.linalg.norm(P_modes))
    within(f"{name}: one-step matrix vs modal amplification", worst, 1e-11, measured=2.4e-13)


# -- error_map: the closed-loop discrete map --------------------------------------------------------


def _seed_closed_loop():
    """9 x 9 M with a light mode (mu_max = 128 1/s with D = 2 I), K = 2 I (the seed's base
    gains K = D = 2), dt chosen so that dt mu_max = 3.84 (dt = 0.03 s)."""
    rng = np.random.default_rng(11)
    M = _spd(rng, NB, 2.0 / SEED_MU, 10.0)
    D, K = 2.0 * np.eye(NB), 2.0 * np.eye(NB)
    dt = SEED_DT_MU / _mu(M, D)[-1]
    return M, D, K, dt


def _dominant_eigenvalue(A: np.ndarray) -> complex:
    lam = np.linalg.eigvals(A)
    return complex(lam[np.argmax(np.abs(lam))])


@pytest.mark.parametrize("name", LAW_NAMES)
def test_error_map_matches_stepping(name):
    """[x+; e+] = error_map [x; e] against stepping the loop (e+ = step(f = -K x, S = K),
    x+ = x + dt e+) for 20 steps at the seed's regime, every step."""
    integ = get_damping_law(name)
    M, D, K, dt = _seed_closed_loop()
    A = integ.error_map(M, D, K, dt)
    assert A.shape == (2 * NB, 2 * NB)
    assert integ.n_steps == integ.n_linear_solves == 0, "error_map must not count as stepping"
    rng = np.random.default_rng(12)
    x, e = rng.standard_normal((2, NB))
    z = np.concatenate([x, e])
    worst = 0.0
    for _ in range(20):
        e = integ.step(_damped(M, D, e, f=-K @ x, S=K), dt)
        x = x + dt * e
        z = A @ z
        z_step = np.concatenate([x, e])
        worst = max(worst, np.linalg.norm(z - z_step) / np.linalg.norm(z_step))
    within(f"{name}: error_map vs stepping", worst, 1e-12, measured=1.4e-14)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_error_map_dominant_eigenvalue_at_seed_regime(name):
    """dt mu_max = 3.84: below the declared stability limit |lambda| < 1; above it (explicit Euler)
    the dominant eigenvalue is real and < -1, the seed's growing period 2 (seed: -2.81)."""
    integ = get_damping_law(name)
    M, D, K, dt = _seed_closed_loop()
    lam = _dominant_eigenvalue(integ.error_map(M, D, K, dt))
    if SEED_DT_MU < integ.stability_limit:
        assert abs(lam) < 1.0, f"{name}: dominant eigenvalue {lam} outside the unit circle"
    else:
        assert lam.imag == 0.0 and lam.real < -1.0, f"{name}: dominant eigenvalue {lam}, expected real < -1"


def test_error_map_seed_values():
    """explicit_euler: lambda real < -1 (-2.93 here with K = D = 2; 1 - 3.84 = -2.84 without stiffness);
    imex_euler: |lambda| < 1."""
    M, D, K, dt = _seed_closed_loop()
    lam_ee = _dominant_eigenvalue(get_damping_law("explicit_euler").error_map(M, D, K, dt))
    lam_imex = _dominant_eigenvalue(get_damping_law("imex_euler").error_map(M, D, K, dt))
    assert lam_ee.imag == 0.0 and lam_ee.real < -1.0
    assert abs(lam_imex) < 1.0
    lam_ee0 = _dominant_eigenvalue(get_damping_law("explicit_euler").error_map(M, D, 0.0 * K, dt))
    within("explicit_euler, K = 0: lambda - (1 - 3.84)", abs(lam_ee0 - (1.0 - SEED_DT_MU)), 1e-12, measured=2.3e-14)
    print(f"[seed] dt = {dt:.5f} s: explicit lambda = {lam_ee.real:.4f}, imex |lambda| = {abs(lam_imex):.6f}")


def test_implicit_pd_is_backward_euler_on_closed_loop():
    """With S = K_lin, implicit_pd's map is (I - dt A_c)^-1 for A_c = [[0, I], [-M^-1 K, -M^-1 D]]."""
    M, D, K, dt = _seed_closed_loop()
    A_c = np.block([[np.zeros((NB, NB)), np.eye(NB)],
                    [-np.linalg.solve(M, K), -np.linalg.solve(M, D)]])
    for h in (dt, 100 * dt):
        A = get_damping_law("implicit_pd").error_map(M, D, K, h)
        ref = np.linalg.inv(np.eye(2 * NB) - h * A_c)
        within(f"implicit_pd vs backward Euler, dt = {h:.3g}", np.linalg.norm(A - ref) / np.linalg.norm(ref),
               1e-12, measured=5.2e-15)


# -- work counters ----------------------------------------------------------------------------------

# (rhs evaluations, linear solves) per step with default options; must cover the registry.
COST_PER_STEP = {
    "explicit_euler": (1, 1),
    "imex_euler": (1, 1),
    "implicit_pd": (1, 1),
    "explicit_euler_substeps": (10, 10),
}


def test_cost_table_covers_registry():
    assert set(COST_PER_STEP) == set(LAW_NAMES)


@pytest.mark.parametrize("name", LAW_NAMES)
def test_work_counters(name):
    integ = get_damping_law(name)
    M, D, K = _linear_system()
    sys = _damped(M, D, np.ones(NB), f=np.ones(NB), S=K)
    for _ in range(7):
        integ.step(sys, 1e-3)
    rhs, solves = COST_PER_STEP[name]
    assert (integ.n_steps, integ.n_rhs_evals, integ.n_linear_solves) == (7, 7 * rhs, 7 * solves)
    integ.amplification(1.0, 1e-3)
    integ.error_map(M, D, K, 1e-3)
    assert integ.n_steps == 7, "analysis methods must not count"
    integ.reset_counters()
    assert (integ.n_steps, integ.n_rhs_evals, integ.n_linear_solves) == (0, 0, 0)


def test_substeps_option_sets_the_cost():
    integ = get_damping_law("explicit_euler_substeps", substeps=3)
    assert integ.options == {"substeps": 3} and integ.stability_limit == 6.0
    M, D, _ = _linear_system()
    for _ in range(4):
        integ.step(_damped(M, D, np.ones(NB)), 1e-3)
    assert (integ.n_steps, integ.n_rhs_evals, integ.n_linear_solves) == (4, 12, 12)


# -- registry, traits and errors --------------------------------------------------------------------


@pytest.mark.parametrize("name", LAW_NAMES)
def test_declared_traits(name):
    integ = get_damping_law(name)
    cls = type(integ)
    assert cls.name == name
    assert isinstance(cls.order, int) and not isinstance(cls.order, bool) and cls.order >= 1
    assert isinstance(cls.implicit_damping, bool) and isinstance(cls.implicit_stiffness, bool)
    assert (integ.stability_limit == math.inf) == integ.implicit_damping
    assert repr(integ).startswith(cls.__name__)


def test_every_damping_law_is_a_registered_integrator():
    from breve.spec.schema import DAMPING_LAWS, ControllerSpec

    assert ControllerSpec().damping == "implicit" and ControllerSpec().damping_law_name == "imex_euler"
    assert set(DAMPING_LAWS.values()) == set(LAW_NAMES)


def test_unknown_name_lists_valid_names():
    with pytest.raises(SpecError) as info:
        get_damping_law("imex_eulr")
    msg = str(info.value)
    assert info.value.key == "controller.damping"
    assert "Did you mean 'imex_euler'?" in msg
    assert all(name in msg for name in LAW_NAMES)
    with pytest.raises(SpecError, match="Valid names"):
        get_damping_law("rk4")


def test_bad_options_raise_spec_error():
    with pytest.raises(SpecError) as info:
        get_damping_law("imex_euler", substeps=3)
    assert info.value.key == "controller.damping_options.substeps" and "options: none" in str(info.value)
    with pytest.raises(SpecError) as info:
        get_damping_law("explicit_euler_substeps", sub_steps=3)
    assert info.value.key == "controller.damping_options.sub_steps" and "substeps" in str(info.value)
    for bad in (0, -2, 2.5, True, "10"):
        with pytest.raises(SpecError) as info:
            get_damping_law("explicit_euler_substeps", substeps=bad)
        assert info.value.key == "controller.damping_options.substeps"


def test_register_rejects_bad_classes():
    before = set(LAW_NAMES)

    class NoTraits(DampingLaw):
        name = "no_traits"

    with pytest.raises(TypeError, match="order"):
        register(NoTraits)

    class Duplicate(type(get_damping_law("imex_euler"))):
        pass

    with pytest.raises(TypeError, match="already registered"):
        register(Duplicate)

    class Abstract(DampingLaw):
        name, order, implicit_damping, implicit_stiffness = "abstract", 1, False, False

    with pytest.raises(TypeError, match="_step_impl"):
        register(Abstract)
    with pytest.raises(SpecError):
        get_damping_law("no_traits")
    assert set(LAW_NAMES) == before


@pytest.mark.parametrize("name", LAW_NAMES)
def test_step_rejects_bad_input(name):
    integ = get_damping_law(name)
    M, D, _ = _linear_system()
    v = np.ones(NB)
    sys = _damped(M, D, v)
    for dt in (0.0, -1e-3, math.nan, math.inf):
        with pytest.raises(ValueError, match="dt"):
            integ.step(sys, dt)
    assert integ.n_steps == 0
    integ.step(sys, 1e-3)
    np.testing.assert_array_equal(sys.v, np.ones(NB))  # the input is not modified
    not_spd = M - 2.0 * np.eye(NB)  # smallest eigenvalue -1
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        integ.step(_damped(not_spd, 0.0 * D, v), 1e-3)


def test_reduced_dynamics_checks_shapes():
    M, D, _ = _linear_system()
    with pytest.raises(ValueError, match="v_des"):
        ReducedDynamics(M, D, np.zeros(NB), np.zeros(NB), np.zeros((NB, 1)))
    with pytest.raises(ValueError, match="S"):
        ReducedDynamics(M, D, np.zeros(NB), np.zeros(NB), np.zeros(NB), S=np.eye(NB - 1))
    with pytest.raises(ValueError, match="M"):
        ReducedDynamics(M[:3], D, np.zeros(NB), np.zeros(NB), np.zeros(NB))
    with pytest.raises(ValueError, match=r"v has shape \(9, 1\)"):
        ReducedDynamics(M, D, np.zeros(NB), np.zeros((NB, 1)), np.zeros(NB))


# -- stability number -------------------------------------------------------------------------------


def test_stability_number_matches_numpy():
    """dt mu_max against max Re eig(solve(M, D)) on 50 random pairs, cond(M), cond(D) up to 1e4."""
    rng = np.random.default_rng(13)
    worst, worst_crit = 0.0, 0.0
    for _ in range(50):
        M = _spd(rng, NB, 10.0 ** rng.uniform(-2, 0), 10.0 ** rng.uniform(0, 2))
        D = _spd(rng, NB, 1.0, 10.0 ** rng.uniform(0, 4))
        dt = 10.0 ** rng.uniform(-3, -1)
        ref = dt * np.linalg.eigvals(np.linalg.solve(M, D)).real.max()
        worst = max(worst, abs(stability_number(M, D, dt) - ref) / ref)
        worst_crit = max(worst_crit, abs(critical_step(M, D) * max_damping_rate(M, D) - 2.0))
    within("stability_number vs numpy eigvals", worst, 1e-10, measured=1.2e-13)
    within("|critical_step * mu_max - 2|", worst_crit, 1e-15, measured=2.2e-16)


def test_stability_number_edge_cases():
    M, D, _ = _linear_system()
    assert stability_number(M, np.zeros((NB, NB)), 0.03) == 0.0
    assert critical_step(M, np.zeros((NB, NB))) == math.inf
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        stability_number(M - 2.0 * np.eye(NB), D, 0.03)
    # the seed's numbers: mu_max = 128 1/s -> dt* = 0.0156 s, and dt mu_max = 3.84 at dt = 0.03 s
    m = np.diag([2.0 / SEED_MU] + [1.0] * (NB - 1))
    assert critical_step(m, 2.0 * np.eye(NB)) == pytest.approx(2.0 / SEED_MU, rel=1e-14)
    assert stability_number(m, 2.0 * np.eye(NB), 0.03) == pytest.approx(SEED_DT_MU, rel=1e-14)


def test_the_old_package_name_still_imports_and_says_where_the_laws_went():
    """``breve.integrators`` became ``breve.damping_laws`` ("integrator" now means only the plant's):
    the old names import for one release, with a DeprecationWarning naming the new ones."""
    import importlib
    import sys

    sys.modules.pop("breve.integrators", None)
    with pytest.warns(DeprecationWarning, match="breve.integrators is now breve.damping_laws"):
        old = importlib.import_module("breve.integrators")
    assert old.Integrator is DampingLaw and old.get_integrator is get_damping_law and old.INTEGRATORS == LAW_NAMES
