"""The interactive session behind `jaxik view`: an arm whose joint types, limits and
lengths the user edits, a target it follows, and a replay between two stored poses.

A `Session` is plain Python and JAX, no GUI: the viewer (`server.py`) draws what a
session holds and forwards the user's edits to it, so all of the behaviour is tested
without a browser.

No recompiles while the user plays: the arm is held with ``code=None`` (joint types are
integer data; limits and lengths float data), the solver's α and λ are JAX scalars, and
the steps per frame and the tolerance are arrays. A type change, a new limit, a new α or
a new step count reuses the compiled frame; only choosing another solver compiles, once
per solver. A frame is the report's "continual solving": up to ``max_steps`` solver steps from
the current pose towards the target (`_motion.frame`), so the Jacobian transpose's gap
between target and effector shows while the target moves.

A session holds either the report's editable arm (joint specs, ``Session("BHH")``) or a
fixed model whose joints come from its file: a URDF chain,
``Session(model=Arm.from_urdf(...))``, or a skeleton, ``Session(model=skeleton)``, with
one target per effector. With ``pose=True`` each target is a full pose (position and
orientation: the packed goal of `_goal`) and only the solvers that take pose goals are
offered. The goal and what is reached are shaped as everywhere: an arm's (3,) (and
(3, 3) rotations), a skeleton's (k, 3) (and (k, 3, 3)), in ``effector_names`` order.
"""

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, Literal

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from .. import _batching, _checks as checks, _goal
from .._arm import (
    DEFAULT_BALL_LIMIT,
    DEFAULT_HINGE_LIMITS,
    DEFAULT_PRISMATIC_LIMITS,
    AbstractModel,
    Arm,
    _check_code,
    default_float,
)
from .._inputs import goal_input
from .._joints import CODE
from .._kinematics import effector_frames, frames, tree
from .._limits import project
from .._motion import Motion, animate, frame
from .._registry import LIVE_SOLVERS, get_solver
from .._solve import DEFAULT_TOL
from .._solver import AbstractSolver, DampedLeastSquares, JacobianTranspose
from .._vocabulary import DEFAULT_SOLVER

JOINT_TYPES = tuple(CODE)
MAX_STEPS_PER_FRAME = 10_000
#: A ball joint's two kinds of limit: |ω| ≤ angle, or a swing cone and a twist range.
BALL_KINDS = ("angle", "swing-twist")


@dataclasses.dataclass(frozen=True)
class JointSpec:
    """One joint as the user sets it. ``lower``/``upper`` bound a hinge's angle in
    degrees or a prismatic joint's extension (link-length units). A ball joint's limit
    is of ``ball_kind`` "angle" (``ball_limit``, its largest rotation in degrees) or
    "swing-twist" (``swing_limit``, the cone's half-angle about the link, and the twist
    range ``twist_lower``…``twist_upper`` about it, in degrees). ``limited=False``
    switches the joint's limit off. ``length`` is the link after the joint."""

    type: str = "H"
    limited: bool = True
    lower: float = round(math.degrees(DEFAULT_HINGE_LIMITS[0]), 9)
    upper: float = round(math.degrees(DEFAULT_HINGE_LIMITS[1]), 9)
    ball_limit: float = round(math.degrees(DEFAULT_BALL_LIMIT), 9)
    length: float = 1.0
    ball_kind: str = "angle"
    swing_limit: float = 60.0
    twist_lower: float = -90.0
    twist_upper: float = 90.0

    @classmethod
    def default(cls, joint_type: str, length: float = 1.0, limited: bool = True) -> "JointSpec":
        """The report's limits for a joint type: hinge ±150°, prismatic ±0.5, ball 120°."""
        if joint_type == "P":
            lo, hi = DEFAULT_PRISMATIC_LIMITS
        else:
            lo, hi = (round(math.degrees(x), 9) for x in DEFAULT_HINGE_LIMITS)
        return cls(joint_type, limited, lo, hi, cls.ball_limit, length)


