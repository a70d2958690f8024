"""The one driver: every solver, every entry point (`solve`, `solve_batch`, `follow`,
the viewer's frames), one loop.

**An attempt** (`attempt`) runs a solver's step rule on a batch of lanes, lanes-last
(see `_solver._base`), from given poses, each lane for up to its own step budget. After
every step the driver computes the error ‖G − E(q)‖ itself, keeps each lane's best
iterate and stops a lane on the one rule shared by all solvers:

- ``CONVERGED``: error ≤ tol (an attempt goes on to tol less the FK's rounding,
  `_target`, while its budget lasts, so that an independent FK agrees) — and where the
  model has a posture term, once the solver says its pose has settled (`settled`):
  until then the lane steps on, each later iterate within the target kept;
- ``NONFINITE``: the step produced NaN/Inf (the lane keeps its last finite iterate);
- ``STALLED``: ``solver.terminate`` fired, or the error has not halved in ``patience``
  steps (a local minimum, often against a joint limit; an unreachable goal's plateau);
- ``MAX_STEPS``: its budget ran out.

A stopped lane no longer moves, so its result never depends on how long the other lanes
keep the loop running. Its state is the explicit `_Loop` module.

**Rounds and slots** (`solve_lanes`): attempt 0 runs every lane from q0; each of
``max_restarts`` rounds after it takes the lanes still above their target (`_target`: a
lane that stalled between it and tol is restarted too) in copies, round r in
min(``copies``, 2^r) (`round_copies`: 2, 4, 8, …; a lane still going — its best copy ran
out of steps having halved its error in its last 3 evaluations, `_GOING` — in the last
round's, 1, 2, 4, …):
copy 0 continues from the lane's best pose, the others start from random in-limit poses
(drawn per seed, round, copy and the lane's goal: `_sample.counter_draws`), and the best
copy is kept. A round's (lane, copy) items stream through `_SLOTS` slots stepped
together: a slot whose attempt stops hands its result in, and free slots take the next
items, so a batch costs the steps its lanes take (lanes that need no restart pay nothing
for them, and a slow lane does not hold up the rest). A lane's result depends on its own
goal, arm and q0 only.

**Chunks and devices** (`map_lanes`): a batch runs in chunks of ``chunk`` lanes
(`lax.map`), each chunk split over the devices with `shard_map` along its lanes when
there are several — also the devices of other processes (`jax.distributed`): every
process then gets the whole result.
"""

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec as P
from jaxtyping import Array, Bool, Float, Int

from ._kernel import one_kernel
from ._kinematics import Lanes, lanes, tree
from ._limits import project
from ._sample import counter_draws, pose_from_draws
from ._solution import Result
from ._solver import AbstractSolver
from ._solver._base import max_leading

_PROGRESS = 0.5  # an attempt must halve its error every `patience` steps
#: a lane whose best copy ran out of steps having halved its error within this many
#: evaluations is still going: its next round starts fewer copies (`solve_lanes`)
_GOING = 2
_SLOTS = 128  # lanes stepped together (fewer for a smaller batch): docs/performance.md
#: the free slots take the next items once at most this share of the slots is busy
_REFILL = (3, 4)


def _select(mask: Bool[Array, " B"], new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(mask, a, b), new, old)


class _Loop(eqx.Module):
    """The state of an attempt, one entry per lane (lanes last)."""

    k: Int[Array, " B"]  # evaluations so far (the history row)
    y: Any  # the solver's iterate, not yet evaluated
    state: Any  # the solver's state (its arrays)
    active: Bool[Array, " B"]
    best_q: Float[Array, "n 3 B"]
    best_err: Float[Array, " B"]
    ref: Float[Array, " B"]  # the error the attempt must halve
    since: Int[Array, " B"]  # evaluations since it last did
    steps: Int[Array, " B"]
    result: Int[Array, " B"]
    target: Float[Array, " B"]  # the error the attempt stops at (`_target`)
    prev: Float[Array, " B"]  # the error at the last evaluation (inf: none yet)
    budget: Int[Array, " B"]
    #: With a history: the error recorded for the last evaluation (row k − 1), which a
    #: non-finite one repeats; the rows themselves are written per lane (`solve_lanes`).
    last: Float[Array, " B"] | None


