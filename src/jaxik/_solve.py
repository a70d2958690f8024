"""`solve` and `solve_batch`: the public face of the one driver (`_driver`).

A single `solve` is a batch of one through the same driver. `solve_batch` compiles once
per (solver, options, batch shape), whatever mix of arm codes the batch holds (joint
types are data); ``tol`` is data (a new tolerance does not recompile). The options are
one `Options` object, checked once, whatever the entry point.
"""

import dataclasses
import functools
import math
import os
import weakref
from collections.abc import Sequence
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _checks as checks, _goal
from ._arm import AbstractModel, Arm, checked, default_poses
from ._batching import TRACES, bucket, first_rows, padded
from ._dispatch import kept_leaves, weak_key
from ._driver import Policy, map_arms, solve_lanes
from ._implicit import arm_tangents, implicit_solution
from ._inputs import float_input, goal_input, model_input
from ._kinematics import chain, lanes
from ._registry import get_solver
from ._solution import Result, Solution
from ._solver import AbstractSolver
from ._vocabulary import DEFAULT_SOLVER

DEFAULT_TOL = 1e-6
#: The largest step budget (``max_steps``): the driver counts steps in int32.
MAX_STEPS = 2**30


class Options(eqx.Module):
    """The settings of every solve, checked once (`solve` and `solve_batch` take them
    as keywords).

    - ``max_steps``: the steps of one attempt (default: the solver's own);
    - ``tol``: converged means error ≤ tol (data: changing it does not recompile);
    - ``max_restarts``: rounds of restarts for the lanes still above tol (less an FK's
      rounding, see `_driver`) after attempt 0;
      round r runs min(``copies``, 2^r) copies of such a lane (2, 4, 8, 8, …; a lane
      whose last attempt ran out of steps still halving its error, the last round's:
      1, 2, 4, …) — one continues from its best pose, the others start from random
      in-limit poses — and keeps the best;
    - ``patience``: an attempt whose error has not halved in this many steps stops as
      stalled (default: the solver's own);
    - ``history``: record attempt 0's error after every step (`Solution.history`);
    - ``chunk``: lanes per compiled chunk; ``devices``: the devices a batch is split
      over (default: all of ``jax.devices()``, which after `jax.distributed.initialize`
      are every process's); ``seed``: the random restart poses;
    - ``orientation_weight``: w in a pose goal's residual [G − E; w·log(R_G R_Eᵀ)]
      (metres per radian; data: changing it does not recompile). Pose goals only.
    """

    max_steps: int | None = None
    tol: float = DEFAULT_TOL
    max_restarts: int = 8
    copies: int = 8
    patience: int | None = None
    history: bool = False
    chunk: int = 16384
    seed: int = 0
    devices: Sequence | None = None
    orientation_weight: float = 1.0

    def __check_init__(self):
        if self.max_steps is not None:
            checks.integer("max_steps", self.max_steps, most=MAX_STEPS)
        if not isinstance(self.tol, jax.core.Tracer):  # data, like orientation_weight
            checks.number("tol", self.tol, positive=True)
        checks.integer("max_restarts", self.max_restarts, least=0)
        checks.integer("copies", self.copies)
        if self.patience is not None:
            checks.integer("patience", self.patience)
        if not isinstance(self.history, bool):
            raise TypeError(f"history must be True or False, got {self.history!r}")
        checks.integer("chunk", self.chunk)
        checks.integer("seed", self.seed, least=0)
        if self.devices is not None and len(self.devices) == 0:
            raise ValueError("devices must name at least one device (or None for all)")
        if not isinstance(self.orientation_weight, jax.core.Tracer):
            checks.number("orientation_weight", self.orientation_weight, positive=True)

    def policy(self, solver: AbstractSolver) -> Policy:
        """The driver's static settings, the solver's defaults filled in."""
        return _policy(
            checks.integer("max_steps", self.max_steps or solver.default_max_steps),
            int(self.max_restarts),
            int(self.copies),
            int(self.patience or solver.default_patience),
            self.history,
            int(self.seed),
        )

    def device_tuple(self, solver: AbstractSolver) -> tuple:
        """The devices a batch is split over: by default every process's devices
        (`jax.devices()`), or for a solver that cannot be split this process's first
        (in a run of several processes each then solves the whole batch itself)."""
        if self.devices is not None:
            devices = tuple(self.devices)
            return devices if solver.shardable else devices[:1]
        return tuple(jax.devices()) if solver.shardable else (jax.local_devices()[0],)


