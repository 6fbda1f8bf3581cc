"""Tolerance checks that carry the value measured when the bound was set.

Every bound in the suite is written as ``within(name, residual, bound, measured)``. Set
``RELTOL_SCALE`` to scale all bounds (e.g. ``RELTOL_SCALE=0.1`` to see which are tight), or to 0
to print every residual next to its bound and measured value without failing (like MuJoCo's
``MJTOL_SCALE``).
"""

from __future__ import annotations

import os

SCALE = float(os.environ.get("RELTOL_SCALE", "1"))


def within(name: str, residual: float, bound: float, measured: float) -> None:
    """Assert ``residual <= bound`` (scaled); ``measured`` documents the value seen when set."""
    residual = float(residual)
    if SCALE == 0.0:
        print(f"[tol] {name}: residual {residual:.3e}  bound {bound:.1e}  (measured {measured:.1e})")
        return
    assert residual == residual, f"{name}: residual is NaN"
    assert residual <= bound * SCALE, (
        f"{name}: residual {residual:.3e} exceeds bound {bound * SCALE:.1e} (measured {measured:.1e} when set)"
    )
