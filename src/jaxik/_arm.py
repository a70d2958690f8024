"""The arm: a serial chain of hinge, prismatic and ball joints, with types as data.

Every joint owns three parameter *slots*; a joint vector in padded form is an
``(n, 3)`` array. A hinge uses slot 0 (angle θ), a prismatic joint slot 0 (extension
d), a ball joint all three (rotation vector ω). Unused slots have the box [0, 0], so
projection pins them at zero and forward kinematics never reads them.

Why types are arrays and not Python structure: one jit-compiled, vmapped call must cover
a batch that mixes all 27 codes of the 3-joint arm (and random lengths and limits). With
``joint_types`` an integer array, arms of the same length n are pytrees of the same
structure, so they stack and vmap; the type only selects between formulas with
``jnp.where``. The user-facing flat vector ``q`` (length ``n_dof``: hinge 1, prismatic
1, ball 3, in joint order) needs a static layout; it is given by the static ``code``
field. A stacked batch of arms (see `stack_arms`) has ``code=None`` and takes padded q.
"""

import abc
import dataclasses
import functools
import math
import weakref
from collections.abc import Sequence
from typing import TYPE_CHECKING, ClassVar, TypeVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from ._dispatch import compiled, weak_key
from ._joints import BALL, CODE, DOF as _DOF, HINGE, LETTERS as _LETTERS, PRISMATIC, may_have_balls
from ._limits import project, rest_axis

#: Default limits of `Arm.from_code` (the report's joint constraints).
DEFAULT_HINGE_LIMITS = (-5 * math.pi / 6, 5 * math.pi / 6)  # ±150°
DEFAULT_PRISMATIC_LIMITS = (-0.5, 0.5)  # link length 1 ± 0.5


class _Default(float):
    """A default value that `Arm.from_code` can tell from the same number passed."""


DEFAULT_BALL_LIMIT: float = _Default(2 * math.pi / 3)  # |ω| ≤ 120°


def default_float():
    """float64 when `jax_enable_x64` is on, else float32: the library follows the user."""
    return jnp.float64 if jax.config.read("jax_enable_x64") else jnp.float32


#: A ball joint's limit fields (per joint).
_BALL_FIELDS = ("ball_limit", "swing_limit", "twist_lower", "twist_upper")
#: The optional posture term's fields (`AbstractModel.with_posture`; None: none).
_POSTURE = ("posture", "posture_pull")


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


def _check_code(code: str) -> list[int]:
    if not isinstance(code, str) or len(code) == 0:
        raise ValueError(f"arm code must be a non-empty string over H/P/B, got {code!r}")
    bad = sorted({c for c in code.upper() if c not in _LETTERS})
    if bad:
        raise ValueError(
            f"unknown joint letter(s) {bad} in arm code {code!r}: use H (hinge), "
            "P (prismatic) or B (ball)"
        )
    return [_LETTERS[c] for c in code.upper()]


def _per_joint(value, n: int, name: str, width: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    shape = (n,) if width is None else (n, width)
    if arr.shape == shape[1:] or arr.shape == ():
        arr = np.broadcast_to(arr, shape).copy()
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape[1:] or '()'} or {shape}, got {arr.shape}")
    return arr


@functools.cache
def _layout(code: str) -> tuple[np.ndarray, np.ndarray]:
    """A code's flat layout: the padded slot (into q_padded.reshape(-1)) of each flat
    entry, and the flat entry each padded slot reads (n_dof: the zero appended after
    the last). Kept per code: every public call lays its q out."""
    flat: list[int] = []
    for i, c in enumerate(code):
        flat.extend(3 * i + k for k in range(_DOF[_LETTERS[c]]))
    index = np.asarray(flat, dtype=np.int32)
    source = np.full(3 * len(code), len(flat), np.int32)
    source[index] = np.arange(len(flat))
    index.flags.writeable = source.flags.writeable = False
    return index, source