@functools.cache
def _policy(*fields) -> Policy:
    return Policy(*fields)


_DEFAULTS = Options()


def make_options(options: "Options | None" = None, **kwargs) -> Options:
    """The `Options` of a call: an ``options`` object, or keywords, or keywords that
    replace some of an object's fields; a ``TypeError`` for an unknown keyword."""
    if options is not None and not isinstance(options, Options):
        raise TypeError(f"options must be a jaxik.Options, got {type(options).__name__}")
    if not kwargs:
        return _DEFAULTS if options is None else options
    unknown = sorted(set(kwargs) - set(Options.__dataclass_fields__))
    if unknown:
        raise TypeError(
            f"unknown keyword(s) {unknown}; the options are {sorted(Options.__dataclass_fields__)}"
        )
    return Options(**kwargs) if options is None else dataclasses.replace(options, **kwargs)


def _prepare(arm: AbstractModel, goal, q0, solver: AbstractSolver, opts: Options):
    model = _checked_model(arm, solver)
    goal = goal_input(
        "goal", goal, solver, opts.orientation_weight, arm, model_checked=True, dtype=model.dtype
    )
    if q0 is None:  # the default pose is made inside the compiled call
        return goal, None, model
    q0 = float_input("q0", q0, model.dtype, "(n_dof,) or (n, 3)", jnp.ndim(q0))
    arm._check_layout(q0.shape)
    return goal, q0, model  # flat or padded, as given: the compiled call pads it


class _Checked(NamedTuple):
    """A model `_checked_model` passed with a solver, and what a call reads of it: its
    dtype, whether q answers flat, and its leaves (a concrete model's: flattening an
    equinox Module in Python costs more than a tuple's flattening in the compiled call's
    dispatch; a traced one's are not kept)."""

    ref: "weakref.ref[AbstractModel]"  # both `weak_key`s: the record goes with either
    solver: "weakref.ref[AbstractSolver]"
    dtype: np.dtype
    flat: bool  # q answers in the arm's layout, whatever q0's
    leaves: tuple | None
    treedef: jax.tree_util.PyTreeDef


#: (id(model), id(solver)) → `_Checked`: the pairs `_checked_model` passed
_PAIRS: dict[tuple[int, int], _Checked] = {}


def _checked_model(arm: AbstractModel, solver: AbstractSolver) -> _Checked:
    """`solve`'s checks of the model and of the solver for it (`checked`, one model,
    `model_input`), once per (model object, solver object): both are immutable, and the
    checks cost more than a warm compiled call (docs/performance.md)."""
    hit = _PAIRS.get((id(arm), id(solver)))
    if hit is not None and hit.ref() is arm and hit.solver() is solver:
        return hit
    checked(arm)
    if arm.joint_types.ndim != 1:
        raise ValueError("solve takes one arm; use solve_batch for a stacked arm batch")
    model_input(solver, arm)
    treedef, leaves, concrete = kept_leaves(arm)
    key = (id(arm), id(solver))
    record = _Checked(
        weak_key(arm, _PAIRS, key),
        weak_key(solver, _PAIRS, key),
        np.dtype(arm.dtype),
        arm.code is not None,
        leaves if concrete else None,
        treedef,
    )
    if len(_PAIRS) > 4096:
        _PAIRS.clear()
    _PAIRS[key] = record
    return record