def arm_from_specs(specs: Sequence[JointSpec], dtype=None) -> Arm:
    """The arm the specs describe, with ``code=None``: its types are data, so arms of one
    joint count share compiled calls. Raises ValueError naming the bad joint value."""
    if not specs:
        raise ValueError("an arm needs at least one joint")
    for i, s in enumerate(specs):
        if s.type not in JOINT_TYPES:
            raise ValueError(f"joint {i + 1}: type must be H, P or B, got {s.type!r}")
        checks.number(f"joint {i + 1} link length", s.length, positive=True)
        if s.type == "B" and s.ball_kind not in BALL_KINDS:
            raise ValueError(f"joint {i + 1}: ball limit kind must be one of {BALL_KINDS}")
        if s.limited and s.type == "B" and s.ball_kind == "swing-twist":
            cone = checks.number(f"joint {i + 1} swing limit", s.swing_limit, positive=True)
            if cone > 180.0:
                raise ValueError(f"joint {i + 1}: a swing limit must be ≤ 180°, got {cone}°")
            lo = checks.number(f"joint {i + 1} twist lower limit", s.twist_lower)
            hi = checks.number(f"joint {i + 1} twist upper limit", s.twist_upper)
            if not -180.0 <= lo < hi <= 180.0:
                raise ValueError(
                    f"joint {i + 1}: twist limits need −180° ≤ lower < upper ≤ 180°, "
                    f"got {lo}° … {hi}°"
                )
        elif s.limited and s.type == "B":
            limit = checks.number(f"joint {i + 1} ball limit", s.ball_limit, positive=True)
            if limit > 180.0:
                raise ValueError(f"joint {i + 1}: a ball limit must be ≤ 180°, got {limit}°")
        elif s.limited:
            lo = checks.number(f"joint {i + 1} lower limit", s.lower)
            hi = checks.number(f"joint {i + 1} upper limit", s.upper)
            if lo > hi:
                raise ValueError(f"joint {i + 1}: lower limit {lo} > upper limit {hi}")
    code = "".join(s.type for s in specs)
    base = Arm.from_code(code, lengths=[s.length for s in specs], limits=False, dtype=dtype)
    lower, upper = np.array(base.lower, np.float64), np.array(base.upper, np.float64)
    ball = np.full(len(specs), np.inf)
    swing = np.full(len(specs), np.inf)
    twist_lo, twist_hi = np.full(len(specs), -np.inf), np.full(len(specs), np.inf)
    for i, s in enumerate(specs):
        if not s.limited:
            continue
        if s.type == "B" and s.ball_kind == "swing-twist":
            swing[i] = min(math.radians(s.swing_limit), math.pi)
            twist_lo[i] = max(math.radians(s.twist_lower), -math.pi)
            twist_hi[i] = min(math.radians(s.twist_upper), math.pi)
        elif s.type == "B":
            ball[i] = min(math.radians(s.ball_limit), math.pi)
        else:
            scale = math.pi / 180.0 if s.type == "H" else 1.0
            lower[i, 0], upper[i, 0] = s.lower * scale, s.upper * scale
    return Arm(
        joint_types=base.joint_types,
        axes=base.axes,
        links=base.links,
        lower=jnp.asarray(lower, base.dtype),
        upper=jnp.asarray(upper, base.dtype),
        ball_limit=jnp.asarray(ball, base.dtype),
        swing_limit=jnp.asarray(swing, base.dtype),
        twist_lower=jnp.asarray(twist_lo, base.dtype),
        twist_upper=jnp.asarray(twist_hi, base.dtype),
        # one compiled frame whatever kind of limit a ball has
        swing_twist_joints=tuple(range(base.n_joints)),
    )


