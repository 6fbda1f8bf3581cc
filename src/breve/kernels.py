"""breve's compiled kernels: which there are, whether their on-disk cache is warm, and warming it.

The step's arithmetic is compiled by Numba (``breve.dynamics._kernel``, ``breve.guidance._kernel``,
``breve.damping_laws._kernel``, ``breve.control._kernel``, ``breve.sim.plants._aba`` (and its ``_spatial``, ``_liegroup``, ``_rk4``),
``breve.sim.plants._reduced``, ``breve._guard``, ``breve.sim._resources``,
``breve.inspection._raycast``, ``breve.inspection._keepout``, ``breve.hardware._pulses``,
``breve.hardware._allocation``, with DAQP through :mod:`breve.hardware._daqp`, LAPACK through
:mod:`breve._lapack_jit` and array copies through :mod:`breve._put`) and cached on disk beside the sources (``__pycache__``; Numba falls back to a user cache folder where that is not
writable, or uses ``NUMBA_CACHE_DIR``). The first use after an install or an edit of a kernel
compiles them (about twenty seconds: 100 kernels, 19.5-19.9 s in two processes on a 2-core AMD EPYC,
``bench/compile_cost.py``); afterwards they load in a fraction of a second, in every
process: CLI runs, tests, Dask workers. ``make demo`` and ``make test`` warm the cache at
install (``python -m breve.kernels``: the two :data:`GROUPS` in a process each where there are
two cores), and ``breve run`` and the others compile a cold cache the same way before their first
step, saying so (:func:`ensure_warm`). An edit of any kernel source makes every kernel cold
(:func:`_sources_changed`: a kernel carries copies of the kernels it calls in other modules, which
Numba does not check).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np


def _dispatchers() -> list:
    from breve import _lapack_jit
    from breve.control import _kernel as control
    from breve.dynamics import _kernel as dynamics
    from breve.guidance import _kernel as guidance
    from breve.inspection import _keepout as keepout
    from breve.inspection import _raycast as raycast
    from breve.damping_laws import _kernel as damping_laws
    from breve import _guard as guard
    from breve.sim import _resources as resources
    from breve.sim.plants import _aba as plant
    from breve.sim.plants import _liegroup as liegroup
    from breve.sim.plants import _rk4 as rk4
    from breve.sim.plants import _spatial as spatial
    from breve.sim.plants import _reduced as reduced_plant
    from breve.hardware import _allocation as allocation
    from breve.hardware import _daqp as daqp_jit
    from breve.hardware import _pulses as pulses

    # With another daqp than the compiled call's layout the allocation takes daqp.solve's path, and
    # the kernels of the compiled call are never compiled: not counted, or they would read cold.
    unused = set() if daqp_jit.AVAILABLE else {daqp_jit.quadprog, allocation.allocate_period}
    out = []
    for module in (_lapack_jit, dynamics, guidance, damping_laws, control, spatial, plant, liegroup, rk4, reduced_plant,
                   guard, resources, raycast, keepout, pulses, daqp_jit, allocation):
        for name in sorted(vars(module)):
            obj = getattr(module, name)
            if hasattr(obj, "py_func") and getattr(obj, "_cache", None) is not None and obj.__module__ == module.__name__ \
                    and obj not in unused:
                out.append(obj)
    return out


#: The record, in the first kernel's cache folder, of the kernel sources the cache was last warmed
#: from (:func:`_record_sources`).
SOURCES_RECORD = "breve-kernel-sources.sha256"


def _sources_digest(dispatchers) -> str:
    """sha256 over every kernel module's name and source text."""
    import hashlib

    h = hashlib.sha256()
    for module, path in sorted({(d.py_func.__module__, d.py_func.__code__.co_filename) for d in dispatchers}):
        h.update(module.encode())
        h.update(Path(path).read_bytes())
    return h.hexdigest()


def _sources_record(dispatchers) -> Path:
    """Where :data:`SOURCES_RECORD` is kept: the first kernel's cache folder."""
    return Path(dispatchers[0]._cache._cache_path) / SOURCES_RECORD


def _sources_changed(dispatchers) -> bool:
    """Whether the cache was last warmed from other kernel sources than these.

    Numba stamps a cached function with its own file's content only, and a kernel that calls one
    in another module carries a copy of it: after an edit of ``breve/damping_laws/_kernel.py`` the
    controller's period loaded its cached copy of the old damping step (checked). So a change to
    any kernel source makes every kernel cold. No record (a cache warmed before there was one, or
    in a folder that cannot be written) says nothing: False."""
    try:
        recorded = _sources_record(dispatchers).read_text().strip()
    except (OSError, AttributeError, IndexError):
        return False
    return recorded != _sources_digest(dispatchers)