def _empty(arms: Arm, opts: Options, solver: AbstractSolver) -> Solution:
    n, dtype = arms.n_joints, arms.dtype
    ints = jnp.zeros((0,), jnp.int32)
    hist = jnp.zeros((0, opts.policy(solver).max_steps + 1), dtype) if opts.history else None
    return Solution(
        q=jnp.zeros((0, n, 3), dtype),
        error=jnp.zeros((0,), dtype),
        effector_errors=jnp.zeros((0, len(arms.tree()["effector_joints"])), dtype),
        steps=ints,
        result=ints,
        converged=jnp.zeros((0,), bool),
        restarts=ints,
        history=hist,
    )


def prepare_batch(
    arms: Arm, goals, q0=None, *, solver=DEFAULT_SOLVER, options: "Options | None" = None, **kwargs
) -> tuple:
    """Check a batch and fill in its defaults: the arguments of the compiled call
    (`compile_batch`), or None for an empty batch."""
    solver = get_solver(solver)
    opts = make_options(options, **kwargs)
    checked(arms, "arms")
    goals = goal_input("goals", goals, solver, opts.orientation_weight, arms, ("batch",))
    batch = goals.shape[0]
    arm_batched = arms.joint_types.ndim == 2
    if arm_batched and arms.joint_types.shape[0] != batch:
        raise ValueError(
            f"{arms.joint_types.shape[0]} arms for {batch} goals: give one arm or one per goal"
        )
    n = arms.n_joints
    if q0 is None:
        if arm_batched:
            q0 = default_poses(arms)
        else:
            q0 = jnp.broadcast_to(arms.default_pose(), (batch, n, 3))
    else:
        nd = jnp.ndim(q0) if jnp.ndim(q0) in (2, 3) else 3  # else: the shape error below
        q0 = float_input("q0", q0, arms.dtype, "(batch, n, 3) or (batch, n_dof)", nd)
        if q0.shape[0] != batch:
            raise ValueError(f"q0 has {q0.shape[0]} rows for {batch} goals")
        if q0.shape[1:] != (n, 3):
            if arm_batched or arms.code is None or q0.shape[1:] != (arms.n_dof,):
                flat = "" if arm_batched else f" or (batch, {arms.n_dof})"
                raise ValueError(f"q0 must have shape (batch, {n}, 3){flat}, got {q0.shape}")
            q0 = jax.vmap(arms.to_padded)(q0)
    if batch == 0:
        return (_empty(arms, opts, solver),)
    policy = opts.policy(solver)
    check_history(policy, bucket(batch, opts.chunk), arms.dtype)
    tol = jnp.asarray(opts.tol, arms.dtype)
    return solver, arms, goals, q0, tol, policy, opts.chunk, opts.device_tuple(solver)


def _traced(x) -> bool:
    return isinstance(x, jax.core.Tracer)


def _memory() -> int:
    """This machine's memory in bytes (a large number where it cannot be read)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 1 << 50


def check_history(policy: Policy, lanes: int, dtype) -> None:
    """``history`` keeps max_steps + 1 errors a goal, in the compiled call and in the
    `Solution` (and a copy between them): refused with the memory it would need when
    that is more than a quarter of this machine's memory."""
    if not policy.history:
        return
    need = 3 * lanes * (policy.max_steps + 1) * jnp.dtype(dtype).itemsize
    if need > _memory() // 4:
        raise ValueError(
            f"history=True with max_steps={policy.max_steps} for {lanes} goal(s) needs "
            f"~{need / 2**30:.1f} GiB, more than a quarter of this machine's "
            f"{_memory() / 2**30:.0f} GiB: lower max_steps or turn history off"
        )


