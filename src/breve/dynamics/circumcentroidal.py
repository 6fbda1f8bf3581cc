"""The circumcentroidal ("breve") change of velocity coordinates and the transformed dynamics.

Following Giordano, Ott, Albu-Schaeffer, "Coordinated control of spacecraft's attitude and
end-effector for space robots", IEEE RA-L 2019, the generalized velocity
``v = [v_B; omega_B; theta_dot]`` (Pinocchio free-flyer, base twist in the bus frame) is mapped to

    y = [v_c_W; omega_B; nu_e+] = Gamma(q) v                                            (1)

    v_c_W    (3,)  world-frame velocity of the system centre of mass
    omega_B  (3,)  bus angular velocity, bus frame (= v[3:6])
    nu_e+    (6,)  camera twist in LOCAL_WORLD_ALIGNED with the linear part taken relative to
                   the CoM: nu_e+ = nu_e - [v_c_W; 0]

With rows ``Gamma = [J_com; [0 I 0]; J_cam - [J_com; 0]]`` the camera row does not depend on the
bus's linear velocity, so ``Gamma = [[R_WB, X, J_c], [0, I, 0], [0, A, J_e]]`` and
``det Gamma = det J_e``: Gamma is singular exactly where the circumcentroidal end-effector
Jacobian ``J_e`` (6 x n) is. The transformed dynamics are

    M_hat = Gamma^-T M Gamma^-1 = blkdiag(m I3, M_breve)                                (2)
    C_hat = Gamma^-T (C - M Gamma^-1 Gamma_dot) Gamma^-1                                (3)
    m v_c_dot = f_c,   M_breve v_breve_dot + C_breve v_breve + C_c v_c = F_breve        (4)
    tau = [f_B; tau_B; tau_arm] = Gamma^T [f_c; F_breve]                                (5)

with ``v_breve = y[3:]``, ``C_breve = C_hat[3:, 3:]`` and ``C_c = C_hat[3:, :3]``. Since M_hat's CoM
block is the constant ``m I3``, ``dM_breve/dt - 2 C_breve`` inherits the skew-symmetry of
``dM/dt - 2 C`` (Pinocchio's Coriolis matrix is the Christoffel one).

Gamma_dot comes from Pinocchio's Jacobian time variations (no finite differences).

Redundant arms (n = 7). ``J_e`` is then 6 x 7 and Gamma gains one null-space row, so that it
stays square (Giordano, Ott, Albu-Schaeffer treat the redundant case the same way):

    y = [v_c_W; omega_B; nu_e+; nu_N],   nu_N = z^T theta_dot,   Gamma[12] = [0 0 z^T]     (6)

with ``z`` (7,) a unit vector spanning the kernel of ``J_e``. The arm block of Gamma is then
``J_arm = [J_e; z^T]`` (n x n), whose singular values are those of J_e and 1, so
``det Gamma = det J_arm = sqrt(det(J_e J_e^T))`` and ``s_min_G`` keeps its meaning. The basis:

* **orientation**: of the two unit kernel vectors, the one with ``det [J_e; z^T] > 0``: it is
  the normalized cofactor vector of J_e (the 7-D cross product of its rows), a continuous
  function of the joint angles wherever J_e has full rank, so the basis never flips sign or
  jumps between steps (z does not depend on the bus attitude: rotating J_e's rows leaves both
  the kernel and the determinant unchanged);
* **rate**: differentiating ``J_e z = 0`` and ``z^T z = 1`` gives ``J_e z_dot = -J_e_dot z``
  with ``z_dot`` orthogonal to z, i.e. in the row space of J_e, so exactly
  ``z_dot = -J_e^+ J_e_dot z`` (J_e_dot is Gamma_dot's camera-row arm block);
* **along a trajectory** (the caller passes its last basis, ``null_basis=``): the sign follows
  the previous basis (``z . z_prev >= 0``), since through a singularity the cofactor vector
  passes through zero and flips; and near a singularity of J_e, where the kernel swings fast
  (the seed saw 69 degrees per step at sigma_6 ~ 1e-3), the last basis is held, with
  ``z_dot = 0``, while ``s_min_J < freeze_floor``. Without ``null_basis`` the terms are a pure
  function of the state, oriented by the determinant.

The CoM row still decouples exactly (the null row does not involve the bus's linear velocity),
and passivity holds for any such Gamma, since C_hat is built from the exact Gamma_dot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from breve._arrays import kernel_floats
from breve._linalg import spd_solve
from breve.dynamics import _kernel
from breve.model.loader import RobotModel

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(eq=False, slots=True)
class Circumcentroidal:
    """Every kinematic and dynamic term of one state, from one Pinocchio pass (read-only by
    convention: not ``frozen``, whose per-field ``object.__setattr__`` made building one of these
    every control step cost 2-3 us more).

    Shapes are for nv = 6 + n; the reduced ("breve") block has nb = nv - 3 rows.

    Attributes:
        q: (nq,) configuration the terms were computed at.
        v: (nv,) generalized velocity.
        Gamma: (nv, nv) map v -> y of eq. (1).
        Gamma_dot: (nv, nv) its time derivative along v.
        Gamma_inv: (nv, nv) its inverse (exact solve; see ``singular``).
        y: (nv,) circumcentroidal velocity ``Gamma v`` = [v_c_W, omega_B, nu_e+].
        M: (nv, nv) joint-space mass matrix (symmetric).
        C: (nv, nv) Pinocchio's Coriolis matrix.
        M_hat: (nv, nv) eq. (2), symmetrized.
        C_hat: (nv, nv) eq. (3).
        M_breve: (nb, nb) reduced inertia, symmetric positive definite away from singularity.
        C_breve: (nb, nb) reduced Coriolis matrix.
        C_c: (nb, 3) coupling of the CoM velocity into the reduced dynamics.
        J_com: (3, nv) world-frame CoM Jacobian.
        Z: (n, n - 6) orthonormal null-space basis of J_e (empty for n = 6).
        null_frozen: True when ``Z`` is the caller's held basis (s_min_J below the floor).
        s_min_G: smallest singular value of Gamma.
        s_min_J: smallest singular value of J_e.
        mass: total mass m [kg].
        com: (3,) system CoM in the world frame [m] (``p_c_W``).
        oMcam: camera pose in the world frame (``pin.SE3``).
        oMbus: bus pose in the world frame (``pin.SE3``).
        singular: True when Gamma could not be inverted exactly (Gamma_inv is then a
            pseudo-inverse and M_hat, C_hat are not meaningful).
    """

    q: np.ndarray
    v: np.ndarray
    Gamma: np.ndarray
    Gamma_dot: np.ndarray
    Gamma_inv: np.ndarray
    y: np.ndarray
    M: np.ndarray
    C: np.ndarray
    M_hat: np.ndarray
    C_hat: np.ndarray
    M_breve: np.ndarray
    C_breve: np.ndarray
    C_c: np.ndarray
    J_com: np.ndarray
    Z: np.ndarray
    null_frozen: bool
    s_min_G: float
    s_min_J: float
    mass: float
    com: np.ndarray
    oMcam: pin.SE3
    oMbus: pin.SE3
    singular: bool

    @property
    def J_e(self) -> np.ndarray:
        """(6, n) circumcentroidal end-effector (camera) Jacobian (a view of Gamma)."""
        return self.Gamma[6:12, 6:]

    @property
    def A_e(self) -> np.ndarray:
        """(6, 3) dependence of nu_e+ on omega_B, ``Gamma[6:12, 3:6]`` (a view)."""
        return self.Gamma[6:12, 3:6]

    @property
    def J_arm(self) -> np.ndarray:
        """(n, n) the arm block of Gamma, ``J_e`` stacked on the null rows ``Z^T`` (eq. 6);
        ``J_e`` itself for n = 6 (a view)."""
        return self.Gamma[6:, 6:]

    @property
    def A_arm(self) -> np.ndarray:
        """(n, 3) ``Gamma[6:, 3:6]`` (A_e with zero null rows; a view)."""
        return self.Gamma[6:, 3:6]

    @property
    def v_c(self) -> np.ndarray:
        """(3,) world-frame CoM velocity [m/s]."""
        return self.y[:3]

    @property
    def v_breve(self) -> np.ndarray:
        """(nv - 3,) reduced velocity [omega_B; nu_e+]."""
        return self.y[3:]

    @property
    def omega_B(self) -> np.ndarray:
        """(3,) bus angular velocity in the bus frame [rad/s]."""
        return self.y[3:6]

    @property
    def nu_e_plus(self) -> np.ndarray:
        """(6,) CoM-relative camera twist, LOCAL_WORLD_ALIGNED [m/s, rad/s]."""
        return self.y[6:12]

    @property
    def nu_N(self) -> np.ndarray:
        """(n - 6,) null-space velocity ``Z^T theta_dot`` [rad/s] (empty for n = 6)."""
        return self.y[12:]


def pinocchio_calls(model: pin.Model, data: pin.Data, q: np.ndarray, v: np.ndarray, cam: int):
    """The Pinocchio algorithms one pass needs (and, alone, the floor the benchmarks time).

    Leaves in ``data``: frame placements, the centroidal map ``Ag``, its time variation ``dAg``
    and the CoM. Returns ``(J_cam, dJ_cam, M, C)``: the camera Jacobian and its time variation
    in LOCAL_WORLD_ALIGNED (6, nv), the mass matrix and the Coriolis matrix (nv, nv).
    """
    # Kinematics, joint Jacobians and their time variation (world frame), in one pass.
    pin.computeJointJacobiansTimeVariation(model, data, q, v)
    pin.updateFramePlacements(model, data)
    J_cam = pin.getFrameJacobian(model, data, cam, _LWA)
    dJ_cam = pin.getFrameJacobianTimeVariation(model, data, cam, _LWA)
    pin.computeCentroidalMapTimeVariation(model, data, q, v)
    # Pinocchio's Python crba returns the full symmetric matrix (a test checks M == M^T).
    M = pin.crba(model, data, q).copy()
    C = pin.computeCoriolisMatrix(model, data, q, v).copy()
    return J_cam, dJ_cam, M, C


def circumcentroidal(robot: RobotModel, q: np.ndarray, v: np.ndarray, data: pin.Data | None = None,
                     null_basis: np.ndarray | None = None, freeze_floor: float = 0.0) -> Circumcentroidal:
    """All circumcentroidal terms at ``(q, v)`` from one Pinocchio pass.

    Args:
        robot: the robot model.
        q: (nq,) configuration.
        v: (nv,) generalized velocity (base twist in the bus frame).
        data: per-run Pinocchio data (``robot.create_data()``); a fresh one when omitted.
        null_basis: (n, n - 6) the caller's last basis ``Z`` (redundant arms only), held instead
            of the fresh one while ``s_min_J < freeze_floor``.
        freeze_floor: ``s_min_J`` below which ``null_basis`` is held (0: never).

    Returns:
        A :class:`Circumcentroidal` with every term of eqs. (1)-(4).
    """
    model = robot.model
    if data is None:
        data = model.createData()
    q = kernel_floats(q)   # a run log's states are read-only (breve._arrays)
    v = kernel_floats(v)

    J_cam, dJ_cam, M, C = pinocchio_calls(model, data, q, v, robot.camera_frame_id)
    oMcam = data.oMf[robot.camera_frame_id].copy()
    oMbus = data.oMf[robot.bus_frame_id].copy()
    com = data.com[0].copy()
    n_arm = robot.n_arm
    held = np.zeros(n_arm) if null_basis is None or null_basis.size == 0 else np.ravel(null_basis).astype(float)
    # The whole post-Pinocchio algebra, compiled (breve.dynamics._kernel). The centroidal map's
    # linear rows are m J_com and its time variation m dJ_com/dt.
    status, J_com, Gamma, Gamma_dot, Gamma_inv, M_hat, C_hat, y, z, s_min_G, s_min_J, frozen = _kernel.algebra(
        data.Ag, data.dAg, J_cam, dJ_cam, M, C, v, robot.mass, held, null_basis is not None and n_arm > 6,
        freeze_floor)
    if status == _kernel.SVD_FAILED:
        raise np.linalg.LinAlgError("the SVD of Gamma or J_e did not converge (non-finite state?)")
    singular = status == _kernel.SINGULAR
    if singular:
        # Exactly singular (measure zero): keep going with the pseudo-inverse and flag it, so
        # that a caller can hold its last good terms instead of crashing mid-mission.
        Gamma_inv = np.linalg.pinv(Gamma)
        M_hat, C_hat = _kernel.transformed(Gamma_inv, Gamma_dot, M, C)
    Z = z.reshape(-1, 1) if n_arm > 6 else np.zeros((6, 0))

    # Positional, in field order (cheaper than keywords on the step path).
    return Circumcentroidal(
        q, v, Gamma, Gamma_dot, Gamma_inv, y, M, C, M_hat, C_hat,
        np.ascontiguousarray(M_hat[3:, 3:]),  # M_breve, C_breve, C_c: contiguous for the law's BLAS calls
        np.ascontiguousarray(C_hat[3:, 3:]),
        np.ascontiguousarray(C_hat[3:, :3]),
        J_com, Z, frozen, s_min_G, s_min_J, robot.mass, com, oMcam, oMbus, singular,
    )


def generalized_forces(dyn: Circumcentroidal, f_c_W: np.ndarray, F_breve: np.ndarray) -> np.ndarray:
    """Actuator-frame generalized forces of eq. (5).

    Args:
        dyn: terms at the current state.
        f_c_W: (3,) force on the CoM channel, world frame [N].
        F_breve: (nv - 3,) reduced wrench [bus torque; camera wrench].

    Returns:
        (nv,) ``[f_B (bus frame, N); tau_B (N m); tau_arm (N m)] = Gamma^T [f_c; F_breve]``.
    """
    return _kernel.generalized_force(dyn.Gamma, np.asarray(f_c_W, dtype=float), np.asarray(F_breve, dtype=float))


def reduced_acceleration(dyn: Circumcentroidal, f_c_W: np.ndarray, F_breve: np.ndarray) -> np.ndarray:
    """Circumcentroidal acceleration ``y_dot`` of eq. (4) under the given reduced forces.

    Returns:
        (nv,) ``[v_c_dot; v_breve_dot]`` where ``v_c_dot = (f_c - C_hat[:3] y) / m`` (the Coriolis
        term is zero to round-off: the CoM channel decouples) and
        ``M_breve v_breve_dot = F_breve - C_breve v_breve - C_c v_c``.
    """
    y = dyn.y
    v_c_dot = _kernel.com_increment(np.asarray(f_c_W, dtype=float), dyn.C_hat, y, dyn.mass, 1.0)
    rhs = F_breve - dyn.C_breve @ dyn.v_breve - dyn.C_c @ dyn.v_c
    v_breve_dot = spd_solve(dyn.M_breve, rhs, "M_breve")
    return np.concatenate([v_c_dot, v_breve_dot])


def joint_acceleration(dyn: Circumcentroidal, y_dot: np.ndarray) -> np.ndarray:
    """Generalized acceleration ``v_dot = Gamma^-1 (y_dot - Gamma_dot v)``, (nv,)."""
    return dyn.Gamma_inv @ (y_dot - dyn.Gamma_dot @ dyn.v)


def gamma_rate_corrected(dyn: Circumcentroidal, y_next: np.ndarray, dt: float) -> np.ndarray:
    """The circumcentroidal velocity to reconstruct at the *current* configuration.

    A step that advances ``y`` to ``y_next`` and then reconstructs ``v+ = Gamma(q)^-1 y_next``
    before moving ``q`` counts the change of Gamma twice: at the new configuration
    ``Gamma(q+) v+ = y_next + dt Gamma_dot v + O(dt^2)``, an O(1) error in the acceleration (the
    fictitious term ``Gamma^-1 Gamma_dot v``), which does not shrink with dt. Reconstructing
    ``y_next - dt Gamma_dot v`` instead is the joint-space Euler step
    ``v+ = v + dt Gamma^-1 (y_dot - Gamma_dot v)``, consistent to first order.

    Args:
        dyn: terms at the current state.
        y_next: (nv,) circumcentroidal velocity wanted after the step.
        dt: step [s].

    Returns:
        (nv,) ``y_next - dt Gamma_dot v`` (compiled: the reduced plant's own call).
    """
    return _kernel.rate_corrected(np.asarray(y_next, dtype=float), dyn.Gamma_dot, dyn.v, float(dt))
