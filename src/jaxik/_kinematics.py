"""Forward kinematics, written once for a chain and a tree, one model, a vmapped batch and
a lanes-last batch.

The kernel sees every model as a **tree** (`Lanes`): joint i has a parent
``parents[i]`` < i (−1: the root, placed in the world), its pivot at ``offsets[i]`` in
its parent's frame, and effector k hangs from joint ``effector_joints[k]`` at the point
``points[k]`` of that joint's frame, with the frame rotation ``tips[k]``. An `Arm` is
the tree with one branch and one effector (`Arm.tree`): offsets (base, link 1, …,
link n−1), the point link n, so a chain runs exactly the operations it always ran.

One formula covers all three joint types, selected by ``joint_types`` (data), so a
vmapped call can mix codes; where the model's code fixes a joint's type, the selection
is made in Python and only that type's terms are traced (`_joints.pick`). Per joint i,
with slots s = q[i] and P the parent's frame (rotation R_P, origin o_P):

    rotation vector  ω_local = θ·a  (hinge),  s  (ball),  0  (prismatic)
    translation      t_local = d·a  (prismatic), 0 otherwise
    R_i = R_P · exp([ω_local]×),   pivot_i = o_P + R_P · offset_i,   o_i = pivot_i + R_i·t_local

and effector k at o_j + R_j · point_k (j its joint), its frame rotation R_j · tip_k.

The kernel (`chain`) is written components-first (see `_so3`): a pose is (n, 3, *lanes)
and the model's fields carry the same trailing lane axes (a lane axis of size 1
broadcasts one shared model over every lane). With no lane axes it is the plain pose of
one model, so `frames` and the solvers' batched steps run the same code. The loop over
joints is a Python loop: n is a static shape and small, so unrolling lets XLA fuse the
whole tree.
"""

import dataclasses
from typing import TYPE_CHECKING, cast

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from . import _so3
from ._arm import checked
from ._dispatch import compiled

if TYPE_CHECKING:
    from ._arm import AbstractModel, Arm
from ._joints import BALL, HINGE, PRISMATIC, joint_type, may_have_balls, pick


class Lanes(eqx.Module):
    """The kernel's view of a model (`tree`), optionally lanes-last: every field with
    the batch as its trailing axis — ``joint_types`` (n, B), ``axes`` (n, 3, B), …;
    B = 1 for one model shared by every lane (it broadcasts).

    ``links[i]`` is joint i's bone, the direction its swing–twist limits are about (an
    arm's following link; a skeleton's first child or effector)."""

    joint_types: Int[Array, "n ..."]
    axes: Float[Array, "n 3 ..."]
    offsets: Float[Array, "n 3 ..."]
    links: Float[Array, "n 3 ..."]
    lower: Float[Array, "n 3 ..."]
    upper: Float[Array, "n 3 ..."]
    ball_limit: Float[Array, "n ..."]
    swing_limit: Float[Array, "n ..."]
    twist_lower: Float[Array, "n ..."]
    twist_upper: Float[Array, "n ..."]
    points: Float[Array, "k 3 ..."]
    tips: Float[Array, "k 3 3 ..."]
    #: The posture term (`AbstractModel.with_posture`; None: none, a static fact).
    posture: Float[Array, "n 3 ..."] | None = None
    posture_pull: Float[Array, "n ..."] | None = None
    #: The error at or below which a step pulls toward the posture (the driver's
    #: per-lane target: goals first); None: every step pulls.
    pull_below: Float[Array, "..."] | None = None
    #: The joints that may have swing–twist limits (static; see `Arm`).
    swing_twist_joints: tuple[int, ...] = eqx.field(static=True, default=())
    #: The model's code (static; None for a stacked batch): the joint types it fixes
    #: are read as Python ints (`_joints.joint_type`), so that a coded model's step
    #: traces only its own joints' formulas.
    code: str | None = eqx.field(static=True, default=None)
    #: Each joint's parent (−1: the root); each effector's joint (static: the topology).
    parents: tuple[int, ...] = eqx.field(static=True, default=())
    effector_joints: tuple[int, ...] = eqx.field(static=True, default=())

    @property
    def has_swing_twist(self) -> bool:
        """Whether any joint may have swing–twist limits (`Arm.has_swing_twist`)."""
        return bool(self.swing_twist_joints)

    @property
    def has_balls(self) -> bool:
        """`Arm.has_balls`: whether a joint may be a ball (static, so that a step traces
        no ball-only work for a model without: `columns`, `retract`, `project`,
        `_solver._base.tangent_at_rim` and `move`)."""
        return may_have_balls(self.code)

    def joint(self, j: int) -> "Lanes":
        """Joint j alone, as a one-joint model (its per-joint fields sliced to j: j + 1,
        the root of no effectors): what a function of one joint's own row and limits
        traces on (`_limits.project_joint`)."""
        per_joint = ("joint_types", "axes", "offsets", "links", "lower", "upper",
                     "ball_limit", "swing_limit", "twist_lower", "twist_upper", "posture",
                     "posture_pull")  # fmt: skip
        fields: dict = {
            f: None if getattr(self, f) is None else getattr(self, f)[j : j + 1] for f in per_joint
        }
        code = None if self.code is None else self.code[j]
        limited = (0,) if j in self.swing_twist_joints else ()
        return dataclasses.replace(
            self, **fields, code=code, parents=(-1,), effector_joints=(), swing_twist_joints=limited
        )

    @property
    def is_chain(self) -> bool:
        """One branch and one effector at its end: what the chain-only methods
        (CCD, FABRIK, the heuristic ball axis) take."""
        n = len(self.parents)
        return self.parents == tuple(range(-1, n - 1)) and self.effector_joints == (n - 1,)