def _solutions(solver, arms, goals, q0, tol, policy, chunk, devices, fallback=True) -> Solution:
    """The driver over a batch (batch first), then the implicit derivative per lane.
    ``fallback``: an arm's error where the driver's overflowed is the distance, here
    (`_scored`); else the caller fills it in (`_finite_errors`, an eager call)."""
    batched = arms.joint_types.ndim == 2
    sg = jax.lax.stop_gradient

    def chunk_fn(arm, args, tol):  # goals (3, size), poses (n, 3, size): lanes-last
        return solve_lanes(solver, arm, args[0], args[1], tol, policy)

    out = map_arms(chunk_fn, sg(arms), (sg(goals), sg(q0)), tol, chunk, devices)
    q, err, steps, result, rounds, hist = out
    # the derivative: implicit function theorem at the solution (`_implicit`), with a
    # relative pseudo-inverse cutoff √eps, above the noise of H in this dtype
    rcond = float(np.sqrt(np.finfo(q.dtype).eps))
    arm_axis = 0 if batched else None
    q = jax.vmap(implicit_solution, in_axes=(0, arm_axis, 0, None))(q, arms, goals, rcond)
    # a model with several (or weighted) effectors: one more FK, read by both the
    # per-effector errors and, where the driver's error overflowed, the distance
    r = _residual(q, arms, goals) if _goal.layout(arms, goals, goals.shape[-1])[2] else None
    if r is not None or fallback:
        err = _scored(err, q, arms, goals, r)
    return Solution(
        q=q,
        error=err,
        effector_errors=err[:, None] if r is None else _effector_errors(r, arms, goals),
        steps=steps,
        result=result,
        converged=result == Result.CONVERGED,
        restarts=rounds,
        history=hist,
    )


def _residual(q: Float[Array, "B n 3"], arms: Arm, goals: Float[Array, "B k"]):
    """r(q; arm, G) per lane, lanes-last (rows, B), by the lanes-last FK (a vmapped FK
    of (3,) rows left a core idle)."""
    L = lanes(arms)
    return _goal.residual(L, goals.T, *chain(L, jnp.moveaxis(q, 0, -1)))


def _distance(q: Float[Array, "B n 3"], arms: Arm, goals: Float[Array, "B k"]):
    """‖r(q; arm, G)‖ per lane (`_norm`)."""
    return _norm(_residual(q, arms, goals))


