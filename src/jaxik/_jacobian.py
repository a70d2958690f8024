"""Position Jacobians of the end effector: autodiff, the seed's cross-product form, and
the seed's ball-axis heuristic; plus the maps that relate them and the matching step.

Slot columns (padded layout, a column per slot, zero for unused slots):

- hinge i:     (R_{i-1} a_i) × (E − p_{i-1})
- prismatic i: R_i a_i
- ball i:      e_k × (E − p_{i-1}) for the world axes e_x, e_y, e_z ("analytic"), or one
  column A × (E − p_{i-1}) with A = V × (G − p_{i-1}) normalised ("heuristic", the
  seed's choice: V the unit direction of the segment after the joint, G the goal).

``autodiff`` differentiates E with respect to the rotation vector ω itself, so its ball
columns are the analytic ones times R_{i-1}·J_l(ω) (`ball_jacobian_map`). The analytic
columns are instead the derivative along a world-frame rotation of the child, so a step
taken with them is applied on the manifold by `retract`:
ω ← log(exp(R_{i-1}ᵀ δ) · exp(ω)).
"""

from typing import Literal

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import _so3
from ._arm import BALL, HINGE, PRISMATIC, Arm
from ._kinematics import Frames, _check_q, frames

JacobianMethod = Literal["autodiff", "analytic", "heuristic", "tangent"]
_METHODS = ("autodiff", "analytic", "heuristic", "tangent")