class AbstractModel(eqx.Module):
    """What an `Arm` and a `Skeleton` share: joints with types as data, limits in padded
    form, a static ``code`` (the flat layout of q), and the layout and start pose made
    from them."""

    # What each model has (its fields, or for a skeleton's bones a property), declared
    # for the type checker only: the fields' order is each model's own.
    if TYPE_CHECKING:

        @property
        def joint_types(self) -> Int[Array, " n"]: ...
        @property
        def axes(self) -> Float[Array, "n 3"]: ...
        @property
        def links(self) -> Float[Array, "n 3"]: ...
        @property
        def lower(self) -> Float[Array, "n 3"]: ...
        @property
        def upper(self) -> Float[Array, "n 3"]: ...
        @property
        def ball_limit(self) -> Float[Array, " n"]: ...
        @property
        def swing_limit(self) -> Float[Array, " n"]: ...
        @property
        def twist_lower(self) -> Float[Array, " n"]: ...
        @property
        def twist_upper(self) -> Float[Array, " n"]: ...
        @property
        def code(self) -> str | None: ...
        @property
        def swing_twist_joints(self) -> tuple[int, ...] | None: ...
        @property
        def posture(self) -> Float[Array, "n 3"] | None: ...
        @property
        def posture_pull(self) -> Float[Array, " n"] | None: ...

    @abc.abstractmethod
    def replace(self, **fields) -> "AbstractModel":
        """A copy with array ``fields`` replaced, checked like a new model."""

    @abc.abstractmethod
    def tree(self) -> dict:
        """The fields of the kernel's tree view (`_kinematics.Lanes`), batch first."""

    def joint_fields(self) -> dict:
        """The part of `tree` every model has as it is: joint types, axes, limits and
        the static facts."""
        names = ("joint_types", "axes", "links", "lower", "upper") + _BALL_FIELDS + _POSTURE
        out = {name: getattr(self, name) for name in names}
        return out | dict(swing_twist_joints=self.swing_twist_joints, code=self.code)

    @property
    def has_swing_twist(self) -> bool:
        """Whether any joint may have swing–twist limits (static: `swing_twist_joints`)."""
        return bool(self.swing_twist_joints)

    def find_swing_twist_joints(self) -> tuple[int, ...]:
        """``swing_twist_joints`` from the arrays: the ball joints with a swing or twist
        limit (in a stacked batch, in any member; every joint for traced arrays, which
        cannot be read)."""
        limits = (self.joint_types, self.swing_limit, self.twist_lower)
        if not all(_is_concrete(x) for x in limits):
            return tuple(range(self.n_joints))
        ball = np.asarray(self.joint_types) == BALL
        limited = np.isfinite(np.asarray(self.swing_limit)) | np.isfinite(
            np.asarray(self.twist_lower)
        )
        st = (ball & limited).reshape(-1, self.n_joints).any(axis=0)
        return tuple(int(i) for i in np.flatnonzero(st))

    @abc.abstractmethod
    def field_shapes(self) -> list[tuple[str, tuple[int, ...]]]:
        """Each array field's shape for one model (`validate`)."""

    @abc.abstractmethod
    def check_geometry(self) -> None:
        """`validate`'s check of the model's own geometry (offsets, frames, topology)."""

    @property
    def n_joints(self) -> int:
        return self.joint_types.shape[-1]

    @property
    def has_balls(self) -> bool:
        """Whether a joint may be a ball (static): False for an arm whose code has none
        (a URDF chain's hinges and slides), so that a step traces no ball-only work
        for it (`Lanes.has_balls`); True for a stacked batch (``code=None``)."""
        return may_have_balls(self.code)

    @property
    def n_dof(self) -> int:
        """Length of the flat joint vector (hinge 1, prismatic 1, ball 3)."""
        if self.code is None:
            raise ValueError("a stacked arm batch has no flat layout; use padded q (n, 3)")
        return sum(_DOF[_LETTERS[c]] for c in self.code)

    @property
    def dtype(self):
        return self.axes.dtype

    def _flat_index(self) -> np.ndarray:
        """Padded slot index (into q_padded.reshape(-1)) of each flat entry."""
        assert self.code is not None
        return _layout(self.code)[0]

    def to_padded(self, q: Float[Array, "..."]) -> Float[Array, "n 3"]:
        """A joint vector in padded (n, 3) form; flat (n_dof,) vectors are scattered."""
        return jnp.asarray(self._padded(jnp.asarray(q)))

    def _check_layout(self, shape: tuple[int, ...]) -> None:
        """A ``ValueError`` unless ``shape`` is a joint vector's: padded (n, 3), or flat
        (n_dof,) for a model with a code."""
        n = self.n_joints
        if shape == (n, 3):
            return
        if self.code is None:
            raise ValueError(
                f"this stacked arm takes padded joint vectors of shape ({n}, 3), got {shape}"
            )
        if shape != (self.n_dof,):
            raise ValueError(
                f"{type(self).__name__.lower()} {self.code!r} takes q of shape ({self.n_dof},) "
                f"(or padded ({n}, 3)), "
                f"got {shape}"
            )

    def _padded(self, q):
        """`to_padded` in q's own kind: a NumPy array stays on the host (no dispatch),
        a JAX one is gathered in JAX."""
        n = self.n_joints
        if q.shape == (n, 3):
            return q
        # (through the class: an equinox Module's bound method is a Module built per
        # access, and this is every public call's input)
        type(self)._check_layout(self, q.shape)
        xp = np if isinstance(q, np.ndarray) else jnp
        if not xp.issubdtype(q.dtype, xp.floating):
            q = q.astype(self.dtype)
        assert self.code is not None
        source = _layout(self.code)[1]
        return xp.concatenate([q, xp.zeros(1, q.dtype)])[source].reshape(n, 3)

    def to_flat(self, q_padded: Float[Array, "n 3"]) -> Float[Array, " n_dof"]:
        assert self.code is not None
        return q_padded.reshape(-1)[_layout(self.code)[0]]

    def default_pose(self) -> Float[Array, "n 3"]:
        """The solvers' default start pose (padded): every joint at the middle of its
        range — a hinge or slide at the middle of its box (0 where unbounded), a ball
        at ω = 0 (the middle of its |ω| ball and swing cone) twisted about its link to
        the middle of its twist range. TRAC-IK's seed, and the mean of `random_pose`.
        Compiled once per model structure (`_dispatch.compiled`).
        """
        return _default_pose(self)

    def _joint_mask(self, joints, what: str) -> np.ndarray:
        """A boolean mask (n,) of ``joints``: joint names (a skeleton's
        ``joint_names``), indices, or a mask itself."""
        n = self.n_joints
        names = getattr(self, "joint_names", None)
        mask = np.zeros(n, bool)
        given = np.asarray(joints)
        if given.dtype == bool:
            if given.shape != (n,):
                raise ValueError(f"a {what} mask has one entry per joint ({n}), got {given.shape}")
            return given
        for j in np.atleast_1d(given).tolist():
            if isinstance(j, str):
                if names is None or j not in names:
                    raise ValueError(f"no joint {j!r} to {what} (joints: {names})")
                mask[names.index(j)] = True
            elif isinstance(j, int) and -n <= j < n:
                mask[j] = True
            else:
                raise ValueError(f"joints to {what} are names or indices in [0, {n}), got {j!r}")
        return mask

    def with_posture(self, q=None, pull=0.5):
        """A copy with a posture term: a reference pose q (default: the default pose;
        projected onto the limits) that the Jacobian solvers pull the joints toward in
        the null space of the goals, goals first, so ``tol`` and ``error`` mean what
        they did (docs/skeleton.md). ``pull``: per joint in [0, 1], the share of its gap
        closed per pull — a scalar for all, one per joint, or a mapping from joint names
        or indices (the rest 0). A pose where the pull has settled meets the goals with
        W(q − q_ref) normal to their null space (W the pulls): the reference's nearest
        pose among those that meet them. The pulls are data: changing them recompiles
        nothing; adding a posture does."""
        n = self.n_joints
        if self.joint_types.ndim != 1:
            raise ValueError("with_posture takes one model: give each its posture, then stack them")
        if isinstance(pull, dict):
            w = np.zeros(n)
            for j, value in pull.items():
                w[self._joint_mask([j], "pull")] = value
        elif np.shape(pull) in ((), (n,)):
            w = np.broadcast_to(np.asarray(pull, float), (n,))
        else:
            raise ValueError(
                f"a posture's pull is a scalar, one per joint ({n}) or a mapping, "
                f"got shape {np.shape(pull)}"
            )
        if not (np.isfinite(w).all() and (w >= 0).all() and (w <= 1).all()):
            raise ValueError(f"a posture's pull must be in [0, 1], got {w.tolist()}")
        pose = self.default_pose() if q is None else self.to_padded(q)
        pose = project(self, jnp.asarray(pose, self.dtype))
        return self.replace(posture=pose, posture_pull=jnp.asarray(w, self.dtype))

    def lock(self, joints, q=None):
        """A copy with ``joints`` held still at their values in q (default: the
        default pose): their box limits pinned, lower = upper = q, so every solver,
        the projection, the random restarts and the implicit derivative keep them
        there — a ball all three entries. ``joints``: joint names (a skeleton's
        ``joint_names``), indices, or a boolean mask (n,). q is projected onto the
        limits first. Limits are data: locking recompiles nothing."""
        mask = self._joint_mask(joints, "lock")
        pose = self.default_pose() if q is None else self.to_padded(q)
        pose = project(self, jnp.asarray(pose, self.dtype))
        pin = jnp.asarray(mask)[:, None]
        return self.replace(
            lower=jnp.where(pin, pose, self.lower), upper=jnp.where(pin, pose, self.upper)
        )