def _target(goal: Float[Array, "3 B"], tol: Float[Array, ""]) -> Float[Array, " B"]:
    """The error an attempt stops at: tol less the rounding of an FK in this dtype,
    4·eps·(1 + |G|), at most half of tol — so that the pose it returns is within tol in
    an FK it did not compute too (float32: ~5e-7 for tol 1e-6; float64: tol)."""
    eps = jnp.finfo(goal.dtype).eps
    size = jnp.sqrt(goal[0] * goal[0] + goal[1] * goal[1] + goal[2] * goal[2])
    return tol - jnp.minimum(tol / 2, 4 * eps * (1 + size))


def _start(
    solver, arm, goal, q, budget, tol, history: bool = False, carried=None, inside: bool = False
):
    """A fresh attempt from ``q`` (projected, unless the caller says it is ``inside``
    the limits already) with these budgets (−1: an idle lane) — resumed from what a
    tracking frame handed on, if ``carried`` — and returns its `_Loop` (arrays) and the
    solver state's static part."""
    q = q if inside else project(arm, q)
    y = solver.from_q(arm, q)
    first = solver.init(arm, goal, y) if carried is None else solver.resume(arm, goal, y, carried)
    state, static = eqx.partition(first, eqx.is_array)
    zero = jnp.zeros_like(budget)
    inf = jnp.full(budget.shape, jnp.inf, q.dtype)
    loop = _Loop(
        k=zero,
        y=y,
        state=state,
        active=budget >= 0,
        best_q=q,
        best_err=inf,
        ref=inf,
        since=zero,
        steps=zero,
        result=jnp.full(budget.shape, Result.MAX_STEPS, jnp.int32),
        target=_target(goal, tol),
        prev=inf,
        budget=budget,
        last=jnp.zeros(budget.shape, q.dtype) if history else None,
    )
    return loop, static


def _advance(solver, arm, goal, c: _Loop, static, tol, patience) -> _Loop:
    """One iteration of every live lane: evaluate the error at its iterate (from the
    solver's own FK), then stop the lane (the rule in the module docstring) or step."""
    full = eqx.combine(c.state, static)
    if arm.posture is not None:  # goals first: a step pulls from a pose within the target
        arm = eqx.tree_at(lambda a: a.pull_below, arm, c.target, is_leaf=lambda x: x is None)
    err, y1, full1 = solver.step(arm, goal, c.y, full)
    q = solver.to_q(arm, c.y)
    live = c.active
    finite = jnp.isfinite(err) & jnp.isfinite(max_leading(jnp.abs(q)))
    converged = finite & (err <= tol)
    reached = finite & (err <= c.target)
    better = live & finite & (err < c.best_err)
    improved = finite & (err < c.ref * _PROGRESS)
    unmoved = solver.terminate(arm, goal, c.y, full) & (c.k > 0)
    done = reached
    if arm.posture is not None:
        # Within the target a later iterate is better (the posture settles after the
        # goals). The last step was a pull when the pose before was within the target:
        # the lane stops once a pull moved the joints no more than the solver allows
        # (`AbstractSolver.settled`) — or, above the target, on the usual rules, the
        # error's progress counted from the last pose within it.
        pulled = c.prev <= c.target
        better = better | (live & reached & (c.best_err <= c.target))
        done = reached & pulled & solver.settled(arm, c.y, full, tol)
        improved = improved | reached
        unmoved = unmoved & (~reached | pulled)
    since = jnp.where(improved, 0, c.since + 1)
    stalled = unmoved | (since > patience)
    stop = live & (done | ~finite | stalled | (c.steps >= c.budget))
    reason = jnp.where(
        converged,
        Result.CONVERGED,
        jnp.where(~finite, Result.NONFINITE, jnp.where(stalled, Result.STALLED, Result.MAX_STEPS)),
    )
    take = live & ~stop
    last = c.last  # row k of a history: the error after k steps (a NaN repeats row k − 1)
    if last is not None:
        last = jnp.where(live, jnp.where(finite, err, last), last)
    return eqx.tree_at(
        lambda c: (
            c.k,
            c.y,
            c.state,
            c.active,
            c.best_q,
            c.best_err,
            c.ref,
            c.since,
            c.steps,
            c.result,
            c.prev,
            c.last,
        ),  # fmt: skip
        c,
        (
            c.k + live.astype(c.k.dtype),
            _select(take, y1, c.y),
            _select(take, eqx.filter(full1, eqx.is_array), c.state),
            take,
            jnp.where(better, q, c.best_q),
            jnp.where(better, err, c.best_err),
            jnp.where(live & improved, err, c.ref),
            jnp.where(live, since, c.since),
            c.steps + take.astype(c.steps.dtype),
            jnp.where(stop, reason, c.result).astype(jnp.int32),
            jnp.where(live, err, c.prev),
            last,
        ),
        is_leaf=lambda x: x is None,
    )


