"""Motion: keyframe animation between two poses, and following a moving goal.

- **Joint space** (`interpolate`): hinge and prismatic joints move linearly; a ball
  joint moves along the SO(3) geodesic between its two key rotations (a slerp of unit
  quaternions). The slerp is taken between the quaternions with w ≥ 0 — every
  rotation vector |ω| ≤ π has one — and, as a cap of S³ of radius < π/2 is convex,
  the whole arc stays inside a ball limit |ω| ≤ θmax ≤ π: every frame is within
  limits. It is the shortest geodesic whenever the relative rotation is ≤ π (always
  when θmax ≤ π/2). A ball joint with swing–twist limits moves linearly in its
  swing–twist coordinates instead (the swing vector and the twist; the twist the short
  way round where it is free): the limit set is a disc times an interval there, which
  is convex, so every frame is within limits too.
- **Task space** (`follow`, used by `animate(mode="task")` and for tracking): the goal
  moves along a path, and each frame takes up to ``max_steps`` solver steps warm-started
  from the previous frame's pose (the report's "continually solving"): each frame is one
  attempt of the one driver (`_driver.attempt`: its stopping rule, best iterate and
  chunking), in one ``lax.scan`` over frames; no restarts (a restart would jump). A
  path of positions (T, 3) or of tip poses (T, 4, 4) (`_goal`: the same packed goals as
  `solve` takes).
"""

import functools
import warnings
from collections.abc import Callable
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from . import _checks as checks, _goal, _so3
from ._arm import BALL, AbstractModel, Arm, checked, default_poses
from ._batching import TRACES, append_copies, bucket, first_rows
from ._driver import attempt, map_arms
from ._inputs import goal_input
from ._kinematics import Lanes, effector_frames, lanes, pose_input
from ._limits import (
    from_swing_twist,
    project,
    swing_twist,
    swing_twist_limited,
    twist_in_range,
    within_limits,
    wrap_angle,
)
from ._registry import get_solver
from ._solve import DEFAULT_TOL, MAX_STEPS, solve
from ._solver import AbstractSolver
from ._vocabulary import DEFAULT_SOLVER

TIMINGS: dict[str, Callable] = {
    "linear": lambda t: t,
    # minimum jerk: zero velocity and acceleration at both keys
    "minimum-jerk": lambda t: t**3 * (10.0 - 15.0 * t + 6.0 * t * t),
}


class Motion(eqx.Module):
    """Frames of a motion: padded poses ``q`` (T, n, 3) (`Arm.to_flat` for the flat
    layout), the goal of each frame, the tip reached — positions (T, 3), or tip poses
    (T, 4, 4) when the goals are poses; a skeleton's with the effector axis, (T, k, 3)
    or (T, k, 4, 4) —, the goal's error (`Solution.error`: the norm
    of the residual), and the solver steps each frame took (0 in joint space). From
    `animate`: each key's IK error and whether it converged (key poses: 0 and True; goal
    keys: their solves)."""

    q: Float[Array, "*batch T n 3"]
    goals: Float[Array, "*batch T 3"] | Float[Array, "*batch T 4 4"]
    effector: Float[Array, "*batch T 3"] | Float[Array, "*batch T 4 4"]
    error: Float[Array, "*batch T"]
    steps: Int[Array, "*batch T"]
    key_error: Float[Array, "2"] | None = None
    key_converged: Bool[Array, "2"] | None = None

    def largest_move(self) -> Float[Array, "*batch"]:
        """The largest change of any joint value between two frames (rad or m): how
        smooth the motion is."""
        return jnp.max(jnp.abs(jnp.diff(self.q, axis=-3)), axis=(-3, -2, -1))


def _timing(timing: str, frames: int, dtype) -> Float[Array, " T"]:
    if timing not in TIMINGS:
        raise ValueError(f"unknown timing {timing!r}; choose one of {sorted(TIMINGS)}")
    return TIMINGS[timing](jnp.linspace(0.0, 1.0, frames, dtype=dtype))