class Arm(AbstractModel):
    """A serial chain of n joints; joint i is followed by a link offset.

    Kinematics (R₀ = I, p₀ = ``base``): hinge Rᵢ = Rᵢ₋₁·exp(θ[aᵢ]×); prismatic Rᵢ = Rᵢ₋₁;
    ball Rᵢ = Rᵢ₋₁·exp([ωᵢ]×); then pᵢ = pᵢ₋₁ + Rᵢ·(linkᵢ + dᵢ·aᵢ) with dᵢ the prismatic
    extension (0 for other joints). The end effector is E = pₙ, and the tip's frame
    (its orientation, for pose goals) Rₙ·``tip``. ``base`` (default 0) places joint 1;
    ``tip`` (default I) is a fixed rotation of the tip after the last joint. A chain
    with fixed rotations between its joints (a URDF's joint origins) needs no more: a
    fixed rotation O moves through a joint, O·exp(θ[a]×) = exp(θ[Oa]×)·O, so
    `from_urdf` carries every origin rotation on to the tip, rotating the axes and
    offsets after it (exact, and the kernel pays nothing for it).

    Limits live in padded form: a box ``[lower, upper]`` per slot (hinge θ, prismatic d;
    ±inf means off; unused slots [0, 0]) and, for a ball joint, one of two kinds (inf
    means off): ``ball_limit``, its largest |ω|, or swing–twist limits about the
    following link's direction — ``swing_limit``, the cone's half-angle σmax ∈ (0, π],
    and the twist range [``twist_lower``, ``twist_upper``] ⊂ [−π, π] (see `_limits`).
    """

    joint_types: Int[Array, " n"]
    axes: Float[Array, "n 3"]
    links: Float[Array, "n 3"]
    lower: Float[Array, "n 3"]
    upper: Float[Array, "n 3"]
    ball_limit: Float[Array, " n"]
    swing_limit: Float[Array, " n"]
    twist_lower: Float[Array, " n"]
    twist_upper: Float[Array, " n"]
    code: str | None = eqx.field(static=True, default=None)
    #: The joints that may have swing–twist limits: a static fact of an arm or a stacked
    #: batch, like its code, so that the steps decompose those joints' rotations only
    #: and an arm without them traces no swing–twist code (it would cost a batch
    #: without them a third of its speed). Derived at construction from concrete data
    #: (`stack_arms` gives a batch the members' union); every joint when built from
    #: traced arrays.
    swing_twist_joints: tuple[int, ...] | None = eqx.field(static=True, default=None)
    base: Float[Array, "3"] = None  # type: ignore[assignment]  # (filled in: 0)
    tip: Float[Array, "3 3"] = None  # type: ignore[assignment]  # (filled in: I)
    #: The posture term (`with_posture`): a reference pose and each joint's pull.
    posture: Float[Array, "n 3"] | None = None
    posture_pull: Float[Array, " n"] | None = None

    def __post_init__(self):
        batch = self.links.shape[:-2]
        if self.base is None:
            self.base = jnp.zeros(batch + (3,), self.links.dtype)
        if self.tip is None:
            self.tip = jnp.broadcast_to(jnp.eye(3, dtype=self.links.dtype), batch + (3, 3))
        if self.swing_twist_joints is None:
            self.swing_twist_joints = self.find_swing_twist_joints()

    def __check_init__(self):
        if all(_is_concrete(x) for x in arm_fields(self)):
            validate(self)

    def replace(self, **fields) -> "Arm":
        """A copy with ``fields`` replaced, checked like a new arm, its static facts
        (``swing_twist_joints``; ``code`` where ``joint_types`` change) derived again.

        Use this, not ``eqx.tree_at``, to edit an arm: a ``tree_at`` edit changes an
        array but not the static fields derived from it, which every entry point then
        refuses (`checked`)."""
        unknown = sorted(set(fields) - set(ARRAY_FIELDS) - {"code"} - set(_POSTURE))
        if unknown:
            raise TypeError(f"Arm.replace() got unknown field(s) {unknown}")
        if "joint_types" in fields and "code" not in fields and self.code is not None:
            types = np.asarray(fields["joint_types"])
            fields["code"] = "".join(CODE[t] if t in _DOF else "?" for t in types.tolist())
        return dataclasses.replace(self, swing_twist_joints=None, **fields)

    # -- construction -----------------------------------------------------------
    @classmethod
    def from_code(
        cls,
        code: str,
        *,
        lengths: float | Sequence[float] = 1.0,
        hinge_limits: tuple[float, float] | None = DEFAULT_HINGE_LIMITS,
        prismatic_limits: tuple[float, float] | None = DEFAULT_PRISMATIC_LIMITS,
        ball_limit: float | None = DEFAULT_BALL_LIMIT,
        swing_limit: float | None = None,
        twist_limits: tuple[float, float] | None = None,
        axes: Sequence[Sequence[float]] | None = None,
        limits: bool = True,
        dtype=None,
    ) -> "Arm":
        """The report's standard arm from a code over {H, P, B}, e.g. ``"BHH"``.

        Links of length ``lengths`` along local +y; hinges rotate about local +z;
        prismatic joints slide along local +y (lengthening the following link); ball
        joints rotate about all three axes. Any code length works (an n-joint arm).
        ``hinge_limits``/``prismatic_limits`` are (lo, hi) boxes and ``ball_limit`` the
        largest |ω|; ``None`` switches that limit off, ``limits=False`` all of them.
        ``swing_limit`` (a cone half-angle about the following link) and
        ``twist_limits`` (lo, hi) give every ball joint swing–twist limits instead of
        the |ω| one (which is then off; passing both kinds is an error).
        ``axes`` overrides each joint's local axis (hinge rotation / prismatic slide).
        """
        types = _check_code(code)
        n = len(types)
        dtype = default_float() if dtype is None else dtype
        if jnp.dtype(dtype) not in (jnp.dtype(jnp.float32), jnp.dtype(jnp.float64)):
            raise ValueError(f"dtype must be float32 or float64, got {jnp.dtype(dtype)}")
        lengths_arr = _per_joint(lengths, n, "lengths")
        if not np.isfinite(lengths_arr).all() or (lengths_arr <= 0).any():
            raise ValueError(f"link lengths must be finite and > 0, got {lengths_arr.tolist()}")
        for name, box in (("hinge_limits", hinge_limits), ("prismatic_limits", prismatic_limits)):
            if box is not None and np.shape(box) != (2,):
                raise ValueError(f"{name} must be a pair (lower, upper) or None, got {box!r}")
        if twist_limits is not None and np.shape(twist_limits) != (2,):
            raise ValueError(
                f"twist_limits must be a pair (lower, upper) or None, got {twist_limits!r}"
            )
        swing_twist = swing_limit is not None or twist_limits is not None
        if swing_twist and ball_limit is not None and ball_limit is not DEFAULT_BALL_LIMIT:
            raise ValueError(
                "a ball joint has either ball_limit (|ω| ≤ θmax) or swing_limit/twist_limits, "
                "not both"
            )
        if swing_twist:
            ball_limit = None
        links = np.zeros((n, 3))
        links[:, 1] = lengths_arr
        default_axes = np.array([[0, 0, 1] if t == HINGE else [0, 1, 0] for t in types], float)
        ax = default_axes if axes is None else _per_joint(axes, n, "axes", 3)
        if not np.isfinite(ax).all():
            raise ValueError(f"joint axes must be finite, got {ax.tolist()}")
        norms = np.linalg.norm(ax, axis=1)
        if (norms < 1e-12).any():
            raise ValueError(f"joint axes must be non-zero, got {ax.tolist()}")
        ax = ax / norms[:, None]
        lower = np.zeros((n, 3))
        upper = np.zeros((n, 3))
        blim = np.full(n, np.inf)
        swing = np.full(n, np.inf)
        twist_lo, twist_hi = np.full(n, -np.inf), np.full(n, np.inf)
        for i, t in enumerate(types):
            if t == BALL:
                lower[i], upper[i] = -np.inf, np.inf
                if limits and ball_limit is not None:
                    blim[i] = ball_limit
                if limits and swing_limit is not None:
                    swing[i] = swing_limit
                if limits and twist_limits is not None:
                    twist_lo[i], twist_hi[i] = twist_limits
                continue
            box = hinge_limits if t == HINGE else prismatic_limits
            if limits and box is not None:
                lo, hi = box
            else:
                lo, hi = -np.inf, np.inf
            lower[i, 0], upper[i, 0] = lo, hi
        return cls(
            joint_types=jnp.asarray(types, dtype=jnp.int32),
            axes=jnp.asarray(ax, dtype=dtype),
            links=jnp.asarray(links, dtype=dtype),
            lower=jnp.asarray(lower, dtype=dtype),
            upper=jnp.asarray(upper, dtype=dtype),
            ball_limit=jnp.asarray(blim, dtype=dtype),
            swing_limit=jnp.asarray(swing, dtype=dtype),
            twist_lower=jnp.asarray(twist_lo, dtype=dtype),
            twist_upper=jnp.asarray(twist_hi, dtype=dtype),
            code=code.upper(),
        )

    @classmethod
    def from_urdf(cls, source, *, tip: str, base: str | None = None, dtype=None) -> "Arm":
        """The serial chain from link ``base`` (default: the URDF's root link) to link
        ``tip`` of a URDF (a file path or the XML text).

        Revolute joints become hinges with their limits, continuous joints unlimited
        hinges, prismatic joints slides; fixed joints and every joint origin (xyz, rpy)
        fold into the offsets, ``base`` and ``tip`` (see `_urdf`), so `end_pose` is
        the URDF's pose of ``tip``. q follows the moving joints from base to tip
        (`urdf_joints` names them). A mimic, floating or planar joint on the path, a
        link that is the child of two joints, or a missing link is a ``ValueError``.
        """
        from ._urdf import parse

        chain = parse(source, tip=tip, base=base)
        n = len(chain.code)
        lower, upper = np.zeros((n, 3)), np.zeros((n, 3))
        lower[:, 0], upper[:, 0] = chain.lower, chain.upper
        dtype = default_float() if dtype is None else dtype
        if jnp.dtype(dtype) not in (jnp.dtype(jnp.float32), jnp.dtype(jnp.float64)):
            raise ValueError(f"dtype must be float32 or float64, got {jnp.dtype(dtype)}")
        f = lambda x: jnp.asarray(x, dtype=dtype)  # noqa: E731
        return cls(
            joint_types=jnp.asarray(_check_code(chain.code), dtype=jnp.int32),
            axes=f(chain.axes),
            links=f(chain.links),
            lower=f(lower),
            upper=f(upper),
            ball_limit=f(np.full(n, np.inf)),
            swing_limit=f(np.full(n, np.inf)),
            twist_lower=f(np.full(n, -np.inf)),
            twist_upper=f(np.full(n, np.inf)),
            code=chain.code,
            base=f(chain.base),
            tip=f(chain.tip),
        )

    # -- the kernel's view ----------------------------------------------------------
    def tree(self) -> dict:
        """The fields of the kernel's tree view (`_kinematics.Lanes`), batch first: the
        chain as a tree of one branch — joint i's pivot at the base (i = 0) or at link
        i − 1 of its parent, one effector at link n of the last joint, its frame
        rotated by ``tip``."""
        n = self.n_joints
        return self.joint_fields() | dict(
            offsets=jnp.concatenate([self.base[..., None, :], self.links[..., :-1, :]], axis=-2),
            points=self.links[..., -1:, :],
            tips=self.tip[..., None, :, :],
            parents=tuple(range(-1, n - 1)),
            effector_joints=(n - 1,),
        )

    #: An arm is one branch with one effector at its end (`Lanes.is_chain`).
    is_chain: ClassVar[bool] = True

    def field_shapes(self) -> list[tuple[str, tuple[int, ...]]]:
        """Each array field's shape for one arm (`validate`)."""
        n = self.joint_types.shape[-1]
        per_joint: list[tuple[str, tuple[int, ...]]]
        per_joint = [(f, (n, 3)) for f in ("axes", "links", "lower", "upper")]
        per_joint += [
            (f, (n,)) for f in ("ball_limit", "swing_limit", "twist_lower", "twist_upper")
        ]
        return per_joint + [("base", (3,)), ("tip", (3, 3))]

    def check_geometry(self) -> None:
        """`validate`'s check of the offsets and the tip frame."""
        links = np.asarray(self.links, np.float64)
        if not np.isfinite(links).all():
            raise ValueError(f"link offsets must be finite, got {links.tolist()}")
        if not np.isfinite(np.asarray(self.base)).all():
            raise ValueError(f"the base position must be finite, got {np.asarray(self.base)}")
        check_rotations("the tip rotation", np.asarray(self.tip, np.float64))

    def reach(self) -> float:
        """The largest distance from the base the end effector can have: the link
        lengths plus every prismatic joint's largest extension (a concrete, single arm)."""
        types = np.asarray(self.joint_types)
        upper = np.asarray(self.upper[:, 0])
        ext = np.where((types == PRISMATIC) & np.isfinite(upper), np.maximum(upper, 0.0), 0.0)
        return float(np.sum(np.linalg.norm(np.asarray(self.links), axis=1) + ext))