def _drop_if_sources_changed() -> None:
    """Remove every kernel's cache index where :func:`_sources_changed`, so that the warm-up
    compiles them all again."""
    dispatchers = _dispatchers()
    if _sources_changed(dispatchers):
        for d in dispatchers:
            Path(d._cache._cache_file._index_path).unlink(missing_ok=True)


def _record_sources() -> None:
    """Record the kernel sources the cache is now warm for (nothing where the folder cannot be
    written: the cache is then trusted as Numba trusts it)."""
    import os

    dispatchers = _dispatchers()
    try:
        record = _sources_record(dispatchers)
        tmp = record.with_name(f".{record.name}.{os.getpid()}")
        tmp.write_text(_sources_digest(dispatchers) + "\n")
        os.replace(tmp, record)
    except (OSError, AttributeError, IndexError):
        pass


def cold_kernels() -> list[str]:
    """Names of the kernels with no valid entry in their on-disk cache (those the next use will
    compile): all of them when a kernel source changed since the last warm-up
    (:func:`_sources_changed`). Empty when the cache cannot be inspected."""
    cold = []
    dispatchers = _dispatchers()
    if _sources_changed(dispatchers):
        return [f"{d.py_func.__module__}.{d.py_func.__name__}" for d in dispatchers]
    for d in dispatchers:
        try:
            # Numba's own index of the function's cached compilations: empty when it is missing or
            # stale for this source (Numba checks the source's stamp when it loads it).
            entries = d._cache._cache_file._load_index()
        except (AttributeError, OSError):  # another Numba layout: say nothing rather than guess
            return []
        if not entries:
            cold.append(f"{d.py_func.__module__}.{d.py_func.__name__}")
    return cold


def _warm_pulses(robot, q, dt: float) -> None:
    """A period of the reference bus hardware's allocation and pulses (breve.hardware._allocation,
    breve.hardware._pulses)."""
    from breve.hardware import _pulses
    from breve.hardware.allocation import Allocator
    from breve.hardware.layout import bus_hardware
    from breve.spec import load_spec
    from breve.sim.plants import _tree

    spec = load_spec({"bus": {"thrusters": "reference", "wheels": "reference"}})
    hw = bus_hardware(spec.bus)
    allocator = Allocator(hw, spec.bus, dt)   # its arithmetic around DAQP, with and without the modulation
    allocator.allocate(np.full(3, 1e-3), np.full(3, 1e-4), np.zeros(3), np.zeros(3), np.zeros(hw.n_wheels))
    with allocator.smooth():
        allocator.allocate(np.full(3, 1e-3), np.full(3, 1e-4), np.zeros(3), np.zeros(3), np.zeros(hw.n_wheels))
    allocator.solve(np.full(3, 1e-3), np.full(3, 1e-4), np.zeros(3))   # the QP's data: its own cache entry too
    # a wrench beyond the thrusters (the least squares' path, finish by itself), and the
    # one-call allocation's parts by themselves (their own cache entries)
    allocator.allocate(np.full(3, 1e3), np.full(3, 1e-4), np.zeros(3), np.zeros(3), np.zeros(hw.n_wheels))
    from breve.hardware import _allocation, _daqp

    f_B, tau_star = np.full(3, 1e-3), np.full(3, 1e-4)
    f, upper_eq, lower_eq = _allocation.prepare(hw.axis_B, hw.rotor_inertia, np.zeros(hw.n_wheels), np.zeros(3), f_B,
                                                tau_star, np.zeros(3), allocator.gain, allocator.set_point_B,
                                                allocator._G_thr, allocator._w_thr, allocator._upper,
                                                allocator._lower)[2:]
    if allocator._daqp_settings is not None:   # the pinned daqp: the compiled call's path
        _daqp.quadprog(allocator._H_eq, f, allocator._E, upper_eq, lower_eq, allocator._sense_eq.copy(),
                       allocator._daqp_settings, np.empty(f.shape[0]))

    w, z6 = np.zeros(hw.n_wheels), np.zeros(6)   # the bus plant's record of a period
    _allocation.bus_diagnostics(hw.axis_B, w, dt, z6[3:6], w, z6[3:6], hw.rotor_inertia, hw.max_speed,
                                np.ones(hw.n_thrusters), dt, z6, z6)
    on = np.zeros(hw.n_thrusters)
    on[0] = 0.5 * dt
    none = np.full(robot.n_arm, np.inf)
    _pulses.pulsed_period(*_tree.tree_of(robot.model), q, np.zeros(robot.nv), np.zeros(robot.nv), on,
                          hw.wrench_per_newton, hw.max_force, hw.axis_B, np.zeros(hw.n_wheels), np.zeros(hw.n_wheels),
                          hw.rotor_inertia, hw.max_speed, dt, dt / 2, -none, none)


