"""Reference frame fields along the path: the bus attitude (inward z, parallel-transported x),
which is also the inward aim's camera frame, tabulated and interpolated on SO(3).

A field is a table of rotations ``R_i`` at arc lengths ``s_i``. Between samples it follows the
geodesic ``R(s) = R_i exp(alpha w_i)``, ``w_i = log(R_i^T R_(i+1))``, ``alpha = (s - s_i)/(s_(i+1) - s_i)``
(SLERP), so the body angular rate along the path is the constant ``w_i / (s_(i+1) - s_i)`` per
unit arc length within a segment: the analytic feed-forward of the attitude reference.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from breve.guidance import _kernel


def _normalize(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class RotationField:
    """Rotations tabulated along arc length, interpolated on SO(3).

    Args:
        s: (N,) increasing arc lengths [m].
        R: (N, 3, 3) world-from-frame rotations.
    """

    def __init__(self, s: np.ndarray, R: np.ndarray):
        self.s = np.array(s, dtype=float)
        self.R = np.array(R, dtype=float)
        self.w = np.array([pin.log3(self.R[i].T @ self.R[i + 1]) for i in range(len(self.s) - 1)])
        self.ds = np.diff(self.s)
        # read-only from the start: the kernels then see one array type (Numba compiles a
        # read-only array's call apart from a writable one's)
        for a in (self.s, self.R, self.w, self.ds):
            a.flags.writeable = False

    def segment(self, s: float) -> int:
        """Index i of the segment [s_i, s_(i+1)] holding ``s`` (clamped)."""
        return _kernel.segment(self.s, float(s))

    def at(self, s: float, i: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(R_W_frame (3, 3), omega per unit arc length in the frame (3,) [rad/m]) at ``s``.

        ``i`` is the segment index if the caller already has it (fields sharing one table).
        """
        s = float(s)
        return _kernel.field_at(s, self.segment(s) if i is None else i, self.s, self.R, self.w, self.ds)


def inward_frames(points_W: np.ndarray, tangent0_W: np.ndarray) -> np.ndarray:
    """Bus attitude field: z toward the origin (target centre), x parallel-transported.

    Args:
        points_W: (N, 3) path samples [m].
        tangent0_W: (3,) direction for x at the first sample (projected onto the plane normal to z).

    Returns:
        (N, 3, 3) rotations with columns [x, y, z]; x changes only as much as z's turning
        forces it to (no flips, no roll about z).
    """
    z = -_normalize(np.asarray(points_W, dtype=float))
    x = np.empty_like(z)
    # Sequential by nature (each x is the previous one projected); plain floats keep it ~20x
    # faster than per-row NumPy calls on 20k samples.
    xx, xy, xz = (float(c) for c in tangent0_W)
    for i, (zx, zy, zz) in enumerate(z.tolist()):
        d = xx * zx + xy * zy + xz * zz
        xx, xy, xz = xx - d * zx, xy - d * zy, xz - d * zz
        n = math.sqrt(xx * xx + xy * xy + xz * xz)
        xx, xy, xz = xx / n, xy / n, xz / n
        x[i] = (xx, xy, xz)
    out = np.empty((len(z), 3, 3))
    out[:, :, 0] = x
    out[:, :, 1] = np.cross(z, x)
    out[:, :, 2] = z
    return out
