"""Derivatives of an IK solution q*(G, arm) by the implicit function theorem.

At a solution returned by `solve`, q* minimises L(q) = ½‖G − E(q; arm)‖² over the limit
set, so its free coordinates satisfy ∇_q L = 0. Differentiating that condition,

    H dq = −(∂∇_q L/∂arm · d arm + ∂∇_q L/∂G · dG),      H = ∇²_q L,

on the free directions, with the constrained ones fixed by their limit:

- a hinge/prismatic slot at a box limit follows that bound (zero when the bound does
  not move), and the unused padded slots stay zero;
- a ball joint at its limit |ω| = θmax keeps its radial component at the limit and is
  free tangentially.

H is singular for a redundant arm (a goal's solution set is a manifold) and near a
singular pose; the solve on the free directions uses a pseudo-inverse with a relative
cutoff ``rcond``, so the derivative returned is the **minimum-norm** one (in the padded
joint coordinates) and stays finite. For a reachable goal this is J⁺ (dG − ∂E/∂arm ·
d arm), the pseudo-inverse of the position Jacobian; for an unreachable one it includes
the residual's curvature term.

The rule is a ``custom_jvp``: forward mode directly, reverse mode (``jax.grad``) by
JAX's transposition of the (linear) tangent map, and both under ``vmap``.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._arm import BALL, Arm
from ._kinematics import end_effector


def _loss(arm: Arm, goal, q):
    r = goal - end_effector(arm, q)
    return 0.5 * jnp.sum(r * r)


def _grad_q(arm: Arm, goal, q):
    return jax.grad(_loss, argnums=2)(arm, goal, q)


def _zeros_like_tree(tree):
    return jax.tree_util.tree_map(jnp.zeros_like, tree)


@eqx.filter_custom_jvp
def implicit_solution(
    q_star: Float[Array, "n 3"], arm: Arm, goal: Float[Array, "3"], rcond: float
) -> Float[Array, "n 3"]:
    """q* itself, with the implicit derivative with respect to ``arm`` and ``goal``
    (see the module docstring). ``q_star`` must be a solution (padded); its own
    tangent is ignored — q* is a function of the arm and the goal only."""
    return q_star


@implicit_solution.def_jvp
def _implicit_jvp(primals, tangents):
    q, arm, goal, rcond = primals
    _, t_arm, t_goal, _ = tangents
    q = jax.lax.stop_gradient(q)
    diff_arm, static_arm = eqx.partition(arm, eqx.is_inexact_array)
    if t_arm is None:
        t_arm = _zeros_like_tree(diff_arm)
    else:  # None leaves are symbolic zeros
        t_arm = jax.tree_util.tree_map(
            lambda p, t: None if p is None else (jnp.zeros_like(p) if t is None else t),
            diff_arm,
            eqx.filter(t_arm, eqx.is_inexact_array),
            is_leaf=lambda x: x is None,
        )
    t_goal = jnp.zeros_like(goal) if t_goal is None else t_goal

    def grad_at(d_arm, g):
        return _grad_q(eqx.combine(d_arm, static_arm), g, q)

    # b = (∂∇_q L/∂arm) d arm + (∂∇_q L/∂G) dG, at fixed q*
    _, b = jax.jvp(grad_at, (diff_arm, goal), (t_arm, t_goal))
    n = q.shape[0]
    m = 3 * n
    H = jax.hessian(_loss, argnums=2)(arm, goal, q).reshape(m, m)

    # the constrained part of dq: box slots at a bound follow it; a ball at its limit
    # keeps its radius at the limit (unused slots have lo == hi == 0: fixed at 0)
    ball = (arm.joint_types == BALL)[:, None]
    at_lo = ~ball & (q <= arm.lower)
    at_hi = ~ball & (q >= arm.upper)
    d_box = jnp.where(at_hi, t_arm.upper, jnp.where(at_lo, t_arm.lower, 0.0))
    radius = jnp.linalg.norm(q, axis=1)
    tight = (arm.joint_types == BALL) & (
        radius >= arm.ball_limit * (1 - 16 * jnp.finfo(q.dtype).eps)
    )
    unit = q / jnp.where(radius > 0, radius, 1.0)[:, None]
    d_ball = jnp.where(tight[:, None], unit * t_arm.ball_limit[:, None], 0.0)
    dq_fixed = jnp.where(ball, d_ball, d_box)

    # the projector onto the free directions
    box_free = (~ball & ~at_lo & ~at_hi).astype(q.dtype)  # (n, 3)
    eye3 = jnp.eye(3, dtype=q.dtype)
    ball_block = jnp.where(tight[:, None, None], eye3 - unit[:, :, None] * unit[:, None, :], eye3)
    blocks = jnp.where(ball[:, :, None], ball_block, box_free[:, :, None] * eye3)  # (n, 3, 3)
    P = jax.scipy.linalg.block_diag(*[blocks[i] for i in range(n)])

    rhs = -(P @ (b.reshape(m) + H @ dq_fixed.reshape(m)))
    x = jnp.linalg.pinv(P @ H @ P, rtol=rcond, hermitian=True) @ rhs
    dq = dq_fixed.reshape(m) + P @ x
    return q, dq.reshape(n, 3)