def check_rotations(what: str, R: np.ndarray) -> None:
    """Rotation matrices (…, 3, 3), to 1e-5, or a ``ValueError`` naming ``what``."""
    eye = np.broadcast_to(np.eye(3), R.shape)
    if not np.isfinite(R).all() or not np.allclose(R @ np.swapaxes(R, -1, -2), eye, atol=1e-5):
        raise ValueError(f"{what} must be a rotation matrix, got {R.tolist()}")
    if (np.linalg.det(R) < 0).any():
        raise ValueError(f"{what} must have determinant +1, got {R.tolist()}")


def _joint_of(mask) -> str:
    """Where a check failed: "joint i" (an arm) or "arm b, joint i" (a stacked batch)."""
    where = tuple(int(x) for x in np.argwhere(mask)[0])
    return f"joint {where[-1]}" if len(where) == 1 else f"arm {where[0]}, joint {where[-1]}"


def validate(arm: "AbstractModel") -> None:
    """Every check of a concrete model (an arm, a stacked batch, a skeleton), in NumPy:
    shapes, joint types, finite geometry, limits (boxes, |ω|, swing–twist), and that the
    static facts agree with the arrays (``code`` with ``joint_types``;
    ``swing_twist_joints`` where a joint has swing–twist limits). A ``ValueError`` names
    the joint."""
    kind = type(arm).__name__
    t = np.asarray(arm.joint_types)
    if t.ndim < 1:
        raise ValueError(f"{kind}.joint_types must have shape (n,), got {t.shape}")
    lead, n = t.shape[:-1], t.shape[-1]
    for name, shape in arm.field_shapes():
        got = tuple(np.shape(getattr(arm, name)))
        if got != lead + shape:
            raise ValueError(f"{kind}.{name} must have shape {lead + shape}, got {got}")
    if not np.isin(t, [HINGE, PRISMATIC, BALL]).all():
        raise ValueError(f"joint_types must be 0 (H), 1 (P) or 2 (B), got {t.tolist()}")
    arm.check_geometry()
    links, axes = np.asarray(arm.links, np.float64), np.asarray(arm.axes, np.float64)
    if not np.isfinite(axes).all():
        raise ValueError(f"joint axes must be finite, got {axes.tolist()}")
    with np.errstate(over="ignore"):
        norms = np.linalg.norm(axes, axis=-1)
    if not np.allclose(norms[t != BALL], 1.0, atol=1e-5):
        bad = (t != BALL) & ~np.isclose(norms, 1.0, atol=1e-5)
        raise ValueError(
            f"hinge and prismatic axes must be unit vectors: {_joint_of(bad)} has "
            f"{axes[tuple(np.argwhere(bad)[0])].tolist()}"
        )
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise ValueError("joint limits must not be NaN (use ±inf to switch one off)")
    if (lo > hi).any():
        at = tuple(np.argwhere(lo > hi)[0])
        i = at[:-1]
        raise ValueError(
            f"{_joint_of((lo > hi).any(-1))} ({CODE[t[i]]}): lower limit {lo[at]} > "
            f"upper limit {hi[at]}"
        )
    if (np.isfinite(lo) != np.isfinite(hi)).any():
        raise ValueError(
            "a joint limit must be finite on both sides or switched off on both: "
            f"{_joint_of((np.isfinite(lo) != np.isfinite(hi)).any(-1))}"
        )
    bl = np.asarray(arm.ball_limit)
    if np.isnan(bl).any() or (bl <= 0).any():
        raise ValueError(f"ball limits must be > 0 (inf switches off), got {bl.tolist()}")
    if (np.isfinite(bl) & (bl > math.pi + 1e-6) & (t == BALL)).any():
        raise ValueError(f"a ball limit |ω| ≤ θmax needs θmax ≤ π, got {bl[t == BALL].tolist()}")
    _validate_swing_twist(arm, t, bl, links)
    _validate_posture(arm, lead, n)
    if arm.code is not None:
        letters = [_LETTERS.get(c, -1) for c in arm.code]
        # a coded batch (skeletons of one topology) has the code in every row
        if len(arm.code) != n or not (t.reshape(-1, n) == np.asarray(letters)).all():
            raise ValueError(
                f"{kind}.code {arm.code!r} does not match joint_types {t.tolist()} (edit "
                f"it with {kind}.replace, which derives the code again)"
            )


