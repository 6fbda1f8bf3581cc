"""Guidance: the helix table, the bus and camera frame fields and the mission reference.

Every numeric bound is ``within(name, residual, bound, measured)``: run with ``RELTOL_SCALE=0`` to
print the residuals. Derivatives are checked against finite differences of the public outputs
(``Helix.at``, ``RotationField.at``, the ``Reference`` sequence of ``MissionGuidance.update``).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import quad
from tolerance import within

from breve.guidance import Helix, MissionGuidance, RotationField, inward_frames, smoothstep
from breve.inspection.targets import SphereTarget
from breve.spec import MissionSpec

R_ORBIT = 2.0  # default mission: sphere radius 1 m + clearance 1 m
N_REV = 5.0


def _rx(angle: float) -> np.ndarray:
    """Right-handed rotation about x (written here, independently of helix.py)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _interior_s(helix: Helix, n: int, seed: int, margin: float = 0.05) -> np.ndarray:
    return np.random.default_rng(seed).uniform(margin, helix.length - margin, n)


@pytest.fixture(scope="module")
def helix() -> Helix:
    return Helix(R_ORBIT, N_REV, 0.0)


@pytest.fixture(scope="module")
def tilted() -> Helix:
    return Helix(1.5, 3.0, 0.4)


def _spec(profile: bool = False):
    """The default guidance; the progress-law tests fly it at cruise everywhere (no speed
    profile: ``orbit.max_acceleration`` null) so that s_dot is the law's own."""
    g = MissionSpec().guidance
    return g if profile else g.model_copy(update={"orbit": g.orbit.model_copy(update={"max_acceleration": None})})


def _guidance(spec=None) -> MissionGuidance:
    return MissionGuidance(SphereTarget(1.0), spec or _spec())


def _fly(g: MissionGuidance, dt: float, t_end: float | None = None, extra_after_complete: int = 0):
    """References of a vehicle that sits exactly on the reference (p_c = the point the next
    reference is issued at), until ``t_end`` or ``extra_after_complete`` steps past completion."""
    refs, k, after = [], 0, None
    while True:
        ref = g.update(k * dt, g.helix.at(g.s_d).p_W, dt)
        refs.append(ref)
        k += 1
        if t_end is not None and k * dt > t_end:
            return refs
        if ref.complete:
            after = 0 if after is None else after + 1
            if after >= extra_after_complete:
                return refs


# --------------------------------------------------------------------------------------- helix


def test_helix_unit_speed_and_tangent_by_central_differences(helix, tilted):
    """|dp/ds| = 1 and t = dp/ds, with a central step of 1 mm (about 1 table interval)."""
    h = 1e-3
    worst_speed, worst_t, worst_unit = 0.0, 0.0, 0.0
    for hx in (helix, tilted):
        for s in _interior_s(hx, 300, seed=1):
            d = (hx.at(s + h).p_W - hx.at(s - h).p_W) / (2 * h)
            pt = hx.at(s)
            worst_speed = max(worst_speed, abs(np.linalg.norm(d) - 1.0))
            worst_t = max(worst_t, np.linalg.norm(d - pt.t_W))
            worst_unit = max(worst_unit, abs(np.linalg.norm(pt.t_W) - 1.0))
    within("| |dp/ds| - 1 | (h = 1 mm)", worst_speed, 1e-4, measured=1.2e-5)
    within("|t - dp/ds| (h = 1 mm)", worst_t, 1e-4, measured=1.3e-5)
    within("| |t| - 1 |", worst_unit, 1e-14, measured=2.2e-16)


def test_helix_unit_speed_pointwise(helix):
    """Pointwise (h = 1e-6, inside one table interval) the arc-length parametrisation is unit speed."""
    h = 1e-6
    worst = 0.0
    for s in _interior_s(helix, 300, seed=2):
        d = (helix.at(s + h).p_W - helix.at(s - h).p_W) / (2 * h)
        worst = max(worst, abs(np.linalg.norm(d) - 1.0), np.linalg.norm(d - helix.at(s).t_W))
    within("| |dp/ds| - 1 | pointwise (h = 1e-6)", worst, 1e-6, measured=1.0e-8)