def ancestors(parents: tuple[int, ...], j: int) -> frozenset[int]:
    """Joint j and the joints above it: the joints that move a point of j's frame."""
    out = set()
    while j >= 0:
        out.add(j)
        j = parents[j]
    return frozenset(out)


def tree(model) -> Lanes:
    """The kernel's view of a model (an `Arm`, a stacked arm batch, a `Skeleton`),
    batch first where the model is stacked; a `Lanes` as it is."""
    if isinstance(model, Lanes):
        return model
    return Lanes(**model.tree())


def lanes(model) -> Lanes:
    """``model``'s `tree` lanes-last: a stacked batch (B, n, …) becomes (n, …, B); one
    model gets a lane axis of size 1."""
    view = tree(model)
    batched = view.joint_types.ndim == 2

    def move(x):
        return jnp.moveaxis(x, 0, -1) if batched else x[..., None]

    return jax.tree_util.tree_map(move, view)


class Frames(eqx.Module):
    """Joint frames of one pose: ``positions[i]`` is p_i (a chain's p_0 is joint 1's
    centre, p_n the end effector; a tree's n pivots, then its k effectors) and
    ``rotations[i]`` is R_i (R_0 = I, the world; R_i after joint i)."""

    positions: Float[Array, "n+k 3"]
    rotations: Float[Array, "n+1 3 3"]


def pose_input(arm: "AbstractModel", q) -> Float[Array, "n 3"]:
    """The public functions' check of (arm, q): one `checked` arm (a stacked batch is
    refused: vmap over it) and q flat (n_dof,) or padded (n, 3), finite, in its dtype:
    padded, a NumPy array for a concrete q (a compiled kernel takes it across itself;
    `jnp.asarray` here cost more than the kernel's call), a JAX one for a traced q."""
    checked(arm)
    if arm.joint_types.ndim != 1:
        raise ValueError(
            "this function takes one arm; for a stacked batch, jax.vmap it over the "
            "batch (arms and poses)"
        )
    if isinstance(q, str):
        raise TypeError(f"q must be an array of numbers, got {q!r}")
    if isinstance(q, jax.core.Tracer):
        qp = arm.to_padded(q)
    else:  # a concrete q is laid out and checked on the host: no dispatched ops
        q = np.asarray(q)
        if q.dtype.kind not in "biuf":
            raise TypeError(f"q must be an array of numbers, got dtype {q.dtype}")
        qp = type(arm)._padded(arm, q)  # (through the class: see `_padded`)
    if not jnp.issubdtype(qp.dtype, jnp.floating):
        raise TypeError(f"q must be a floating array, got dtype {qp.dtype}")
    if not isinstance(qp, jax.core.Tracer) and not np.all(np.isfinite(qp)):
        raise ValueError(f"q must be finite, got {q}")
    if isinstance(qp, jax.core.Tracer):
        return qp.astype(arm.dtype)
    # (typed as an Array: the compiled kernels and jnp take the NumPy array alike)
    return cast(Array, np.asarray(qp, arm.dtype))


def joint_motion(arm: "Lanes", q: Float[Array, "n 3 ..."], i: int):
    """Joint i's local rotation vector and translation along its axis, each (3, *lanes),
    or None where the joint's type is static and has none (a hinge no translation, a
    slide no rotation)."""
    t = joint_type(arm, i)
    along = q[i, :1] * arm.axes[i]
    return pick(t == HINGE, along, pick(t == BALL, q[i], None)), pick(t == PRISMATIC, along, None)


def local_motion(arm: "Lanes", q: Float[Array, "n 3 ..."]):
    """`joint_motion` of every joint, stacked (n, 3, *lanes); absent terms are zero."""
    zero = jnp.zeros(jnp.broadcast_shapes(q.shape[1:], arm.axes.shape[1:]), q.dtype)
    motions = [joint_motion(arm, q, i) for i in range(q.shape[0])]
    rot, trans = zip(*motions, strict=True)
    return tuple(jnp.stack([zero if x is None else x for x in xs]) for xs in (rot, trans))