def _validate_posture(arm: "AbstractModel", lead: tuple, n: int) -> None:
    """The posture term's fields: both or neither, shaped per joint, finite, the
    pulls in [0, 1]."""
    pose, w = arm.posture, arm.posture_pull
    if pose is None and w is None:
        return
    if pose is None or w is None:
        raise ValueError("posture and posture_pull come together (use with_posture)")
    for name, x, shape in (("posture", pose, (n, 3)), ("posture_pull", w, (n,))):
        if tuple(np.shape(x)) != lead + shape:
            raise ValueError(f"{name} must have shape {lead + shape}, got {np.shape(x)}")
        if not np.isfinite(np.asarray(x)).all():
            raise ValueError(f"{name} must be finite")
    pulls = np.asarray(w)
    if ((pulls < 0) | (pulls > 1)).any():
        raise ValueError(f"a posture's pull must be in [0, 1], got {pulls.tolist()}")


def _validate_swing_twist(
    arm: "AbstractModel", t: np.ndarray, bl: np.ndarray, links: np.ndarray
) -> None:
    kind, rows, n = type(arm).__name__, arm.swing_twist_joints, t.shape[-1]
    if not isinstance(rows, tuple) or not all(type(i) is int and 0 <= i < n for i in rows):
        raise ValueError(
            f"{kind}.swing_twist_joints must be a tuple of joint indices in [0, {n}), got {rows!r}"
        )
    sw = np.asarray(arm.swing_limit)
    lo, hi = np.asarray(arm.twist_lower), np.asarray(arm.twist_upper)
    if np.isnan(sw).any() or np.isnan(lo).any() or np.isnan(hi).any():
        raise ValueError("swing and twist limits must not be NaN (use inf to switch off)")
    if (sw <= 0).any() or (np.isfinite(sw) & (sw > math.pi + 1e-6)).any():
        raise ValueError(f"a swing limit is a cone half-angle in (0, π], got {sw.tolist()}")
    if (np.isfinite(lo) != np.isfinite(hi)).any() or (lo >= hi).any():
        raise ValueError(
            "twist limits must be finite on both sides with lower < upper, or off on "
            f"both (got lower={lo.tolist()}, upper={hi.tolist()})"
        )
    finite = np.isfinite(lo)
    if (lo[finite] < -math.pi - 1e-6).any() or (hi[finite] > math.pi + 1e-6).any():
        raise ValueError(f"twist limits must lie in [−π, π], got {lo.tolist()}, {hi.tolist()}")
    st = np.isfinite(sw) | finite
    if not st.any():
        return
    if (st & (t != BALL)).any():
        raise ValueError(f"{_joint_of(st & (t != BALL))}: swing–twist limits are for ball joints")
    if (st & np.isfinite(bl)).any():
        raise ValueError(
            f"{_joint_of(st & np.isfinite(bl))} (B): a ball joint has either an angle limit "
            "|ω| ≤ θmax or swing–twist limits, not both"
        )
    if (st & ~(np.linalg.norm(links, axis=-1) > 0)).any():
        raise ValueError(
            f"{_joint_of(st & ~(np.linalg.norm(links, axis=-1) > 0))} (B): swing–twist "
            "limits are about the following link, which must not be zero"
        )
    listed = np.zeros(n, bool)
    listed[list(rows)] = True
    if (st & ~listed).any():
        raise ValueError(
            f"{kind}.swing_twist_joints is {arm.swing_twist_joints}, but "
            f"{_joint_of(st & ~listed)} has swing–twist limits: an edit through "
            f"eqx.tree_at does not update a model's static fields; use {kind}.replace(...) "
            "(or build it again)"
        )


