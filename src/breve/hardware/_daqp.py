"""DAQP from compiled (Numba nopython) code: the same C solver ``daqp.solve`` calls.

``daqp.solve`` is a thin wrapper: it fills DAQP's three C structures (the problem, the settings,
the result) from its arguments and calls ``daqp_quadprog``, which the installed extension module
exports. :func:`quadprog` fills the same structures, byte for byte, and calls the same function,
so its ``x`` and exit flag are the wrapper's to the bit (``tests/test_bus_hardware.py`` holds
them on random allocation problems); the settings are the wrapper's own defaults, read from its
signature, with the caller's ``primal_tol``.

The structures' layout is that of the pinned DAQP (``DAQPProblem``, ``DAQPSettings`` and
``DAQPResult`` of 0.11.0's ``types.h`` and ``api.h``, x86-64 natural alignment). With another
version installed :data:`AVAILABLE` is False and the allocation calls ``daqp.solve`` instead.
The solver is registered with llvmlite under a fixed symbol name, as :mod:`breve._lapack_jit`
does for LAPACK, so that Numba's on-disk cache stays valid in the next process.
"""

from __future__ import annotations

import ctypes
import functools
import inspect
from pathlib import Path

import llvmlite.binding as llvm
import numpy as np
from numba import config, njit, types

#: The DAQP whose structure layout this module writes.
LAYOUT_VERSION = "0.11.0"

try:
    import daqp

    # The installed distribution's metadata folder beside the module: one stat, where
    # importlib.metadata.version scans every installed distribution (~40 ms at start-up). Another
    # layout of the install reads as another version: the wrapper's path, never a wrong structure.
    AVAILABLE = (Path(daqp.__file__).parent / f"daqp-{LAYOUT_VERSION}.dist-info").is_dir()
except ImportError:
    AVAILABLE = False

# DAQPProblem (80 bytes): int n, m, ms; then (from byte 16) the pointers H, f, A, bupper, blower,
# sense, break_points; int nh, problem_type at bytes 72, 76. As int64 slots:
_P_SLOTS = 10
# DAQPSettings (136 bytes) as float64 slots: five tolerances, then cycle_tol and iter_limit as two
# int32 at bytes 40 and 44, then ten doubles from byte 48, then eq_reduction and presolve as two
# int32 at bytes 128 and 132.
_S_SLOTS = 17
_S_DOUBLES = ("primal_tol", "dual_tol", "zero_tol", "pivot_tol", "progress_tol")
_S_INTS_A = ("cycle_tol", "iter_limit")          # int32 indices 10, 11
_S_DOUBLES_B = ("fval_bound", "eps_prox", "eta_prox", "rho_soft", "rel_subopt", "abs_subopt", "sing_tol",
                "refactor_tol", "time_limit", "w_soft")   # slots 6..15
_S_INTS_B = ("eq_reduction", "presolve")           # int32 indices 32, 33
# DAQPResult (64 bytes): pointers x, lam; doubles fval, soft_slack; int exitflag, iter, nodes at
# bytes 32, 36, 40; doubles solve_time, setup_time at bytes 48, 56.
_R_SLOTS = 8
_R_EXITFLAG = 8   # its int32 index


def settings(primal_tol: float) -> np.ndarray:
    """(17,) float64, DAQPSettings' bytes: ``daqp.solve``'s defaults with ``primal_tol``."""
    if not AVAILABLE:
        raise RuntimeError(f"breve's compiled DAQP call needs daqp {LAYOUT_VERSION}")
    values = {**_wrapper_defaults(), "primal_tol": primal_tol}
    buf = np.zeros(_S_SLOTS)
    ints = buf.view(np.int32)
    for i, name in enumerate(_S_DOUBLES):
        buf[i] = float(values[name])
    for i, name in enumerate(_S_INTS_A):
        ints[10 + i] = int(values[name])
    for i, name in enumerate(_S_DOUBLES_B):
        buf[6 + i] = float(values[name])
    for i, name in enumerate(_S_INTS_B):
        ints[32 + i] = int(values[name])
    return buf


@functools.cache
def _wrapper_defaults() -> dict:
    """``daqp.solve``'s keyword defaults (read once: a signature costs ~0.1 ms)."""
    return {k: p.default for k, p in inspect.signature(daqp.solve).parameters.items()}


def _external():
    if not AVAILABLE:
        return None
    address = ctypes.cast(ctypes.CDLL(daqp.__file__).daqp_quadprog, ctypes.c_void_p).value
    if config.DISABLE_JIT:
        # the interpreted fallback (NUMBA_DISABLE_JIT=1): the same symbol through ctypes
        return ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p)(address)
    symbol = "breve_daqp_quadprog"
    llvm.add_symbol(symbol, address)
    return types.ExternalFunction(symbol, types.void(types.voidptr, types.voidptr, types.voidptr))


_quadprog = _external()


@njit(cache=True)
def quadprog(H, f, A, bupper, blower, sense, settings_buf, x):
    """DAQP on ``min 0.5 x' H x + f' x`` s.t. ``blower <= [x[:ms]; A x] <= bupper`` with the
    constraint kinds ``sense`` (int32; 5: equality), as ``daqp.solve(H, f, A, bupper, blower,
    sense, **settings)`` solves it.

    Args:
        H: (n, n) C-order; f: (n,); A: (mA, n) C-order; bupper, blower: (m,), the first
            ``m - mA`` simple bounds; sense: (m,) int32 (DAQP may mark it, as the wrapper lets
            it); settings_buf: :func:`settings`'s buffer; x: (n,) written with the solution.

    Returns:
        DAQP's exit flag (1: optimal).
    """
    n = H.shape[0]
    m = bupper.shape[0]
    mA = A.shape[0]
    problem = np.zeros(_P_SLOTS, dtype=np.int64)
    p32 = problem.view(np.int32)
    p32[0], p32[1], p32[2] = n, m, m - mA
    problem[2] = H.ctypes.data
    problem[3] = f.ctypes.data
    if mA > 0:
        problem[4] = A.ctypes.data
    if m > 0:
        problem[5] = bupper.ctypes.data
        problem[6] = blower.ctypes.data
        problem[7] = sense.ctypes.data
    lam = np.empty(max(m, 1))
    result = np.zeros(_R_SLOTS, dtype=np.int64)
    result[0] = x.ctypes.data
    if m > 0:
        result[1] = lam.ctypes.data
    _quadprog(result.ctypes, problem.ctypes, settings_buf.ctypes)   # daqp_quadprog(res, qp, settings)
    # the arrays whose addresses the structures hold are alive to here (arguments, or used below)
    flag = result.view(np.int32)[_R_EXITFLAG]
    lam[0] = 0.0
    return flag