def test_helix_curvature_vector(helix, tilted):
    """p_ss equals the FD second derivative; exactly p_ss . t = 0 and, on a sphere, p . p_ss = -1."""
    h = 1e-2  # the FD second derivative needs to span several table intervals
    worst_fd, worst_perp, worst_sphere = 0.0, 0.0, 0.0
    for hx in (helix, tilted):
        for s in _interior_s(hx, 300, seed=3):
            pt = hx.at(s)
            dd = (hx.at(s + h).p_W - 2 * pt.p_W + hx.at(s - h).p_W) / h**2
            k = np.linalg.norm(pt.p_ss_W)
            worst_fd = max(worst_fd, np.linalg.norm(dd - pt.p_ss_W) / k)
            worst_perp = max(worst_perp, abs(pt.p_ss_W @ pt.t_W) / k)
            # |p| = R  =>  p . t = 0  =>  t . t + p . p_ss = 0
            worst_sphere = max(worst_sphere, abs(pt.p_W @ pt.p_ss_W + 1.0))
    within("p_ss vs FD second derivative (relative, h = 1 cm)", worst_fd, 2e-2, measured=1.1e-3)
    within("p_ss . t / |p_ss|", worst_perp, 1e-14, measured=2.1e-16)
    within("p . p_ss + 1 (sphere identity)", worst_sphere, 1e-13, measured=8.9e-16)


def test_helix_lies_on_the_sphere(helix, tilted):
    worst = 0.0
    for hx in (helix, tilted):
        R = hx.radius
        worst = max(worst, np.abs(np.linalg.norm(hx.points_W, axis=1) - R).max() / R)
        for s in _interior_s(hx, 200, seed=4, margin=0.0):
            worst = max(worst, abs(np.linalg.norm(hx.at(s).p_W) - R) / R)
    within("| |p| - R | / R", worst, 1e-14, measured=3.0e-16)


@pytest.mark.parametrize("tilt", [0.0, 0.4, -1.1, math.pi / 2])
def test_helix_runs_pole_to_pole_about_the_tilted_axis(tilt):
    hx = Helix(R_ORBIT, 2.5, tilt)
    axis = _rx(tilt) @ np.array([0.0, 0.0, 1.0])  # = (0, -sin tilt, cos tilt)
    start = np.linalg.norm(hx.at(0.0).p_W - R_ORBIT * axis)
    end = np.linalg.norm(hx.at(hx.length).p_W + R_ORBIT * axis)
    within(f"p(0) - R z_tilt (tilt {tilt})", start, 1e-14, measured=0.0)
    within(f"p(L) + R z_tilt (tilt {tilt})", end, 1e-14, measured=2.4e-16)
    # clamped beyond the ends
    np.testing.assert_array_equal(hx.at(-1.0).p_W, hx.at(0.0).p_W)
    np.testing.assert_array_equal(hx.at(hx.length + 1.0).p_W, hx.at(hx.length).p_W)


def test_tilt_rotates_the_helix_about_x():
    base = Helix(R_ORBIT, N_REV, 0.0)
    worst_pts, worst_s, worst_t = 0.0, 0.0, 0.0
    for tilt in (0.3, -0.8, 2.0):
        hx = Helix(R_ORBIT, N_REV, tilt)
        Rx = _rx(tilt)
        worst_pts = max(worst_pts, np.abs(hx.points_W - base.points_W @ Rx.T).max() / R_ORBIT)
        worst_s = max(worst_s, np.abs(hx.s_table - base.s_table).max() / base.length)
        for s in _interior_s(hx, 50, seed=5):
            a, b = hx.at(s), base.at(s)
            worst_t = max(worst_t, np.linalg.norm(a.t_W - Rx @ b.t_W), np.linalg.norm(a.p_ss_W - Rx @ b.p_ss_W) / 10)
    within("tilted points vs R_x(tilt) p", worst_pts, 1e-14, measured=0.0)
    within("arc-length table invariant under tilt", worst_s, 1e-13, measured=1.2e-15)
    within("tilted t, p_ss vs R_x(tilt) t, p_ss", worst_t, 1e-11, measured=2.5e-13)