def live_solvers(pose: bool, model: AbstractModel | None = None) -> tuple[str, ...]:
    """The live solvers for a position target, or (``pose``) the ones taking pose goals;
    with ``model``, only those that solve it (CCD and FABRIK have their own rules)."""
    return tuple(
        n for n in LIVE_SOLVERS if (not pose or get_solver(n).pose_goals) and _solves(n, model)
    )


def _solves(name: str, model: AbstractModel | None) -> bool:
    if model is None:
        return True
    solver = get_solver(name)
    try:
        solver.check_model(tree(model))
    except ValueError:
        return False
    return model.posture is None or solver.posture_term


@eqx.filter_jit
def _live_frame(solver, arm, goal, q, steps, tol):
    _batching.TRACES["live_frame"] = _batching.TRACES.get("live_frame", 0) + 1
    q1, _, taken = frame(solver, arm, goal, q, steps, tol)
    fr, ends = _frames_and_ends(arm, q1)
    return q1, taken, jnp.max(jnp.abs(q1 - q)), fr, ends


def _frames_and_ends(arm, q):
    """The joint frames and every effector's pose (k, 4, 4) of one pose."""
    return frames(arm, q), effector_frames(arm, arm.to_padded(q), True)


_pose_frames = eqx.filter_jit(_frames_and_ends)


@dataclasses.dataclass(frozen=True)
class Key:
    """A stored key pose: padded q, its joint positions, and the joints it was stored on
    (None for a fixed arm: its joints never change)."""

    q: np.ndarray
    positions: np.ndarray
    specs: tuple[JointSpec, ...] | None