#: id(arm) → (weak reference,): the arm objects `checked` passed
_CHECKED: dict[int, tuple["weakref.ref[AbstractModel]"]] = {}


def checked(arm, name: str = "arm") -> "AbstractModel":
    """``arm`` after `validate` — an entry point's check of what it was given: a
    ``TypeError`` for a non-Arm, a ``ValueError`` where an edit left the arrays out of
    the arm's limits' rules or its static facts. Concrete arms only (a traced arm was
    checked where it was made); each arm object is checked once."""
    if not isinstance(arm, AbstractModel):
        raise TypeError(f"{name} must be a jaxik.Arm or jaxik.Skeleton, got {type(arm).__name__}")
    hit = _CHECKED.get(id(arm))
    if hit is not None and hit[0]() is arm:
        return arm
    if all(_is_concrete(x) for x in jax.tree_util.tree_leaves(arm)):
        validate(arm)
        if len(_CHECKED) > 4096:
            _CHECKED.clear()
        _CHECKED[id(arm)] = (weak_key(arm, _CHECKED, id(arm)),)
    return arm


#: The arm's array fields, in order (what `_kinematics.Lanes` lays out lanes-last).
ARRAY_FIELDS = (
    "joint_types",
    "axes",
    "links",
    "lower",
    "upper",
    "ball_limit",
    "swing_limit",
    "twist_lower",
    "twist_upper",
    "base",
    "tip",
)


