"""`solve`: one driver loop for every solver, and its batched, compiled-once form.

The loop (``lax.while_loop``, or ``lax.scan`` with masking for a fixed trip count)
runs ``solver.step`` and after every step computes the error ‖G − E(q)‖ itself,
records it in a fixed-length history and stops on the one rule shared by all solvers:
error ≤ tol (converged), the step budget (max steps), ``solver.terminate`` (stalled),
or a non-finite iterate (the last finite one is kept).

Under ``vmap`` a while-loop runs until its slowest lane stops (finished lanes are
masked), so its cost is that of the slowest member; ``loop="scan"`` always runs
``max_steps`` steps. `solve_batch` jit-compiles one vmapped call per solver and
setting, whatever mix of arm codes the batch holds (the types are data).
"""

from collections.abc import Callable
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from . import _checks as checks
from ._arm import Arm
from ._implicit import implicit_solution
from ._kinematics import end_effector
from ._limits import project
from ._sample import random_pose
from ._solution import Result, Solution
from ._solver import (
    AbstractSolver,
    DampedLeastSquares,
    JacobianTranspose,
    Optimistix,
    PseudoInverse,
    SelectivelyDampedLeastSquares,
)

DEFAULT_TOL = 1e-6
DEFAULT_RESTARTS = 8
_PROGRESS = 0.5  # an attempt must halve its error every `patience` steps
_OPTX_TOL = 1e-9  # optimistix's rtol/atol: a stall test, kept well below DEFAULT_TOL

#: The solvers by their short names (the CLI's names), with jaxik's defaults.
SOLVERS: dict[str, Callable[[], AbstractSolver]] = {
    "jt": lambda: JacobianTranspose(alpha=0.05),
    "jt-buss": lambda: JacobianTranspose(alpha="buss"),
    "pinv": lambda: PseudoInverse(),
    "dls": lambda: DampedLeastSquares(),
    "sdls": lambda: SelectivelyDampedLeastSquares(),
    "lm": lambda: Optimistix(optx.LevenbergMarquardt(rtol=_OPTX_TOL, atol=_OPTX_TOL)),
    # Gauss–Newton and Dogleg solve J δ = −r; planar or degenerate arms make J rank
    # deficient (and padded slots add zero columns), so a minimum-norm SVD solve.
    "gn": lambda: Optimistix(
        optx.GaussNewton(rtol=_OPTX_TOL, atol=_OPTX_TOL, linear_solver=lx.SVD())
    ),
    "dogleg": lambda: Optimistix(
        optx.Dogleg(rtol=_OPTX_TOL, atol=_OPTX_TOL, linear_solver=lx.SVD())
    ),
    "bfgs": lambda: Optimistix(optx.BFGS(rtol=_OPTX_TOL, atol=_OPTX_TOL)),
}


def get_solver(solver: "str | AbstractSolver") -> AbstractSolver:
    """A solver object from itself or its short name (see `SOLVERS`)."""
    if isinstance(solver, AbstractSolver):
        return solver
    if isinstance(solver, str) and solver in SOLVERS:
        return SOLVERS[solver]()
    raise ValueError(f"unknown solver {solver!r}; choose one of {sorted(SOLVERS)}")


def _is_tracer(x) -> bool:
    return isinstance(x, jax.core.Tracer)


def _check_finite(name: str, x: Array) -> Array:
    if not _is_tracer(x):
        if not bool(jnp.all(jnp.isfinite(x))):
            raise ValueError(f"{name} must be finite, got {x}")
        return x
    return eqx.error_if(x, ~jnp.all(jnp.isfinite(x)), f"{name} must be finite")


def _check_settings(
    max_steps: int, tol: float, loop: str, restarts: int, patience: int, adjoint: str
) -> None:
    checks.integer("restarts", restarts, least=0)
    checks.integer("patience", patience)
    checks.integer("max_steps", max_steps)
    checks.number("tol", tol, positive=True)
    if loop not in ("while", "scan"):
        raise ValueError(f"loop must be 'while' or 'scan', got {loop!r}")
    if adjoint not in ("implicit", "unrolled"):
        raise ValueError(f"adjoint must be 'implicit' or 'unrolled', got {adjoint!r}")
    if adjoint == "unrolled" and loop != "scan":
        raise ValueError(
            "adjoint='unrolled' differentiates through the loop: it needs loop='scan' "
            "(a while-loop cannot be reverse-differentiated)"
        )