def chain(model, q: Float[Array, "n 3 ..."]):
    """The kernel: positions ``ps`` — the n joints' pivots, then the k effectors —
    and rotations ``Rs`` — R_0 = I (the world), then R_i after joint i at index i + 1
    (each (3, *lanes) and (3, 3, *lanes)), as lists. For a chain these are p_0 … p_n
    and R_0 … R_n: the pivots, the end effector last."""
    arm = tree(model)
    lanes_shape = q.shape[2:]
    n = q.shape[0]
    Rs = [_so3.eye(q.dtype, lanes_shape)]
    ps: list = []
    slide: list = []  # each joint's local translation (None: none)
    turned = [False]  # whether R_{i+1} is still I (no product for the joints before a turn)
    for i in range(n):
        par = arm.parents[i]
        rot, trans = joint_motion(arm, q, i)
        if par < 0:
            p = jnp.broadcast_to(arm.offsets[i], (3,) + lanes_shape).astype(q.dtype)
        else:
            offset = arm.offsets[i] if slide[par] is None else arm.offsets[i] + slide[par]
            p = ps[par] + (_so3.mv(Rs[par + 1], offset) if turned[par + 1] else offset)
        R, is_turned = Rs[par + 1], turned[par + 1]
        if rot is not None:
            local = _so3.exp(rot)
            R = _so3.mm(R, local) if is_turned else local
            is_turned = True
        ps.append(p)
        Rs.append(R)
        slide.append(trans)
        turned.append(is_turned)
    for k, j in enumerate(arm.effector_joints):
        point = arm.points[k] if slide[j] is None else arm.points[k] + slide[j]
        ps.append(ps[j] + (_so3.mv(Rs[j + 1], point) if turned[j + 1] else point))
    return ps, Rs


def parent_rotation(arm: Lanes, Rs: list, i: int):
    """The rotation of joint i's parent frame, R_{i−1} of a chain (its axis's frame)."""
    return Rs[arm.parents[i] + 1]


def effector_rotations(model, Rs: list) -> list:
    """Each effector's frame rotation R_j·tip_k, from the kernel's rotations."""
    arm = tree(model)
    out = []
    for k, j in enumerate(arm.effector_joints):
        R = Rs[j + 1]
        out.append(_so3.mm(R, jnp.broadcast_to(arm.tips[k], R.shape)))
    return out


def frames(arm: "Arm", q) -> Frames:
    """All joint frames for q (flat or padded)."""
    return _compiled_joint_frames(arm, pose_input(arm, q))


@compiled
def _compiled_joint_frames(arm, qp: Float[Array, "n 3"]) -> Frames:
    """`frames`' kernel, compiled once per model structure (as `_compiled_effectors`)."""
    ps, Rs = chain(arm, qp)
    return Frames(positions=jnp.stack(ps), rotations=jnp.stack(Rs))


def forward(arm: "Arm", q) -> Float[Array, "n+k 3"]:
    """Joint positions, shape (n+1, 3) for an arm: row 0 the base joint, the last row
    the end effector (a skeleton: its n pivots, then its k effectors)."""
    return frames(arm, q).positions


def _one_effector(model, name: str) -> None:
    """A ``ValueError`` for a model with several effectors (read from its static facts,
    without building the kernel's view)."""
    count = 1 if model.is_chain else len(model.effector_joints)
    if count != 1:
        raise ValueError(
            f"{name} is for a model with one effector; this one has {count}: use "
            "effector_positions / effector_poses"
        )


def end_effector(arm: "Arm", q) -> Float[Array, "3"]:
    """The end-effector position E(q), shape (3,)."""
    _one_effector(arm, "end_effector")
    return _compiled_effectors(arm, pose_input(arm, q), pose=False)[0]


def _homogeneous(R: Float[Array, "3 3"], p: Float[Array, "3"]) -> Float[Array, "4 4"]:
    top = jnp.concatenate([R, p[:, None]], axis=1)
    return jnp.concatenate([top, jnp.asarray([[0, 0, 0, 1]], top.dtype)], axis=0)


def end_pose(arm: "Arm", q) -> Float[Array, "4 4"]:
    """The tip's pose as a homogeneous transform [[R, E], [0, 1]], shape (4, 4): its
    orientation Rₙ·``arm.tip`` and its position E(q) (the target form of a pose goal)."""
    _one_effector(arm, "end_pose")
    return effector_poses(arm, q)[0]


def effector_frames(model, qp: Float[Array, "n 3"], pose: bool) -> Float[Array, "k ..."]:
    """The kernel's effector positions (k, 3), or with ``pose`` frames (k, 4, 4), of one
    padded pose (no input checks: the compiled callers' form)."""
    ps, Rs = chain(model, qp)
    ends = ps[qp.shape[0] :]
    if not pose:
        return jnp.stack(ends)
    rots = effector_rotations(model, Rs)
    return jnp.stack([_homogeneous(R, p) for R, p in zip(rots, ends, strict=True)])


#: The public functions' kernel, compiled once per model structure: run op by op, a
#: humanoid's FK is thousands of dispatched ops.
_compiled_effectors = compiled(effector_frames)


def effector_positions(model, q) -> Float[Array, "k 3"]:
    """Every effector's position, shape (k, 3), in ``model.effector_names`` order (an
    arm: its one end effector)."""
    return _compiled_effectors(model, pose_input(model, q), pose=False)


def effector_poses(model, q) -> Float[Array, "k 4 4"]:
    """Every effector's frame as a homogeneous transform [[R, E], [0, 1]], shape
    (k, 4, 4): the target form of its pose goal."""
    return _compiled_effectors(model, pose_input(model, q), pose=True)
