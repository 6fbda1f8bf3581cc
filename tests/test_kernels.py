"""The compiled kernels: the interpreted fallback (``py_func``, the same source) gives the same
numbers, LAPACK from compiled code is scipy's to the bit, and a cold cache is detected.

The physics the kernels compute is checked against independent references elsewhere (finite
differences, ABA, MuJoCo: test_circumcentroidal.py, test_control.py, test_guidance.py); here the
compiled and the interpreted runs of one source must agree.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import SPECS, random_states
from scipy.linalg import lapack

from breve import _lapack_jit
from breve.control import _kernel as control_kernel
from breve.control.digital import DigitalController
from breve.dynamics import circumcentroidal
from breve.guidance import MissionGuidance
from breve.guidance import _kernel as guidance_kernel
from breve.inspection import load_target
from breve.kernels import cold_kernels, warm_up
from breve.model import load_robot
from breve.spec import load_spec


def test_lapack_from_compiled_code_is_scipys_to_the_bit():
    rng = np.random.default_rng(50)
    for _ in range(50):
        A = rng.standard_normal((12, 12))
        np.testing.assert_array_equal(_lapack_jit.singular_values(A)[0], lapack.dgesdd(A, compute_uv=0)[1])
        lu, piv, _ = lapack.dgetrf(A)
        np.testing.assert_array_equal(_lapack_jit.inverse(A)[0], lapack.dgetri(lu, piv)[0])
        B = A[:6, :7].copy()
        U, s, Vt, _ = lapack.dgesdd(B, full_matrices=1)
        got = _lapack_jit.svd(B)
        for a, b in zip(got[:3], (U, s, Vt)):
            np.testing.assert_array_equal(a, b)
        assert _lapack_jit.det_sign(A) == np.sign(np.linalg.det(A))
        x, info = _lapack_jit.general_solve(A[:7, :7], A[:7, 8].copy())   # the reconstruction's exact tier
        np.testing.assert_array_equal(x, lapack.dgesv(A[:7, :7], A[:7, 8])[2])
        X, info = _lapack_jit.general_solve_columns(A[:3, :3].copy(), A[:3, 3:12].copy())   # the redundant arm's Schur complement
        assert info == 0 and not X.flags.c_contiguous   # column-major, as np.linalg.solve's result in compiled code
        np.testing.assert_array_equal(X, lapack.dgesv(A[:3, :3], A[:3, 3:12])[2])
        # The SPD solves and the generalized eigenvalues of the damping laws and mu_max, on a
        # matrix whose two triangles differ in the last bits (as R diag(d) R^T's do).
        P = A[:9, :9] @ A[:9, :9].T + 0.1 * np.eye(9)
        P[0, 1] += 1e-15
        D, b = A[3:, 3:] @ A[3:, 3:].T, A[:9, 11].copy()
        x, info = _lapack_jit.spd_solve(P, b)
        np.testing.assert_array_equal(x, lapack.dposv(P, b)[1])
        F, info = _lapack_jit.cholesky_upper(P)
        c = lapack.dpotrf(P, lower=0, clean=0)[0]
        np.testing.assert_array_equal(F.T, c)
        np.testing.assert_array_equal(_lapack_jit.cholesky_solve(F, b), lapack.dpotrs(c, b, lower=0)[0])
        np.testing.assert_array_equal(_lapack_jit.generalized_eigenvalues(D, P)[0], lapack.dsygv(D, P, jobz="N")[0])
        w, V, info = _lapack_jit.symmetric_eigen(P)   # the modal gains' square root, from the lower triangle
        w_ref, V_ref, info_ref = lapack.dsyevd(P, compute_v=1, lower=1)
        assert info == info_ref == 0 and not V.flags.c_contiguous
        np.testing.assert_array_equal(w, w_ref)
        np.testing.assert_array_equal(V, V_ref)
    # Not positive definite: the same info as the wrappers'.
    assert _lapack_jit.spd_solve(-np.eye(9), np.ones(9))[1] == lapack.dposv(-np.eye(9), np.ones(9))[2] == 1
    singular = np.diag([1.0, 0.0, 2.0])   # exactly singular: info names the zero pivot, as dgesv's
    assert _lapack_jit.general_solve(singular, np.ones(3))[1] == lapack.dgesv(singular, np.ones(3))[3] == 2
    assert _lapack_jit.general_solve_columns(singular, np.ones((3, 2)))[1] == 2
    assert _lapack_jit.generalized_eigenvalues(np.eye(9), -np.eye(9))[1] == 10


@pytest.fixture(scope="module")
def mission_parts():
    spec = load_spec(SPECS / "inspection.yaml")
    guidance = MissionGuidance(load_target(spec.target), spec.guidance)
    return spec, guidance


def test_guidance_kernels_interpreted_agree(mission_parts):
    """The reference and the guidance step (progress law and reference), compiled vs
    interpreted, at 200 arc lengths."""
    _, g = mission_parts
    h, bf = g.helix, g.bus_field
    rng = np.random.default_rng(51)
    for s in rng.uniform(0.0, h.length, 200):
        args = (s, 0.02, 1e-4, g.r_cam, h.s_table, h.u_table, h.du_ds, h.R_scaled, h.revolutions, h.length,
                bf.R, bf.w, bf.ds)
        for a, b in zip(guidance_kernel.reference(*args), guidance_kernel.reference.py_func(*args)):
            np.testing.assert_array_equal(a, b)
        p_c = h.at(s).p_W + rng.normal(0.0, 0.01, 3)
        args = (30.0, p_c, s, 20.0, 0.5, g.r_cam, h.s_table, h.u_table, h.du_ds, h.R_scaled, h.revolutions,
                h.length, g.v_table, bf.R, bf.w, bf.ds)
        (sd, sdd, ref), (sd_i, sdd_i, ref_i) = guidance_kernel.update(*args), guidance_kernel.update.py_func(*args)
        assert (sd, sdd) == (sd_i, sdd_i)
        for a, b in zip(ref, ref_i):
            np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["ur3_box", "ur3_7_box"])
def test_control_kernels_interpreted_agree(mission_parts, name):
    """The law and the actuator command, compiled vs interpreted, at 20 random states: equal to
    1e-12 relative (the interpreted NumPy and the compiled BLAS calls measured bit-equal)."""
    spec, g = mission_parts
    robot = load_robot(name)
    ctrl = DigitalController(spec.controller, robot, spec.guidance.camera.standoff)
    ref = g.start()
    for q, v in random_states(robot, seed=52, n=20, s_min_J_floor=0.03):
        dyn = circumcentroidal(robot, q, 0.1 * v)
        out = ctrl.law.compute(dyn, ref, spec.controller.dt)
        v_next = ctrl.damping.step(out.reduced, spec.controller.dt)
        args = (out.reduced.M, out.reduced.v, v_next, spec.controller.dt, dyn.C_hat[3:], dyn.y, dyn.Gamma,
                out.f_c_W, 10.0, True, 0.05, True, ctrl.joint_limit, ctrl.speed_limit, dyn.v[6:])
        for a, b in zip(control_kernel.command(*args), control_kernel.command.py_func(*args)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()))
        for fn in (control_kernel.quaternion_error, control_kernel.attitude_error):
            for a, b in zip(fn(dyn.oMcam.rotation), fn.py_func(dyn.oMcam.rotation)):
                np.testing.assert_array_equal(a, b)


def test_warm_cache_is_warm_and_a_fresh_cache_dir_is_cold(tmp_path):
    """After warm_up every kernel's cache index is on disk; a process pointed at an empty cache
    folder (NUMBA_CACHE_DIR) sees every one of them cold, and says so before compiling."""
    warm_up()
    assert cold_kernels() == []
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    code = "from breve.kernels import cold_kernels, announce_if_cold; import sys; print(len(cold_kernels())); announce_if_cold(sys.stdout)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
    n_cold, message = out.stdout.splitlines()[:2]
    assert int(n_cold) >= 20  # measured 30: every compiled function of the step
    assert message.startswith("breve: compiling") and "cached afterwards" in message


_FALLBACK_RUN = """
import hashlib, sys
import numpy as np
import breve
from breve.runlog import open_run
res = breve.run(sys.argv[1], out=sys.argv[2], overrides=["simulation.duration=1", "simulation.termination=duration"])
reader = open_run(res.run_dir)
for name in reader.signals():
    print(name, hashlib.sha256(np.ascontiguousarray(reader.signal(name)).tobytes()).hexdigest())
