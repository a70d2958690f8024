"""Forward kinematics, written once for one arm, a vmapped batch and a lanes-last batch.

One formula covers all three joint types, selected by ``arm.joint_types`` (data), so a
vmapped call can mix codes; where the arm's code fixes a joint's type, the selection is
made in Python and only that type's terms are traced (`_joints.pick`). Per joint i,
with slots s = q[i]:

    rotation vector  ω_local = θ·a  (hinge),  s  (ball),  0  (prismatic)
    translation      t_local = d·a  (prismatic), 0 otherwise
    R_i = R_{i-1} · exp([ω_local]×),   p_i = p_{i-1} + R_i · (link_i + t_local)

from R_0 = I and p_0 = ``arm.base``; the tip's orientation is R_n · ``arm.tip``.

The kernel (`chain`) is written components-first (see `_so3`): a pose is (n, 3, *lanes)
and the arm's fields carry the same trailing lane axes (`Lanes`; a lane axis of size 1
broadcasts one shared arm over every lane). With no lane axes it is the plain (n, 3)
pose of one `Arm`, so `frames` and the solvers' batched steps run the same code. The
loop over joints is a Python loop: n is a static shape and small, so unrolling lets XLA
fuse the whole chain.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float, Int

from . import _so3
from ._arm import ARRAY_FIELDS, Arm, arm_fields, checked
from ._joints import BALL, HINGE, PRISMATIC, joint_type, may_have_balls, pick


class Lanes(eqx.Module):
    """An arm batch laid out lanes-last: the fields of `Arm` with the batch as their
    trailing axis — ``joint_types`` (n, B), ``axes`` (n, 3, B), …; B = 1 for one arm
    shared by every lane (it broadcasts)."""

    joint_types: Int[Array, "n ..."]
    axes: Float[Array, "n 3 ..."]
    links: Float[Array, "n 3 ..."]
    lower: Float[Array, "n 3 ..."]
    upper: Float[Array, "n 3 ..."]
    ball_limit: Float[Array, "n ..."]
    swing_limit: Float[Array, "n ..."]
    twist_lower: Float[Array, "n ..."]
    twist_upper: Float[Array, "n ..."]
    base: Float[Array, "3 ..."]
    tip: Float[Array, "3 3 ..."]
    has_swing_twist: bool = eqx.field(static=True, default=True)  # see `Arm`
    #: The arm's code (static; None for a stacked batch): the joint types it fixes are
    #: read as Python ints (`_joints.joint_type`), so that a coded arm's step traces
    #: only its own joints' formulas.
    code: str | None = eqx.field(static=True, default=None)

    @property
    def has_balls(self) -> bool:
        """`Arm.has_balls`: whether a joint may be a ball (static, so that a step traces
        no ball-only work for an arm without: `columns`, `retract`, `project`,
        `_solver._base.tangent_at_rim` and `move`)."""
        return may_have_balls(self.code)


def lanes(arm: Arm) -> Lanes:
    """``arm`` lanes-last: a stacked batch (B, n, …) becomes (n, …, B); one arm gets a
    lane axis of size 1."""
    batched = arm.joint_types.ndim == 2

    def move(x):
        return jnp.moveaxis(x, 0, -1) if batched else x[..., None]

    moved = {name: move(x) for name, x in zip(ARRAY_FIELDS, arm_fields(arm), strict=True)}
    return Lanes(**moved, has_swing_twist=bool(arm.has_swing_twist), code=arm.code)


class Frames(eqx.Module):
    """Joint frames of one pose: ``positions[i]`` is p_i (p_0 = 0 is joint 1's centre,
    p_n the end effector) and ``rotations[i]`` is R_i (R_0 = I, the base)."""

    positions: Float[Array, "n+1 3"]
    rotations: Float[Array, "n+1 3 3"]


def pose_input(arm: Arm, q) -> Float[Array, "n 3"]:
    """The public functions' check of (arm, q): one `checked` arm (a stacked batch is
    refused: vmap over it) and q flat (n_dof,) or padded (n, 3), finite, in its dtype."""
    checked(arm)
    if arm.joint_types.ndim != 1:
        raise ValueError(
            "this function takes one arm; for a stacked batch, jax.vmap it over the "
            "batch (arms and poses)"
        )
    if isinstance(q, str):
        raise TypeError(f"q must be an array of numbers, got {q!r}")
    qp = arm.to_padded(q)
    if not jnp.issubdtype(qp.dtype, jnp.floating):
        raise TypeError(f"q must be a floating array, got dtype {qp.dtype}")
    if not isinstance(qp, jax.core.Tracer) and not bool(jnp.all(jnp.isfinite(qp))):
        raise ValueError(f"q must be finite, got {q}")
    return qp.astype(arm.dtype) if qp.dtype != arm.dtype else qp


def joint_motion(arm: "Arm | Lanes", q: Float[Array, "n 3 ..."], i: int):
    """Joint i's local rotation vector and translation along its axis, each (3, *lanes),
    or None where the joint's type is static and has none (a hinge no translation, a
    slide no rotation)."""
    t = joint_type(arm, i)
    along = q[i, :1] * arm.axes[i]
    return pick(t == HINGE, along, pick(t == BALL, q[i], None)), pick(t == PRISMATIC, along, None)


def local_motion(arm: "Arm | Lanes", q: Float[Array, "n 3 ..."]):
    """`joint_motion` of every joint, stacked (n, 3, *lanes); absent terms are zero."""
    zero = jnp.zeros(jnp.broadcast_shapes(q.shape[1:], arm.axes.shape[1:]), q.dtype)
    motions = [joint_motion(arm, q, i) for i in range(q.shape[0])]
    rot, trans = zip(*motions, strict=True)
    return tuple(jnp.stack([zero if x is None else x for x in xs]) for xs in (rot, trans))


def chain(arm: "Arm | Lanes", q: Float[Array, "n 3 ..."]):
    """The kernel: positions p_0 … p_n (each (3, *lanes)) and rotations R_0 … R_n
    (each (3, 3, *lanes)), as lists."""
    lanes_shape = q.shape[2:]
    R = _so3.eye(q.dtype, lanes_shape)
    p = jnp.broadcast_to(arm.base, (3,) + lanes_shape).astype(q.dtype)
    Rs, ps = [R], [p]
    turned = False  # whether R is still I (no product for the joints before a turn)
    for i in range(q.shape[0]):
        rot, trans = joint_motion(arm, q, i)
        if rot is not None:
            local = _so3.exp(rot)
            R = _so3.mm(R, local) if turned else local
            turned = True
        offset = arm.links[i] if trans is None else arm.links[i] + trans
        p = p + (_so3.mv(R, offset) if turned else offset)
        Rs.append(R)
        ps.append(p)
    return ps, Rs


def effector(arm: "Arm | Lanes", q: Float[Array, "n 3 ..."]) -> Float[Array, "3 *lanes"]:
    """E(q), lanes-last (the kernel's end effector)."""
    return chain(arm, q)[0][-1]


def tip_rotation(arm: "Arm | Lanes", Rs: list) -> Float[Array, "3 3 *lanes"]:
    """The tip's orientation Rₙ·tip from the kernel's rotations."""
    return _so3.mm(Rs[-1], jnp.broadcast_to(arm.tip, Rs[-1].shape))


def frames(arm: Arm, q) -> Frames:
    """All joint frames for q (flat or padded)."""
    ps, Rs = chain(arm, pose_input(arm, q))
    return Frames(positions=jnp.stack(ps), rotations=jnp.stack(Rs))


def forward(arm: Arm, q) -> Float[Array, "n+1 3"]:
    """Joint positions, shape (n+1, 3): row 0 the base joint, the last row the end effector."""
    return frames(arm, q).positions


def end_effector(arm: Arm, q) -> Float[Array, "3"]:
    """The end-effector position E(q), shape (3,)."""
    return effector(arm, pose_input(arm, q))


def end_pose(arm: Arm, q) -> Float[Array, "4 4"]:
    """The tip's pose as a homogeneous transform [[R, E], [0, 1]], shape (4, 4): its
    orientation Rₙ·``arm.tip`` and its position E(q) (the target form of a pose goal)."""
    ps, Rs = chain(arm, pose_input(arm, q))
    R = tip_rotation(arm, Rs)
    top = jnp.concatenate([R, ps[-1][:, None]], axis=1)
    bottom = jnp.asarray([[0, 0, 0, 1]], top.dtype)
    return jnp.concatenate([top, bottom], axis=0)