def _loop(cond, body, init, lanes: int):
    """``lax.while_loop(cond, body, init)`` over ``lanes`` lanes; one lane's as one
    XLA:CPU kernel (`_kernel`: its ~100 tiny fusions a step cost more to run one by one
    than their arithmetic)."""
    run = lambda init: jax.lax.while_loop(cond, body, init)  # noqa: E731
    return one_kernel(run, init) if lanes == 1 else run(init)


def attempt(
    solver: AbstractSolver,
    arm: Lanes,
    goal: Float[Array, "3 B"],
    q: Float[Array, "n 3 B"],
    budget: Int[Array, " B"],
    tol: Float[Array, ""],
    patience: int | Int[Array, ""],
    carried: Any = None,
):
    """Up to ``budget`` steps per lane from ``q`` (projected onto the limits; a lane with
    a negative budget stays idle), from a fresh solver state or, given ``carried``, one
    resumed from the last attempt's (`AbstractSolver.resume`, for tracking). Returns
    each lane's best pose, its error, the steps taken, the `Result` code and what the
    final state hands on (`AbstractSolver.carry`).

    Each iteration evaluates the error at the lane's iterate — from the solver's own
    forward kinematics (`AbstractSolver.step`), one FK per step — then stops the lane or
    takes the step; so a lane with budget K is evaluated K + 1 times and the pose it
    ends on is always scored."""
    loop, static = _start(solver, arm, goal, q, budget, tol, carried=carried)
    out = _loop(
        lambda c: jnp.any(c.active),
        lambda c: _advance(solver, arm, goal, c, static, tol, patience),
        loop,
        budget.shape[-1],
    )
    handed = solver.carry(eqx.combine(out.state, static))
    return out.best_q, out.best_err, out.steps, out.result, handed


def _take(tree, idx):
    """Lanes ``idx`` of every leaf (a leaf with a lane axis of 1 is shared: kept)."""
    return jax.tree_util.tree_map(
        lambda x: x if x.shape[-1] == 1 else jnp.take(x, idx, axis=-1), tree
    )


class Policy(eqx.Module):
    """The driver's static settings (see `_solve.Options`, which checks them)."""

    max_steps: int = eqx.field(static=True)
    max_restarts: int = eqx.field(static=True)
    copies: int = eqx.field(static=True)
    patience: int = eqx.field(static=True)
    history: bool = eqx.field(static=True)
    seed: int = eqx.field(static=True)


def round_copies(r: Int[Array, ""], copies: int) -> Int[Array, ""]:
    """The copies of each pending lane in round r: min(copies, 2^r) — 1 in attempt 0,
    then 2, 4, 8, … up to ``copies``. Most lanes that need a restart converge from
    their first random start, so the wide rounds are spent on the few hard lanes only
    (HHH, float32, 10,000 goals: 12.3 → 8.0 steps a solve at the same success)."""
    return jnp.minimum(jnp.left_shift(1, jnp.minimum(r, 30)), copies).astype(jnp.int32)