sys.stdout.flush()
# Skip the interpreter's teardown: once in 17 tries a native library's thread aborted it
# ("terminate called without an active exception") after the run was complete; that is not
# what this test is about, and the run's log above is already whole.
import os
os._exit(0)
"""


@pytest.mark.parametrize("spec", ["inspection.yaml", "legacy_explicit.yaml"])
def test_interpreted_fallback_flies_the_same_mission(tmp_path, spec):
    """``NUMBA_DISABLE_JIT=1`` (every kernel's source run by the interpreter, LAPACK through
    ctypes on the same symbols) flies 1 s of the reference mission, on the multibody and on the
    reduced plant, to the same log as the compiled kernels, every signal to the bit (measured:
    all 47 and 50 equal). Before the ctypes route the interpreted LAPACK calls silently did
    nothing."""
    logs = []
    for name, env in (("interpreted", {"NUMBA_DISABLE_JIT": "1"}), ("compiled", {})):
        done = subprocess.run([sys.executable, "-c", _FALLBACK_RUN, str(SPECS / spec), str(tmp_path / name)],
                              check=True, capture_output=True, text=True, env={**os.environ, **env})
        logs.append(done.stdout.splitlines())
    assert len(logs[0]) > 40
    assert logs[0] == logs[1]


_OVERLOADS = """
import json
import breve.kernels as K
K.warm_up(group="plants")
print(json.dumps({f"{d.py_func.__module__}.{d.py_func.__name__}": [str(s) for s in d.overloads]
                  for d in K._dispatchers() if len(d.overloads) > 1}))
