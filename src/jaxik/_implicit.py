"""Derivatives of an IK solution q*(G, arm) by the implicit function theorem.

At a solution returned by `solve`, q* minimises L(q) = ½‖r(q; arm, G)‖² over the limit
set (r the goal's residual, `_goal`: G − E for a position, 6 rows for a pose), so its
free coordinates satisfy ∇_q L = 0. Differentiating that condition,

    H dq = −(∂∇_q L/∂arm · d arm + ∂∇_q L/∂G · dG),      H = ∇²_q L,

on the free directions, with the constrained ones fixed by their limit:

- a hinge/prismatic slot at a box limit follows that bound (zero when the bound does
  not move), and the unused padded slots stay zero;
- a ball joint at an active bound — its angle limit |ω| = θmax, the edge of its
  swing cone σ = σmax, or an end of its twist range — moves so that the bound keeps
  holding (along the bound's normal, by the bound's own change) and is free along it.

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

from . import _goal
from ._arm import BALL, Arm
from ._kinematics import chain
from ._limits import ball_bounds


def _loss(arm: Arm, goal, q):
    r = _goal.residual(arm, goal, *chain(arm, q))
    return 0.5 * jnp.sum(r * r)


def _grad_q(arm: Arm, goal, q):
    return jax.grad(_loss, argnums=2)(arm, goal, q)


def arm_tangents(arm: Arm, t_arm) -> tuple[Arm, Arm, Arm]:
    """An arm's differentiable part, its static part and the tangents of the first as
    a custom JVP gets them (``None``, or ``None`` leaves: symbolic zeros) made arrays."""
    diff, static = eqx.partition(arm, eqx.is_inexact_array)
    if t_arm is None:
        return diff, static, jax.tree_util.tree_map(jnp.zeros_like, diff)
    t_diff = jax.tree_util.tree_map(
        lambda p, t: None if p is None else (jnp.zeros_like(p) if t is None else t),
        diff,
        eqx.filter(t_arm, eqx.is_inexact_array),
        is_leaf=lambda x: x is None,
    )
    return diff, static, t_diff


@eqx.filter_custom_jvp
def implicit_solution(
    q_star: Float[Array, "n 3"], arm: Arm, goal: Float[Array, " k"], rcond: float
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
    diff_arm, static_arm, t_arm = arm_tangents(arm, t_arm)
    t_goal = jnp.zeros_like(goal) if t_goal is None else t_goal

    n = q.shape[0]
    m = 3 * n
    # a ball joint's active bounds g_k(q; arm) = 0 (its angle limit, or its swing cone
    # and twist range): N = ∂g/∂q, its rows the active normals, per joint
    _, active = ball_bounds(arm, q)
    full = jax.jacfwd(lambda x: ball_bounds(arm, x)[0])(q)  # (n, 3, n, 3)
    normals = jnp.where(active[:, :, None], jnp.stack([full[i, :, i] for i in range(n)]), 0.0)
    inverse = jnp.linalg.pinv(normals)  # (n, 3, 3); zero rows (inactive) drop out
    # their multipliers, from stationarity ∇L + Nᵀμ = 0; the Lagrangian L + μ·g carries
    # the bounds' curvature (a cone's rim is curved), which L alone misses
    mu = -jnp.einsum("nji,nj->ni", inverse, _grad_q(arm, goal, q))

    def lagrangian(a, g, x):
        return _loss(a, g, x) + jnp.sum(mu * jnp.where(active, ball_bounds(a, x)[0], 0.0))

    def grad_at(d_arm, g):
        return jax.grad(lagrangian, argnums=2)(eqx.combine(d_arm, static_arm), g, q)

    # b = (∂∇_q ℒ/∂arm) d arm + (∂∇_q ℒ/∂G) dG, at fixed q*
    _, b = jax.jvp(grad_at, (diff_arm, goal), (t_arm, t_goal))
    H = jax.hessian(lagrangian, argnums=2)(arm, goal, q).reshape(m, m)

    # the constrained part of dq: box slots at a bound follow it (unused slots have
    # lo == hi == 0: fixed at 0); a ball joint's active bounds keep holding: dq_ball =
    # −N⁺ (∂g/∂arm · d arm), free along the null space of N
    ball = (arm.joint_types == BALL)[:, None]
    at_lo = ~ball & (q <= arm.lower)
    at_hi = ~ball & (q >= arm.upper)
    d_box = jnp.where(at_hi, t_arm.upper, jnp.where(at_lo, t_arm.lower, 0.0))

    def bounds_at(d_arm):
        return ball_bounds(eqx.combine(d_arm, static_arm), q)[0]

    _, dg = jax.jvp(bounds_at, (diff_arm,), (t_arm,))
    dg = jnp.where(active, dg, 0.0)
    d_ball = -jnp.einsum("nij,nj->ni", inverse, dg)
    dq_fixed = jnp.where(ball, d_ball, d_box)

    # the projector onto the free directions
    box_free = (~ball & ~at_lo & ~at_hi).astype(q.dtype)  # (n, 3)
    eye3 = jnp.eye(3, dtype=q.dtype)
    ball_block = eye3 - inverse @ normals
    blocks = jnp.where(ball[:, :, None], ball_block, box_free[:, :, None] * eye3)  # (n, 3, 3)
    P = jax.scipy.linalg.block_diag(*[blocks[i] for i in range(n)])

    rhs = -(P @ (b.reshape(m) + H @ dq_fixed.reshape(m)))
    x = jnp.linalg.pinv(P @ H @ P, rtol=rcond, hermitian=True) @ rhs
    dq = dq_fixed.reshape(m) + P @ x
    return q, dq.reshape(n, 3)