def slerp_rotvec(w0: Float[Array, "3"], w1: Float[Array, "3"], s) -> Float[Array, "3"]:
    """The rotation vector a fraction ``s`` along the great arc of S³ from
    quat(w0) to quat(w1), both taken with w ≥ 0 (see the module docstring)."""
    p, r = _so3.quat_from_rotvec(w0), _so3.quat_from_rotvec(w1)
    cos = jnp.clip(jnp.dot(p, r), -1.0, 1.0)
    angle = jnp.arccos(cos)
    close = angle < 1e-4  # nearly equal keys: normalised lerp (error O(angle³))
    safe = jnp.where(close, 1.0, angle)
    a = jnp.where(close, 1.0 - s, jnp.sin((1.0 - s) * safe) / jnp.sin(safe))
    b = jnp.where(close, s, jnp.sin(s * safe) / jnp.sin(safe))
    quat = a * p + b * r
    return _so3.rotvec_from_quat(quat / jnp.linalg.norm(quat))


def _key_pose(arm: AbstractModel, q, name: str) -> Float[Array, "n 3"]:
    q = jnp.asarray(q)
    try:
        qp = arm.to_padded(q)
    except ValueError as exc:
        raise ValueError(f"{name} pose: {exc}") from None
    if not jnp.issubdtype(qp.dtype, jnp.floating):
        qp = qp.astype(arm.dtype)
    if qp.dtype != arm.dtype:
        raise ValueError(f"{name} pose dtype {qp.dtype} does not match the arm's {arm.dtype}")
    if not bool(jnp.all(jnp.isfinite(qp))):
        raise ValueError(f"{name} pose must be finite, got {q}")
    if not bool(within_limits(arm, qp, slack=1e-6)):
        raise ValueError(f"{name} pose {np.asarray(q).tolist()} is outside the joint limits")
    return qp


def _check_frames(frames) -> int:
    return checks.integer("frames", frames, least=2)


@eqx.filter_jit
def _interpolate(arm: AbstractModel, q0, q1, s):
    ball = (arm.joint_types == BALL)[:, None]

    if arm.has_swing_twist:
        s0, tau0 = swing_twist(arm, q0)
        s1, tau1 = swing_twist(arm, q1)
        # each key's twist as the representative inside its range (no seam at ±π); a
        # free twist goes the short way round
        free = ~jnp.isfinite(arm.twist_lower)
        tau0 = twist_in_range(arm, tau0)
        tau1 = jnp.where(free, tau0 + wrap_angle(tau1 - tau0), twist_in_range(arm, tau1))

    def at(si):
        lin = (1.0 - si) * q0 + si * q1
        rot = jax.vmap(slerp_rotvec, in_axes=(0, 0, None))(q0, q1, si)
        if arm.has_swing_twist:
            s, tau = (1.0 - si) * s0 + si * s1, (1.0 - si) * tau0 + si * tau1
            st = swing_twist_limited(arm)[:, None]
            rot = jnp.where(st, from_swing_twist(arm, s, tau), rot)
        return project(arm, jnp.where(ball, rot, lin))

    q = jax.vmap(at)(s)
    return q.at[0].set(q0).at[-1].set(q1)  # the keys exactly


def interpolate(
    arm: AbstractModel,
    start: Float[Array, "..."],
    end: Float[Array, "..."],
    frames: int = 60,
    *,
    timing: str = "minimum-jerk",
) -> Float[Array, "T n 3"]:
    """``frames`` padded poses from key pose ``start`` to ``end`` (flat or padded, both
    within limits): linear for hinge/prismatic, a geodesic slerp for ball joints;
    ``timing`` ("linear" or "minimum-jerk") maps frame time to path fraction."""
    frames = _check_frames(frames)
    q0, q1 = _key_pose(arm, start, "start"), _key_pose(arm, end, "end")
    return _interpolate(arm, q0, q1, _timing(timing, frames, arm.dtype))


def follow_lanes(solver: AbstractSolver, arm: Lanes, goals, q0, steps, tol):
    """The kernel of tracking, lanes-last: goals (T, k, B) (k = 3 positions, 13 packed
    poses), q0 (n, 3, B), steps (B,).
    Frame t is one driver `attempt` of up to ``steps`` steps from frame t−1's best
    pose, its solver state resumed from frame t−1's (`AbstractSolver.carry`: e.g.
    optimistix's trust-region size) — no patience: a frame is short; no restarts: a
    restart would jump."""
    q0 = project(arm, q0)
    carried0 = solver.carry(solver.init(arm, goals[0], solver.from_q(arm, q0)))

    def one(c, goal):
        q, carried = c
        q1, e, taken, _, carried1 = attempt(
            solver, arm, goal, q, steps, tol, _NO_PATIENCE, carried=carried
        )
        return (q1, carried1), (q1, e, taken)

    _, out = jax.lax.scan(one, (q0, carried0), goals)
    return out