def test_length_is_the_arc_length_and_grows_with_revolutions():
    lengths, worst = [], 0.0
    for n_rev in (0.5, 1.0, 2.0, 5.0, 10.0):
        hx = Helix(R_ORBIT, n_rev)

        def speed(u, hx=hx):
            th = math.pi * u  # |p_u| of eq. (1), written out here
            return R_ORBIT * math.sqrt(math.pi**2 + (2 * math.pi * n_rev * math.sin(th)) ** 2)

        exact = quad(speed, 0.0, 1.0, limit=500, epsabs=1e-13, epsrel=1e-13)[0]
        worst = max(worst, abs(hx.length - exact) / exact)
        lengths.append(hx.length)
    within("table length vs quadrature of |p_u|", worst, 1e-12, measured=5.7e-15)
    assert np.all(np.diff(lengths) > 0.0), lengths
    assert lengths[0] > math.pi * R_ORBIT  # longer than a meridian


# -------------------------------------------------------------------------------------- frames


def _transport_metrics(F: np.ndarray) -> tuple[float, float, float]:
    """(max |x_(i+1) . y_i| / |dz|^2, max |w_z| / |w|^2, min x_i . x_(i+1)) of a frame field."""
    x, y, z = F[:, :, 0], F[:, :, 1], F[:, :, 2]
    dz2 = np.einsum("ij,ij->i", z[1:] - z[:-1], z[1:] - z[:-1])
    xy = np.abs(np.einsum("ij,ij->i", x[1:], y[:-1])) / dz2
    w = np.array([pin.log3(F[i].T @ F[i + 1]) for i in range(len(F) - 1)])
    wz = np.abs(w[:, 2]) / np.einsum("ij,ij->i", w, w)
    return float(xy.max()), float(wz.max()), float(np.einsum("ij,ij->i", x[1:], x[:-1]).min())


@pytest.mark.parametrize("which", ["mission", "tilted"])
def test_inward_frames_orthonormal_and_inward(which, helix, tilted):
    hx = helix if which == "mission" else tilted
    F = inward_frames(hx.points_W, hx.at(0.0).t_W)
    orth = np.abs(np.einsum("nji,njk->nik", F, F) - np.eye(3)).max()
    det = np.abs(np.linalg.det(F) - 1.0).max()
    inward = np.abs(F[:, :, 2] + hx.points_W / np.linalg.norm(hx.points_W, axis=1, keepdims=True)).max()
    within("inward frames R^T R - I", orth, 1e-14, measured=7.8e-16)
    within("inward frames det - 1", det, 1e-14, measured=8.9e-16)
    within("inward frames z + p/|p|", inward, 1e-15, measured=0.0)
    # x starts on the initial tangent (projected; at the pole it is already normal to z)
    t0 = hx.at(0.0).t_W
    within("x_0 . t_0 - 1", abs(F[0, :, 0] @ t0 - 1.0), 1e-14, measured=0.0)


