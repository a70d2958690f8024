"""Forward kinematics as pure functions of (arm, q).

One formula covers all three joint types, selected by ``arm.joint_types`` (data), so a
vmapped call can mix codes. Per joint i, with slots s = q[i]:

    rotation vector  ω_local = θ·a  (hinge),  s  (ball),  0  (prismatic)
    translation      t_local = d·a  (prismatic), 0 otherwise
    R_i = R_{i-1} · exp([ω_local]×),   p_i = p_{i-1} + R_i · (link_i + t_local)

The loop over joints is a Python loop: n is a static shape and small, so unrolling
lets XLA fuse the whole chain.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import _so3
from ._arm import BALL, HINGE, PRISMATIC, Arm


class Frames(eqx.Module):
    """Joint frames of one pose: ``positions[i]`` is p_i (p_0 = 0 is joint 1's centre,
    p_n the end effector) and ``rotations[i]`` is R_i (R_0 = I, the base)."""

    positions: Float[Array, "n+1 3"]
    rotations: Float[Array, "n+1 3 3"]


def _check_q(arm: Arm, q) -> Float[Array, "n 3"]:
    qp = arm.to_padded(q)
    if not jnp.issubdtype(qp.dtype, jnp.floating):
        raise ValueError(f"q must be a floating array, got dtype {qp.dtype}")
    if not isinstance(qp, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(qp))):
        raise ValueError(f"q must be finite, got {q}")
    return qp.astype(arm.dtype) if qp.dtype != arm.dtype else qp


def local_motion(arm: Arm, q: Float[Array, "n 3"]):
    """Per joint: the local rotation vector and the local translation along the axis."""
    t = arm.joint_types[:, None]
    s0 = q[:, :1]
    rot = jnp.where(t == HINGE, s0 * arm.axes, jnp.where(t == BALL, q, 0.0))
    trans = jnp.where(t == PRISMATIC, s0 * arm.axes, 0.0)
    return rot, trans


def frames(arm: Arm, q) -> Frames:
    """All joint frames for q (flat or padded)."""
    qp = _check_q(arm, q)
    rot, trans = local_motion(arm, qp)
    R = jnp.eye(3, dtype=qp.dtype)
    p = jnp.zeros(3, dtype=qp.dtype)
    Rs, ps = [R], [p]
    for i in range(arm.n_joints):
        R = R @ _so3.exp(rot[i])
        p = p + R @ (arm.links[i] + trans[i])
        Rs.append(R)
        ps.append(p)
    return Frames(positions=jnp.stack(ps), rotations=jnp.stack(Rs))


def forward(arm: Arm, q) -> Float[Array, "n+1 3"]:
    """Joint positions, shape (n+1, 3): row 0 the base joint, the last row the end effector."""
    return frames(arm, q).positions


def end_effector(arm: Arm, q) -> Float[Array, "3"]:
    """The end-effector position E(q), shape (3,)."""
    return frames(arm, q).positions[-1]