"""

#: Kernels compiled for two argument types on purpose: ``_add_half_skew`` takes a block of a
#: larger matrix (a non-contiguous view) as well as a whole one.
_TWO_TYPES = {"breve.sim.plants._liegroup._add_half_skew"}


@pytest.mark.slow
def test_a_first_compile_compiles_each_plant_kernel_once(tmp_path):
    """Numba compiles a kernel again for every new argument type, and a literal ``False`` or a
    read-only array is a type of its own: before the fix the RK4 compiled four times (a literal
    from run_free and the pulses, a read-only global from rk4_step), 1.26 s each. In an empty
    cache the plant half of the warm-up (about 45 s) now compiles each kernel for one argument
    type (the two-type ones listed, with their reason)."""
    import json

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", _OVERLOADS], env=env, capture_output=True, text=True, timeout=600,
                         check=True)
    twice = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(twice) <= _TWO_TYPES, twice


def test_put_copies_into_the_view_and_refuses_another_shape():
    """breve._put's loops, compiled: the slice's parent changes, to the bit; a length or shape that
    differs is a ValueError (Numba's setitem raises too), not a write past the end."""
    from breve._put import put, put2

    a, b = np.zeros(6), np.array([0.1, -0.0, np.nextafter(1.0, 2.0)])
    put(a[3:], b)
    assert a.tobytes() == np.concatenate((np.zeros(3), b)).tobytes()
    M = np.zeros((4, 4))
    put2(M[1:3, 2:], np.arange(4.0).reshape(2, 2))
    assert np.array_equal(M[1:3, 2:], [[0.0, 1.0], [2.0, 3.0]]) and M.sum() == 6.0
    put(M[3], np.ones(4))
    assert np.array_equal(M[3], np.ones(4))
    with pytest.raises(ValueError):
        put(a[:2], b)
    with pytest.raises(ValueError):
        put2(M[:2, :2], np.ones((2, 3)))


_HELPERS_COMPILED = """
import collections, json
from numba.core import event
compiled = collections.Counter()
class Count(event.Listener):
    def on_start(self, e):
        d = e.data["dispatcher"]
        compiled[d.py_func.__module__] += 1
    def on_end(self, e):
        pass
event.register("numba:compile", Count())
import breve.kernels as K
K.warm_up()
print(json.dumps(compiled))
"""


@pytest.mark.slow
def test_a_first_compile_formats_no_strings(tmp_path):
    """No kernel copies an array into a slice or a row with Numba's own setitem, whose shape
    error formats its message at run time (breve._put): in an empty cache the whole warm-up
    compiles none of Numba's string helpers (before: 36 compilations of numba.cpython.unicode and
    51 of its builtins, 3.1 s and 1.8 s exclusive in one process, bench/compile_cost.py, paid by
    each of the warm-up's processes; measured now 0 and 9, the builtins other array code needs)."""
    import json

    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    out = subprocess.run([sys.executable, "-c", _HELPERS_COMPILED], env=env, capture_output=True, text=True,
                         timeout=900, check=True)
    compiled = json.loads(out.stdout.strip().splitlines()[-1])
    assert compiled.get("numba.cpython.unicode", 0) == 0, compiled
    assert compiled.get("numba.cpython.builtins", 0) <= 12, compiled   # measured 9 (51 before)
    # nor its quicksort: the pulses sort their cut times by insertion (6 compilations, 1.4 s before)
    assert compiled.get("numba.misc.quicksort", 0) == 0, compiled


_RUN_COUNTING_COMPILES = """
import sys, warnings
warnings.simplefilter("ignore")
import breve
from numba.core import event
compiled = []
class Count(event.Listener):
    def on_start(self, e):
        d = e.data["dispatcher"]
        compiled.append(f"{d.py_func.__module__}.{d.py_func.__name__}")
    def on_end(self, e):
        pass
with event.install_listener("numba:compile", Count()):
    breve.run(sys.argv[1], out=sys.argv[2], overrides=["simulation.duration=2"])
    if len(sys.argv) > 3:   # and the diagnostics that replay the run's own logged states
        from breve.cli import app
        for command in ("report", "stability"):
            try:
                app([command, sys.argv[2]], standalone_mode=False)
            except SystemExit:
                pass
print(len(compiled), sorted(set(compiled)))
"""


@pytest.mark.slow
def test_after_the_warm_up_a_mission_compiles_nothing(tmp_path):
    """``python -m breve.kernels`` into an empty cache, then in fresh processes the reference
    mission (bus hardware, coverage, keep-out) with ``breve report`` and ``breve stability`` on
    its run, and the scan-aim mission: not one compilation. Before the fixes the first mission
    compiled the ray cast again for the read-only points of a kept path table (5 compilations,
    measured), and the report compiled the dynamics' algebra for a run log's read-only states and
    the guidance for the writable copies of the path tables its replay made."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    subprocess.run([sys.executable, "-m", "breve.kernels"], env=env, check=True, capture_output=True, timeout=900)
    for spec, diagnostics in (("inspection.yaml", ["diagnostics"]), ("inspection_scan.yaml", [])):
        out = subprocess.run([sys.executable, "-c", _RUN_COUNTING_COMPILES, str(SPECS / spec), str(tmp_path / spec),
                              *diagnostics], env=env, check=True, capture_output=True, text=True, timeout=600)
        assert out.stdout.strip().splitlines()[-1] == "0 []", (spec, out.stdout)


@pytest.mark.slow
def test_a_cold_cache_is_warmed_before_the_first_step(tmp_path):
    """``breve run`` on an empty cache runs the install's warm-up first (a process per group on
    two cores) rather than compiling kernel by kernel inside the mission: it says so, the cache is
    then whole, and the next run compiles nothing and says nothing (measured: a cold 20 s
    reference mission 42.8-47.9 s against 77.4-78.5 s before, three alternated pairs in a
    loaded hour)."""
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    cmd = [sys.executable, "-m", "breve.cli", "run", str(SPECS / "inspection.yaml"), "--set", "simulation.duration=2",
           "--set", "simulation.termination=duration", "--no-progress"]
    first = subprocess.run([*cmd, "--out", str(tmp_path / "first")], env=env, capture_output=True, text=True,
                           timeout=900, check=True)
    lines = first.stderr.splitlines()
    assert lines[0].startswith("breve: compiling") and "cached afterwards" in lines[0], first.stderr
    cores = len(os.sched_getaffinity(0))
    assert lines[1].startswith("breve: kernels ready in") and (("2 processes" in lines[1]) == (cores >= 2)), lines[1]
    code = "from breve.kernels import cold_kernels; print(len(cold_kernels()))"
    left = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
    assert left.stdout.strip() == "0"
    second = subprocess.run([*cmd, "--out", str(tmp_path / "second")], env=env, capture_output=True, text=True,
                            timeout=300, check=True)
    assert "breve: compiling" not in second.stderr and "kernels ready" not in second.stderr


_FLY_VARIANTS = """
import json, sys, tempfile, warnings
from pathlib import Path
warnings.simplefilter("ignore")
import breve
from numba.core import event
cases = json.loads(sys.argv[1])
compiled = {}
class Count(event.Listener):
    def on_start(self, e):
        d = e.data["dispatcher"]
        compiled.setdefault(name, []).append(f"{d.py_func.__module__}.{d.py_func.__name__}")
    def on_end(self, e):
        pass