def arm_fields(arm) -> tuple:
    """The arm's arrays in `ARRAY_FIELDS` order."""
    return tuple(getattr(arm, name) for name in ARRAY_FIELDS)


#: `Arm.default_pose` of every arm of a stacked batch, (B, n, 3): one compiled call
#: (eager, the vmap would be traced again on every call).
default_poses = jax.jit(jax.vmap(Arm.default_pose))


def _middle_pose(model: AbstractModel) -> Float[Array, "n 3"]:
    """`AbstractModel.default_pose`'s kernel."""

    def middle(lo, hi):
        finite = jnp.isfinite(lo) & jnp.isfinite(hi)
        return jnp.where(
            finite, 0.5 * (jnp.where(finite, lo, 0.0) + jnp.where(finite, hi, 0.0)), 0.0
        )

    twist = middle(model.twist_lower, model.twist_upper)[..., None] * rest_axis(model)
    ball = (model.joint_types == BALL)[..., None]
    q = jnp.where(ball, twist, middle(model.lower, model.upper))
    return project(model, q)


#: one compiled call: op by op, a skeleton's projection onto its swing–twist limits is
#: hundreds of dispatches (docs/performance.md)
_default_pose = compiled(_middle_pose)


_Model = TypeVar("_Model", bound=AbstractModel)