def _safe_unit(v: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    sq = jnp.sum(v * v, axis=-1, keepdims=True)
    tiny = sq < jnp.finfo(v.dtype).eps ** 2
    n = jnp.sqrt(jnp.where(tiny, jnp.ones_like(sq), sq))
    return jnp.where(tiny, 0.0, v / n)


def heuristic_ball_axis(fr: Frames, goal: Float[Array, "3"]) -> Float[Array, "n 3"]:
    """The seed's ball axis per joint: A_i = unit(V_i × (G − p_{i-1})), 0 if parallel."""
    p_joint = fr.positions[:-1]
    V = _safe_unit(fr.positions[1:] - p_joint)
    return _safe_unit(jnp.cross(V, goal - p_joint))


def slot_twists(
    arm: Arm, fr: Frames, ball_axes: Float[Array, "n 3 3"]
) -> tuple[Float[Array, "n 3 3"], Float[Array, "n 3 3"]]:
    """World angular and linear unit motions per slot: ``ang[i, k]``, ``lin[i, k]``.

    ``ball_axes[i]`` holds, row by row, the world rotation axes of a ball joint's slots.
    """
    t = arm.joint_types[:, None, None]
    world_axis = jnp.einsum("nij,nj->ni", fr.rotations[:-1], arm.axes)
    slot0 = (jnp.arange(3) == 0)[None, :, None]
    axis_slot0 = jnp.where(slot0, world_axis[:, None, :], 0.0)
    ang = jnp.where(t == HINGE, axis_slot0, jnp.where(t == BALL, ball_axes, 0.0))
    lin = jnp.where(t == PRISMATIC, axis_slot0, 0.0)
    return ang, lin


def _columns(fr: Frames, ang, lin) -> Float[Array, "3 n*3"]:
    lever = fr.positions[-1] - fr.positions[:-1]  # E − p_{i-1}
    cols = jnp.cross(ang, lever[:, None, :]) + lin  # (n, 3 slots, 3)
    return cols.reshape(-1, 3).T


def ball_axes_for(
    arm: Arm, fr: Frames, method: str, goal: Float[Array, "3"] | None
) -> Float[Array, "n 3 3"]:
    n = arm.n_joints
    eye = jnp.broadcast_to(jnp.eye(3, dtype=fr.positions.dtype), (n, 3, 3))
    if method == "heuristic":
        if goal is None:
            raise ValueError("method='heuristic' needs the goal (the seed's ball axis uses it)")
        A = heuristic_ball_axis(fr, goal)
        return jnp.where((jnp.arange(3) == 0)[None, :, None], A[:, None, :], 0.0)
    return eye


def analytic_jacobian(
    arm: Arm,
    fr: Frames,
    method: str = "analytic",
    goal: Float[Array, "3"] | None = None,
) -> tuple[Float[Array, "3 n*3"], Float[Array, "n 3 3"]]:
    """Padded cross-product Jacobian and the ball slot axes it used (for `retract`)."""
    axes = ball_axes_for(arm, fr, method, goal)
    ang, lin = slot_twists(arm, fr, axes)
    return _columns(fr, ang, lin), axes


def retract(
    arm: Arm,
    q: Float[Array, "n 3"],
    step: Float[Array, "n 3"],
    fr: Frames,
    ball_axes: Float[Array, "n 3 3"] | None,
) -> Float[Array, "n 3"]:
    """Apply a slot step: additive for hinge/prismatic (and for ω when ``ball_axes`` is
    None, the autodiff convention); on the manifold for ball joints otherwise."""
    q_add = q + step
    if ball_axes is None:
        return q_add
    delta_world = jnp.einsum("nkj,nk->nj", ball_axes, step)
    delta_local = jnp.einsum("nji,nj->ni", fr.rotations[:-1], delta_world)  # R_{i-1}ᵀ δ
    omega = jax.vmap(_so3.compose_rotvec)(delta_local, q)
    return jnp.where((arm.joint_types == BALL)[:, None], omega, q_add)


def ball_jacobian_map(arm: Arm, q) -> Float[Array, "m m"]:
    """Block-diagonal M with J_autodiff = J_analytic · M (block R_{i-1}·J_l(ω_i) for a
    ball joint, identity otherwise); shape (n_dof, n_dof) for flat q, (3n, 3n) padded."""
    qp = _check_q(arm, q)
    fr = frames(arm, qp)
    Jl = jax.vmap(_so3.left_jacobian)(qp)
    blocks = jnp.where(
        (arm.joint_types == BALL)[:, None, None],
        fr.rotations[:-1] @ Jl,
        jnp.eye(3, dtype=qp.dtype),
    )
    n = arm.n_joints
    M = jnp.zeros((3 * n, 3 * n), qp.dtype)
    for i in range(n):
        M = M.at[3 * i : 3 * i + 3, 3 * i : 3 * i + 3].set(blocks[i])
    if jnp.ndim(q) == 1:
        idx = arm._flat_index()
        M = M[idx][:, idx]
    return M


def jacobian(
    arm: Arm,
    q,
    method: JacobianMethod = "autodiff",
    goal: Float[Array, "3"] | None = None,
) -> Float[Array, "3 m"]:
    """∂E/∂q, shape (3, n_dof) for flat q or (3, 3n) for padded q (a column per slot).

    ``"autodiff"``: `jax.jacfwd` of `end_effector`, any joint mix. ``"analytic"``: the
    seed's cross-product columns, world axes for ball joints. ``"heuristic"``: analytic,
    but a ball joint has the single seed column about A = V × (G − p) (needs ``goal``).
    ``"tangent"``: autodiff of E along `retract` at a zero step; equals ``"analytic"``.
    """
    if method not in _METHODS:
        raise ValueError(f"unknown Jacobian method {method!r}; choose one of {_METHODS}")
    flat = jnp.ndim(q) == 1
    qp = _check_q(arm, q)
    if goal is not None:
        goal = jnp.asarray(goal, qp.dtype)
        if goal.shape != (3,):
            raise ValueError(f"goal must have shape (3,), got {goal.shape}")
    if method == "autodiff":
        from ._kinematics import end_effector

        J = jax.jacfwd(lambda x: end_effector(arm, x))(qp).reshape(3, -1)
    elif method == "tangent":
        from ._kinematics import end_effector

        fr = frames(arm, qp)
        axes = ball_axes_for(arm, fr, "analytic", None)

        def along(step):
            return end_effector(arm, retract(arm, qp, step, fr, axes))

        J = jax.jacfwd(along)(jnp.zeros_like(qp)).reshape(3, -1)
    else:
        J, _ = analytic_jacobian(arm, frames(arm, qp), method, goal)
    return J[:, arm._flat_index()] if flat else J