def _fresh(
    arm: Lanes, seed: int, r: Int[Array, ""], copy: Int[Array, " W"], goal: Float[Array, "m W"]
) -> Float[Array, "n 3 W"]:
    """Random in-limit poses, one per slot, drawn from (seed, round r, its copy, its
    lane's goal): a lane's starts depend on nothing else."""
    draws = counter_draws(seed, r, copy, goal, arm.joint_types.shape[0], arm.axes.dtype)
    return pose_from_draws(arm, *draws)


class _Lanes(eqx.Module):
    """What the driver keeps per lane (B) across attempts."""

    q: Float[Array, "n 3 B"]
    err: Float[Array, " B"]
    steps: Int[Array, " B"]
    result: Int[Array, " B"]
    rounds: Int[Array, " B"]
    #: Attempt 0's error after every step (H + 1 rows), written a row a tick, and how
    #: many rows each lane wrote (rows after them repeat the last, filled in at the end).
    history: Float[Array, "H B"] | None
    rows: Int[Array, " B"] | None
    copy: Int[Array, " B"]  # the copy that gave this round's best (−1: an earlier round)
    going: Bool[Array, " B"]  # this round's best copy ran out of steps while still halving


class _Queue(eqx.Module):
    """A round's items, (lane, copy) pairs: first the lanes still going (`_GOING`), each
    in the last round's number of copies, then the others in this round's
    (`round_copies`); a lane's copies in order."""

    lanes: Int[Array, " B"]  # the pending lanes, those still going first, then B (none)
    going: Int[Array, ""]  # how many are still going
    copies: tuple[Int[Array, ""], Int[Array, ""]]  # a going lane's, another's
    total: Int[Array, ""]

    @classmethod
    def of(cls, pending: Bool[Array, " B"], going: Bool[Array, " B"], r, most: int):
        """Round r's queue; ``most`` caps a lane's copies (`Policy.copies`)."""
        B = pending.shape[0]
        mine = (round_copies(jnp.maximum(r - 1, 0), most), round_copies(r, most))
        going = pending & going
        n = jnp.sum(going, dtype=jnp.int32)
        total = n * mine[0] + (jnp.sum(pending, dtype=jnp.int32) - n) * mine[1]
        # one pass over both masks: index i < B is going lane i, B + i the other lane i
        both = jnp.concatenate([going, pending & ~going])
        at = jnp.nonzero(both, size=B, fill_value=2 * B)[0].astype(jnp.int32)
        return cls(jnp.where(at < 2 * B, at % B, B), n, mine, total)

    def at(self, item: Int[Array, " W"]) -> tuple[Int[Array, " W"], Int[Array, " W"]]:
        """The (lane, copy) of each queue item (< total)."""
        split = self.going * self.copies[0]
        first = item < split
        j = jnp.where(first, item, item - split)
        n = jnp.where(first, *self.copies)
        pos = jnp.where(first, 0, self.going) + j // n
        return self.lanes[jnp.minimum(pos, self.lanes.shape[0] - 1)], j % n


class _Slots(eqx.Module):
    """The W slots a round steps together: each works on one (lane, copy) at a time."""

    loop: _Loop
    lane: Int[Array, " W"]  # B: none
    copy: Int[Array, " W"]
    arm: Lanes
    goal: Float[Array, "3 W"]
    head: Int[Array, ""]  # the next item of the round's queue


