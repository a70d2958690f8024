"""The skeleton: a tree of hinge, slide and ball joints with several effectors.

A chain is the tree with one branch, so a skeleton is solved by the same kernel, the
same Jacobian, the same projection and the same driver as an `Arm` (`_kinematics.tree`
is the one view both are given to them as). What a skeleton adds is data: each joint's
parent (static topology) and its pivot in its parent's frame (``offsets``), and each
effector's joint, point and frame (``points``, ``tips``) and weight.
"""

import dataclasses
from collections.abc import Mapping, Sequence
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._arm import (
    _BALL_FIELDS,
    _POSTURE,
    AbstractModel,
    _is_concrete,
    check_rotations,
    default_float,
    validate,
)
from ._bvh import read as read_bvh
from ._joints import CODE, LETTERS

#: The fields a `Skeleton` holds per joint and per effector (its arrays, in order).
_JOINT_FIELDS = ("axes", "offsets", "lower", "upper")


class Skeleton(AbstractModel):
    """A kinematic tree of n joints and k effectors.

    Joint i turns (hinge: θ about ``axes[i]``; ball: its rotation vector ω) or slides
    (d along ``axes[i]``) its frame relative to its parent's, ``parents[i]`` < i (−1:
    the root, whose pivot ``offsets[i]`` is in the world frame); its pivot sits at
    ``offsets[i]`` in its parent's frame. Effector k is the point ``points[k]`` of joint
    ``effector_joints[k]``'s frame, with the frame rotation ``tips[k]`` (for pose
    goals) and the weight ``weights[k]`` of its residual in the least-squares objective
    Σ c_k‖r_k‖². Limits as for an `Arm` (padded boxes; a ball's |ω| limit or swing
    cone and twist range about its bone, `links`). q is flat in joint order as for an
    arm (``joint_names``): a ball's three entries its rotation vector relative to its
    parent's frame, a hinge θ, a slide d.
    """

    joint_types: Int[Array, " n"]
    axes: Float[Array, "n 3"]
    offsets: Float[Array, "n 3"]
    lower: Float[Array, "n 3"]
    upper: Float[Array, "n 3"]
    ball_limit: Float[Array, " n"]
    swing_limit: Float[Array, " n"]
    twist_lower: Float[Array, " n"]
    twist_upper: Float[Array, " n"]
    points: Float[Array, "k 3"]
    tips: Float[Array, "k 3 3"]
    weights: Float[Array, " k"]
    parents: tuple[int, ...] = eqx.field(static=True)
    effector_joints: tuple[int, ...] = eqx.field(static=True)
    joint_names: tuple[str, ...] = eqx.field(static=True)
    effector_names: tuple[str, ...] = eqx.field(static=True)
    code: str = eqx.field(static=True)
    swing_twist_joints: tuple[int, ...] | None = eqx.field(static=True, default=None)
    #: The posture term (`with_posture`): a reference pose and each joint's pull.
    posture: Float[Array, "n 3"] | None = None
    posture_pull: Float[Array, " n"] | None = None

    def __post_init__(self):
        if self.swing_twist_joints is None:
            self.swing_twist_joints = self.find_swing_twist_joints()

    def __check_init__(self):
        if all(_is_concrete(x) for x in jax.tree_util.tree_leaves(self)):
            validate(self)

    # -- construction -------------------------------------------------------------
    @classmethod
    def build(
        cls,
        joints: Sequence[Mapping],
        effectors: Mapping[str, tuple[str, Sequence[float] | np.ndarray] | str],
        *,
        root: str = "pinned",
        dtype=None,
    ) -> "Skeleton":
        """A skeleton from a list of joints, parents before children, each a mapping with
        ``name``, ``parent`` (a name, or None for the root), ``type`` ("H", "P", "B"),
        ``offset`` (its pivot in its parent's frame) and optionally ``axis`` (default
        +z), ``limits`` ((lo, hi) for a hinge or slide), ``ball_limit``, ``swing_limit``
        and ``twist_limits``; and ``effectors``: a name → a joint name (its pivot) or
        (joint name, point in its frame). ``root="free"`` puts the root joints on a
        floating base (`free_root`): q starts with its x, y, z and rotation vector."""
        dtype = default_float() if dtype is None else dtype
        if root not in ("pinned", "free"):
            raise ValueError(f"root must be 'pinned' or 'free', got {root!r}")
        if root == "free":
            joints = free_root(joints)
        names = [str(j["name"]) for j in joints]
        if len(set(names)) != len(names):
            raise ValueError(f"joint names must be unique, got {names}")
        index = {nm: i for i, nm in enumerate(names)}
        n = len(joints)
        if n == 0:
            raise ValueError("a skeleton needs at least one joint")
        parents, types = [], []
        axes, offsets = np.zeros((n, 3)), np.zeros((n, 3))
        lower, upper = np.zeros((n, 3)), np.zeros((n, 3))
        ball, swing = np.full(n, np.inf), np.full(n, np.inf)
        tlo, thi = np.full(n, -np.inf), np.full(n, np.inf)
        for i, j in enumerate(joints):
            parent = j.get("parent")
            if parent is not None and (parent not in index or index[parent] >= i):
                raise ValueError(
                    f"joint {names[i]!r}: its parent {parent!r} must be a joint listed before it"
                )
            parents.append(-1 if parent is None else index[parent])
            letter = str(j.get("type", "B")).upper()
            if letter not in LETTERS:
                raise ValueError(f"joint {names[i]!r}: type must be H, P or B, got {letter!r}")
            t = LETTERS[letter]
            types.append(t)
            offsets[i] = np.asarray(j.get("offset", (0, 0, 0)), float)
            ax = np.asarray(j.get("axis", (0, 0, 1)), float)
            norm = np.linalg.norm(ax)
            if not norm > 0:
                raise ValueError(f"joint {names[i]!r}: its axis must be non-zero, got {ax}")
            axes[i] = ax / norm
            if letter == "B":
                lower[i], upper[i] = -np.inf, np.inf
                if j.get("ball_limit") is not None:
                    ball[i] = j["ball_limit"]
                if j.get("swing_limit") is not None:
                    swing[i] = j["swing_limit"]
                if j.get("twist_limits") is not None:
                    tlo[i], thi[i] = j["twist_limits"]
            else:
                lim = j.get("limits")
                lower[i, 0], upper[i, 0] = (-np.inf, np.inf) if lim is None else lim
        eff_names, eff_joints, points = [], [], []
        for name, where in effectors.items():
            joint, point = (where, (0.0, 0.0, 0.0)) if isinstance(where, str) else where
            if joint not in index:
                raise ValueError(f"effector {name!r}: no joint {joint!r} (joints: {names})")
            eff_names.append(str(name))
            eff_joints.append(index[joint])
            points.append(np.asarray(point, float))
        if not eff_names:
            raise ValueError("a skeleton needs at least one effector")
        k = len(eff_names)
        f = lambda x: jnp.asarray(x, dtype=dtype)  # noqa: E731
        return cls(
            joint_types=jnp.asarray(types, jnp.int32),
            axes=f(axes),
            offsets=f(offsets),
            lower=f(lower),
            upper=f(upper),
            ball_limit=f(ball),
            swing_limit=f(swing),
            twist_lower=f(tlo),
            twist_upper=f(thi),
            points=f(np.stack(points)),
            tips=f(np.broadcast_to(np.eye(3), (k, 3, 3))),
            weights=f(np.ones(k)),
            parents=tuple(parents),
            effector_joints=tuple(eff_joints),
            joint_names=tuple(names),
            effector_names=tuple(eff_names),
            code="".join(CODE[t] for t in types),
        )

    @classmethod
    def from_urdf(
        cls,
        source,
        *,
        effectors: Mapping[str, tuple[str, Sequence[float]] | str],
        base: str | None = None,
        root: str = "pinned",
        dtype=None,
    ) -> "Skeleton":
        """The tree of a URDF (a file path, XML text or bytes) below link ``base``
        (default: the root link) that moves ``effectors``: a name → a link (its origin)
        or (link, point in its frame). Revolute joints become hinges with their limits,
        continuous joints unlimited hinges, prismatic joints slides, spherical joints
        (pybullet's extension) unlimited balls; fixed joints and origins fold in as for
        `Arm.from_urdf`, so each effector's pose is the URDF's. Joints that move no
        effector are left out (``joint_names`` lists the rest, q in that order);
        ``root="free"`` adds a floating base (`free_root`)."""
        from ._urdf import parse_tree

        tree = parse_tree(source, effectors=dict(effectors), base=base)
        made = cls.build(tree.joints, tree.effectors, root=root, dtype=dtype)
        return made.replace(tips=tree.tips)

    @classmethod
    def from_bvh(
        cls,
        source,
        *,
        effectors: Sequence[str] | None = None,
        root: str = "pinned",
        dtype=None,
    ):
        """A BVH file (a path or its text) as ``(skeleton, clip)``: its hierarchy as a
        skeleton — three rotation channels a ball joint, one a hinge, none fixed (folded
        into its children), an ``End Site`` an effector ``<joint>_end`` and each joint
        named in ``effectors`` one at its pivot — and its motion as a `Clip` in this
        skeleton's q layout (the rules: `_bvh`). ``root="free"``: the ROOT's position
        becomes three slides before it (`free_root`; its rotation channels are its own
        joint's), its track q's first three entries."""
        if root not in ("pinned", "free"):
            raise ValueError(f"root must be 'pinned' or 'free', got {root!r}")
        joints, ends, clip = read_bvh(source, effectors=effectors)
        if root == "free":
            first = dict(joints[0], offset=np.zeros(3))
            joints = free_root([first] + joints[1:], rotation=False)
            q = np.concatenate([clip.root, clip.q], axis=1)
            clip = dataclasses.replace(clip, q=q)
        return cls.build(joints, ends, dtype=dtype), clip

    def to_mjcf(self, name: str = "jaxik") -> str:
        """This skeleton as MuJoCo MJCF text: a body per joint, nested by parent, its
        joint (hinge, slide, ball; box and |ω| limits — a swing–twist limit has no MJCF
        form and is left out), each effector a site (`_mjcf`)."""
        from ._mjcf import to_mjcf

        return to_mjcf(self, name)

    def replace(self, **fields) -> "Skeleton":
        """A copy with array ``fields`` replaced (``weights``, ``offsets``, limits, …),
        checked like a new skeleton, its static facts derived again."""
        allowed = set(_JOINT_FIELDS + _BALL_FIELDS + _POSTURE) | {"points", "tips", "weights"}
        unknown = sorted(set(fields) - allowed)
        if unknown:
            raise TypeError(f"Skeleton.replace() got unknown field(s) {unknown}")
        fields = {
            key: v if v is None or isinstance(v, jax.core.Tracer) else jnp.asarray(v, self.dtype)
            for key, v in fields.items()
        }
        return dataclasses.replace(self, swing_twist_joints=None, **fields)

    # -- what the kernel and the checks read ---------------------------------------------
    #: A skeleton may branch: its topology says (`Lanes.is_chain`).
    is_chain: ClassVar[bool] = False

    @property
    def links(self) -> Float[Array, "n 3"]:
        """Each joint's bone: its first child's offset, else its first effector's point,
        else zero — the direction its swing–twist limits are about."""
        rows = []
        for i in range(len(self.parents)):
            children = [c for c, p in enumerate(self.parents) if p == i]
            ends = [k for k, j in enumerate(self.effector_joints) if j == i]
            if children:
                rows.append(self.offsets[..., children[0], :])
            elif ends:
                rows.append(self.points[..., ends[0], :])
            else:
                rows.append(jnp.zeros_like(self.offsets[..., 0, :]))
        return jnp.stack(rows, axis=-2)

    def tree(self) -> dict:
        """The fields of the kernel's view (`_kinematics.Lanes`)."""
        return self.joint_fields() | dict(
            offsets=self.offsets,
            points=self.points,
            tips=self.tips,
            parents=self.parents,
            effector_joints=self.effector_joints,
        )

    def field_shapes(self) -> list[tuple[str, tuple[int, ...]]]:
        """Each array field's shape (`validate`)."""
        n, k = len(self.parents), len(self.effector_joints)
        return (
            [(f, (n, 3)) for f in _JOINT_FIELDS]
            + [(f, (n,)) for f in _BALL_FIELDS]
            + [("points", (k, 3)), ("tips", (k, 3, 3)), ("weights", (k,))]
        )

    def check_geometry(self) -> None:
        """`validate`'s check of the topology, the offsets and the effectors."""
        n = len(self.parents)
        if np.shape(self.joint_types)[-1:] != (n,):
            raise ValueError(f"Skeleton.joint_types must have shape ({n},) (one per parent)")
        for i, p in enumerate(self.parents):
            if not -1 <= p < i:
                raise ValueError(f"joint {i}: its parent {p} must come before it (or be −1)")
        if len(self.joint_names) != n or len(set(self.joint_names)) != n:
            raise ValueError(f"Skeleton.joint_names must be {n} unique names")
        k = len(self.effector_joints)
        if len(self.effector_names) != k or len(set(self.effector_names)) != k:
            raise ValueError(f"Skeleton.effector_names must be {k} unique names")
        if not all(0 <= j < n for j in self.effector_joints):
            raise ValueError(f"effector joints must be in [0, {n}), got {self.effector_joints}")
        for name in ("offsets", "points"):
            if not np.isfinite(np.asarray(getattr(self, name))).all():
                raise ValueError(f"Skeleton.{name} must be finite")
        check_rotations("an effector's frame rotation (tips)", np.asarray(self.tips, np.float64))
        w = np.asarray(self.weights)
        if not (np.isfinite(w).all() and (w >= 0).all() and (w > 0).any()):
            raise ValueError(f"effector weights must be finite, ≥ 0, not all 0, got {w.tolist()}")


#: The joints `free_root` puts under a skeleton: three slides and a ball.
FREE_ROOT = ("root_x", "root_y", "root_z", "root_rotation")


def free_root(joints: Sequence[Mapping], *, rotation: bool = True) -> list[dict]:
    """``joints`` (`Skeleton.build`'s) on a floating base: slides ``root_x``,
    ``root_y``, ``root_z`` along the world axes then a ball ``root_rotation`` (unlimited)
    at the world origin, the parent of every former root joint; q starts with the base's
    position and rotation vector. ``rotation=False`` leaves the ball out (a root joint
    that is a ball already, as a BVH ROOT's)."""
    names: tuple[str, ...] = FREE_ROOT if rotation else FREE_ROOT[:3]
    clash = sorted({str(j["name"]) for j in joints} & set(names))
    if clash:
        raise ValueError(f"joint name(s) {clash} are the free root's: rename them")
    base: list[dict] = [
        dict(name=names[i], parent=names[i - 1] if i else None, type="P", axis=np.eye(3)[i])
        for i in range(3)
    ]
    if rotation:
        base.append(dict(name=names[3], parent=names[2], type="B"))
    top = names[-1]
    return base + [dict(j, parent=top) if j.get("parent") is None else dict(j) for j in joints]
