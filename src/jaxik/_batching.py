"""What every batched entry point shares: the batch size it compiles for (`bucket`), the
padding lanes that fill it (`padded`, `grow`, which converge at once), the first rows of
a padded result (`first_rows`), and a count of traces (`compile_count`, for the tests)."""

import functools

import jax
import jax.numpy as jnp

from . import _goal
from ._arm import Arm
from ._kinematics import chain
from ._limits import project

#: How often each compiled entry point was traced in this process, by name.
TRACES: dict[str, int] = {}


def compile_count(name: str = "solve_batch") -> int:
    """How often an entry point (default: the batch driver) has been traced (compiled)
    in this process."""
    return TRACES.get(name, 0)


@functools.partial(jax.jit, static_argnums=1)
def first_rows(sol, batch: int):
    """The first ``batch`` rows of a padded batch's result — a `Solution`, or any pytree
    of batch-first arrays (compiled: eager slicing of its fields cost milliseconds)."""
    return jax.tree_util.tree_map(lambda x: x[:batch], sol)


def bucket(batch: int, chunk: int) -> int:
    """The batch size `solve_batch` compiles for, so that nearby batch sizes share a
    compilation: up to ``chunk``, the next multiple of an eighth of the enclosing power
    of two (at most 12.5% padding: 99 and 100 goals run one program for 112, 10,000 one
    for 10,240); beyond it the next multiple of ``chunk``, which the chunked batch pads
    to anyway. (An eighth, not a power of two: a padding lane costs the driver more than
    its steps; docs/performance.md.)"""
    if batch > chunk:
        return -(-batch // chunk) * chunk
    step = 1 << max((batch - 1).bit_length() - 3, 0)
    return min(-(-batch // step) * step, chunk)


def padded(args: tuple, size: int) -> tuple:
    """`prepare_batch`'s arguments grown to ``size`` lanes (`grow`)."""
    solver, arms, goals, q0, *rest = args
    if size == goals.shape[0]:
        return args
    return (solver, *grow(arms, goals, q0, size), *rest)


def grow(arms: Arm, goals, q0, size: int):
    """Copies of the last arm, each at the last start pose with that pose's own end
    effector (or tip pose) as its goal, so that a padding lane converges at its first
    evaluation and costs no steps. The FK runs in a program of one lane
    (`_padding_lane`), compiled once per model whatever the batch size; what depends on
    the sizes (`_last_rows`, `_append`) is slicing and copying only."""
    extra = size - goals.shape[0]
    batched = arms.joint_types.ndim == 2
    if batched:
        last, q_last, g_last = _last_rows((arms, q0, goals))
    else:
        last, (q_last, g_last) = arms, _last_rows((q0, goals))
    q_last, g_last = _padding_lane(last, q_last, g_last)
    if batched:
        arms = _append(arms, last, extra)
    goals, q0 = _append((goals, q0), (g_last, q_last), extra)
    return arms, goals, q0


@jax.jit
def _last_rows(tree):
    return jax.tree_util.tree_map(lambda x: x[-1], tree)


@jax.jit
def _padding_lane(arm: Arm, q, goal):
    """A padding lane's start (q projected onto the limits) and its goal: where q puts
    the effector (or tip pose)."""
    TRACES["padding lane"] = TRACES.get("padding lane", 0) + 1
    q = project(arm, q)
    ps, Rs = chain(arm, q)
    return q, _goal.of_pose(arm, ps, Rs, goal)


@functools.partial(jax.jit, static_argnums=2)
def _append(tree, rows, extra: int):
    return jax.tree_util.tree_map(lambda x, r: append_copies(x, r, extra), tree, rows)


def append_copies(x, row, extra: int):
    """``x`` (batch first) with ``extra`` copies of ``row`` after it: batch padding."""
    return jnp.concatenate([x, jnp.broadcast_to(row, (extra,) + row.shape)])
