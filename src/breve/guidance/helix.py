"""The pole-to-pole spherical helix the system CoM flies, tabulated by arc length.

With u in [0, 1], polar angle ``theta = pi u`` and azimuth ``phi = 2 pi N u``:

    p(u) = R_tilt R [sin(theta) cos(phi), sin(theta) sin(phi), cos(theta)]          (1)

``R_tilt`` rotates the polar axis about world x by the spec's tilt. The path is tabulated on a
fine grid of u; the arc length s(u) is integrated with Simpson's rule per interval, and s -> u
is a cubic Hermite interpolation with the exact slopes du/ds = 1 / |p_u| at the nodes (linear
interpolation would leave |dp/ds| off 1 by ~3e-4 inside an interval).
Derivatives are analytic in u and converted to arc length with du/ds = 1 / |p_u|:

    t = p_s = p_u / |p_u|,      p_ss = (p_uu - (t . p_uu) t) / |p_u|^2                 (2)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from breve.guidance import _kernel


def _rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@dataclass(frozen=True)
class HelixPoint:
    """The helix at one arc length.

    Attributes:
        s: arc length [m].
        p_W: (3,) position, world frame [m].
        t_W: (3,) unit tangent.
        p_ss_W: (3,) second derivative in arc length (curvature vector) [1/m].
    """

    s: float
    p_W: np.ndarray
    t_W: np.ndarray
    p_ss_W: np.ndarray


class Helix:
    """Spherical helix of radius ``radius`` [m] with ``revolutions`` turns, pole to pole.

    Args:
        radius: sphere radius R [m] (target bounding radius + clearance).
        revolutions: number of azimuth turns N between the poles.
        tilt: rotation of the polar axis about world x [rad].
        samples: grid size of the arc-length table.
    """

    def __init__(self, radius: float, revolutions: float, tilt: float = 0.0, samples: int = 20001):
        self.radius = float(radius)
        self.revolutions = float(revolutions)
        self.R_tilt = _rot_x(tilt)
        self.R_scaled = self.radius * self.R_tilt  # (3, 3) [m]: the tilt times the radius, as the kernels take it
        u = np.linspace(0.0, 1.0, samples)
        pts = self._p(u)
        speed = self._speed(u)
        mid = self._speed(0.5 * (u[:-1] + u[1:]))
        seg = np.diff(u) / 6.0 * (speed[:-1] + 4.0 * mid + speed[1:])  # Simpson per interval
        self.u_table = u
        self.s_table = np.concatenate([[0.0], np.cumsum(seg)])
        self.du_ds = 1.0 / speed
        self.points_W = pts
        self.length = float(self.s_table[-1])
        # read-only from the start (the tables are never changed): the kernels see one array
        # type whoever calls them (Numba compiles a read-only array's call apart)
        for a in (self.u_table, self.s_table, self.du_ds, self.points_W, self.R_scaled, self.R_tilt):
            a.flags.writeable = False

    def _angles(self, u):
        return np.pi * u, 2.0 * np.pi * self.revolutions * u

    def _speed(self, u: np.ndarray) -> np.ndarray:
        """|dp/du| on an array of u (the tilt does not change lengths)."""
        th = np.pi * u
        return self.radius * np.sqrt(np.pi**2 + (2.0 * np.pi * self.revolutions * np.sin(th)) ** 2)

    def _p(self, u: np.ndarray) -> np.ndarray:
        th, ph = self._angles(np.asarray(u, dtype=float))
        local = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)
        return self.radius * local @ self.R_tilt.T

    def curvature_table(self) -> np.ndarray:
        """(samples,) path curvature ``|p_ss|`` [1/m] at the table's nodes (analytic: compiled,
        :func:`breve.guidance._kernel.helix_curvature`)."""
        return _kernel.helix_curvature(self.u_table, self.revolutions, self.radius)

    def at(self, s: float) -> HelixPoint:
        """Position, tangent and curvature vector at arc length ``s`` (clamped to the path); u(s)
        is a cubic Hermite on the table with the exact node slopes du/ds (compiled:
        :func:`breve.guidance._kernel.helix_point`)."""
        s = min(max(float(s), 0.0), self.length)
        p, t, p_ss = _kernel.helix_point(s, self.s_table, self.u_table, self.du_ds, self.R_scaled,
                                         self.revolutions, self.length)
        return HelixPoint(s=s, p_W=p, t_W=t, p_ss_W=p_ss)