_NO_PATIENCE = 2**30


def frame(solver: AbstractSolver, arm: AbstractModel, goal, q, steps, tol):
    """One tracking frame for one model (the viewer's): up to ``steps`` steps from q.
    Returns the new pose, its error and the steps taken."""
    q1, e, taken = follow_lanes(
        solver, lanes(arm), goal[None, :, None], q[..., None], steps[None], tol
    )
    return q1[0, ..., 0], e[0, 0], taken[0, 0]


@eqx.filter_jit
def _follow_batch_jit(solver, arms, goals, q0, steps, tol, devices):
    TRACES["follow_batch"] = TRACES.get("follow_batch", 0) + 1

    def chunk_fn(arm, args, tol):
        goals, q0, steps = args
        return follow_lanes(solver, arm, goals, q0, steps, tol)

    q, e, k = map_arms(chunk_fn, arms, (goals, q0, steps), tol, _CHUNK, devices)
    arm_axis = 0 if arms.joint_types.ndim == 2 else None
    _, pose, several = _goal.layout(arms, goals, goals.shape[-1])

    def tip(arm, x):  # what the goals aim at: an arm's tip, a skeleton's effectors
        ends = effector_frames(arm, x, pose)
        return ends if several else ends[-1]

    eff = jax.vmap(jax.vmap(tip, in_axes=(None, 0)), in_axes=(arm_axis, 0))(arms, q)
    return Motion(q=q, goals=_goal.shown(arms, goals), effector=eff, error=e, steps=k)


_CHUNK = 4096  # tracking runs per chunk


def _check_max_steps(max_steps) -> None:
    arr = np.asarray(max_steps)
    if not np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.bool_):
        raise TypeError(f"max_steps must be an integer (or integers), got {max_steps!r}")
    if (arr < 1).any() or (arr > MAX_STEPS).any():
        raise ValueError(f"max_steps must be integers in 1…{MAX_STEPS}, got {max_steps!r}")


def _check_tol(tol) -> None:
    if not isinstance(tol, jax.core.Tracer):  # data: a traced tol is taken as it is
        checks.number("tol", tol, positive=True)


def _path_input(goals, solver, weight, model, lead) -> Array:
    """A path of goals in the driver's packed form (`_inputs.goal_input`), ≥ 1 frame."""
    goals = goal_input("goals", goals, solver, weight, model, lead)
    if goals.shape[len(lead) - 1] < 1:
        raise ValueError("goals must have at least one frame")
    return jnp.asarray(goals)


def follow(
    arm: AbstractModel,
    goals: Float[Array, "T 3"] | Float[Array, "T 4 4"],
    q0: Float[Array, "..."] | None = None,
    *,
    solver: "str | AbstractSolver" = DEFAULT_SOLVER,
    max_steps: int = 10,
    tol: float = DEFAULT_TOL,
    orientation_weight: float = 1.0,
) -> Motion:
    """Track a moving goal: frame t takes up to ``max_steps`` solver steps from frame
    t−1's pose (frame 0 from ``q0``, default `Arm.default_pose`; a ``q0`` outside the
    limits is projected onto them, as in `solve`). ``goals``: positions (T, 3) or tip
    poses (T, 4, 4) (``orientation_weight`` as in `solve`). Compiled once per (solver,
    arm code, goal kind, T); ``max_steps``, ``tol`` and the weight are data."""
    checked(arm)
    solver = get_solver(solver)
    _check_max_steps(max_steps)
    _check_tol(tol)
    goals = _path_input(goals, solver, orientation_weight, arm, ("T",))
    qp0 = arm.default_pose() if q0 is None else project(arm, pose_input(arm, q0))
    k = jnp.asarray(max_steps, jnp.int32)[None]
    tol_arr = jnp.asarray(tol, arm.dtype)
    m = _follow_batch_jit(
        solver, arm, goals[None], qp0[None], k, tol_arr, (jax.local_devices()[0],)
    )
    return jax.tree_util.tree_map(lambda x: x[0], m)