class Session:
    """The viewer's state: joint specs (None for a fixed ``model``), the model, its
    pose, the goal (positions, or with ``pose=True`` poses: one per effector), the
    solver and its settings, stored key poses and the last replay. Every method
    validates its input and raises ValueError before changing anything; the viewer
    shows the message."""

    def __init__(
        self,
        code: str | None = None,
        *,
        model: AbstractModel | None = None,
        pose: bool = False,
        solver: str = DEFAULT_SOLVER,
        alpha: float = 0.05,
        damping: float = 0.05,
        max_steps: int = 10,
        tol: float = DEFAULT_TOL,
        frames: int = 60,
        dtype=None,
    ):
        if not isinstance(pose, bool):
            raise TypeError(f"pose must be True or False, got {pose!r}")
        self.pose = pose
        self.specs: tuple[JointSpec, ...] | None
        self.model: AbstractModel
        if model is None:
            self.dtype = jnp.dtype(default_float() if dtype is None else dtype)
            codes = _check_code("HHH" if code is None else code)
            self.specs = tuple(JointSpec.default(CODE[t]) for t in codes)
            self.model = arm_from_specs(self.specs, self.dtype)
        else:
            if code is not None:
                raise ValueError("give a code or a model, not both")
            if not isinstance(model, AbstractModel) or model.joint_types.ndim != 1:
                raise ValueError(
                    "model must be one jaxik.Arm or jaxik.Skeleton (not a stacked batch)"
                )
            self.dtype = jnp.dtype(model.dtype if dtype is None else dtype)
            if self.dtype != model.dtype:
                raise ValueError(f"dtype {self.dtype} does not match the model's {model.dtype}")
            self.specs, self.model = None, model
        view = tree(self.model)
        #: The effectors' names (an arm's one tip: None) and which of them a target
        #: drives (weight > 0; a free effector's target moves nothing).
        self.effector_names: tuple[str, ...] | None = getattr(model, "effector_names", None)
        k = len(view.effector_joints)
        weights = np.ones(k) if self.effector_names is None else np.asarray(model.weights)  # type: ignore[union-attr]
        self.driven = tuple(int(i) for i in np.flatnonzero(weights > 0))
        n = len(view.parents)
        #: The drawn bones: index pairs into ``positions`` (a joint's pivot and its
        #: parent's; an effector and its joint's pivot).
        self.bones = tuple((p, i) for i, p in enumerate(view.parents) if p >= 0) + tuple(
            (j, n + e) for e, j in enumerate(view.effector_joints)
        )
        self.solver_name, self.alpha, self.damping = DEFAULT_SOLVER, 0.05, 0.05
        self.max_steps, self.tol = 10, DEFAULT_TOL
        self.solver: AbstractSolver = get_solver(DEFAULT_SOLVER)
        self.set_solver(solver, alpha=alpha, damping=damping, max_steps=max_steps, tol=tol)
        self.frames = _frames(frames)
        self.start: Key | None = None
        self.end: Key | None = None
        self.motion: Motion | None = None
        self.q: Array = self.home()
        self.positions: np.ndarray = np.zeros((n + k, 3))
        self.rotations: np.ndarray = np.zeros((n, 3, 3))
        self._ends: np.ndarray = np.zeros((k, 4, 4))  # every effector's pose
        self._goals: np.ndarray = np.zeros((k, 3))
        self._goal_rotations: np.ndarray | None = None  # (k, 3, 3) when ``pose``
        self.last_steps = 0
        self._moved = False
        self.reset()

    # -- what the viewer draws -----------------------------------------------------
    @property
    def code(self) -> str:
        return "".join(CODE[int(t)] for t in np.asarray(self.model.joint_types))

    @property
    def editable(self) -> bool:
        """Whether the joints can be edited (the report's arm; not a fixed model)."""
        return self.specs is not None

    def _shown(self, x: np.ndarray) -> np.ndarray:
        """Per-effector rows as the caller sees them: an arm's one, a skeleton's all."""
        return x[0] if self.effector_names is None else x

    @property
    def goal(self) -> np.ndarray:
        """The target positions: an arm's (3,), a skeleton's (k, 3)."""
        return self._shown(self._goals)

    @property
    def goal_rotation(self) -> np.ndarray | None:
        """The targets' orientations when ``pose`` ((3, 3), a skeleton's (k, 3, 3)),
        else None."""
        return None if self._goal_rotations is None else self._shown(self._goal_rotations)

    @property
    def effector(self) -> np.ndarray:
        """Where the effectors are: an arm's tip (3,), a skeleton's (k, 3)."""
        return self._shown(self._ends[:, :3, 3])

    @property
    def effector_rotation(self) -> np.ndarray:
        """The effectors' orientations (an arm's tip: the last joint's rotation times
        ``tip``; (3, 3), a skeleton's (k, 3, 3))."""
        return self._shown(self._ends[:, :3, :3])

    @property
    def moving(self) -> bool:
        """True while the next frame may still move the arm (False once a frame left
        it in place: converged, stalled, or nothing changed)."""
        return self._moved

    @property
    def errors(self) -> np.ndarray:
        """Each effector's distance to its target (k,) (0 for a free effector)."""
        d = np.linalg.norm(self._goals - self._ends[:, :3, 3], axis=1)
        return np.where(np.isin(np.arange(len(d)), self.driven), d, 0.0)

    @property
    def error(self) -> float:
        """The largest distance from an effector to its target."""
        return float(self.errors.max())

    @property
    def orientation_errors(self) -> np.ndarray | None:
        """Each effector's angle (rad) to its target's orientation (pose only)."""
        if self._goal_rotations is None:
            return None
        rel = self._goal_rotations @ np.swapaxes(self._ends[:, :3, :3], -1, -2)
        cos = (np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0
        angle = np.arccos(np.clip(cos, -1.0, 1.0))
        return np.where(np.isin(np.arange(len(angle)), self.driven), angle, 0.0)

    @property
    def orientation_error(self) -> float | None:
        """The largest angle (rad) between an effector's orientation and its target's
        (pose only)."""
        angles = self.orientation_errors
        return None if angles is None else float(angles.max())

    # -- edits -----------------------------------------------------------------------
    def set_joint(
        self,
        index: int,
        *,
        type: str | None = None,
        limited: bool | None = None,
        lower: float | None = None,
        upper: float | None = None,
        ball_limit: float | None = None,
        length: float | None = None,
        ball_kind: str | None = None,
        swing_limit: float | None = None,
        twist_lower: float | None = None,
        twist_upper: float | None = None,
    ) -> None:
        """Change joint ``index`` (0-based). A new type starts from that type's default
        limits (unless given) and its default start value; the pose is projected onto
        the new limits. The compiled frame is reused (types and limits are data)."""
        if self.specs is None:
            raise ValueError("this model's joints come from its file; they cannot be edited here")
        if not isinstance(index, int) or not 0 <= index < len(self.specs):
            raise ValueError(f"joint index must be 0…{len(self.specs) - 1}, got {index!r}")
        old = self.specs[index]
        spec = old
        if type is not None:
            joint_type = type.upper() if isinstance(type, str) else type
            if joint_type not in JOINT_TYPES:
                raise ValueError(f"joint {index + 1}: type must be H, P or B, got {type!r}")
            if joint_type != old.type:
                spec = JointSpec.default(joint_type, old.length, old.limited)
        changes: dict[str, Any] = dict(
            lower=lower,
            upper=upper,
            ball_limit=ball_limit,
            length=length,
            ball_kind=ball_kind,
            swing_limit=swing_limit,
            twist_lower=twist_lower,
            twist_upper=twist_upper,
        )
        spec = dataclasses.replace(spec, **{k: v for k, v in changes.items() if v is not None})
        if limited is not None:
            spec = dataclasses.replace(spec, limited=bool(limited))
        specs = self.specs[:index] + (spec,) + self.specs[index + 1 :]
        arm = arm_from_specs(specs, self.dtype)  # raises before anything changes
        q = np.asarray(self.q).copy()
        if spec.type != old.type:
            q[index] = np.asarray(arm.default_pose())[index]
        self.specs, self.model = specs, arm
        self.motion = None
        self._set_pose(project(arm, jnp.asarray(q, self.dtype)))
        self._moved = True

    def set_solver(
        self,
        name: str | None = None,
        *,
        alpha: float | None = None,
        damping: float | None = None,
        max_steps: int | None = None,
        tol: float | None = None,
    ) -> None:
        """Choose the live solver (`LIVE_SOLVERS`) and its settings: ``alpha`` (Jᵀ's
        fixed step), ``damping`` (DLS's λ), ``max_steps`` a frame, ``tol`` (stop a frame
        at error ≤ tol). α, λ, max_steps and tol are data: changing them does not
        recompile."""
        name = self.solver_name if name is None else name
        offered = live_solvers(self.pose, self.model)
        if name not in offered:
            if name in live_solvers(self.pose):
                raise ValueError(f"{name} cannot solve this model; choose one of {offered}")
            if name in LIVE_SOLVERS:
                raise ValueError(f"{name} solves position targets only; choose one of {offered}")
            raise ValueError(f"unknown live solver {name!r}; choose one of {offered}")
        alpha = checks.number("α (alpha)", self.alpha if alpha is None else alpha, positive=True)
        damping = self.damping if damping is None else damping
        damping = checks.number("λ (damping)", damping, positive=True)
        tol = checks.number("tolerance", self.tol if tol is None else tol, positive=True)
        max_steps = self.max_steps if max_steps is None else max_steps
        max_steps = checks.integer("max_steps", max_steps, most=MAX_STEPS_PER_FRAME)
        if name == "jt":
            solver: AbstractSolver = JacobianTranspose(alpha=jnp.asarray(alpha, self.dtype))
        elif name == "dls":
            solver = DampedLeastSquares(damping=jnp.asarray(damping, self.dtype))
        else:
            solver = get_solver(name)
        self.solver_name, self.alpha, self.damping = name, alpha, damping
        self.max_steps, self.tol, self.solver = int(max_steps), tol, solver
        self._moved = True

    def move_target(self, goal, rotation=None) -> None:
        """Put the target at ``goal`` — an arm's (3,); a skeleton's (k, 3), or a dict
        from effector names to positions (3,) that moves only those targets — and, for
        a pose target, its orientation at ``rotation`` ((3, 3); (k, 3, 3) or a dict;
        default: unchanged), then solve one frame towards it."""
        goals = self._rows("the target", goal, (3,), self._goals)
        R = self._goal_rotations
        if rotation is not None:
            if not self.pose:
                raise ValueError("a position target has no orientation (Session(pose=True))")
            assert R is not None
            R = self._rows("the target's rotation", rotation, (3, 3), R)
            T = np.broadcast_to(np.eye(4), (len(R), 4, 4)).copy()
            T[:, :3, :3] = R
            _goal.check_pose("the target's rotation", T, self.dtype)
        self._goals, self._goal_rotations = goals, R
        self._moved = True
        self.step()

    def _rows(self, what: str, x, shape: tuple[int, ...], old: np.ndarray) -> np.ndarray:
        """``old`` (k, *shape) with the rows ``x`` gives: one array for an arm's one
        effector, (k, *shape) for a skeleton's, or a dict of effector names. Finite and
        of that shape, or a ValueError naming it."""
        text = "3 finite numbers" if shape == (3,) else "a 3×3 matrix"
        names = self.effector_names
        if isinstance(x, dict):
            if names is None:
                raise ValueError(f"{what}: an arm has one effector; give {text}, not a dict")
            unknown = sorted(str(key) for key in x if key not in names)
            if unknown:
                raise ValueError(f"{what}: unknown effector(s) {unknown}; these are {list(names)}")
            rows = {names.index(key): v for key, v in x.items()}
        elif names is None:
            rows = {0: x}
        else:
            arr = np.asarray(x, np.float64) if _numeric(x) else None
            if arr is None or arr.shape != (len(names), *shape):
                raise ValueError(
                    f"{what} must be one row per effector, shape {(len(names), *shape)}, or a "
                    f"dict of effector names, got {x!r}"
                )
            rows = dict(enumerate(arr))
        out = old.copy()
        for i, v in rows.items():
            row = np.asarray(v, np.float64) if _numeric(v) else None
            if row is None or row.shape != shape or not np.isfinite(row).all():
                label = what if names is None else f"{what} of {names[i]!r}"
                raise ValueError(f"{label} must be {text}, got {v!r}")
            out[i] = row
        return out

    def _packed_goal(self) -> Array:
        """The goal as the driver takes it (`goal_input`): an arm's (3,) or packed pose
        (13,), a skeleton's rows per effector with their weights."""
        if self._goal_rotations is None:
            goal = self._goals
        else:
            goal = np.broadcast_to(np.eye(4), (len(self._goals), 4, 4)).copy()
            goal[:, :3, :3], goal[:, :3, 3] = self._goal_rotations, self._goals
        goal = np.asarray(self._shown(goal), self.dtype)
        return jnp.asarray(goal_input("the target", goal, self.solver, 1.0, self.model))

    def step(self) -> bool:
        """One frame: up to ``max_steps`` solver steps from the current pose towards the
        target. Returns whether the pose changed (False once converged or stalled)."""
        if not self._moved:  # nothing changed since a frame that did not move the arm
            return False
        q, taken, change, fr, ends = _live_frame(
            self.solver,
            self.model,
            self._packed_goal(),
            self.q,
            jnp.asarray(self.max_steps, jnp.int32),
            jnp.asarray(self.tol, self.dtype),
        )
        self.q = q
        self._read_frames(fr, ends)
        self.last_steps = int(taken)
        self._moved = float(change) > 10 * float(jnp.finfo(self.dtype).eps)
        return self._moved

    def home(self) -> Array:
        """Where the session starts and `reset` returns: an arm's default pose (bent,
        as the report's); a skeleton's rest pose, q = 0 projected onto its limits (a
        BVH file's bind pose, a URDF's zero)."""
        if self.effector_names is None:
            return self.model.default_pose()
        return project(self.model, jnp.zeros((self.model.n_joints, 3), self.dtype))

    def reset(self) -> None:
        """The home pose (`home`) with each target on its effector; keys and replay
        cleared (joint types, limits and solver settings are kept)."""
        self.start = self.end = self.motion = None
        self._set_pose(self.home())
        self._goals = self._ends[:, :3, 3].copy()
        self._goal_rotations = self._ends[:, :3, :3].copy() if self.pose else None
        self._moved = False

    # -- keys and replay ---------------------------------------------------------------
    def store_start(self) -> None:
        """Store the current pose as the start key."""
        self.start = self._key()

    def store_end(self) -> None:
        """Store the current pose as the end key."""
        self.end = self._key()

    def _key(self) -> Key:
        return Key(np.asarray(self.q).copy(), self.positions.copy(), self.specs)

    def replay(self, mode: Literal["joint", "task"] = "joint", frames: int | None = None) -> Motion:
        """The animation from the start key to the end key (`jaxik.animate` with these
        keys, the live solver and its settings), shown from frame 0 (`show`)."""
        frames = self.frames if frames is None else _frames(frames)
        if mode not in ("joint", "task"):
            raise ValueError(f"replay mode must be 'joint' or 'task', got {mode!r}")
        for key, name in ((self.start, "start"), (self.end, "end")):
            if key is None:
                raise ValueError(f"store {'a start' if name == 'start' else 'an end'} pose first")
            if key.specs != self.specs:
                raise ValueError(
                    f"the arm changed since the {name} pose was stored; store it again"
                )
        assert self.start is not None and self.end is not None
        self.frames = frames
        self.motion = animate(
            self.model,
            jnp.asarray(self.start.q, self.dtype),
            jnp.asarray(self.end.q, self.dtype),
            frames,
            mode=mode,
            pose=self.pose,
            solver=self.solver,
            max_steps=self.max_steps,
            tol=self.tol,
        )
        self.show(0)
        return self.motion

    def show(self, index: int) -> None:
        """Pose the arm at replay frame ``index``; the target moves to that frame's goal."""
        if self.motion is None:
            raise ValueError("nothing to show: play a replay first")
        total = self.motion.q.shape[0]
        if isinstance(index, bool) or not isinstance(index, int | np.integer):
            raise ValueError(f"frame index must be an integer, got {index!r}")
        if not 0 <= index < total:
            raise ValueError(f"frame index must be 0…{total - 1}, got {index}")
        self._set_pose(self.motion.q[index])
        shown = np.asarray(self.motion.goals[index], np.float64)
        goal = shown.reshape((-1, 4, 4) if self.pose else (-1, 3))  # (k, …)
        if self.pose:  # poses (k, 4, 4)
            self._goals, self._goal_rotations = goal[:, :3, 3].copy(), goal[:, :3, :3].copy()
        else:
            self._goals = goal.copy()
        self._moved = False

    def _set_pose(self, q) -> None:
        self.q = q
        self._read_frames(*_pose_frames(self.model, q))
        self.last_steps = 0

    def _read_frames(self, fr, ends) -> None:
        """Joint positions (n + k, 3: the pivots, then the effectors; an arm's n + 1),
        the rotation after each joint (n, 3, 3) and the effectors' poses (k, 4, 4)."""
        self.positions = np.asarray(fr.positions, np.float64)
        self.rotations = np.asarray(fr.rotations, np.float64)[1:]
        self._ends = np.asarray(ends, np.float64)


def _numeric(x) -> bool:
    """Whether x reads as a float array (not a string, a dict or an object)."""
    try:
        return np.asarray(x).dtype.kind in "biuf"
    except (TypeError, ValueError):
        return False


def _frames(frames) -> int:
    return checks.integer("replay frames", frames, least=2, most=10_000)