def _settings(
    solver, max_steps, tol, loop, restarts, patience, adjoint="implicit"
) -> tuple[AbstractSolver, dict]:
    """The solver object and checked settings, the solver's defaults filled in."""
    solver = get_solver(solver)
    max_steps = solver.default_max_steps if max_steps is None else max_steps
    patience = solver.default_patience if patience is None else patience
    _check_settings(max_steps, tol, loop, restarts, patience, adjoint)
    return solver, dict(
        max_steps=max_steps,
        tol=tol,
        loop=loop,
        restarts=restarts,
        patience=patience,
        adjoint=adjoint,
    )


def _error(arm: Arm, goal: Array, q: Array) -> Array:
    return jnp.linalg.norm(goal - end_effector(arm, q))


def start_pose(arm: Arm, q0: Float[Array, "n 3"], attempt) -> Float[Array, "n 3"]:
    """The start of attempt k: q0, then its mirror −q0, then random in-limit poses
    (fixed keys, so a solve is deterministic)."""
    rand = random_pose(jax.random.fold_in(jax.random.key(0), attempt), arm)
    q = jnp.where(attempt == 0, q0, jnp.where(attempt == 1, -q0, rand))
    return project(arm, q)


def _run(
    solver: AbstractSolver,
    arm: Arm,
    goal: Float[Array, "3"],
    q0: Float[Array, "n 3"],
    max_steps: int,
    tol: float,
    loop: str,
    restarts: int,
    patience: int,
):
    """The driver on padded q. Returns (best q, its error, steps, result, history,
    attempts used)."""
    q0 = project(arm, q0)

    def begin(attempt, best_q):
        # the last attempt polishes the best point found so far
        polish = (attempt == restarts) & (attempt > 0)
        pose = jnp.where(polish, best_q, start_pose(arm, q0, attempt))
        y = solver.from_q(arm, pose)
        q = solver.to_q(arm, y)
        # Solver states may hold static parts (optimistix keeps jaxprs there): only
        # the arrays travel through the loop, the rest stays at its first value.
        state, static = eqx.partition(solver.init(arm, goal, y, tol), eqx.is_array)
        return y, q, _error(arm, goal, q), state, static

    y0, q_start, err0, state0, static_state = begin(jnp.asarray(0), q0)
    history0 = jnp.full((max_steps + 1,), err0)
    done0 = err0 <= tol
    result0 = jnp.where(done0, Result.CONVERGED, Result.MAX_STEPS).astype(jnp.int32)
    zero = jnp.asarray(0)
    carry0 = dict(
        k=zero,
        y=y0,
        state=state0,
        done=done0,
        result=result0,
        history=history0,
        best_q=q_start,
        best_err=err0,
        attempt_best=err0,
        attempt_ref=err0,
        since=zero,
        attempt=zero,
    )

    def body(c):
        y1, full_state1 = solver.step(arm, goal, c["y"], eqx.combine(c["state"], static_state))
        state1, _ = eqx.partition(full_state1, eqx.is_array)
        q1 = solver.to_q(arm, y1)
        err1 = _error(arm, goal, q1)
        finite = jnp.isfinite(err1) & jnp.all(jnp.isfinite(q1))
        err1 = jnp.where(finite, err1, c["attempt_best"])
        k1 = c["k"] + 1
        converged = finite & (err1 <= tol)
        improved = finite & (err1 < c["attempt_ref"] * _PROGRESS)
        attempt_ref = jnp.where(improved, err1, c["attempt_ref"])
        since = jnp.where(improved, 0, c["since"] + 1)
        impatient = (since >= patience) & (c["attempt"] < restarts)
        stalled = solver.terminate(arm, goal, y1, full_state1) | impatient
        stuck = (~finite | stalled) & ~converged
        better = finite & (err1 < c["best_err"])
        best_q = jnp.where(better, q1, c["best_q"])
        best_err = jnp.where(better, err1, c["best_err"])
        restart = stuck & (c["attempt"] < restarts) & (k1 < max_steps)
        attempt = c["attempt"] + restart.astype(c["attempt"].dtype)
        y_r, _, err_r, state_r, _ = begin(attempt, best_q)
        pick = lambda a, b: jax.tree_util.tree_map(  # noqa: E731
            lambda u, v: jnp.where(restart, u, v), a, b
        )
        y_next, state_next = pick((y_r, state_r), (y1, state1))
        attempt_best = jnp.where(restart, err_r, jnp.minimum(err1, c["attempt_best"]))
        attempt_ref = jnp.where(restart, err_r, attempt_ref)
        since = jnp.where(restart, 0, since)
        done = converged | (k1 >= max_steps) | (stuck & ~restart)
        result = jnp.where(
            converged,
            Result.CONVERGED,
            jnp.where(
                stuck & ~restart,
                jnp.where(finite, Result.STALLED, Result.NONFINITE),
                Result.MAX_STEPS,
            ),
        ).astype(jnp.int32)
        return dict(
            k=k1,
            y=y_next,
            state=state_next,
            done=done,
            result=result,
            history=c["history"].at[k1].set(err1),
            best_q=best_q,
            best_err=best_err,
            attempt_best=attempt_best,
            attempt_ref=attempt_ref,
            since=since,
            attempt=attempt,
        )

    if loop == "while":
        c = jax.lax.while_loop(lambda c: ~c["done"], body, carry0)
    else:

        def scan_body(c, _):
            new = body(c)
            return jax.tree_util.tree_map(lambda a, b: jnp.where(c["done"], a, b), c, new), None

        c, _ = jax.lax.scan(scan_body, carry0, None, length=max_steps)
    k = c["k"]
    history = jnp.where(jnp.arange(max_steps + 1) > k, c["history"][k], c["history"])
    return c["best_q"], c["best_err"], k, c["result"], history, c["attempt"]