#: The warm-up's two halves, compiled by two processes at once where there are two cores (their
#: kernels barely overlap): the dynamics, the controller, the seed's plant, keep-out and LAPACK's
#: bridges; and the multibody plants, the bus hardware's pulses and allocation, guidance, the ray
#: casts and the bookkeeping (23.0 and 16.5 s alone at LLVM's -O3 here).
GROUPS = ("control", "plants")

#: LLVM's optimisation level (``NUMBA_OPT``) each group's process of :func:`warm_up_parallel`
#: compiles at, unless ``NUMBA_OPT`` is set already. The controller's kernels are branchy
#: small-matrix code in which -O3's extra passes buy nothing measurable (the reference mission's
#: controller 81-82 us a step at -O2 against 83 at -O3, ``bench/mission_breakdown.py``) and cost
#: their half 3.6 s (19.4 against 23.0 s); the plant's ABA and RK4 loops lose ~8 % at -O2 and stay
#: at -O3. No level changes a bit of a result: without fast-math flags LLVM neither reassociates
#: nor contracts floating-point arithmetic (``bench/log_hashes.py``: every case identical; the
#: tests' interpreted-fallback check holds the installed cache, built this way, to the interpreter's
#: bits). A kernel compiled later in another process (the cache gone stale) takes that process's
#: level.
GROUP_OPT = {"control": "2", "plants": None}


def _warm_control(spec, target) -> None:
    """The dynamics, the digital controller (both gain modes), the seed's plant, the
    reconstruction and keep-out."""
    from breve.control import _kernel as _control_kernel
    from breve.control.digital import DigitalController
    from breve.dynamics import circumcentroidal, gamma_rate_corrected, reconstruct_velocity
    from breve.inspection.keepout import KeepOut
    from breve.model import load_robot
    from breve.sim.plants.reduced import ReducedPlant

    for name in ("ur3_box", "ur3_7_box"):
        robot = load_robot(name)
        q = robot.q_nominal.copy()
        data = robot.create_data()
        dyn = circumcentroidal(robot, q, np.zeros(robot.nv), data, np.zeros((robot.n_arm, robot.n_arm - 6)), 0.025)
        KeepOut(robot, target).update(data)  # data.oMi is at q
        controller = DigitalController(spec.controller, robot, spec.guidance.camera.standoff)
        decision = controller.decide(dyn, _held_reference(dyn), dyn.com, dyn.v_c)
        controller.law.matrices(dyn.M_breve, dyn.oMcam.rotation)  # the manifest's
        _control_kernel.modal_matrices(_control_kernel.task_inertia(dyn.M_breve, robot.n_arm - 6), np.ones(9),
                                       np.ones(9))  # controller.gains: auto
        dt, rest = spec.controller.dt, np.zeros(robot.nv)
        ReducedPlant(robot, controller.damping, spec.controller).advance(q, rest, dyn, decision, dt)
        reconstruct_velocity(dyn, gamma_rate_corrected(dyn, dyn.y, dt))
    _warm_lapack()


def _held_reference(dyn):
    """A reference that holds the robot where it is (the CoM, the bus level, the camera as it
    is), of the guidance's own array types (float64, C order, writable: numba types them as the
    guidance kernels' outputs): the controller's half of the warm-up flies on it without compiling
    the guidance, which the plants' half compiles (the first compile's longer half, by ~5 s)."""
    from breve.guidance.mission import Reference

    z = np.zeros(3)
    return Reference(0.0, 0.0, 0.0, 0.0, False, dyn.com.copy(), z.copy(), z.copy(), np.eye(3), z.copy(),
                     np.array(dyn.oMcam.rotation, order="C"), z.copy(), np.array(dyn.oMcam.translation, order="C"),
                     np.zeros(6), z.copy())


