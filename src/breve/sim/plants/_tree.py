"""The kinematic tree flattened for the multibody plant's compiled kernels (:func:`tree_of`).

Pinocchio's articulated-body algorithm, ``integrate`` and ``Jlog6(exp6(.))`` rewritten as Numba
kernels on a flattened kinematic tree, so that a plant step (four ABA evaluations, three stage
points and the final point on the group) is one compiled call instead of some twenty Python to
C++ calls (see :mod:`breve.sim.plants.multibody` for the scheme this reproduces).

Conventions (Pinocchio's, kept so that states pass between the two unchanged):

* ``q = [r_BN_N (3), quat_BN (x, y, z, w), theta (n_arm)]``: the free flyer's position in the world
  and its unit quaternion, then the revolute joint angles [rad].
* ``v = [v_B_B (3), omega_BN_B (3), theta_dot (n_arm)]``: the base twist in the *body* frame
  (linear first), then the joint rates.
* Spatial motions are ``[linear; angular]`` and forces ``[force; moment]``; a joint's placement
  ``liMi = (R, p)`` maps child-frame coordinates to the parent's, ``x_parent = R x_child + p``.
* ``integrate(q, dq)`` is right multiplication on the free flyer, ``M(q) exp6(dq[:6])``.

The tree (:func:`tree_of`) is three contiguous arrays, passed to every kernel as its first three
arguments (``aba(*tree, q, v, tau)``): a few arrays rather than one per field keeps Numba's
per-argument dispatch cost down (~0.1 us each).

Supported joints: one ``JointModelFreeFlyer`` at the root, then 1-dof revolute joints
(``RX``, ``RY``, ``RZ``, ``RevoluteUnaligned``); anything else is refused by :func:`tree_of`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

# joint kind codes (column J_KIND of Tree.joint)
FREE_FLYER, RX, RY, RZ, REVOLUTE = 0, 1, 2, 3, 4
_KIND_OF = {"JointModelFreeFlyer": FREE_FLYER, "JointModelRX": RX, "JointModelRY": RY,
            "JointModelRZ": RZ, "JointModelRevoluteUnaligned": REVOLUTE}

# columns of Tree.joint (int64, one row per body)
J_PARENT, J_KIND, J_IQ, J_IV = 0, 1, 2, 3
# columns of Tree.body (float64, one row per body)
B_AXIS = 0      # (3) revolute axis in the joint frame
B_ROT = 3       # (9) joint placement rotation, row-major, parent_from_joint
B_POS = 12      # (3) joint placement translation [m], in the parent frame
B_MASS = 15     # (1) body mass [kg]
B_COM = 16      # (3) centre of mass in the joint frame [m]
B_ICOM = 19     # (9) rotational inertia about the CoM, joint-frame axes, row-major [kg m^2]
B_WIDTH = 28
# Tree.extra (float64): gravity [linear; angular] (6) [m/s^2], then the armature (nv) [kg m^2]



class Tree(NamedTuple):
    """A kinematic tree flattened for the kernels (build with :func:`tree_of`).

    Bodies are numbered ``0 .. nb-1`` in Pinocchio's joint order without the universe
    (body ``i`` is Pinocchio's joint ``i + 1``); body 0 is the free-flying root.

    Attributes:
        joint: (nb, 4) int64: parent body (-1 for the root), kind code, idx_q, idx_v.
        body: (nb, 28) float64: axis, placement rotation and translation, mass, CoM lever,
            rotational inertia about the CoM (column offsets ``B_*`` of this module).
        extra: (6 + nv,) float64: ``model.gravity`` as ``[linear; angular]``, then the armature.
    """

    joint: np.ndarray
    body: np.ndarray
    extra: np.ndarray


def tree_of(model: pin.Model) -> Tree:
    """The :class:`Tree` of a Pinocchio model: free flyer at the root, revolute joints after.

    Raises:
        ValueError: a joint other than a root free flyer and 1-dof revolute joints
            (RX, RY, RZ, RevoluteUnaligned), with what to do about it.
    """
    nb = model.njoints - 1
    joint = np.empty((nb, 4), dtype=np.int64)
    body = np.zeros((nb, B_WIDTH))
    for i in range(nb):
        jm = model.joints[i + 1]
        name = jm.shortname()
        kind = _KIND_OF.get(name)
        if kind is None:
            raise ValueError(f"breve's compiled ABA handles a root free flyer and revolute joints "
                             f"(RX, RY, RZ, RevoluteUnaligned); joint {i + 1} "
                             f"({model.names[i + 1]!r}) is {name}: use the Pinocchio plant path")
        parent = model.parents[i + 1] - 1
        if (kind == FREE_FLYER) != (i == 0) or (i == 0 and parent != -1):
            raise ValueError("breve's compiled ABA needs the free flyer as joint 1, attached to the "
                             f"universe, and only there (joint {i + 1} is {name})")
        if kind != FREE_FLYER and parent >= i:
            raise ValueError("joints must be ordered parents first (Pinocchio's order)")
        joint[i] = (parent, kind, jm.idx_q, jm.idx_v)
        if kind == RX:
            body[i, B_AXIS:B_AXIS + 3] = (1.0, 0.0, 0.0)
        elif kind == RY:
            body[i, B_AXIS:B_AXIS + 3] = (0.0, 1.0, 0.0)
        elif kind == RZ:
            body[i, B_AXIS:B_AXIS + 3] = (0.0, 0.0, 1.0)
        elif kind == REVOLUTE:
            body[i, B_AXIS:B_AXIS + 3] = jm.extract().axis
        placement = model.jointPlacements[i + 1]
        body[i, B_ROT:B_ROT + 9] = placement.rotation.reshape(9)
        body[i, B_POS:B_POS + 3] = placement.translation
        inertia = model.inertias[i + 1]
        body[i, B_MASS] = inertia.mass
        body[i, B_COM:B_COM + 3] = inertia.lever
        body[i, B_ICOM:B_ICOM + 9] = np.asarray(inertia.inertia).reshape(9)
    extra = np.concatenate([np.asarray(model.gravity.vector, dtype=float),
                            np.asarray(model.armature, dtype=float)])
    return Tree(np.ascontiguousarray(joint), np.ascontiguousarray(body), np.ascontiguousarray(extra))