def _prepare(arm: Arm, goal, q0):
    if not isinstance(arm, Arm):
        raise ValueError(f"arm must be a jaxik.Arm, got {type(arm).__name__}")
    goal = jnp.asarray(goal)
    if goal.shape != (3,):
        raise ValueError(f"goal must have shape (3,), got {goal.shape}")
    if not jnp.issubdtype(goal.dtype, jnp.floating):
        goal = goal.astype(arm.dtype)
    if goal.dtype != arm.dtype:
        raise ValueError(f"goal dtype {goal.dtype} does not match the arm's {arm.dtype}")
    goal = _check_finite("goal", goal)
    if q0 is None:
        return goal, arm.default_pose(), arm.code is not None
    q0 = jnp.asarray(q0)
    if jnp.issubdtype(q0.dtype, jnp.floating) and q0.dtype != arm.dtype:
        raise ValueError(f"q0 dtype {q0.dtype} does not match the arm's {arm.dtype}")
    flat = q0.ndim == 1
    qp = arm.to_padded(q0)
    return goal, _check_finite("q0", qp), flat


def solve(
    arm: Arm,
    goal: Float[Array, "3"],
    q0: Float[Array, "..."] | None = None,
    *,
    solver: "str | AbstractSolver" = "lm",
    max_steps: int | None = None,
    tol: float = DEFAULT_TOL,
    loop: Literal["while", "scan"] = "while",
    restarts: int = DEFAULT_RESTARTS,
    patience: int | None = None,
    adjoint: Literal["implicit", "unrolled"] = "implicit",
) -> Solution:
    """Position IK: q within the joint limits minimising ‖G − E(q)‖.

    ``q0`` defaults to `Arm.default_pose` (a bent, non-singular pose) and is projected
    onto the limits. ``solver`` is a solver object or a short name (`SOLVERS`);
    ``max_steps`` (the total budget, restarts included) defaults to the solver's own.

    An attempt that stalls — ``solver.terminate`` fires, or the error has not halved
    within ``patience`` steps (default: the solver's own; a local minimum, often against
    a joint limit) — restarts, up to ``restarts`` times: from −q0 (the other elbow),
    then from random in-limit poses with fixed keys; the last restart instead polishes
    the best point found, with no patience limit (an unreachable goal's error plateaus
    at its distance, and the approach to the closest point can be slow). The returned
    q is the best iterate seen. Compiled once per (solver, settings, arm code); works
    under jit and vmap.

    Differentiable: ``q`` and ``error`` carry derivatives with respect to the goal and
    the arm's float parameters (links, axes, limits). ``adjoint="implicit"`` (default)
    uses the implicit function theorem at the solution (`_implicit`: the minimum-norm
    derivative for redundant arms, zero along a clamped limit direction);
    ``adjoint="unrolled"`` differentiates through every iteration (needs
    ``loop="scan"``).
    """
    solver, settings = _settings(solver, max_steps, tol, loop, restarts, patience, adjoint)
    goal, qp0, flat = _prepare(arm, goal, q0)
    return _solve_jit(solver, arm, goal, qp0, tuple(settings.values()), flat)