def solve_lanes(
    solver: AbstractSolver,
    arm: Lanes,
    goal: Float[Array, "3 B"],
    q0: Float[Array, "n 3 B"],
    tol: Float[Array, ""],
    policy: Policy,
):
    """Attempt 0 from q0, then the restart rounds (module docstring). Returns the best
    pose, its error, the steps spent on each lane (all attempts and copies), the result
    code, the restart rounds each lane took part in, and attempt 0's history (or None).

    A round's work is a queue (`_Queue`): its pending lanes × their copies
    (`round_copies`: 1 in attempt 0, then 2, 4, … up to ``copies``; a lane still going,
    the last round's number), in that order. W slots step together (one
    compiled step for every attempt); a slot whose attempt stops hands its result to its
    lane, and when at most 3/4 of the slots are busy (`_REFILL`) the free ones take the
    next items of the queue. So a batch costs the steps its lanes take, not W × its
    slowest lane's.
    A lane's result never depends on the others: each copy starts from what the lane had
    when the round began (copy 0 is always taken before the lane's other copies), and
    ties between copies go to the lower copy."""
    B = goal.shape[-1]
    S = policy.copies
    aim = _target(goal, tol)  # a lane stopped above it (stalled, budget) is restarted
    W = min(_SLOTS, B)
    H = policy.max_steps if policy.history else None
    patience = policy.patience

    def load(r, queue: _Queue, lanes: _Lanes, s: _Slots, static) -> _Slots:
        """The free slots take the next items of the round's queue."""
        free = ~s.loop.active
        item = s.head + jnp.cumsum(free, dtype=jnp.int32) - 1
        new = free & (item < queue.total)
        lane, copy = queue.at(item)
        lane = jnp.where(new, lane, B)
        safe = jnp.minimum(lane, B - 1)
        arm_s, goal_s = _take(arm, safe), jnp.take(goal, safe, axis=-1)
        begun = jnp.take(lanes.q, safe, axis=-1)
        # attempt 0 has copy 0 only; a lane's pose is inside its limits (q0 projected
        # once, then its best iterates), so only the random starts are projected here
        start = jax.lax.cond(
            r == 0,
            lambda: begun,
            lambda: jnp.where(
                copy == 0, begun, project(arm_s, _fresh(arm_s, policy.seed, r, copy, goal_s))
            ),
        )
        budget = jnp.where(new, policy.max_steps, -1).astype(jnp.int32)
        fresh, _ = _start(solver, arm_s, goal_s, start, budget, tol, H is not None, inside=True)
        shared = lambda x, y: x if x.shape[-1] == 1 else jnp.where(new, x, y)  # noqa: E731
        return _Slots(
            loop=_select(new, fresh, s.loop),
            lane=jnp.where(new, lane, s.lane),
            copy=jnp.where(new, copy, s.copy),
            arm=jax.tree_util.tree_map(shared, arm_s, s.arm),
            goal=jnp.where(new, goal_s, s.goal),
            head=s.head + jnp.sum(new, dtype=jnp.int32),
        )

    def hand_in(r, lanes: _Lanes, s: _Slots, done) -> _Lanes:
        """The slots whose attempts stopped give their results to their lanes."""
        lane = jnp.where(done, s.lane, B)
        e = jnp.where(done, s.loop.best_err, jnp.inf)
        # each lane's best copy among these: the smallest error, then the lower copy
        best_e = jnp.full((B + 1,), jnp.inf, e.dtype).at[lane].min(e)
        top = done & (e == best_e[lane])
        best_c = jnp.full((B + 1,), S, jnp.int32).at[jnp.where(top, lane, B)].min(s.copy)
        top = top & (s.copy == best_c[lane])
        held_e = jnp.take(lanes.err, jnp.minimum(lane, B - 1))
        held_c = jnp.take(lanes.copy, jnp.minimum(lane, B - 1))
        win = top & ((e < held_e) | ((e == held_e) & (s.copy < held_c)))
        into = jnp.where(win, lane, B)
        err = lanes.err.at[into].set(e, mode="drop")
        head = done & (s.copy == 0)  # copy 0 carries the lane's bookkeeping
        at = jnp.where(head, lane, B)
        result = lanes.result.at[at].set(s.loop.result, mode="drop")
        ok = done & (jnp.take(err, jnp.minimum(lane, B - 1)) <= tol)
        result = result.at[jnp.where(ok, lane, B)].set(Result.CONVERGED, mode="drop")
        rows = lanes.rows
        if rows is not None:  # attempt 0's rows written
            rows = rows.at[jnp.where(r == 0, at, B)].set(s.loop.k, mode="drop")
        return _Lanes(
            q=lanes.q.at[..., into].set(s.loop.best_q, mode="drop"),
            err=err,
            steps=lanes.steps.at[lane].add(s.loop.steps, mode="drop"),
            result=result,
            rounds=lanes.rounds.at[at].add((r > 0).astype(jnp.int32), mode="drop"),
            history=lanes.history,
            rows=rows,
            copy=lanes.copy.at[into].set(s.copy, mode="drop"),
            going=lanes.going.at[into].set(
                (s.loop.result == Result.MAX_STEPS) & (s.loop.since <= _GOING), mode="drop"
            ),
        )

    def one_round(c):
        r, lanes = c
        pending = (lanes.err > aim) | (r == 0)
        queue = _Queue.of(pending, lanes.going, r, S)
        fresh = (jnp.full((B,), -1, jnp.int32), jnp.zeros_like(pending))
        lanes = eqx.tree_at(lambda x: (x.copy, x.going), lanes, fresh)
        none = jnp.full((W,), -1, jnp.int32)
        # idle slots: a zero `_Loop` of the right structure (its start is never run)
        idle, static = eqx.filter_eval_shape(
            _start,
            solver,
            _take(arm, none * 0),
            goal[:, :W],
            lanes.q[..., :W],
            none,
            tol,
            H is not None,
        )
        idle = jax.tree_util.tree_map(lambda x: jnp.zeros(x.shape, x.dtype), idle)
        slots = _Slots(
            loop=idle,
            lane=jnp.full((W,), B, jnp.int32),
            copy=jnp.zeros((W,), jnp.int32),
            arm=_take(arm, jnp.zeros((W,), jnp.int32)),
            goal=jnp.take(goal, jnp.zeros((W,), jnp.int32), axis=-1),
            head=jnp.asarray(0, jnp.int32),
        )

        def tick(c):
            lanes, s = c
            busy = jnp.sum(s.loop.active, dtype=jnp.int32)
            s = jax.lax.cond(
                (s.head < queue.total) & (_REFILL[1] * busy <= _REFILL[0] * W),
                lambda s: load(r, queue, lanes, s, static),
                lambda s: s,
                s,
            )
            was = s.loop.active
            loop = _advance(solver, s.arm, s.goal, s.loop, static, tol, patience)
            if H is not None:  # attempt 0's row k of every live slot: O(W) a tick
                col = jnp.where(was & (r == 0), s.lane, B)
                hist = lanes.history.at[jnp.minimum(s.loop.k, H), col].set(loop.last, mode="drop")
                lanes = eqx.tree_at(lambda x: x.history, lanes, hist)
            s = eqx.tree_at(lambda s: s.loop, s, loop)
            return hand_in(r, lanes, s, was & ~loop.active), s

        lanes, _ = _loop(
            lambda c: jnp.any(c[1].loop.active) | (c[1].head < queue.total), tick, (lanes, slots), W
        )
        return r + 1, lanes

    zeros = jnp.zeros((B,), jnp.int32)
    lanes = _Lanes(
        q=project(arm, q0),
        err=jnp.full((B,), jnp.inf, q0.dtype),
        steps=zeros,
        result=jnp.full((B,), Result.MAX_STEPS, jnp.int32),
        rounds=zeros,
        history=None if H is None else jnp.zeros((H + 1, B), q0.dtype),
        rows=None if H is None else zeros,
        copy=zeros,
        going=zeros > 0,
    )

    def more(c):  # rounds stop as soon as every lane is at its target
        return (c[0] == 0) | ((c[0] <= policy.max_restarts) & jnp.any(c[1].err > aim))

    _, out = jax.lax.while_loop(more, one_round, (jnp.asarray(0, jnp.int32), lanes))
    hist, rows = out.history, out.rows
    if hist is not None and rows is not None and H is not None:  # rows after a stop repeat
        last = jnp.take_along_axis(hist, jnp.maximum(rows - 1, 0)[None], axis=0)
        hist = jnp.where(jnp.arange(H + 1)[:, None] >= rows, last, hist)
    return out.q, out.err, out.steps, out.result, out.rounds, hist


