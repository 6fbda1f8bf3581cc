"""The keep-out bound of :class:`breve.inspection.keepout.KeepOut`, compiled (Numba, cached on disk).

The only copy of eq. (1) of ``KeepOut``: each body's bound vertices placed in the world by their
joints' placements, and each body's floor lowered by the largest displacement of its vertices
since its last exact distance (and by the slack). The bound only decides which bodies need a coal
call: the minimum logged is coal's exact distance whatever the bound's last bits.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def vertex_bounds(H: np.ndarray, V: np.ndarray, vj: np.ndarray, W_last: np.ndarray, floor: np.ndarray,
                  starts: np.ndarray, slack: float) -> tuple[np.ndarray, np.ndarray]:
    """``(W (K, 3) [m], bound (B,) [m])``: the vertices ``V`` (K, 3) (joint frames) placed by the
    world-from-joint transforms ``H`` (J, 4, 4), vertex k by ``H[vj[k]]``, and per body b (rows
    ``starts[b]`` up to the next body's) ``floor[b] - max_k |W_k - W_last_k| - slack``."""
    K, B = V.shape[0], floor.shape[0]
    W = np.empty((K, 3))
    for k in range(K):
        h = H[vj[k]]
        for r in range(3):
            W[k, r] = h[r, 0] * V[k, 0] + h[r, 1] * V[k, 1] + h[r, 2] * V[k, 2] + h[r, 3]
    bound = np.empty(B)
    for b in range(B):
        end = starts[b + 1] if b + 1 < B else K
        largest = 0.0
        for k in range(starts[b], end):
            dx, dy, dz = W[k, 0] - W_last[k, 0], W[k, 1] - W_last[k, 1], W[k, 2] - W_last[k, 2]
            disp = math.sqrt(dx * dx + dy * dy + dz * dz)
            if disp > largest or disp != disp:  # a NaN propagates, as np.maximum's
                largest = disp
        bound[b] = floor[b] - largest - slack
    return W, bound
