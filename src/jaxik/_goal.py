"""Goals and their residual, written once for every solver, the driver and the
implicit derivative.

A **position goal** is a point G (3,); a **pose goal** a homogeneous transform of the
tip, [[R_G, G], [0, 1]] (4, 4). Inside the library a goal is one array per lane
(lanes-last like the kernel): 3 rows for a position, `POSE_ROWS` = 13 for a pose — G,
R_G's 9 entries row by row, and the orientation weight w — so that the driver moves,
pads and selects goals of either kind as the same kind of array, and w is data (a new
weight does not recompile).

The residual r (what every solver drives to 0 and `Solution.error` is the norm of):

- position: r = G − E(q);
- pose: r = [G − E(q); w·log(R_G·R_Eᵀ)], R_E the tip's orientation (`Arm.tip`). The
  orientation error is the rotation vector of the rotation still to be applied to the
  tip **in the world frame**, so its Jacobian rows are the joints' world angular
  velocities (hinge: its axis R_{i-1}a_i; slide: 0; ball: the world axes), exact at
  r = 0 — the rows `_jacobian.columns` adds for a pose goal.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _so3
from ._kinematics import tip_rotation

POSE_ROWS = 13


def is_pose(goal: Float[Array, "k ..."]) -> bool:
    """Whether a packed goal (rows first) is a pose goal."""
    return goal.shape[0] == POSE_ROWS


def weight(goal: Float[Array, "13 ..."]) -> Float[Array, "..."]:
    return goal[12]


def residual(arm, goal: Float[Array, "k ..."], ps: list, Rs: list) -> Float[Array, "k2 ..."]:
    """r for the kernel's frames (``ps``, ``Rs`` from `_kinematics.chain`): 3 rows for a
    position goal, 6 for a pose goal (module docstring)."""
    e = goal[:3] - ps[-1]
    if not is_pose(goal):
        return e
    R_G = goal[3:12].reshape((3, 3) + goal.shape[1:])
    R_E = tip_rotation(arm, Rs)
    rel = _so3.mm(R_G, jnp.swapaxes(R_E, 0, 1))  # R_G·R_Eᵀ
    return jnp.concatenate([e, weight(goal) * _so3.log(rel)])


def norm(e: Float[Array, "k ..."]) -> Float[Array, "..."]:
    """‖e‖ over the rows, as a sum of squares (fused)."""
    sq = e[0] * e[0]
    for i in range(1, e.shape[0]):
        sq = sq + e[i] * e[i]
    return jnp.sqrt(sq)


def pack(pose: Float[Array, "... 4 4"], w) -> Float[Array, "... 13"]:
    """Pose goals (…, 4, 4) in the packed form (…, 13), batch first (in NumPy for a
    NumPy input: no eager JAX ops per call)."""
    concrete = isinstance(pose, np.ndarray) and not isinstance(w, jax.core.Tracer)
    xp = np if concrete else jnp
    lead = pose.shape[:-2]
    wcol = xp.broadcast_to(xp.asarray(w, pose.dtype), lead + (1,))
    return xp.concatenate([pose[..., :3, 3], pose[..., :3, :3].reshape(lead + (9,)), wcol], -1)


def unpack(goals: Float[Array, "... 13"]) -> Float[Array, "... 4 4"]:
    """Packed pose goals, batch first, back as homogeneous transforms (the weight
    dropped): `pack`'s inverse for what a caller reads back."""
    lead = goals.shape[:-1]
    top = jnp.concatenate([goals[..., 3:12].reshape(lead + (3, 3)), goals[..., :3, None]], -1)
    bottom = jnp.broadcast_to(jnp.asarray([0, 0, 0, 1], goals.dtype), lead + (1, 4))
    return jnp.concatenate([top, bottom], -2)


def of_pose(arm, ps: list, Rs: list, like: Float[Array, "k ..."]) -> Float[Array, "k ..."]:
    """The goal of the kind of ``like`` (and its weight) that the frames reach exactly:
    a padding lane's goal."""
    if not is_pose(like):
        return ps[-1]
    R = tip_rotation(arm, Rs).reshape((9,) + ps[-1].shape[1:])
    return jnp.concatenate([ps[-1], R, like[12:13]])


def check_pose(name: str, goals, dtype) -> None:
    """A concrete pose goal must be a rigid transform: a rotation block (orthonormal,
    determinant +1, to 1e-5) and a last row (0, 0, 0, 1)."""
    if isinstance(goals, jax.core.Tracer):
        return
    g = np.asarray(goals, np.float64).reshape(-1, 4, 4)
    R = g[:, :3, :3]
    err = np.abs(np.einsum("bij,bkj->bik", R, R) - np.eye(3)).max(axis=(1, 2))
    bad = np.nonzero((err > 1e-5) | (np.linalg.det(R) < 0))[0]
    if len(bad):
        raise ValueError(
            f"{name}: a pose goal's upper-left 3×3 block must be a rotation matrix "
            f"(orthonormal, det +1); row(s) {bad[:5].tolist()} are not"
        )
    bottom = np.abs(g[:, 3] - np.array([0, 0, 0, 1])).max(axis=1)
    bad = np.nonzero(bottom > 1e-6)[0]
    if len(bad):
        raise ValueError(
            f"{name}: a pose goal's last row must be (0, 0, 0, 1); row(s) {bad[:5].tolist()} "
            "are not"
        )