with tempfile.TemporaryDirectory() as tmp, event.install_listener("numba:compile", Count()):
    for i, (name, spec, overrides) in enumerate(cases):
        breve.run(spec, out=Path(tmp) / str(i), overrides=["simulation.duration=1", "simulation.termination=duration",
                                                          *overrides])
print(json.dumps(compiled))
"""

TARGETS = SPECS / "targets"

#: Missions beyond the warm-up's own two robots and sphere: example-robot-data's arms, the NASA
#: meshes as downloaded, the other plants, the navigation and the scan aim, the seed's specs.
_VARIANTS = [
    ("xarm7_box", "inspection.yaml", ["robot.model=xarm7_box"]),
    ("ur10_box", "inspection.yaml", ["robot.model=ur10_box"]),
    ("ur5_box ideal bus", "inspection_ideal.yaml", ["robot.model=ur5_box"]),
    ("TDRS mesh", "inspection.yaml", [f"target.mesh={TARGETS / 'tdrs.stl'}", "target.recentre=true",
                                      "target.size=3.5"]),
    ("Juno mesh, scan aim", "inspection_scan.yaml", [f"target.mesh={TARGETS / 'Juno.stl'}", "target.recentre=true",
                                                     "target.size=3.5"]),
    ("MuJoCo plant", "inspection.yaml", ["plant.backend=mujoco"]),
    ("navigation", "inspection_nav.yaml", []),
    ("reduced plant", "legacy_explicit.yaml", []),
    ("seed truth", "legacy_truth.yaml", []),
    ("ripple at dt 0.10", "omega_ripple_dt010.yaml", []),
]


@pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="nothing is compiled")
def test_missions_beyond_the_warm_up_compile_nothing():
    """With the cache as the install warms it (``python -m breve.kernels``, which flies the UR3
    twins on a sphere), a fresh process flies ten other missions, 1 s each, and compiles not
    one kernel: other arms (example-robot-data's xArm7, UR10 and UR5), the NASA meshes as
    downloaded, the MuJoCo and the reduced plant, navigation, the scan aim, the seed's specs.
    Numba types arrays by dtype, rank, layout and writability, so a new robot or mesh compiles
    nothing only if every array it passes has the warm-up's types (measured: none compiled in
    any of the ten; the slow test above checks the same from an empty cache for two)."""
    import json

    cases = [(name, str(SPECS / spec), overrides) for name, spec, overrides in _VARIANTS]
    out = subprocess.run([sys.executable, "-c", _FLY_VARIANTS, json.dumps(cases)], capture_output=True, text=True,
                         timeout=600, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {}


def test_a_kernel_source_other_than_the_warm_ups_makes_every_kernel_cold():
    """The warm-up records the kernel sources it compiled (their sha256, beside the cache): with
    the record saying other sources, every kernel reads cold, since a kernel carries copies of the
    kernels it calls in other modules and Numba checks its own file only. The record put back,
    the cache is warm again."""
    from pathlib import Path

    from breve import kernels

    dispatchers = kernels._dispatchers()
    record = Path(dispatchers[0]._cache._cache_path) / kernels.SOURCES_RECORD
    kept = record.read_text()
    assert kept.strip() == kernels._sources_digest(dispatchers)
    assert cold_kernels() == []
    try:
        record.write_text("0" * 64 + "\n")
        assert len(cold_kernels()) == len(dispatchers)   # measured 100
    finally:
        record.write_text(kept)
    assert cold_kernels() == []


@pytest.mark.slow
def test_an_edit_of_a_called_kernel_compiles_its_callers_again(tmp_path):
    """A copy of the package, warmed into its own cache; then a comment appended to
    ``damping_laws/_kernel.py``, whose damping step the controller's period calls. Numba alone
    would load the period's cached copy of the old step (it did: 1 hit, 0 misses); here every
    kernel reads cold, and the next warm-up compiles the period again."""
    import shutil

    src = tmp_path / "src"
    shutil.copytree(Path(__file__).resolve().parents[1] / "src" / "breve", src / "breve",
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    env = {**os.environ, "PYTHONPATH": str(src), "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    probe = ("from breve import kernels; from breve.control import _kernel as k; import json; "
             "c = kernels.cold_kernels(); print(json.dumps([len(c), 'breve.control._kernel.controller_period' in c]))")

    def run(*args):
        return subprocess.run([sys.executable, *args], env=env, capture_output=True, text=True, timeout=900,
                              check=True, cwd=tmp_path).stdout.strip().splitlines()[-1]

    run("-m", "breve.kernels")
    assert run("-c", probe) == "[0, false]"
    with open(src / "breve" / "damping_laws" / "_kernel.py", "a") as f:
        f.write("# an edit\n")
    n_cold, period_cold = json.loads(run("-c", probe))
    assert period_cold and n_cold >= 90   # measured 100: every kernel
    run("-m", "breve.kernels")
    assert run("-c", probe) == "[0, false]"
    counted = ("from breve.control import _kernel as k; from breve import kernels; kernels.warm_up(group='control'); "
               "print(sum(k.controller_period.stats.cache_misses.values()), sum(k.controller_period.stats.cache_hits.values()))")
    assert run("-c", counted) == "0 1"   # loaded, not compiled, now that the edit has been warmed


def test_group_processes_take_their_level_unless_numba_opt_is_set(monkeypatch):
    """The controller's group compiles at -O2 and the plants' at the process's own level; a
    ``NUMBA_OPT`` the user set reaches every group unchanged."""
    from breve import kernels

    monkeypatch.delenv("NUMBA_OPT", raising=False)
    assert kernels._group_env("control")["NUMBA_OPT"] == "2"
    assert "NUMBA_OPT" not in kernels._group_env("plants")
    monkeypatch.setenv("NUMBA_OPT", "3")
    assert kernels._group_env("control")["NUMBA_OPT"] == "3"
    assert kernels._group_env("plants")["NUMBA_OPT"] == "3"
