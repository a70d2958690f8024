"""Goals and their residual, written once for every solver, the driver and the
implicit derivative.

A **position goal** is a point G (3,); a **pose goal** a homogeneous transform of the
tip, [[R_G, G], [0, 1]] (4, 4). Inside the library a goal is one array per lane
(lanes-last like the kernel): 3 rows for a position, `POSE_ROWS` = 13 for a pose — G,
R_G's 9 entries row by row, and the orientation weight w — so that the driver moves,
pads and selects goals of either kind as the same kind of array, and w is data (a new
weight does not recompile). A model with k effectors (a `Skeleton`) takes one goal per
effector, stacked, each with its weight c as one more row (3 + 1 or 13 + 1 rows an
effector; c = 0: the effector is free), so the residual is Σ c‖r_k‖²'s.

The residual r (what every solver drives to 0 and `Solution.error` is the norm of):

- position: r = G − E(q);
- pose: r = [G − E(q); w·log(R_G·R_Eᵀ)], R_E the tip's orientation (`Arm.tip`). The
  orientation error is the rotation vector of the rotation still to be applied to the
  tip **in the world frame**, so its Jacobian rows are the joints' world angular
  velocities (hinge: its axis R_{i-1}a_i; slide: 0; ball: the world axes), exact at
  r = 0 — the rows `_jacobian.columns` adds for a pose goal;
- several effectors: r = [√c₁·r₁; …; √c_k·r_k], the effectors' residuals stacked.
"""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _so3
from ._kinematics import effector_rotations, tree

POSE_ROWS = 13


def layout(arm, goal: Float[Array, "rows ..."], rows: int | None = None) -> tuple[int, bool, bool]:
    """A packed goal's rows per effector, whether it is a pose goal and whether each
    effector carries a weight (a skeleton's goals: a last row w per effector); ``rows``
    the goal's row count where its rows are not first."""
    per = (goal.shape[0] if rows is None else rows) // len(tree(arm).effector_joints)
    return per, per >= POSE_ROWS, per in (4, POSE_ROWS + 1)


def shown(arm, goals: Float[Array, "... rows"]) -> Float[Array, "..."]:
    """Packed goals (batch first, rows last) as a caller gave them: positions (…, 3) or
    poses (…, 4, 4), a skeleton's with the effector axis (…, k, 3) or (…, k, 4, 4)."""
    per, pose, weighted = layout(arm, goals, goals.shape[-1])
    if not weighted:
        return unpack(goals) if pose else goals
    parts = goals.reshape(goals.shape[:-1] + (-1, per))
    return unpack(parts[..., :POSE_ROWS]) if pose else parts[..., :3]