def stack_arms(arms: Sequence[_Model]) -> _Model:
    """Stack arms of the same joint count into one batched Arm (``code=None``), or
    skeletons of one topology into one batched Skeleton (its ``code`` kept).

    The result is vmappable: one compiled call covers any mix of codes, lengths and
    limits. Its joint vectors are padded, shape (batch, n, 3).
    """
    arms = list(arms)
    if not arms:
        raise ValueError("stack_arms needs at least one arm")
    ns = {a.n_joints for a in arms}
    if len(ns) != 1:
        raise ValueError(f"stack_arms needs arms with one joint count, got {sorted(ns)}")
    dtypes = {a.dtype for a in arms}
    if len(dtypes) != 1:
        raise ValueError(f"stack_arms needs arms of one dtype, got {dtypes}")

    if len({a.posture is None for a in arms}) != 1:
        raise ValueError("stack_arms needs all models with a posture term or none")

    def stack(*xs):
        if all(_is_concrete(x) for x in xs):  # one host copy: jnp.stack of 1000s is slow
            return jnp.asarray(np.stack([np.asarray(x) for x in xs]), dtype=xs[0].dtype)
        return jnp.stack(xs)

    if not all(isinstance(a, Arm) for a in arms):  # skeletons: one topology, its code kept
        if len({jax.tree_util.tree_structure(a) for a in arms}) != 1:
            raise ValueError(
                "stack_arms stacks skeletons of one topology: the same joints, effectors, "
                "names and kinds of limit (their sizes, limits and weights may differ)"
            )
        return jax.tree_util.tree_map(stack, *arms)
    joints = _union(a.swing_twist_joints for a in arms)
    uncoded = [dataclasses.replace(a, code=None, swing_twist_joints=joints) for a in arms]  # type: ignore[call-arg]
    return jax.tree_util.tree_map(stack, *uncoded)


def _union(sets) -> tuple[int, ...]:
    return tuple(sorted(set().union(*(s or () for s in sets))))


def concat_arms(batches: Sequence[Arm]) -> Arm:
    """Stacked batches (or single arms) of one joint count and dtype, one after the
    other: a batch whose members have no swing–twist limits joins one with them (its
    static `Arm.swing_twist_joints` become the union), which a plain ``tree_map`` of
    ``concatenate`` refuses."""
    batches = [stack_arms([b]) if b.joint_types.ndim == 1 else b for b in batches]
    if not batches:
        raise ValueError("concat_arms needs at least one batch")
    if len({b.n_joints for b in batches}) != 1 or len({b.dtype for b in batches}) != 1:
        raise ValueError(
            "concat_arms needs batches of one joint count and dtype, got "
            f"{sorted({(b.n_joints, str(b.dtype)) for b in batches})}"
        )
    if len({b.posture is None for b in batches}) != 1:
        raise ValueError("concat_arms needs all batches with a posture term or none")
    joints = _union(b.swing_twist_joints for b in batches)
    batches = [dataclasses.replace(b, swing_twist_joints=joints) for b in batches]
    return jax.tree_util.tree_map(lambda *xs: jnp.concatenate(xs), *batches)


def repeat_arms(arms: Sequence[Arm], counts: Sequence[int]) -> Arm:
    """Stack ``arms`` and repeat row i ``counts[i]`` times (cheap: one stack, one repeat)."""
    stacked = stack_arms(arms)
    reps = np.asarray(counts)
    return jax.tree_util.tree_map(lambda x: jnp.repeat(x, reps, axis=0), stacked)


def urdf_joints(source, *, tip: str, base: str | None = None) -> list[str]:
    """The names of the moving joints of `Arm.from_urdf`'s chain, base to tip: the
    order of its joint vector q."""
    from ._urdf import parse

    return list(parse(source, tip=tip, base=base).names)


def all_codes(n: int = 3) -> list[str]:
    """All 3ⁿ codes over H/P/B in lexicographic order (27 for the report's arm)."""
    import itertools

    return ["".join(p) for p in itertools.product(CODE, repeat=n)]
