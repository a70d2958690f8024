"""Joint limits: projection, a membership test, and a smooth bijective reparameterisation.

jaxik's own iterative solvers *project* after every step (clip the hinge/prismatic box,
scale a ball's rotation vector back to |ω| ≤ θmax). optimistix has no bound constraints
for least squares, so its solvers run on unconstrained variables u with

- q = lo + (hi − lo)·sigmoid(u) on a finite box (identity where the box is off), and
- ω = θmax·tanh(|u|)·u/|u| on a limited ball joint,

both smooth bijections onto the open limit set; a final projection removes rounding.
"""

from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from ._joints import BALL

if TYPE_CHECKING:  # annotations only: the arm module uses `project`
    from ._arm import Arm
    from ._kinematics import Lanes


def _ball_mask(arm) -> Bool[Array, "n 1 ..."]:
    return (arm.joint_types == BALL)[:, None]


def _safe_norm(x: Float[Array, "... 3"]) -> tuple[Array, Array, Array]:
    sq = jnp.sum(x * x, axis=-1, keepdims=True)
    tiny = sq < jnp.finfo(x.dtype).tiny * 1e4
    n = jnp.sqrt(jnp.where(tiny, jnp.ones_like(sq), sq))
    return sq, tiny, n


def slot_norm(q: Float[Array, "n 3 ..."]) -> Float[Array, "n ..."]:
    """|q_i| per joint (a ball joint's rotation angle), as adds of the three slots."""
    return jnp.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2])


def project(arm: "Arm | Lanes", q: Float[Array, "n 3 ..."]) -> Float[Array, "n 3 ..."]:
    """The nearest point of the limit set (per joint: box clip; ball: radial scale).
    A kernel function: one pose (n, 3) or lanes-last poses (n, 3, *lanes)."""
    q = jnp.clip(q, arm.lower, arm.upper)
    sq = q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2]
    tiny = sq < jnp.finfo(q.dtype).tiny * 1e4
    n = jnp.sqrt(jnp.where(tiny, jnp.ones_like(sq), sq))
    lim = arm.ball_limit
    # a hair inside, so that the rounded norm of the result never exceeds the limit, in
    # this computation or another one (XLA may contract the squares differently): a
    # point within 4 eps of the sphere is moved onto the inner sphere too
    inside = 1.0 - 4 * jnp.finfo(q.dtype).eps
    keep = tiny | (n <= lim * inside) | ~jnp.isfinite(lim)
    safe_lim = jnp.where(jnp.isfinite(lim), lim, 1.0)  # no inf/n: its gradient is NaN
    scale = jnp.where(keep, 1.0, inside * safe_lim / n)
    return jnp.where(_ball_mask(arm), q * scale[:, None], q)


def within_limits(arm: "Arm", q: Float[Array, "n 3"], slack: float = 0.0) -> Bool[Array, ""]:
    """True when q lies in the limit set (to ``slack``)."""
    box = jnp.all((q >= arm.lower - slack) & (q <= arm.upper + slack))
    ball = jnp.all(jnp.where(arm.joint_types == BALL, slot_norm(q) <= arm.ball_limit + slack, True))
    return box & ball


def _finite_box(arm: "Arm"):
    return jnp.isfinite(arm.lower) & jnp.isfinite(arm.upper) & (arm.upper > arm.lower)


def from_unconstrained(arm: "Arm", u: Float[Array, "n 3"]) -> Float[Array, "n 3"]:
    """u ∈ ℝ^(n×3) ↦ q inside the limits (a smooth bijection onto the open set)."""
    box = _finite_box(arm)
    lo = jnp.where(box, arm.lower, 0.0)
    width = jnp.where(box, arm.upper - arm.lower, 1.0)
    q_box = jnp.where(box, lo + width * jax.nn.sigmoid(u), u)
    # Degenerate boxes (unused slots, lo == hi) pin the value.
    q = jnp.where(arm.lower == arm.upper, arm.lower, q_box)
    sq, tiny, r = _safe_norm(u)
    lim = arm.ball_limit[..., None]
    limited = _ball_mask(arm) & jnp.isfinite(lim)
    safe_lim = jnp.where(limited, lim, 1.0)
    # tanh(r)/r with its Taylor series at r → 0 ("double where": r is safe).
    small = sq < 1e-6
    ratio = jnp.where(small, 1.0 - sq / 3.0, jnp.tanh(r) / r)
    q_ball = safe_lim * ratio * u
    q_ball = jnp.where(tiny, safe_lim * u, q_ball)
    return jnp.where(limited, q_ball, q)


def to_unconstrained(arm: "Arm", q: Float[Array, "n 3"]) -> Float[Array, "n 3"]:
    """The inverse of `from_unconstrained`, after pulling q strictly inside the limits."""
    eps = jnp.sqrt(jnp.finfo(q.dtype).eps)
    box = _finite_box(arm)
    lo = jnp.where(box, arm.lower, 0.0)
    width = jnp.where(box, arm.upper - arm.lower, 1.0)
    s = jnp.clip((q - lo) / width, eps, 1.0 - eps)
    u_box = jnp.where(box, jnp.log(s) - jnp.log1p(-s), q)
    u = jnp.where(arm.lower == arm.upper, 0.0, u_box)
    lim = arm.ball_limit[..., None]
    limited = _ball_mask(arm) & jnp.isfinite(lim)
    safe_lim = jnp.where(limited, lim, 1.0)
    sq, tiny, r = _safe_norm(q)
    rho = jnp.clip(r / safe_lim, 0.0, 1.0 - eps)
    small = (rho * rho) < 1e-6
    safe_rho = jnp.where(small, 0.5, rho)
    ratio = jnp.where(small, 1.0 + rho * rho / 3.0, jnp.arctanh(safe_rho) / safe_rho)
    u_ball = jnp.where(tiny, q / safe_lim, ratio * q / safe_lim)
    return jnp.where(limited, u_ball, u)
