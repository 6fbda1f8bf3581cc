"""The mission's initial state: the robot at rest on the reference, camera on its pose."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from breve.dynamics import circumcentroidal
from breve.errors import SpecError


def camera_pose_error(dyn, R_W_ed: np.ndarray, r_cam: float) -> np.ndarray:
    """(6,) camera error relative to the CoM: [p_e - p_c - r_cam z_ed; world rotation vector]."""
    R_We = dyn.oMcam.rotation
    rel = dyn.oMcam.translation - dyn.com
    return np.concatenate([rel - r_cam * R_W_ed[:, 2], R_We @ pin.log3(R_W_ed.T @ R_We)])


def _newton(robot, q, ref, r_cam, data, tol, max_iter) -> float:
    """Newton on the arm angles of ``q`` (in place); returns the final residual norm."""
    v = np.zeros(robot.nv)
    err = np.inf
    for _ in range(max_iter):
        dyn = circumcentroidal(robot, q, v, data)
        e = camera_pose_error(dyn, ref.R_W_ed, r_cam)
        err = float(np.linalg.norm(e))
        if err < tol:
            break
        step = np.linalg.lstsq(dyn.J_e, e, rcond=None)[0]
        q[7:] -= np.clip(step, -0.3, 0.3)
    return err


def _wrapped(robot, theta: np.ndarray) -> np.ndarray:
    """The arm angles as the start takes them: each revolute joint's angle wrapped into (-pi, pi]
    (the same pose), or, where that lies outside the joint's range and a turn more or less lies
    inside it, that one (a range such as [0.82, 5.46] rad); prismatic joints as they are."""
    out = np.array(theta, dtype=float)
    lo, hi = robot.lower_limit, robot.upper_limit
    for i, j in enumerate(range(2, robot.model.njoints)):
        if "Prismatic" in robot.model.joints[j].shortname():
            continue
        a = float(np.mod(out[i] + np.pi, 2 * np.pi) - np.pi)
        if not lo[i] <= a <= hi[i]:
            a = next((b for b in (a + 2 * np.pi, a - 2 * np.pi) if lo[i] <= b <= hi[i]), a)
        out[i] = a
    return out


def _outside(robot, theta: np.ndarray) -> np.ndarray:
    """Indices of the arm joints whose (wrapped) angle lies outside the robot's position range."""
    return np.flatnonzero((theta < robot.lower_limit) | (theta > robot.upper_limit))


def _excursion(robot, theta: np.ndarray) -> float:
    """How far [rad] the angles lie past the joints' ranges, summed (0 inside)."""
    return float(np.sum(np.maximum(robot.lower_limit - theta, 0.0) + np.maximum(theta - robot.upper_limit, 0.0)))


def initial_state(robot, ref, r_cam: float, theta_guess: np.ndarray | None = None,
                  tol: float = 1e-12, max_iter: int = 50, restarts: int = 40) -> tuple[np.ndarray, np.ndarray]:
    """(q0, v0): bus at the reference attitude, CoM on the reference point, camera on its pose,
    every arm joint inside its position range.

    The arm angles solve ``camera_pose_error = 0`` by Newton's method on the circumcentroidal
    Jacobian J_e (the camera's CoM-relative twist per joint rate at a fixed bus attitude), from
    ``theta_guess`` (default the robot's nominal angles). A solution counts once its angles,
    wrapped into (-pi, pi], lie inside the joints' ranges: a start past a limit would put the
    plant's joint stops to work from the first step (the Unitree Z1's first solution had three
    joints out of range, one by 1.8 rad). Otherwise up to ``restarts`` further starts are drawn
    inside the ranges by a fixed-seed Generator (deterministic), keeping the best conditioned
    solution in range. The bus is then translated so that the system CoM sits on ``ref.p_cd_W``.
    Velocity is zero.

    Raises:
        SpecError: no start reaches the pose (names ``guidance.camera.standoff``), or none
            reaches it inside the joints' ranges (names the joints and their ranges).
    """
    q = robot.q_nominal.copy()
    q[:3] = 0.0
    q[3:7] = pin.Quaternion(ref.R_W_bd).coeffs()
    if theta_guess is not None:
        q[7:] = theta_guess
    v = np.zeros(robot.nv)
    data = robot.create_data()
    err = _newton(robot, q, ref, r_cam, data, tol, max_iter)
    if not (err < 1e-9 and len(_outside(robot, _wrapped(robot, q[7:]))) == 0):
        rng = np.random.default_rng(0)  # a fixed seed: the same spec always starts the same way
        lo = np.maximum(robot.lower_limit, -np.pi)
        hi = np.minimum(robot.upper_limit, np.pi)
        best = None
        # the reached pose nearest to the ranges (the sum of the angles' excursions past them), for the message
        nearest = (_excursion(robot, _wrapped(robot, q[7:])), _wrapped(robot, q[7:])) if err < 1e-9 else None
        for _ in range(restarts):
            trial = q.copy()
            trial[7:] = rng.uniform(lo, hi)
            e = _newton(robot, trial, ref, r_cam, data, tol, max_iter)
            if e < 1e-9:
                theta = _wrapped(robot, trial[7:])
                if len(_outside(robot, theta)) == 0:
                    s = circumcentroidal(robot, trial, v, data).s_min_J
                    if best is None or s > best[0]:
                        best = (s, trial)
                elif nearest is None or _excursion(robot, theta) < nearest[0]:
                    nearest = (_excursion(robot, theta), theta)
        if best is None and nearest is None:
            raise SpecError(
                f"the arm cannot place the camera {r_cam} m from the CoM along the pointing axis "
                f"(residual {err:.2e} from the nominal arm, and no solution from {restarts} other "
                "starts); change the standoff or give robot.initial_arm near a solution",
                key="guidance.camera.standoff",
            )
        if best is None:
            theta = nearest[1]
            out = _outside(robot, theta)
            names = robot.arm_joint_names
            where = ", ".join(f"{names[i]} at {theta[i]:.3f} rad (range [{robot.lower_limit[i]:.3f}, "
                              f"{robot.upper_limit[i]:.3f}])" for i in out) or "joints outside their ranges"
            raise SpecError(
                f"the arm places the camera {r_cam} m from the CoM along the pointing axis only with {where} (of the solutions found, the nearest to the ranges), "
                f"and none of {restarts} starts inside the ranges reaches it: change the standoff, give "
                "robot.initial_arm near a solution inside the ranges, or check the robot's joint limits",
                key="guidance.camera.standoff",
            )
        q = best[1]
    q[7:] = _wrapped(robot, q[7:])
    dyn = circumcentroidal(robot, q, v, data)
    q[:3] += ref.p_cd_W - dyn.com
    return q, v