def _warm_plants(spec, target) -> None:
    """The multibody plant (RK4 and Euler, the stop paths, the wheels), the pulses, the ABA, the
    Lie-group maps, the bookkeeping, coverage's ray casts and the scan aim's step."""
    from breve.guidance import MissionGuidance
    from breve.inspection import CoverageMap, PinholeCamera
    from breve.model import load_robot
    from breve.sim.divergence import check_divergence
    from breve.sim.plants import _aba, _liegroup, _tree
    from breve.sim.plants.multibody import PinocchioPlant
    from breve.sim.resources import ResourceTracker
    from breve.spec import load_spec

    for name in ("ur3_box", "ur3_7_box"):
        robot = load_robot(name)
        q = robot.q_nominal.copy()
        dt, rest = spec.controller.dt, np.zeros(robot.nv)
        PinocchioPlant(robot, dt / 2).run(q, rest, rest, dt)
        # A joint on its stop and pushed into it (the resting-torque path, rare in a mission),
        # the Euler plant, and the kernels only the tests call.
        j = int(np.flatnonzero(np.isfinite(robot.upper_limit))[0])
        on_stop, push = q.copy(), rest.copy()
        on_stop[7 + j], push[6 + j] = robot.upper_limit[j], 1.0
        PinocchioPlant(robot, dt / 2).run(on_stop, rest, push, dt)
        PinocchioPlant(robot, dt / 2, integrator="euler").run(q, rest, rest, dt)
        # a bus with wheels (breve.hardware): the gyrostat's free flight and its stop-path step
        wheels = np.array([[0.0, 0.0, 1e-3], [0.0, 1e-3, 0.0]])
        PinocchioPlant(robot, dt / 2).run(q, rest, rest, dt, Hw=wheels)
        PinocchioPlant(robot, dt / 2).run(on_stop, rest, push, dt, Hw=wheels)
        _warm_pulses(robot, q, dt)
        _aba.aba(*_tree.tree_of(robot.model), q, rest, rest)
        _liegroup.jlog6_exp6(np.zeros(6))
    check_divergence(0, q=np.zeros(3), v=np.zeros(3))
    ResourceTracker(1.0, 200.0, 0.03).update(np.ones(3), np.ones(3), np.ones(3))
    guidance = MissionGuidance(target, spec.guidance, samples=201)   # (compiled in both groups: coverage needs it)
    ref = guidance.update(0.0, guidance.start().p_cd_W, spec.controller.dt)
    # a coverage marking's ray cast (one origin), and the scan aim's step (its swing, its re-plan
    # and aim points: rays with one origin each)
    CoverageMap(target).mark(PinholeCamera(), ref.R_W_ed, ref.p_ed_W)
    scan_spec = load_spec({"target": {"mesh": "sphere"}, "guidance": {"camera": {"aim": "scan"}}})
    scan = MissionGuidance(target, scan_spec.guidance, samples=201)
    scan.attach_coverage(CoverageMap(target), PinholeCamera(), target)
    scan.update(0.0, scan.start().p_cd_W, scan_spec.controller.dt)
    target.ray_caster.first_hit(np.zeros((2, 3)), np.ones((2, 3)))
    from breve.inspection import _raycast

    _raycast._dot3(np.ones(3), np.ones(3))  # inlined into the others: its own cache entry only from a direct call


def warm_up(report: Callable[[str], None] | None = None, group: str | None = None) -> float:
    """Compile (or load) every kernel the mission step uses, for the 6- and 7-DoF reference
    robots, by flying one control period of each; returns the wall time [s].

    Args:
        report: called with one line when done.
        group: one of :data:`GROUPS` to warm that half only (what each process of
            :func:`warm_up_parallel` does); None for all.
    """
    from breve.inspection import load_target
    from breve.spec import load_spec

    if group not in (None, *GROUPS):
        raise ValueError(f"unknown kernel group {group!r}: one of {', '.join(GROUPS)}")
    start = time.perf_counter()
    spec = load_spec({"target": {"mesh": "sphere"}, "inspection": {"enabled": False}})
    target = load_target(spec.target)
    if group in (None, "control"):
        _warm_control(spec, target)
    if group in (None, "plants"):
        _warm_plants(spec, target)
    wall = time.perf_counter() - start
    if report is not None:
        report(f"breve: kernels ready in {wall:.1f} s")
    return wall