def map_arms(fn, arms, lane_args, shared, chunk: int, devices: tuple):
    """`map_lanes` with a model: ``fn(arm, lane_chunk, shared)`` gets it as `Lanes` —
    a stacked batch (B, n, …) travels with its lanes, one model is shared by all."""
    batched = arms.joint_types.ndim == 2
    view = tree(arms)
    arrays, static = eqx.partition(view, eqx.is_array)
    args = (lane_args, arrays if batched else None)
    common = (shared, None if batched else lanes(view))

    def chunk_fn(args, common):
        arm = eqx.combine(args[1], static) if batched else common[1]
        return fn(arm, args[0], common[0])

    batch = jax.tree_util.tree_leaves(lane_args)[0].shape[0]
    return map_lanes(chunk_fn, args, common, batch, chunk, devices)


def map_lanes(fn, lane_args, shared, batch: int, chunk: int, devices: tuple):
    """``fn(lane_chunk, shared)`` over a batch: ``lane_args`` is a pytree of arrays with
    the batch first (B, …); ``fn`` gets each chunk lanes-last (…, size) and returns
    lanes-last arrays; the result comes back batch-first. ``shared`` goes to every
    chunk and device whole."""
    ndev = len(devices)
    size = -(-min(chunk, batch) // ndev) * ndev  # a multiple of the device count
    n_chunks = -(-batch // size)
    pad = n_chunks * size - batch

    def deal(x, forward: bool):
        """A chunk's lanes dealt round the devices (lane j to device j mod ndev) and
        back: a batch sorted by code or difficulty (the sweep's, `mixed_batch`'s) then
        splits evenly instead of leaving one device with the slow half."""
        if ndev == 1:
            return x
        first, second = (size // ndev, ndev) if forward else (ndev, size // ndev)
        x = x.reshape((n_chunks, first, second) + x.shape[2:])
        return jnp.swapaxes(x, 1, 2).reshape((n_chunks, size) + x.shape[3:])

    def lanes_last(x):  # (B, …) → (chunks, …, size), the last lane repeated as padding
        if pad:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)])
        x = deal(x.reshape((n_chunks, size) + x.shape[1:]), True)
        return jnp.moveaxis(x, 1, -1)

    def batch_first(x):  # (chunks, …, size) → (B, …)
        x = deal(jnp.moveaxis(x, -1, 1), False)
        return x.reshape((n_chunks * size,) + x.shape[2:])[:batch]

    chunks = jax.tree_util.tree_map(lanes_last, lane_args)
    if ndev == 1:  # no mesh needed (and lineax, inside optimistix, fails under one)
        out = jax.lax.map(lambda c: fn(c, shared), chunks)
        return jax.tree_util.tree_map(batch_first, out)
    mesh = Mesh(np.asarray(devices), ("b",))
    lane_spec = lambda x: P(*([None] * (x.ndim - 1) + ["b"]))  # noqa: E731
    in_specs = (
        jax.tree_util.tree_map(lambda x: lane_spec(x[0]), chunks),
        jax.tree_util.tree_map(lambda x: P(), shared),
    )
    out_struct = jax.eval_shape(fn, jax.tree_util.tree_map(lambda x: x[0], chunks), shared)
    out_specs = jax.tree_util.tree_map(lane_spec, out_struct)
    # check_vma=False: loop carries start from constants (zeros, budgets) that do not
    # vary along the mesh, while their updates do; every lane is independent anyway
    sharded = jax.shard_map(fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs, check_vma=False)
    out = jax.lax.map(lambda c: sharded(c, shared), chunks)
    # every process gets the whole result (in one process this is XLA's own choice)
    whole = NamedSharding(mesh, P())
    return jax.tree_util.tree_map(
        lambda x: jax.lax.with_sharding_constraint(batch_first(x), whole), out
    )