def split(arm, goal: Float[Array, "rows ..."]) -> list:
    """The packed goal per effector."""
    per = layout(arm, goal)[0]
    return [goal[per * k : per * (k + 1)] for k in range(goal.shape[0] // per)]


def row_weights(arm, goal: Float[Array, "rows ..."]):
    """Per effector, the weight of its orientation rows (None: a position goal) and the
    factor √w of all its rows (None: unweighted): what `_jacobian.columns` scales by."""
    _, pose, weighted = layout(arm, goal)
    parts = split(arm, goal)
    spins = [g[12] for g in parts] if pose else None
    scales = [jnp.sqrt(g[-1]) for g in parts] if weighted else None
    return spins, scales


def positions(arm, goal: Float[Array, "rows ..."]) -> Float[Array, "3k ..."]:
    """The goal positions of every effector, stacked."""
    return jnp.concatenate([g[:3] for g in split(arm, goal)])


def residual(arm, goal: Float[Array, "k ..."], ps: list, Rs: list) -> Float[Array, "k2 ..."]:
    """r for the kernel's frames (``ps``, ``Rs`` from `_kinematics.chain`): per
    effector 3 rows for a position goal, 6 for a pose goal (module docstring), times √w
    for a weighted goal, stacked effector by effector."""
    _, pose, weighted = layout(arm, goal)
    n = len(ps) - len(tree(arm).effector_joints)
    rots = effector_rotations(arm, Rs) if pose else None
    out = []
    for k, g in enumerate(split(arm, goal)):
        e = g[:3] - ps[n + k]
        if pose:
            assert rots is not None
            R_G = g[3:12].reshape((3, 3) + g.shape[1:])
            rel = _so3.mm(R_G, jnp.swapaxes(rots[k], 0, 1))  # R_G·R_Eᵀ
            e = jnp.concatenate([e, g[12] * _so3.log(rel)])
        out.append(e * jnp.sqrt(g[-1]) if weighted else e)
    return out[0] if len(out) == 1 else jnp.concatenate(out)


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
    packed = pose.reshape(pose.shape[:-2] + (16,))[..., _PACKED]  # the weight's slot next
    if concrete:
        packed[..., 12] = w
        return packed
    return jnp.asarray(packed).at[..., 12].set(jnp.asarray(w, pose.dtype))  # w may be traced


#: Where `pack`'s entries come from in a row-major 4×4: the position, the rotation's rows,
#: then a slot the weight overwrites.
_PACKED = np.asarray([3, 7, 11, 0, 1, 2, 4, 5, 6, 8, 9, 10, 15])


def unpack(goals: Float[Array, "... 13"]) -> Float[Array, "... 4 4"]:
    """Packed pose goals, batch first, back as homogeneous transforms (the weight
    dropped): `pack`'s inverse for what a caller reads back."""
    lead = goals.shape[:-1]
    top = jnp.concatenate([goals[..., 3:12].reshape(lead + (3, 3)), goals[..., :3, None]], -1)
    bottom = jnp.broadcast_to(jnp.asarray([0, 0, 0, 1], goals.dtype), lead + (1, 4))
    return jnp.concatenate([top, bottom], -2)


def of_pose(arm, ps: list, Rs: list, like: Float[Array, "k ..."]) -> Float[Array, "k ..."]:
    """The goal of the kind of ``like`` (and its weights) that the frames reach exactly:
    a padding lane's goal."""
    _, pose, weighted = layout(arm, like)
    n = len(ps) - len(tree(arm).effector_joints)
    rots = effector_rotations(arm, Rs) if pose else None
    out = []
    for k, g in enumerate(split(arm, like)):
        part = [ps[n + k]]
        if pose:
            assert rots is not None
            part += [rots[k].reshape((9,) + ps[n + k].shape[1:]), g[12:13]]
        if weighted:
            part.append(g[-1:])
        out.extend(part)
    return jnp.concatenate(out)


def check_pose(name: str, goals, dtype) -> None:
    """A concrete pose goal must be a rigid transform: a rotation block (orthonormal,
    determinant +1, to 1e-5) and a last row (0, 0, 0, 1)."""
    if isinstance(goals, jax.core.Tracer):
        return
    g = np.asarray(goals, np.float64).reshape(-1, 4, 4)
    if len(g) == 1:  # one goal in Python floats: NumPy's calls are dear after a compiled one
        rotation, row = _one_pose_faults(g[0].tolist())
        bad_rotation, bad_row = [0] * rotation, [0] * row
    else:
        R = g[:, :3, :3]
        err = np.abs(np.einsum("bij,bkj->bik", R, R) - np.eye(3)).max(axis=(1, 2))
        bad_rotation = np.nonzero((err > 1e-5) | (np.linalg.det(R) < 0))[0].tolist()
        bottom = np.abs(g[:, 3] - np.array([0, 0, 0, 1])).max(axis=1)
        bad_row = np.nonzero(bottom > 1e-6)[0].tolist()
    if bad_rotation:
        raise ValueError(
            f"{name}: a pose goal's upper-left 3×3 block must be a rotation matrix "
            f"(orthonormal, det +1); row(s) {bad_rotation[:5]} are not"
        )
    if bad_row:
        raise ValueError(
            f"{name}: a pose goal's last row must be (0, 0, 0, 1); row(s) {bad_row[:5]} are not"
        )


def _one_pose_faults(m: list[list[float]]) -> tuple[bool, bool]:
    """`check_pose`'s two tests of one 4×4 (nested lists), by the same thresholds:
    whether the rotation block is not a rotation, whether the last row is not (0, 0, 0, 1)."""
    r = [row[:3] for row in m[:3]]
    err = max(
        abs(sum(a * b for a, b in zip(r[i], r[k], strict=True)) - (i == k))
        for i in range(3)
        for k in range(3)
    )
    det = (
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
    )
    bottom = max(abs(a - b) for a, b in zip(m[3], (0.0, 0.0, 0.0, 1.0), strict=True))
    return (err > 1e-5) or (det < 0), bottom > 1e-6