def _norm(r: Float[Array, "rows B"]) -> Float[Array, " B"]:
    """‖r‖ per lane; where ‖r‖² overflows (|r| ≳ 1e154 in float64), by an exact
    power-of-two scaling (or inf) — finite derivatives on both branches."""
    sq = jnp.sum(r * r, axis=0)
    e = jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)  # finite at 0
    finite = jnp.isfinite(sq)
    s = 2.0 ** -(3 * jnp.finfo(r.dtype).maxexp // 4)
    r_far = jnp.where(finite, 1.0 / s, r)
    far = jnp.sqrt(jnp.sum((r_far * s) ** 2, axis=0)) / s
    return jnp.where(finite, e, far)


def _effector_errors(r: Float[Array, "rows B"], arms, goals) -> Float[Array, "B k"]:
    """Each effector's unweighted error (B, k) from the weighted residual (√c_k r_k),
    past overflow too (`_norm`)."""
    c = jnp.stack([part[-1] for part in _goal.split(lanes(arms), goals.T)])  # (k, B)
    blocks = r.reshape((c.shape[0], -1) + r.shape[1:])  # (k, rows of one, B)
    size = _norm(jnp.moveaxis(blocks, 1, 0))
    return jnp.where(c > 0, size / jnp.sqrt(jnp.where(c > 0, c, 1.0)), 0.0).T


@eqx.filter_custom_jvp
def _scored(err: Float[Array, " B"], q: Float[Array, "B n 3"], arms: Arm, goals, r):
    """The solution's error: the driver's value — its FK already scored the pose, so the
    forward pass runs none — or, where it overflowed, the distance (from ``r``, the
    residual at q where the caller has it, else `_distance`); its derivative is
    `_distance`'s, through q (the implicit solution), the arm and the goal."""
    if r is not None:
        return jnp.where(jnp.isfinite(err), err, _norm(r))
    return jax.lax.cond(
        jnp.all(jnp.isfinite(err)),
        lambda: err,
        lambda: jnp.where(jnp.isfinite(err), err, _distance(q, arms, goals)),
    )


@_scored.def_jvp
def _scored_jvp(primals, tangents):
    err, q, arms, goals, _ = primals
    _, t_q, t_arms, t_goals, _ = tangents
    diff, static, t_diff = arm_tangents(arms, t_arms)
    zeros = lambda x, t: jnp.zeros_like(x) if t is None else t  # noqa: E731 (None: a 0)
    value, d = jax.jvp(
        lambda x, a, g: _distance(x, eqx.combine(a, static), g),
        (q, diff, goals),
        (zeros(q, t_q), t_diff, zeros(goals, t_goals)),
    )
    return jnp.where(jnp.isfinite(err), err, value), d


@eqx.filter_jit
def _solve_batch_jit(
    solver, arms, goals, q0, tol, policy, chunk, devices, fallback=True
) -> Solution:
    TRACES["solve_batch"] = TRACES.get("solve_batch", 0) + 1
    return _solutions(solver, arms, goals, q0, tol, policy, chunk, devices, fallback)


def _solve_one(solver, arm, goal, q0, tol, policy, device, flat, fallback) -> Solution:
    TRACES["solve"] = TRACES.get("solve", 0) + 1
    q0 = arm.default_pose() if q0 is None else arm._padded(q0)
    sol = _solutions(solver, arm, goal[None], q0[None], tol, policy, 1, (device,), fallback)
    sol = jax.tree_util.tree_map(lambda x: x[0], sol)
    return eqx.tree_at(lambda s: s.q, sol, arm.to_flat(sol.q)) if flat else sol


class _Static:
    """`solve`'s static arguments (solver, policy, device, flat, fallback) hashed once: `jax.jit`
    hashes its static arguments on every call, and an equinox Module's hash walks its
    fields in Python."""

    __slots__ = ("args", "_hash")

    def __init__(self, *args):
        self.args = args
        self._hash = hash(args)

    def __hash__(self) -> int:
        return self._hash

    def __eq__(self, other) -> bool:
        return self is other or (isinstance(other, _Static) and self.args == other.args)


def _solve_keyed(key: _Static, treedef, leaves: tuple, goal, q0, tol) -> Solution:
    arm = jax.tree_util.tree_unflatten(treedef, leaves)
    return _solve_one(key.args[0], arm, goal, q0, tol, *key.args[1:])


def _solve_checked(key: _Static, model: _Checked, arm, goal, q0, tol) -> Solution:
    """The compiled call on a checked model's kept leaves (a traced model's its own)."""
    leaves = model.leaves if model.leaves is not None else tuple(jax.tree_util.tree_leaves(arm))
    return _solve_static(key, model.treedef, leaves, goal, q0, tol)


@functools.lru_cache(maxsize=256)
def _tol(tol, dtype: np.dtype) -> np.ndarray:
    """A hashable ``tol`` as the compiled call's argument, made once per dtype."""
    out = np.asarray(tol, dtype)
    out.flags.writeable = False
    return out


_solve_jit = eqx.filter_jit(_solve_one)
_solve_static = jax.jit(_solve_keyed, static_argnums=(0, 1))
#: (solver, options, keywords) of a call → (solver, options, {(flat, eager): key}, policy): all
#: but the input checks of a call whose settings were seen before (hashable ones only)
_KEYS: dict[tuple, tuple] = {}


def _known(solver, options, kwargs: dict) -> tuple:
    """The cached settings of a call like this one (or None) and its cache key (None
    when a setting is unhashable: an array, a traced ``tol``, a list of devices). A
    keyword's type is part of the key: ``max_steps=True`` is refused even after 1."""
    key = (solver, options, tuple(sorted((k, type(v), v) for k, v in kwargs.items())))
    try:
        return _KEYS.get(key), key
    except TypeError:
        return None, None


def solve(
    arm: AbstractModel,
    goal: Float[Array, "3"] | Float[Array, "4 4"],
    q0: Float[Array, "..."] | None = None,
    *,
    solver: "str | AbstractSolver" = DEFAULT_SOLVER,
    options: "Options | None" = None,
    **kwargs,
) -> Solution:
    """IK: q within the joint limits minimising ‖r(q)‖ — for a position goal G (3,)
    r = G − E(q); for a pose goal, a (4, 4) transform [[R_G, G], [0, 1]] of the tip,
    r = [G − E(q); w·log(R_G·R_Eᵀ)] (the orientation error in the world frame, radians,
    weighted by ``orientation_weight`` w; see `_goal`).

    ``q0`` (flat or padded) defaults to `Arm.default_pose` (every joint at the middle of its range);
    a ``q0`` outside the limits is projected onto them. The returned ``q`` is in the
    arm's flat layout (n_dof,) whatever q0's (`solve_batch` answers padded).
    ``solver`` is a solver object or a short name (`SOLVERS`; default `DEFAULT_SOLVER`,
    jaxik's Levenberg–Marquardt).
    The settings are an ``options`` object (`Options`) or its fields as keywords (both:
    the keywords replace the object's fields): ``max_steps``, ``tol``, ``max_restarts``,
    ``copies``, ``patience``, ``history``, ``seed``, ``orientation_weight``; an unknown
    keyword is a ``TypeError``.

    The driver (`_driver`) runs attempt 0 from q0 and, while the error is above tol,
    up to ``max_restarts`` rounds of restarts; the returned q is the best iterate seen and
    always within the limits. Works under jit and vmap; called outside a trace it
    returns once the answer is computed (it reads the error).

    Differentiable: ``q`` and ``error`` carry derivatives with respect to the goal and
    the arm's float parameters (links, axes, limits), by the implicit function theorem
    at the solution (`_implicit`: the minimum-norm derivative for redundant arms, zero
    along a clamped limit direction).
    """
    known, key = _known(solver, options, kwargs)
    if known is None:
        chosen, opts = get_solver(solver), make_options(options, **kwargs)
    else:
        chosen, opts = known[:2]
    goal, qp0, model = _prepare(arm, goal, q0, chosen, opts)
    # an eager call (nothing traced) fills in an overflowed error after the call
    eager = model.leaves is not None and not _traced(goal) and not _traced(qp0)
    if known is not None:  # its tol is hashable (else the settings were not kept)
        check_history(known[3], 1, model.dtype)  # the memory it needs depends on the dtype
        kept = _tol(opts.tol, model.dtype)
        sol = _solve_checked(known[2][model.flat, eager], model, arm, goal, qp0, kept)
    else:
        sol, eager = _solve_new(chosen, opts, key, model, arm, goal, qp0, eager)
    return _finite_errors(sol, arm, goal) if eager else sol


def _solve_new(chosen, opts: Options, key, model: _Checked, arm, goal, qp0, eager: bool):
    """`solve` with settings not seen before: their policy and static keys made (and
    kept under ``key`` where hashable), then the compiled call. Returns the solution
    and whether it is eager (a traced ``tol`` is not)."""
    dtype = model.dtype
    eager = eager and not _traced(opts.tol)
    tol = jnp.asarray(opts.tol, dtype) if _traced(opts.tol) else np.asarray(opts.tol, dtype)
    # (through the class: an equinox Module's bound method is a Module built per access)
    device = jax.local_devices()[0] if opts.devices is None else opts.devices[0]
    policy = Options.policy(opts, chosen)
    check_history(policy, 1, dtype)
    try:  # a hashable solver (no array fields) is static for plain jax.jit: less overhead
        hash(chosen)
    except TypeError:
        return _solve_jit(chosen, arm, goal, qp0, tol, policy, device, model.flat, not eager), eager
    keys = {(f, e): _Static(chosen, policy, device, f, not e) for f in (0, 1) for e in (0, 1)}
    if key is not None:
        if len(_KEYS) > 4096:
            _KEYS.clear()
        _KEYS[key] = (chosen, opts, keys, policy)
    return _solve_checked(keys[model.flat, eager], model, arm, goal, qp0, tol), eager


def solve_batch(
    arms: Arm,
    goals: Float[Array, "batch ..."],
    q0=None,
    *,
    solver: "str | AbstractSolver" = DEFAULT_SOLVER,
    options: "Options | None" = None,
    **kwargs,
) -> Solution:
    """Solve a batch in one compiled call: ``arms`` is one Arm (shared) or a stacked
    batch from `stack_arms` (any code mix; padded q); ``goals`` positions (batch, 3) or
    tip poses (batch, 4, 4), as in `solve`. ``q0`` (batch, n, 3), or flat
    (batch, n_dof) for one arm with a code. Keywords: ``solver`` and the `Options`, as
    in `solve`. Returns a batched `Solution` (q padded). Compiles once per (solver,
    options, `bucket` of the batch size); arm codes and ``tol`` never recompile. Called
    outside a trace it returns once the answer is computed (it reads the errors, as
    `solve` does: `_finite_errors`)."""
    args = prepare_batch(arms, goals, q0, solver=solver, options=options, **kwargs)
    if len(args) == 1:
        return args[0]
    batch = args[2].shape[0]
    size = bucket(batch, args[6])
    eager = not any(map(_traced, jax.tree_util.tree_leaves(args[1:5])))
    sol = _solve_batch_jit(*padded(args, size), not eager)  # type: ignore[call-arg]
    sol = sol if size == batch else first_rows(sol, batch)
    return _finite_errors(sol, args[1], args[2]) if eager else sol


def compile_batch(arms: Arm, goals: Float[Array, "batch 3"], q0=None, **kwargs):
    """Compile `solve_batch` ahead of time for this batch's shapes and options; call
    the result on `prepare_batch`'s output: ``compiled(*prepare_batch(...))``."""
    args = prepare_batch(arms, goals, q0, **kwargs)
    compiled = _solve_batch_jit.lower(*args, False).compile()  # type: ignore[attr-defined]
    return lambda *given: _finite_errors(compiled(*given, False), given[1], given[2])


@eqx.filter_jit
def _distances(q: Float[Array, "B n 3"], arms, goals: Float[Array, "B k"]) -> Float[Array, " B"]:
    return _distance(q, arms, goals)


def _finite_errors(sol: Solution, arms, goals) -> Solution:
    """An eager call's answer with the error where the driver's overflowed (inf: ‖r‖²
    past the dtype's range, a goal ~1e154 away in float64) replaced by the distance
    (`_distance`), in a program of its own compiled only when that happens — so the
    solve's own program carries no second FK (a cold compile's seconds:
    docs/performance.md). A traced call does this inside (`_scored`)."""
    err = np.asarray(sol.error)
    if math.isfinite(float(err)) if err.ndim == 0 else np.isfinite(err).all():
        return sol
    if _goal.layout(arms, goals, goals.shape[-1])[2]:  # weighted effectors: filled in
        return sol  # by the program from its shared FK (`_solutions`); an inf is the distance's
    if err.ndim == 0:  # one goal; a coded arm's q is flat
        q = sol.q if sol.q.ndim == 2 else arms.to_padded(sol.q)
        far = _distances(q[None], arms, goals[None])[0]
    else:
        far = _distances(sol.q, arms, goals)
    fixed = jnp.where(jnp.isfinite(sol.error), sol.error, far)
    return eqx.tree_at(lambda s: (s.error, s.effector_errors), sol, (fixed, fixed[..., None]))
