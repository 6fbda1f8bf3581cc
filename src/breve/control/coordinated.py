"""The coordinated bus-attitude / camera impedance controller in circumcentroidal coordinates.

Continuous-time only: this module never steps anything (the damping law owns dt). Per control
step it returns the CoM force and the reduced dynamics *split* the damping law needs.

Reduced error coordinates (nb = 9 for n = 6, 10 for n = 7)::

    x_tilde = [eps_b; x_pos; eps_e]      bus quaternion-error vector, camera position relative to
                                         the CoM minus its reference, camera quaternion-error vector
    e = v_breve - v_breve_des            v_breve = [omega_B; nu_e+]
    x_tilde_dot = J_x e,  J_x = blkdiag(J_b, I3, J_e R_e^T)                         (1)

with the attitude Jacobians of :func:`breve.control.laws.attitude_error` (J_e acts on the camera
rate in the camera frame; nu_e+'s angular part is world-aligned, hence ``R_e^T``). The law is the
seed diagnosis's right-hand side (docs/seed_diagnosis.md)

    M_breve e_dot = RHS = -C_breve e - D e - J_x^T K x_tilde + coupling + posture + FF   (2)
    FF = M_breve v_breve_dot_des,  coupling = -C_c v_c,  posture = 0 for n = 6 (eq. 3 for n = 7),

i.e. the commanded reduced wrench is ``F_breve = M_breve a_des + C_breve v_des - D e - J_x^T K x``
and the plant's own CoM coupling ``C_c v_c`` (zero to round-off, see the dynamics tests) is not
compensated. The damping ``-D e`` is handed to the damping law separately
(``f_explicit = RHS + D e``) so that it may be treated implicitly.

Redundant arms (n = 7, nb = 10). ``v_breve`` gains the null velocity ``nu_N = Z^T theta_dot``
(see :mod:`breve.dynamics.circumcentroidal`) and ``x_tilde`` the posture error
``x_N = Z^T (theta - theta_ref)``. The task impedance (K, D) has no null entries; the posture
is a PD on the null coordinate applied through the inertia's null columns,

    posture = M_breve[:, N] a_N,   a_N = -K_N x_N - D_N nu_N                             (3)

so that in the nominal model it accelerates the null coordinate alone: ``M_breve^-1 posture =
[0; a_N]``, the bus and camera accelerations are exactly those without it (the task is never
disturbed; tests check this through ABA). ``theta_ref`` is ``controller.arm.posture`` or the
mission's initial arm angles (the best-conditioned IK solution, so the pull is away from the
singularities and the joint limits the initial pose avoided). Its damping is explicit; it is
stable while ``dt D_N < 2`` (0.06 at the defaults).

The camera position error is taken relative to the CoM, ``(p_e - p_c) - r_cam z_ed``, so the
breve law stays decoupled from the CoM channel (whose own loop holds ~mm errors); the world-frame
camera error ``p_e - p_ed`` is what the scorecard judges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from breve.carried import Carries
from breve.control import _kernel
from breve.dynamics import Circumcentroidal
from breve.damping_laws import ReducedDynamics


def _diag3(g) -> np.ndarray:
    return np.asarray(g if isinstance(g, list) else [g, g, g], dtype=float)


@dataclass(slots=True)
class ControlOutput:
    """What one control step decides (read-only by convention, like the step's other records).

    Attributes:
        f_c_W: (3,) CoM force [N] (after saturation).
        f_c_saturated: True when the CoM force hit F_max.
        reduced: the split reduced dynamics for the damping law.
        F_breve: (nb,) commanded reduced wrench (actuator intent before the plant's saturation).
        x_tilde: (nb,) task error.
        e: (nb,) reduced velocity error.
        gamma: conditioning ramp value in [floor, 1].
        K_diag: (nb,) stiffness actually used (after the ramp).
        D_diag: (nb,) damping actually used (after the ramp).
        z_b_err_deg: bus pointing error [deg].
        z_e_err_deg: camera axis error [deg].
    """

    f_c_W: np.ndarray
    f_c_saturated: bool
    reduced: ReducedDynamics
    F_breve: np.ndarray
    x_tilde: np.ndarray
    e: np.ndarray
    gamma: float
    K_diag: np.ndarray
    D_diag: np.ndarray
    z_b_err_deg: float
    z_e_err_deg: float


class CoordinatedController(Carries):
    """Coordinated CoM + bus + camera law (modes ``coordinated``, ``base``, ``com``).

    Args:
        spec: the mission's ``ControllerSpec``.
        r_cam: camera standoff from the CoM [m].
        with_stiffness: also return the linearised stiffness ``S = J_x^T K J_x`` (only
            damping laws that treat the stiffness implicitly need it; it costs a 9x9 product).
    """

    #: what the law carries between decisions: the last desired velocity (the feed-forward's
    #: backward difference), the camera position integral, and the gains of the last ramp value
    CARRIED = ("_v_des_prev", "_integral", "_gains_cache")

    def __init__(self, spec, r_cam: float, with_stiffness: bool = False, n_null: int = 0):
        self.spec = spec
        self.r_cam = r_cam
        self.with_stiffness = with_stiffness
        self.n_null = n_null
        null = spec.arm.null_space
        self.posture_on = n_null > 0 and null.enable
        self.posture_ref: np.ndarray | None = None  # (n,) [rad], set_posture()
        #: ``controller.gains: auto``: the gains below are rates, shaped by the inertia at each
        #: decision (:mod:`breve.control.tuning`); ``rates`` what is flown.
        self.shaped = spec.gains == "auto"
        self.rates = None
        if self.shaped:
            from breve.control.tuning import delivered_rates

            r = self.rates = delivered_rates(spec)
            mu, w2 = r.delivered, r.stiffness
            self.com_K, self.com_D = w2("com"), mu["com"]
            self.K_N, self.D_N = w2("null"), mu["null"]
            self.K_b, self.D_b = np.full(3, w2("bus")), np.full(3, mu["bus"])
            self.K_e = np.repeat([w2("camera_position"), w2("camera_rotation")], 3)
            self.D_e = np.repeat([mu["camera_position"], mu["camera_rotation"]], 3)
        else:
            g_b, g_e = spec.base.gains, spec.ee.gains
            self.com_K, self.com_D = spec.com.K, spec.com.D
            self.K_N, self.D_N = null.K, null.D
            self.K_b, self.D_b = _diag3(g_b.K), _diag3(g_b.D)
            self.K_e = np.concatenate([_diag3(g_e.K_pos), _diag3(g_e.K_rot)])
            self.D_e = np.concatenate([_diag3(g_e.D_pos), _diag3(g_e.D_rot)])
        self._v_des_prev: np.ndarray | None = None
        self._integral = np.zeros(3)  # integrated camera position error [m s]
        self._gains_cache: tuple[float, tuple[np.ndarray, np.ndarray]] = (float("nan"), (None, None))
        self._mode = _kernel.MODES[spec.mode]
        self._config: _kernel.LawConfig | None = None   # built on first use (config)
        self._no_prev = np.zeros(9 + n_null)  # stands in for the previous v_des before the first step

    def gains(self, gamma: float) -> tuple[np.ndarray, np.ndarray]:
        """(K (nb,), D (nb,)) diagonal gains after the conditioning ramp ``gamma`` and the mode.

        The ramp scales the camera gains always and the bus gains only when
        ``controller.base.derate.gain`` is true; mode ``base`` has no camera stiffness and mode
        ``com`` no stiffness at all (damping stays, so the reduced motion is still damped).
        """
        if gamma == self._gains_cache[0]:  # the ramp sits at 1 most of a mission
            return self._gains_cache[1]
        K, D = _kernel.gains(float(gamma), self.K_b, self.D_b, self.K_e, self.D_e, self.n_null,
                             self.spec.base.derate.gain, self._mode)
        K.flags.writeable = False
        D.flags.writeable = False
        self._gains_cache = (gamma, (K, D))
        return K, D

    @classmethod
    def of(cls, spec, robot, with_stiffness: bool = False) -> CoordinatedController:
        """The law of a mission spec on ``robot`` (its standoff, its null space): what the
        diagnostics rebuild a run's law with."""
        return cls(spec.controller, spec.guidance.camera.standoff, with_stiffness=with_stiffness,
                   n_null=robot.n_arm - 6)

    def ramp(self, s_min_G: float) -> float:
        """The conditioning ramp gamma at ``s_min_G`` (``controller.conditioning``)."""
        c = self.spec.conditioning
        return float(_kernel.conditioning_ramp(float(s_min_G), c.low, c.high, c.floor))

    def matrices_at(self, dyn) -> tuple[np.ndarray, np.ndarray, float]:
        """(K_lin, D_breve, gamma): :meth:`matrices` at the state ``dyn`` with its ramp."""
        gamma = self.ramp(dyn.s_min_G)
        K_lin, D = self.matrices(dyn.M_breve, dyn.oMcam.rotation, gamma)
        return K_lin, D, gamma

    def matrices(self, M_breve: np.ndarray, R_W_cam: np.ndarray, gamma: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """(K_lin, D_breve) (nb, nb) the law acts with at zero task error after the ramp ``gamma``:
        the damping matrix and the linearised stiffness ``J_x^T K J_x`` (both quaternion
        Jacobians 0.5 I) of the diagonal gains, or under ``controller.gains: auto`` the
        inertia-shaped pair of :func:`breve.control._kernel.modal_matrices` on the task inertia
        (:func:`breve.control._kernel.task_inertia`). The one place outside the compiled law that turns gains into matrices (the
        diagnostics and the manifest read it)."""
        K, Dd = self.gains(gamma)
        nb = K.size
        if self.shaped:
            D, K_lin = np.zeros((nb, nb)), np.zeros((nb, nb))
            D[:9, :9], K_lin[:9, :9] = _kernel.modal_matrices(
                _kernel.task_inertia(np.ascontiguousarray(M_breve, dtype=float), nb - 9), np.array(K[:9]), np.array(Dd[:9]))
            return K_lin, D
        return self.linear_stiffness(K, R_W_cam), self.damping_matrix(Dd, R_W_cam)

    @staticmethod
    def linear_stiffness(K_diag: np.ndarray, R_W_cam: np.ndarray) -> np.ndarray:
        """``J_x^T diag(K) J_x`` (nb, nb) of the diagonal gains at zero task error (both
        quaternion Jacobians 0.5 I)."""
        half = 0.5 * np.eye(3)
        J_x = CoordinatedController.task_jacobian(half, half, R_W_cam, K_diag.size - 9)
        return _kernel.task_stiffness(np.ascontiguousarray(K_diag, dtype=float), J_x)

    @staticmethod
    def damping_matrix(D_diag: np.ndarray, R_W_cam: np.ndarray) -> np.ndarray:
        """D_breve (nb, nb): diagonal, with the camera's rotational block given in camera axes
        (``R D R^T``; the angular part of nu_e+ is world-aligned)."""
        return _kernel.damping_matrix(np.asarray(D_diag, dtype=float), R_W_cam)

    @staticmethod
    def task_jacobian(J_b: np.ndarray, J_e: np.ndarray, R_W_cam: np.ndarray, n_null: int = 0) -> np.ndarray:
        """J_x (nb, nb) of eq. (1): ``blkdiag(J_b, I3, J_e R_e^T, I_null)``.

        At zero attitude error both quaternion Jacobians are ``0.5 I``. The null block (n = 7)
        is the identity; it carries no task stiffness.
        """
        return _kernel.task_jacobian(np.asarray(J_b, dtype=float), np.asarray(J_e, dtype=float), R_W_cam, n_null)

    @property
    def config(self) -> _kernel.LawConfig:
        """The law's configuration as the compiled law reads it (built on first use, from the
        gains and the spec; the law's gains are not changed after construction)."""
        if self._config is None:
            spec = self.spec
            c, integ = spec.conditioning, spec.ee.integral
            arr = lambda a: np.ascontiguousarray(a, dtype=float)   # noqa: E731 - one dtype per field for Numba
            self._config = _kernel.LawConfig(
                com_K=float(self.com_K), com_D=float(self.com_D), F_max=float(spec.com.F_max), c_low=float(c.low),
                c_high=float(c.high), c_floor=float(c.floor), K_b=arr(self.K_b), D_b=arr(self.D_b),
                K_e=arr(self.K_e), D_e=arr(self.D_e), derate_bus=bool(spec.base.derate.gain), mode=int(self._mode),
                integ_on=bool(integ.enabled), K_i=float(integ.K_i), integ_limit=float(integ.limit),
                r_cam=float(self.r_cam), n_null=int(self.n_null), posture_on=bool(self.posture_on),
                K_N=float(self.K_N), D_N=float(self.D_N), with_stiffness=bool(self.with_stiffness),
                shaped=bool(self.shaped))
        return self._config

    @property
    def mode_code(self) -> int:
        """``controller.mode`` as the compiled law's code (``_kernel.MODES``)."""
        return self._mode

    def carried(self) -> tuple[np.ndarray, bool, np.ndarray]:
        """The state a decision reads: ``(last v_des (nb,), whether there is one, camera position
        integral (3,) [m s])`` (zeros stand in for v_des before the first decision)."""
        prev = self._v_des_prev
        return (self._no_prev if prev is None else prev), prev is not None, self._integral

    def carry(self, v_des: np.ndarray, integral: np.ndarray) -> None:
        """Keep a decision's desired velocity (the next feed-forward's backward difference) and
        camera position integral for the next decision."""
        self._v_des_prev = v_des
        self._integral = integral

    def set_posture(self, theta_ref: np.ndarray) -> None:
        """The posture reference (n,) [rad] of a redundant arm's null-space pull."""
        self.posture_ref = np.array(theta_ref, dtype=float)

    def reset(self) -> None:
        """Forget the previous desired velocity (the feed-forward's finite difference) and the
        camera position integral."""
        self._v_des_prev = None
        self._integral = np.zeros(3)

    def compute(self, dyn: Circumcentroidal, ref, dt: float, p_c: np.ndarray | None = None,
                v_c: np.ndarray | None = None) -> ControlOutput:
        """One control decision at the state ``dyn`` against the reference ``ref``.

        Args:
            dyn: circumcentroidal terms at the current state.
            ref: the guidance :class:`~breve.guidance.Reference` for this step.
            dt: control step [s], used only for the feed-forward's backward difference of the
                desired velocity (the reference is piecewise geodesic, so this is its exact rate
                within a segment).
            p_c, v_c: (3,) CoM position [m] and velocity [m/s] as navigation reports them
                (default the true ``dyn.com``, ``dyn.v_c``).
        """
        p_c = dyn.com if p_c is None else p_c
        v_c = dyn.v_c if v_c is None else v_c
        q_arm = dyn.q[7:]
        theta_ref = q_arm if self.posture_ref is None else self.posture_ref
        prev, has_prev, integral = self.carried()
        (f_c, f_sat, D, f_explicit, v_des, S, F_breve, x, e, gamma, K, Dd, z_b, z_e,
         integral) = _kernel.law(
            self.config, dyn.mass, np.asarray(p_c, dtype=float), np.asarray(v_c, dtype=float), dyn.v_c,
            dyn.oMbus.rotation, dyn.oMcam.rotation, dyn.oMcam.translation, dyn.s_min_G, dyn.M_breve, dyn.C_breve,
            dyn.C_c, dyn.v_breve, q_arm, dyn.Z, ref.p_cd_W, ref.v_cd_W, ref.a_cd_W, ref.R_W_bd, ref.omega_bd_D,
            ref.R_W_ed, ref.nu_e_plus_des, theta_ref, dt, prev, has_prev, integral)
        self.carry(v_des, integral)
        v = dyn.v_breve
        # The kernel's shapes are right by construction: skip ReducedDynamics' shape checks.
        reduced = ReducedDynamics.trusted(dyn.M_breve, D, f_explicit, v, v_des, S if self.with_stiffness else None)
        return ControlOutput(f_c, f_sat, reduced, F_breve, x, e, gamma, K, Dd, z_b, z_e)