@pytest.mark.parametrize("which", ["mission", "tilted"])
def test_inward_frames_are_parallel_transported(which, helix, tilted):
    """No roll about z: x_(i+1) . y_i and the z-component of log(F_i^T F_(i+1)) are O(dz^2)."""
    hx = helix if which == "mission" else tilted
    F = inward_frames(hx.points_W, hx.at(0.0).t_W)
    xy, wz, xx = _transport_metrics(F)
    within("max |x_(i+1) . y_i| / |dz|^2", xy, 5.0, measured=0.5)
    within("max |w_z| / |w|^2", wz, 2.5, measured=0.25)
    assert xx > 0.99, f"x flips between samples: min x_i . x_(i+1) = {xx}"

    # Negative control: the same field with a roll of 1e-4 rad per sample about z must fail.
    n = len(F)
    c, s = np.cos(1e-4 * np.arange(n)), np.sin(1e-4 * np.arange(n))
    Rz = np.zeros((n, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    xy_bad, wz_bad, _ = _transport_metrics(F @ Rz)
    assert xy_bad > 5.0 * 100 and wz_bad > 2.5 * 100, (xy_bad, wz_bad)


def _random_rotations(rng, n, scale=2.0):
    return np.array([pin.exp3(scale * rng.standard_normal(3)) for _ in range(n)])


# ------------------------------------------------------------------------------- RotationField


def _random_field(seed: int, n: int = 60) -> RotationField:
    rng = np.random.default_rng(seed)
    s = np.concatenate([[0.0], np.cumsum(rng.uniform(0.01, 0.5, n - 1))])
    return RotationField(s, _random_rotations(rng, n, scale=1.0))


@pytest.fixture(scope="module")
def bus_field() -> RotationField:
    return _guidance().bus_field


@pytest.mark.parametrize("which", ["random", "mission"])
def test_rotation_field_nodes_geodesic_and_rate(which, bus_field):
    f = _random_field(8) if which == "random" else bus_field
    rng = np.random.default_rng(9)
    idx = np.arange(len(f.s)) if len(f.s) < 1000 else rng.integers(0, len(f.s), 500)
    node = max(np.abs(f.at(f.s[i])[0] - f.R[i]).max() for i in idx)
    node = max(node, np.abs(f.at(f.s[-1])[0] - f.R[-1]).max())
    within(f"{which}: R(s_i) - R_i at nodes", node, 1e-14, measured=1.8e-15)

    worst_geo, worst_rate = 0.0, 0.0
    for i in rng.integers(0, len(f.ds), 300):
        alpha = rng.uniform(0.1, 0.8)
        s = f.s[i] + alpha * f.ds[i]
        R, w = f.at(s)
        w_seg = pin.log3(f.R[i].T @ f.R[i + 1])
        worst_geo = max(worst_geo, np.linalg.norm(pin.log3(f.R[i].T @ R) - alpha * w_seg))
        h = 0.1 * f.ds[i]  # forward, inside the segment
        R_h, _ = f.at(s + h)
        w_fd = pin.log3(R.T @ R_h) / h
        worst_rate = max(worst_rate, np.linalg.norm(w_fd - w) / np.linalg.norm(w))
    within(f"{which}: log(R_i^T R(s)) - alpha w_i (geodesic)", worst_geo, 1e-12, measured=4.6e-14)
    within(f"{which}: rate vs FD log(R^T R(s+h))/h (relative)", worst_rate, 1e-8, measured=9.0e-11)

    # clamped at the ends
    np.testing.assert_allclose(f.at(f.s[0] - 1.0)[0], f.R[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(f.at(f.s[-1] + 1.0)[0], f.R[-1], rtol=0, atol=1e-14)


# ----------------------------------------------------------------------------- MissionGuidance


def test_progress_is_monotone_and_bounded():
    """With the vehicle scattered around the reference (ahead and behind), s never decreases,
    advances by exactly s_dot dt, and s_dot stays within [0, v_cruise]."""
    spec = _spec()
    g = _guidance(spec)
    rng = np.random.default_rng(10)
    dt, v = 0.1, spec.orbit.cruise_speed
    refs = []
    for k in range(1500):
        pt = g.helix.at(g.s_d)
        p_c = pt.p_W + rng.normal(0.0, 0.4) * pt.t_W + rng.normal(0.0, 0.2, 3)
        refs.append(g.update(k * dt, p_c, dt))
    s = np.array([r.s for r in refs])
    s_dot = np.array([r.s_dot for r in refs])
    assert np.all(np.diff(s) >= 0.0), "the reference moved backwards"
    assert s_dot.min() >= 0.0 and s_dot.max() <= v, (s_dot.min(), s_dot.max())
    assert s[-1] > 5.0  # it did advance
    within("s_(k+1) - s_k - s_dot_k dt", np.abs(np.diff(s) - s_dot[:-1] * dt).max(), 1e-12, measured=8.8e-16)
    progress = np.array([r.progress for r in refs])
    assert np.all(np.diff(progress) >= 0.0) and progress.max() <= 1.0


def test_lag_slows_and_stops_the_reference():
    spec = _spec()
    g = _guidance(spec)
    dt, v, L = 0.03, spec.orbit.cruise_speed, spec.lookahead
    T = spec.startup.ramp_time
    k = 0
    while k * dt <= T + 1.0:  # reach cruise on the reference
        g.update(k * dt, g.helix.at(g.s_d).p_W, dt)
        k += 1

    def lagging(lag: float, steps: int):
        out = []
        for _ in range(steps):
            pt = g.helix.at(g.s_d)
            nonlocal k
            out.append(g.update(k * dt, pt.p_W - lag * pt.t_W, dt))
            k += 1
        return out

    # half the look-ahead: half speed
    half = lagging(0.5 * L, 200)
    worst_half = max(abs(r.s_dot - 0.5 * v) for r in half)
    rate = (half[-1].s - half[0].s) / ((len(half) - 1) * dt)
    within("s_dot at half look-ahead lag - v/2", worst_half, 1e-15, measured=2.1e-17)
    within("mean advance rate at half look-ahead lag - v/2", abs(rate - 0.5 * v) / v, 1e-12, measured=1.9e-14)
    # a quarter: three quarters of the speed
    quarter = lagging(0.25 * L, 10)
    within("s_dot at quarter look-ahead lag - 3v/4", max(abs(r.s_dot - 0.75 * v) for r in quarter), 1e-15, measured=0.0)
    # beyond the look-ahead: the reference waits
    stop = lagging(1.2 * L, 200)
    assert all(r.s_dot == 0.0 for r in stop)
    assert stop[-1].s == stop[0].s == g.s_d
    # ahead of the reference (negative lag): no faster than cruise
    ahead = lagging(-0.3, 10)
    within("s_dot ahead of the reference - v", max(abs(r.s_dot - v) for r in ahead), 1e-15, measured=0.0)


def test_startup_ramp():
    spec = _spec()
    g = _guidance(spec)
    dt, v, T = 0.03, spec.orbit.cruise_speed, spec.startup.ramp_time
    refs = _fly(g, dt, t_end=T + 3.0)
    assert refs[0].t == 0.0 and refs[0].s_dot == 0.0 and refs[0].s == 0.0
    worst_ramp = max(abs(r.s_dot - v * smoothstep(r.t / T)[0]) for r in refs)
    cruise = [r for r in refs if r.t >= T]
    worst_cruise = max(abs(r.s_dot - v) for r in cruise)
    assert len(cruise) > 50
    within("s_dot - v smoothstep(t/T) on the reference", worst_ramp, 1e-15, measured=0.0)
    within("s_dot - v after ramp_time", worst_cruise, 1e-15, measured=0.0)
    # the ramp is C1 and monotone: s_dot non-decreasing, start and end rates zero
    s_dot = np.array([r.s_dot for r in refs])
    assert np.all(np.diff(s_dot) >= 0.0)
    assert smoothstep(0.0)[1] == 0.0 and smoothstep(1.0)[1] == 0.0
    # also from the start() reference: at rest at the first pole
    st = _guidance(spec).start()
    assert st.s_dot == 0.0 and not np.any(st.v_cd_W) and not np.any(st.nu_e_plus_des)


@pytest.fixture(scope="module")
def cruise_refs():
    """dt = 0.03 (nominal) references, ramp included, for 40 s."""
    return 0.03, _fly(_guidance(), 0.03, t_end=40.0)


@pytest.fixture(scope="module")
def fine_refs():
    """dt = 0.003 references (steps 0.3 mm, shorter than the table intervals) up to 23 s."""
    return 0.003, _fly(_guidance(), 0.003, t_end=23.0)


def test_centripetal_feed_forward_matches_fd(cruise_refs):
    dt, refs = cruise_refs
    T = _spec().startup.ramp_time
    worst, worst_v = 0.0, 0.0
    for i in range(1, len(refs) - 1):
        if refs[i - 1].t < T:
            continue
        rm, r, rp = refs[i - 1], refs[i], refs[i + 1]
        a_fd = (rp.v_cd_W - rm.v_cd_W) / (2 * dt)
        worst = max(worst, np.linalg.norm(a_fd - r.a_cd_W) / np.linalg.norm(r.a_cd_W))
        v_fd = (rp.p_cd_W - rm.p_cd_W) / (2 * dt)
        worst_v = max(worst_v, np.linalg.norm(v_fd - r.v_cd_W) / np.linalg.norm(r.v_cd_W))
    within("a_cd vs central FD of v_cd at cruise (relative)", worst, 1e-3, measured=1.4e-5)
    within("v_cd vs central FD of p_cd at cruise (relative)", worst_v, 1e-3, measured=1.5e-5)


def test_camera_twist_feed_forward_matches_fd(fine_refs):
    """Within one table interval the field is a geodesic, so the forward FD over one step equals
    the feed-forward to round-off; across intervals the rate is piecewise constant and a central
    FD differs by up to half the jump between intervals (~3e-3 relative, near the poles)."""
    dt, refs = fine_refs
    g = _guidance()
    T = g.spec.startup.ramp_time
    s_nodes = g.bus_field.s
    worst_lin, worst_ang, worst_central, n_inside = 0.0, 0.0, 0.0, 0
    for i in range(1, len(refs) - 1):
        rm, r, rp = refs[i - 1], refs[i], refs[i + 1]
        if rm.t < T:
            continue
        nu = r.nu_e_plus_des
        om_c = pin.log3(rp.R_W_ed @ rm.R_W_ed.T) / (2 * dt)
        worst_central = max(worst_central, np.linalg.norm(om_c - nu[3:]) / np.linalg.norm(nu[3:]))
        seg = g.bus_field.segment(r.s)
        if rm.s < s_nodes[seg] or rp.s > s_nodes[seg + 1]:  # the window leaves the interval
            continue
        n_inside += 1
        # central for the position (a rotating vector's forward chord is off by O(|omega| dt));
        # forward for the rotation (constant rate on the geodesic: exact)
        lin_fd = ((rp.p_ed_W - rp.p_cd_W) - (rm.p_ed_W - rm.p_cd_W)) / (2 * dt)
        om_fd = pin.log3(rp.R_W_ed @ r.R_W_ed.T) / dt  # world axes
        worst_lin = max(worst_lin, np.linalg.norm(lin_fd - nu[:3]) / np.linalg.norm(nu[:3]))
        worst_ang = max(worst_ang, np.linalg.norm(om_fd - nu[3:]) / np.linalg.norm(nu[3:]))
        assert np.array_equal(nu[3:], r.omega_ed_W)
    assert n_inside > 100, n_inside
    within("nu_e+ linear vs central FD of p_ed - p_cd (relative)", worst_lin, 1e-7, measured=3.8e-9)
    within("nu_e+ angular vs forward FD of R_W_ed (relative)", worst_ang, 1e-10, measured=1.4e-12)
    within("nu_e+ angular vs central FD across intervals (relative)", worst_central, 1e-2, measured=8.4e-4)


def test_sphere_target_geometry(cruise_refs):
    """p_ed - p_cd = r_cam z_ed; camera frame = bus frame; bus z at the centre; aim on the sphere."""
    dt, refs = cruise_refs
    r_cam = _spec().camera.standoff
    worst_off, worst_z, worst_aim, worst_aim_dir, worst_rate = 0.0, 0.0, 0.0, 0.0, 0.0
    for r in refs:
        worst_off = max(worst_off, np.linalg.norm(r.p_ed_W - r.p_cd_W - r_cam * r.R_W_ed[:, 2]))
        np.testing.assert_array_equal(r.R_W_ed, r.R_W_bd)
        worst_z = max(worst_z, np.linalg.norm(r.R_W_bd[:, 2] + r.p_cd_W / np.linalg.norm(r.p_cd_W)))
        worst_aim = max(worst_aim, abs(np.linalg.norm(r.aim_W) - 1.0))
        # aim_W is the table sample at or below s: within one table interval of the bus z line
        worst_aim_dir = max(worst_aim_dir, np.linalg.norm(np.cross(r.aim_W, r.R_W_bd[:, 2])))
        # the same field, so the camera world rate is the bus rate rotated to world
        worst_rate = max(worst_rate, np.linalg.norm(r.omega_ed_W - r.R_W_bd @ r.omega_bd_D))
    within("p_ed - p_cd - r_cam z_ed", worst_off, 1e-14, measured=1.3e-16)
    # between table nodes z_bd follows the SLERP geodesic, p_cd the helix: O(interval angle^2)
    within("z_bd + p_cd/|p_cd| (points at the centre)", worst_z, 1e-5, measured=1.4e-7)
    within("|aim_W| - 1 (on the sphere)", worst_aim, 1e-14, measured=1.1e-16)
    max_interval_angle = float(np.diff(_guidance().helix.s_table).max()) / R_ORBIT
    # structural bound: at most one interval behind (ratio <= 1), 2 leaves room for round-off
    within("|aim_W x z_bd| / largest table-interval angle", worst_aim_dir / max_interval_angle, 2.0,
           measured=0.48)
    within("omega_ed_W - R_bd omega_bd_D", worst_rate, 1e-15, measured=0.0)


def test_mission_completes_at_the_end_of_the_path():
    spec = _spec()
    g = _guidance(spec)
    refs = _fly(g, 0.3, extra_after_complete=5)
    first = next(i for i, r in enumerate(refs) if r.complete)
    assert first > 0 and not any(r.complete for r in refs[:first])
    assert all(r.progress < 1.0 for r in refs[:first])
    for r in refs[first:]:
        assert r.complete and r.s == g.length and r.progress == 1.0
        assert r.s_dot == 0.0 and not np.any(r.v_cd_W) and not np.any(r.nu_e_plus_des)
    assert g.s_d == g.length
    end_pole = np.linalg.norm(refs[-1].p_cd_W - np.array([0.0, 0.0, -R_ORBIT]))
    within("final p_cd at the south pole", end_pole, 1e-14, measured=2.4e-16)
    # the flight time is about length / cruise speed plus half the ramp (smoothstep mean 1/2)
    t_expected = g.length / spec.orbit.cruise_speed + 0.5 * spec.startup.ramp_time
    within("completion time vs L/v + T/2 (relative)", abs(refs[first].t - t_expected) / t_expected, 1e-2,
           measured=1.0e-3)


MEASURED_POLE = 3.6e-15


def test_speed_profile_bounds_centripetal_and_path_acceleration():
    """The reference slows where the helix turns tightly (the poles: curvature 4 N / R) so that
    v^2 kappa <= a, changes speed no faster than a along the path, and comes to rest at the end."""
    from breve.guidance.mission import MIN_SPEED

    spec = _spec(profile=True)
    g = _guidance(spec)
    a, v_cruise = spec.orbit.max_acceleration, spec.orbit.cruise_speed
    s, v, kappa = g.helix.s_table, g.v_table, g.helix.curvature_table()
    # At a pole the path is an Archimedean spiral r = R phi / (2 N) (geodesic curvature 4 N / R)
    # on the sphere (normal curvature 1 / R).
    N, R = spec.orbit.revolutions, g.helix.radius
    within("pole curvature vs sqrt(16 N^2 + 1) / R", abs(kappa[0] * R - np.sqrt(16 * N * N + 1)), 1e-9,
           measured=MEASURED_POLE)
    assert v.max() <= v_cruise and v.min() == MIN_SPEED and v[-1] == MIN_SPEED
    within("max v^2 kappa - a (relative)", max((v ** 2 * kappa).max() / a - 1, 0.0), 1e-12, measured=0.0)
    dv2 = np.abs(np.diff(v ** 2)) / (2 * np.diff(s))  # |v dv/ds| on each interval
    within("max |v dv/ds| - a (relative)", max(dv2.max() / a - 1, 0.0), 1e-9, measured=0.0)
    assert v[len(v) // 2] == v_cruise  # the equator flies at cruise
    # The flown reference after the startup ramp honours the bound in its feed-forward.
    refs = _fly(g, 0.03, extra_after_complete=1)
    late = [r for r in refs if r.t > spec.startup.ramp_time and not r.complete]
    worst = max(float(np.linalg.norm(r.a_cd_W)) for r in late)
    within("max |a_cd| after the ramp - sqrt(2) a (relative)", max(worst / (np.sqrt(2) * a) - 1, 0.0), 1e-2,
           measured=0.0)
    assert refs[-1].complete


class _Unfingerprinted:
    """A target without ``fingerprint``: its path tables are built afresh every time."""

    def __init__(self, target):
        self._target = target
        self.bounding_radius = target.bounding_radius

    def aim_points(self, points_W):
        return self._target.aim_points(points_W)


def test_path_tables_are_reused_per_target_and_orbit_and_read_only():
    """A second mission on the same target and orbit shares the first one's tables (read-only),
    and flies the references a fresh build gives, bit for bit; another orbit builds its own."""
    from breve.inspection import load_target

    spec = MissionSpec.model_validate({"target": {"mesh": "satellite"}})
    first = MissionGuidance(load_target(spec.target), spec.guidance, samples=2001)
    again = MissionGuidance(load_target(spec.target), spec.guidance, samples=2001)
    fresh = MissionGuidance(_Unfingerprinted(load_target(spec.target)), spec.guidance, samples=2001)
    assert again.helix is first.helix and again.aim_table_W is first.aim_table_W
    assert fresh.helix is not first.helix
    with pytest.raises(ValueError):
        first.aim_table_W[0, 0] = 0.0  # read-only: no mission can change another's path
    p = first.start().p_cd_W
    for k in range(50):
        a, b = again.update(0.03 * k, p, 0.03), fresh.update(0.03 * k, p, 0.03)
        for field in ("p_cd_W", "v_cd_W", "a_cd_W", "R_W_bd", "omega_bd_D", "R_W_ed", "nu_e_plus_des", "aim_W"):
            assert np.array_equal(getattr(a, field), getattr(b, field)), field
    other = spec.guidance.model_copy(update={"orbit": spec.guidance.orbit.model_copy(update={"revolutions": 4.0})})
    assert MissionGuidance(load_target(spec.target), other, samples=2001).helix is not first.helix
    sphere = MissionSpec.model_validate({"target": {"mesh": "sphere", "radius": 0.7}})
    assert (MissionGuidance(load_target(sphere.target), sphere.guidance, samples=2001).helix
            is not MissionGuidance(load_target(sphere.target.model_copy(update={"radius": 0.8})), sphere.guidance,
                                   samples=2001).helix)


def test_camera_reference_across_a_gap_between_two_panels_stays_continuous_and_in_reach():
    """Two parallel panels 1 m apart with nothing between them: rays from the path toward the
    centre hit a panel or pass between them and miss. The camera reference must not jump
    there (the mechanism of the bus flips on real models: an axis bent toward the nearest
    surface jumped between panels within one table sample, at up to 82 rad/m of path), and the
    arm must not be asked for a pose it cannot hold: the camera sits at the standoff on the bus
    reference's inward axis everywhere, its rate is the bus reference's, at most 1/R per metre."""
    import trimesh

    from breve.inspection.targets import MeshTarget

    panels = trimesh.util.concatenate([trimesh.creation.box(extents=(1.2, 0.04, 1.2)).apply_translation(
        [0.0, y, 0.0]) for y in (-0.5, 0.5)])
    target = MeshTarget(panels, name="two panels")
    spec = _spec()
    g = MissionGuidance(target, spec)
    # the path crosses the gap and the panels (measured: 13761 misses of 20001 rays)
    assert 100 < target.n_aim_misses < len(g.aim_table_W) - 100
    R, r_cam = g.helix.radius, spec.camera.standoff
    s = np.linspace(0.0, g.length, 40001)
    refs = [g.reference_at(0.0, si, 0.1, 0.0) for si in s]
    p_ed = np.array([r.p_ed_W for r in refs])
    worst_pose, worst_rate = 0.0, 0.0
    for r in refs:
        worst_pose = max(worst_pose, np.abs(r.R_W_bd.T @ (r.p_ed_W - r.p_cd_W) - [0.0, 0.0, r_cam]).max(),
                         np.abs(r.R_W_bd.T @ r.R_W_ed - np.eye(3)).max())
        worst_rate = max(worst_rate, np.linalg.norm(r.omega_ed_W) / 0.1 * R)
    step = np.linalg.norm(np.diff(p_ed, axis=0), axis=1) / np.diff(s)
    within("camera pose in the bus reference frame - (r_cam e_z, I)", worst_pose, 1e-14, measured=8.9e-16)
    # the inward axis turns at exactly 1/R per metre on the sphere; SLERP between nodes keeps it
    within("camera reference rate * R per unit path speed - 1", abs(worst_rate - 1.0), 1e-6, measured=5.2e-8)
    # the camera moves on a sphere of radius R - r_cam: (1 - r_cam / R) per metre of path
    within("camera path step / path step - (1 - r_cam / R)", np.abs(step - (1.0 - r_cam / R)).max(), 1e-4,
           measured=3.7e-6)