@eqx.filter_jit
def _solve_jit(solver, arm, goal, qp0, settings, flat) -> Solution:
    *loop_settings, adjoint = settings
    if adjoint == "implicit":
        no_grad = jax.lax.stop_gradient
        q, err, k, result, history, attempts = _run(
            solver, no_grad(arm), no_grad(goal), no_grad(qp0), *loop_settings
        )
        # the pseudo-inverse cutoff (relative): √eps, above the noise of H in this dtype
        q = implicit_solution(q, arm, goal, float(np.sqrt(np.finfo(q.dtype).eps)))
        r = goal - end_effector(arm, q)
        sq = jnp.sum(r * r)
        e = jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)  # finite at 0
        err = no_grad(err) + (e - no_grad(e))  # the loop's value, the solution's derivative
    else:
        q, err, k, result, history, attempts = _run(solver, arm, goal, qp0, *loop_settings)
    q_out = arm.to_flat(q) if flat else q
    return Solution(
        q=q_out,
        error=err,
        steps=k,
        result=result,
        converged=result == Result.CONVERGED,
        history=history,
        restarts=attempts,
    )


_TRACES: dict[str, int] = {}


def compile_count(name: str = "solve_batch") -> int:
    """How often `solve_batch` has been traced (compiled) in this process."""
    return _TRACES.get(name, 0)


@eqx.filter_jit
def _solve_batch_jit(solver, arm, goals, q0, settings, arm_batched):
    _TRACES["solve_batch"] = _TRACES.get("solve_batch", 0) + 1

    def one(a, g, q):
        return solve(a, g, q, solver=solver, **settings)

    in_axes = (0 if arm_batched else None, 0, 0)
    return jax.vmap(one, in_axes=in_axes)(arm, goals, q0)


def prepare_batch(
    arms: Arm,
    goals: Float[Array, "batch 3"],
    q0: Float[Array, "batch ..."] | None = None,
    *,
    solver: "str | AbstractSolver" = "lm",
    max_steps: int | None = None,
    tol: float = DEFAULT_TOL,
    loop: Literal["while", "scan"] = "while",
    restarts: int = DEFAULT_RESTARTS,
    patience: int | None = None,
    adjoint: Literal["implicit", "unrolled"] = "implicit",
) -> tuple:
    """Check a batch and fill in its defaults: the arguments of the compiled call."""
    solver, settings = _settings(solver, max_steps, tol, loop, restarts, patience, adjoint)
    goals = jnp.asarray(goals)
    if goals.ndim != 2 or goals.shape[1] != 3:
        raise ValueError(f"goals must have shape (batch, 3), got {goals.shape}")
    batch = goals.shape[0]
    arm_batched = arms.joint_types.ndim == 2
    if arm_batched and arms.joint_types.shape[0] != batch:
        raise ValueError(
            f"{arms.joint_types.shape[0]} arms for {batch} goals: give one arm or one per goal"
        )
    if q0 is None:
        if arm_batched:
            q0 = jax.vmap(Arm.default_pose)(arms)
        else:
            q0 = jnp.broadcast_to(arms.default_pose(), (batch, arms.n_joints, 3))
            if arms.code is not None:
                q0 = jax.vmap(arms.to_flat)(q0)
    q0 = jnp.asarray(q0)
    if q0.shape[0] != batch:
        raise ValueError(f"q0 has {q0.shape[0]} rows for {batch} goals")
    return solver, arms, goals, q0, settings, arm_batched


def solve_batch(arms: Arm, goals: Float[Array, "batch 3"], q0=None, **kwargs) -> Solution:
    """Solve a batch in one compiled call: ``arms`` is one Arm (shared) or a stacked
    batch from `stack_arms` (any code mix; padded q). Keywords as in `solve`. Returns a
    batched `Solution`.

    Compiles once per (solver, settings, batch shape); arm codes never recompile.
    """
    return _solve_batch_jit(*prepare_batch(arms, goals, q0, **kwargs))


def compile_batch(arms: Arm, goals: Float[Array, "batch 3"], q0=None, **kwargs):
    """Compile `solve_batch` ahead of time for this batch's shapes and settings; call
    the result on `prepare_batch`'s output: ``compiled(*prepare_batch(...))``."""
    lowered = _solve_batch_jit.lower(*prepare_batch(arms, goals, q0, **kwargs))  # type: ignore[attr-defined]
    return lowered.compile()