def warm_up_parallel(report: Callable[[str], None] | None = None, processes: int | None = None) -> float:
    """:func:`warm_up` with its :data:`GROUPS` compiled at once (Numba compiles on one core): the
    group at this process's own optimisation level here, each other one by a process of its own
    at its :data:`GROUP_OPT`; then every kernel loaded here (anything still cold is compiled
    here). Serial where there is one core or ``processes`` is 1. Where a kernel source changed
    since the last warm-up every kernel is compiled again, and the sources are recorded once all
    are warm (:func:`_sources_changed`). Returns the wall time [s].

    Raises:
        RuntimeError: a group's process failed (its output is on stderr).
    """
    import os
    import subprocess

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    n = min(len(GROUPS), cores if processes is None else processes)
    start = time.perf_counter()
    _drop_if_sources_changed()
    if n > 1:
        # One group here rather than in a process of its own: that saves a process's imports
        # (~1.1 s), and the loading pass below then finds everything imported.
        here = next((g for g in GROUPS if GROUP_OPT[g] is None), GROUPS[-1])
        procs = {g: subprocess.Popen([sys.executable, "-m", "breve.kernels", "--group", g], env=_group_env(g))
                 for g in GROUPS if g != here}
        try:
            warm_up(group=here)
        finally:
            failed = [g for g, p in procs.items() if p.wait() != 0]
        if failed:
            raise RuntimeError(f"compiling the kernels failed in group {', '.join(failed)} (see above)")
    warm_up()
    _record_sources()
    wall = time.perf_counter() - start
    if report is not None:
        report(f"breve: kernels ready in {wall:.1f} s" + (f" ({n} processes)" if n > 1 else ""))
    return wall


def _group_env(group: str) -> dict:
    """The environment of ``group``'s warm-up process: this one's, with its :data:`GROUP_OPT`
    level where ``NUMBA_OPT`` is not set."""
    import os

    env = dict(os.environ)
    if GROUP_OPT[group] is not None and "NUMBA_OPT" not in env:
        env["NUMBA_OPT"] = GROUP_OPT[group]
    return env


def _warm_lapack() -> None:
    """Call each LAPACK bridge once by itself: the other kernels compile them into their own
    code, so without a direct call they would have no cache entry and read as cold."""
    from breve import _lapack_jit as lj

    A = np.eye(3) * 2.0
    b = np.ones(3)
    lj.to_fortran(A)
    lj.gesdd_lwork(3, 3, False)
    lj.singular_values(A)
    lj.svd(A)
    lj.lu_factor(A)
    lj.inverse(A)
    lj.det_sign(A)
    lj.spd_solve(A, b)
    lj.general_solve(A, b)
    lj.general_solve_columns(A, np.ones((3, 2)))
    lj.symmetric_eigen(A)
    lj.cholesky_solve(lj.cholesky_upper(A)[0], b)
    lj.generalized_eigenvalues(A, A)


#: Set once this process has found every kernel's cache warm: a cache does not turn cold under a
#: running process, so its later runs (a campaign worker's cases) skip reading the indexes (~4 ms).
_seen_warm = False


def announce_if_cold(stream=None) -> list[str]:
    """Print one line to ``stream`` (stderr) when some kernels are cold; returns their names
    (empty when every kernel's cache is warm)."""
    global _seen_warm
    if _seen_warm:
        return []
    cold = cold_kernels()
    _seen_warm = not cold
    if cold:
        print(f"breve: compiling {len(cold)} kernels (first use after an install or an edit; about twenty "
              "seconds on two cores, cached afterwards)", file=stream or sys.stderr, flush=True)
    return cold


def ensure_warm(stream=None) -> None:
    """Compile the cold kernels now, as ``make`` does at install (:func:`warm_up_parallel`: a
    process per group where there are the cores, each at its :data:`GROUP_OPT`), saying so on
    ``stream`` (stderr); nothing when the cache is warm.

    What a mission, ``breve check``, ``tune``, ``stability``, a diagnosis or a campaign's driver
    calls before its first compiled step. Left to compile on first use, the kernels a mission calls
    would compile one after another in its own process, every one at that process's level: a cold
    ``breve run specs/inspection.yaml`` of 20 s took 77.4-78.5 s so and 42.8-47.9 s after this
    warm-up (three alternated pairs in a loaded hour, the warm-up 38.5-42.1 s of it)."""
    global _seen_warm
    if not announce_if_cold(stream):
        return
    out = stream or sys.stderr
    warm_up_parallel(lambda line: print(line, file=out, flush=True))
    _seen_warm = True


def main(argv: list[str] | None = None) -> int:
    """``python -m breve.kernels [--group G] [--serial]``: warm the cache (what ``make`` runs)."""
    import argparse

    ap = argparse.ArgumentParser(prog="python -m breve.kernels", description="Compile breve's kernels into "
                                 "their on-disk cache (or load them where it is warm).")
    ap.add_argument("--group", choices=GROUPS, help="warm one half only (the parallel warm-up's processes)")
    ap.add_argument("--serial", action="store_true", help="one process (default: one per group where there "
                                                          "are the cores)")
    args = ap.parse_args(argv)
    if args.group is not None:
        warm_up(group=args.group)
        return 0
    announce_if_cold(sys.stdout)
    warm_up_parallel(print, processes=1 if args.serial else None)
    return 0


if __name__ == "__main__":
    sys.exit(main())