def follow_batch(
    arms: Arm,
    goals: Float[Array, "batch T 3"] | Float[Array, "batch T 4 4"],
    q0: Float[Array, "batch n 3"] | None = None,
    *,
    solver: "str | AbstractSolver" = DEFAULT_SOLVER,
    max_steps: "int | Int[Array, ' batch']" = 10,
    tol: float = DEFAULT_TOL,
    orientation_weight: float = 1.0,
) -> Motion:
    """Many tracking runs in one compiled call: ``arms`` one Arm or a stacked batch
    (any code mix), ``goals`` (batch, T, 3) positions or (batch, T, 4, 4) tip poses,
    ``max_steps`` one budget a frame or one per run (data: a sweep over them does not
    recompile). q0: padded poses, projected onto the limits as in `solve`."""
    checked(arms, "arms")
    solver = get_solver(solver)
    _check_max_steps(max_steps)
    _check_tol(tol)
    goals = _path_input(goals, solver, orientation_weight, arms, ("batch", "T"))
    batch = goals.shape[0]
    arm_batched = arms.joint_types.ndim == 2
    if arm_batched and arms.joint_types.shape[0] != batch:
        raise ValueError(f"{arms.joint_types.shape[0]} arms for {batch} goal paths")
    if q0 is None:
        q0 = (
            default_poses(arms)
            if arm_batched
            else jnp.broadcast_to(arms.default_pose(), (batch, arms.n_joints, 3))
        )
    q0 = jnp.asarray(q0)
    if q0.shape != (batch, arms.n_joints, 3):
        raise ValueError(f"q0 must be padded, shape {(batch, arms.n_joints, 3)}, got {q0.shape}")
    k = jnp.broadcast_to(jnp.asarray(max_steps, jnp.int32), (batch,))
    tol_arr = jnp.asarray(tol, arms.dtype)
    devices = tuple(jax.devices()) if solver.shardable else (jax.local_devices()[0],)
    size = bucket(batch, _CHUNK)  # nearby batch sizes share one compilation
    if size != batch:
        arms, goals, q0, k = _grow_runs(arms, goals, q0, k, size)
    motion = _follow_batch_jit(solver, arms, goals, q0, k, tol_arr, devices)
    return motion if size == batch else first_rows(motion, batch)


@functools.partial(jax.jit, static_argnums=4)
def _grow_runs(arms: Arm, goals, q0, steps, size: int):
    """``size`` runs: copies of the last run with no steps a frame, so that a padding
    run costs its frames' evaluations only (as `solve_batch` pads, `_batching.bucket`)."""
    extra = size - goals.shape[0]
    if arms.joint_types.ndim == 2:
        arms = jax.tree_util.tree_map(lambda x: append_copies(x, x[-1], extra), arms)
    rows = (goals[-1], q0[-1], jnp.zeros_like(steps[-1]))
    return arms, *(
        append_copies(x, r, extra) for x, r in zip((goals, q0, steps), rows, strict=True)
    )


def animate(
    arm: AbstractModel,
    start: Float[Array, "..."],
    end: Float[Array, "..."],
    frames: int = 60,
    *,
    mode: Literal["joint", "task"] = "joint",
    keys: Literal["pose", "goal"] = "pose",
    pose: bool = False,
    timing: str = "minimum-jerk",
    solver: "str | AbstractSolver" = DEFAULT_SOLVER,
    max_steps: int = 50,
    tol: float = DEFAULT_TOL,
    orientation_weight: float = 1.0,
) -> Motion:
    """The motion between two keys, ``frames`` frames long, of an arm or a skeleton.

    ``keys="pose"``: ``start``/``end`` are joint vectors within limits. ``keys="goal"``:
    they are goals — an arm's tip position (3,), or tip pose (4, 4) with ``pose=True``;
    a skeleton's (k, 3) or (k, 4, 4), one per effector — first solved by IK (`solve`,
    from the default pose; the end key from the start key's solution) into key poses.
    ``mode="joint"`` interpolates the key poses (`interpolate`); ``mode="task"`` moves
    every effector's goal from the start key's to the end key's with ``timing`` — the
    position along the straight segment and, with ``pose=True``, the orientation along
    the geodesic between the keys' — solving each frame from the previous one
    (`follow`; ``orientation_weight`` as in `solve`). A skeleton's goals and effectors
    have the effector axis: (T, k, 3) or (T, k, 4, 4).
    """
    frames = _check_frames(frames)
    if mode not in ("joint", "task"):
        raise ValueError(f"mode must be 'joint' or 'task', got {mode!r}")
    if not isinstance(pose, bool):
        raise TypeError(f"pose must be True or False, got {pose!r}")
    weight = orientation_weight if pose else 1.0
    several = _several(arm)
    if keys == "goal":
        kind = "tip poses (4, 4)" if pose else "positions (3,)"
        want: tuple[int, ...] = (4, 4) if pose else (3,)
        if several:
            k = len(arm.effector_names)  # type: ignore[attr-defined]
            kind, want = f"one goal per effector, shape {(k, *want)}", (k, *want)
        for name, g in (("start", start), ("end", end)):
            if np.shape(g) != want:
                raise ValueError(
                    f"{name}: with keys='goal'{' and pose=True' if pose else ''} the keys "
                    f"are {kind}, got shape {np.shape(g)}"
                )
        s0 = solve(arm, start, arm.default_pose(), tol=tol, orientation_weight=weight)
        s1 = solve(arm, end, s0.q, tol=tol, orientation_weight=weight)
        q_start, q_end = arm.to_padded(s0.q), arm.to_padded(s1.q)
        key_error = jnp.stack([s0.error, s1.error])
        key_converged = jnp.stack([s0.converged, s1.converged])
        if not bool(jnp.all(key_converged)):
            warnings.warn(unreached_keys(key_error, key_converged), stacklevel=2)
    elif keys == "pose":
        q_start, q_end = _key_pose(arm, start, "start"), _key_pose(arm, end, "end")
        key_error, key_converged = jnp.zeros(2, arm.dtype), jnp.ones(2, bool)
    else:
        raise ValueError(f"keys must be 'pose' or 'goal', got {keys!r}")
    s = _timing(timing, frames, arm.dtype)
    if mode == "joint":
        q = _interpolate(arm, q_start, q_end, s)
        eff = _tips(arm, q, pose)
        zeros = jnp.zeros(frames, jnp.int32)
        m = Motion(q=q, goals=eff, effector=eff, error=jnp.zeros(frames, arm.dtype), steps=zeros)
    else:
        goals = _tip_path(arm, q_start, q_end, s, pose)
        m = follow(
            arm,
            goals,
            q_start,
            solver=solver,
            max_steps=max_steps,
            tol=tol,
            orientation_weight=weight,
        )
    return eqx.tree_at(
        lambda m: (m.key_error, m.key_converged),
        m,
        (key_error, key_converged),
        is_leaf=lambda x: x is None,
    )


def _several(model) -> bool:
    """Whether the model's goals carry an effector axis (a `Skeleton`'s named effectors)."""
    return getattr(model, "effector_names", None) is not None


@functools.partial(jax.jit, static_argnums=2)
def _tips(arm: AbstractModel, q: Float[Array, "T n 3"], pose: bool):
    """Each frame's effectors: positions (T, 3) or poses (T, 4, 4) of an arm's tip; a
    skeleton's (T, k, 3) or (T, k, 4, 4)."""
    ends = jax.vmap(effector_frames, in_axes=(None, 0, None))(arm, q, pose)
    return ends if _several(arm) else ends[:, 0]


@functools.partial(jax.jit, static_argnums=4)
def _tip_path(arm: AbstractModel, q0, q1, s, pose: bool):
    """Goals from q0's effectors to q1's at path fractions s, every effector at once:
    positions on the segment and, for poses, R(s) = R₀·exp(s·log(R₀ᵀR₁)) (the geodesic;
    the short way round). Shaped as `_tips`."""
    T0, T1 = effector_frames(arm, q0, True), effector_frames(arm, q1, True)  # (k, 4, 4)
    p = T0[None, :, :3, 3] + s[:, None, None] * (T1[:, :3, 3] - T0[:, :3, 3])[None]
    if pose:
        w = jax.vmap(lambda a, b: _so3.log(a.T @ b))(T0[:, :3, :3], T1[:, :3, :3])  # (k, 3)
        turns = jax.vmap(jax.vmap(_so3.exp))(s[:, None, None] * w[None])  # (T, k, 3, 3)
        R = T0[None, :, :3, :3] @ turns
        top = jnp.concatenate([R, p[..., None]], axis=-1)
        bottom = jnp.broadcast_to(jnp.asarray([0, 0, 0, 1], p.dtype), top.shape[:-2] + (1, 4))
        p = jnp.concatenate([top, bottom], axis=-2)
    return p if _several(arm) else p[:, 0]


def unreached_keys(key_error, key_converged) -> str:
    """The warning for key goals the IK did not reach."""
    missed = [
        f"{name} key goal missed by {float(e):.3g}"
        for name, e, ok in zip(("start", "end"), key_error, key_converged, strict=True)
        if not bool(ok)
    ]
    return "; ".join(missed) + " (unreachable? the motion runs between the closest poses found)"
