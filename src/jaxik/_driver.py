"""The one driver: every solver, every entry point (`solve`, `solve_batch`, `follow`,
the viewer's frames), one loop.

**An attempt** (`attempt`) runs a solver's step rule on a batch of lanes, lanes-last
(see `_solver._base`), from given poses, each lane for up to its own step budget. After
every step the driver computes the error ‖G − E(q)‖ itself, keeps each lane's best
iterate and stops a lane on the one rule shared by all solvers:

- ``CONVERGED``: error ≤ tol;
- ``NONFINITE``: the step produced NaN/Inf (the lane keeps its last finite iterate);
- ``STALLED``: ``solver.terminate`` fired, or the error has not halved in ``patience``
  steps (a local minimum, often against a joint limit; an unreachable goal's plateau);
- ``MAX_STEPS``: its budget ran out.

A stopped lane no longer moves, so its result never depends on how long the other lanes
keep the loop running. Its state is the explicit `_Loop` module.

**Restarts** (`solve_lanes`): after attempt 0 from q0, each of ``restarts`` rounds
takes the lanes still above tol — gathered in pages of at most ⌈B/32⌉ lanes, so lanes
that need no restart pay nothing for it — in ``copies`` copies each: copy 0 continues
from the lane's best pose, the others start from random in-limit poses, and the best
copy is kept. The random poses are a fixed sequence (seed, round, copy), the same for
every lane: a lane's result depends on its own goal, arm and q0 only.

**Chunks and devices** (`map_lanes`): a batch runs in chunks of ``chunk`` lanes
(`lax.map`; small chunks keep a step's intermediates in cache), each chunk split over
the devices with `shard_map` along its lanes (on one device too, so that the program is
the same whatever the device count).
"""

import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec as P
from jaxtyping import Array, Bool, Float, Int

from ._arm import Arm
from ._kinematics import Lanes, lanes
from ._limits import project
from ._sample import draws, pose_from_draws
from ._solution import Result
from ._solver import AbstractSolver
from ._solver._base import max_leading

_PROGRESS = 0.5  # an attempt must halve its error every `patience` steps
_PAGE = 32  # a restart page holds at most ⌈B / _PAGE⌉ lanes


def _select(mask: Bool[Array, " B"], new, old):
    return jax.tree_util.tree_map(lambda a, b: jnp.where(mask, a, b), new, old)


class _Loop(eqx.Module):
    """The state of an attempt, one entry per lane (lanes last)."""

    k: Int[Array, ""]  # loop iterations so far (the history row)
    y: Any  # the solver's iterate, not yet evaluated
    state: Any  # the solver's state (its arrays)
    active: Bool[Array, " B"]
    best_q: Float[Array, "n 3 B"]
    best_err: Float[Array, " B"]
    ref: Float[Array, " B"]  # the error the attempt must halve
    since: Int[Array, " B"]  # evaluations since it last did
    steps: Int[Array, " B"]
    result: Int[Array, " B"]
    history: Float[Array, "H B"] | None


def attempt(
    solver: AbstractSolver,
    arm: Lanes,
    goal: Float[Array, "3 B"],
    q: Float[Array, "n 3 B"],
    budget: Int[Array, " B"],
    tol: Float[Array, ""],
    patience: int | Int[Array, ""],
    history: int | None = None,
):
    """Up to ``budget`` steps per lane from ``q`` (projected onto the limits; a lane with
    a negative budget stays idle). Returns
    each lane's best pose, its error, the steps taken, the `Result` code and, with
    ``history`` = H, the error after every step (H + 1 rows, padded after the stop).

    Each iteration evaluates the error at the lane's iterate — from the solver's own
    forward kinematics (`evaluate_and_step`), one FK per step — then stops the lane or
    takes the step; so a lane with budget K is evaluated K + 1 times and the pose it
    ends on is always scored."""
    q = project(arm, q)
    y = solver.from_q(arm, q)
    state, static = eqx.partition(solver.init(arm, goal, y), eqx.is_array)
    dtype = q.dtype
    zero = jnp.zeros_like(budget)
    inf = jnp.full(budget.shape, jnp.inf, dtype)
    loop = _Loop(
        k=jnp.asarray(0),
        y=y,
        state=state,
        active=budget >= 0,
        best_q=q,
        best_err=inf,
        ref=inf,
        since=zero,
        steps=zero,
        result=jnp.full(budget.shape, Result.MAX_STEPS, jnp.int32),
        history=None if history is None else jnp.zeros((history + 1,) + budget.shape, dtype),
    )

    def body(c: _Loop) -> _Loop:
        full = eqx.combine(c.state, static)
        err, y1, full1 = solver.evaluate_and_step(arm, goal, c.y, full)
        q = solver.to_q(arm, c.y)
        live = c.active
        finite = jnp.isfinite(err) & jnp.isfinite(max_leading(jnp.abs(q)))
        converged = finite & (err <= tol)
        better = live & finite & (err < c.best_err)
        improved = finite & (err < c.ref * _PROGRESS)
        since = jnp.where(improved, 0, c.since + 1)
        stalled = (solver.terminate(arm, goal, c.y, full) & (c.k > 0)) | (since > patience)
        stop = live & (converged | ~finite | stalled | (c.steps >= budget))
        reason = jnp.where(
            converged,
            Result.CONVERGED,
            jnp.where(
                ~finite, Result.NONFINITE, jnp.where(stalled, Result.STALLED, Result.MAX_STEPS)
            ),
        )
        take = live & ~stop
        hist = c.history
        if hist is not None:
            before = hist[jnp.maximum(c.k - 1, 0)]
            hist = hist.at[c.k].set(jnp.where(live & finite, err, before))
        return _Loop(
            k=c.k + 1,
            y=_select(take, y1, c.y),
            state=_select(take, eqx.filter(full1, eqx.is_array), c.state),
            active=take,
            best_q=jnp.where(better, q, c.best_q),
            best_err=jnp.where(better, err, c.best_err),
            ref=jnp.where(live & improved, err, c.ref),
            since=jnp.where(live, since, c.since),
            steps=c.steps + take.astype(c.steps.dtype),
            result=jnp.where(stop, reason, c.result).astype(jnp.int32),
            history=hist,
        )

    out = jax.lax.while_loop(lambda c: jnp.any(c.active), body, loop)
    hist = out.history
    if hist is not None:  # rows after the loop's last evaluation repeat it
        last = hist[jnp.maximum(out.k - 1, 0)]
        hist = jnp.where(jnp.arange(hist.shape[0])[:, None] >= out.k, last, hist)
    return out.best_q, out.best_err, out.steps, out.result, hist


def _take(tree, idx):
    """Lanes ``idx`` of every leaf (a leaf with a lane axis of 1 is shared: kept)."""
    return jax.tree_util.tree_map(
        lambda x: x if x.shape[-1] == 1 else jnp.take(x, idx, axis=-1), tree
    )


class Policy(eqx.Module):
    """The driver's static settings (see `_solve.Options`, which checks them)."""

    max_steps: int = eqx.field(static=True)
    restarts: int = eqx.field(static=True)
    copies: int = eqx.field(static=True)
    patience: int = eqx.field(static=True)
    history: bool = eqx.field(static=True)
    seed: int = eqx.field(static=True)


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

    Every attempt runs through one call site on a page of W lanes (so the step is
    compiled once): attempt 0 takes W lanes a page, a restart round W / copies lanes a
    page, each lane in ``copies`` slots."""
    B = goal.shape[-1]
    n = q0.shape[0]
    S = policy.copies
    W = S * max(1, math.ceil(B / _PAGE))  # slots per page
    W = min(W, max(B, S))
    H = policy.max_steps if policy.history else None
    slot = jnp.arange(W, dtype=jnp.int32)
    tile = lambda x: jnp.tile(x, (1,) * (x.ndim - 1) + (-(-W // S),))[..., :W]  # noqa: E731

    def page(r, c):
        q, err, steps, result, rounds, hist, pending = c
        copies = jnp.where(r == 0, 1, S)  # attempt 0: one slot a lane
        (idx,) = jnp.nonzero(pending, size=W, fill_value=B)
        pos = slot // copies  # slot j holds the lane at position j // copies, copy j % copies
        copy = slot % copies
        lane_of_slot = jnp.take(idx, pos)
        valid = (pos < W // copies) & (lane_of_slot < B)
        lane = jnp.minimum(lane_of_slot, B - 1)
        arm_p, goal_p = _take(arm, lane), jnp.take(goal, lane, axis=-1)
        u, d, rr = draws(jax.random.fold_in(jax.random.key(policy.seed), r), n, q.dtype, (S,))
        fresh = pose_from_draws(arm_p, tile(u), tile(d), tile(rr))
        start = jnp.where(copy == 0, jnp.take(q, lane, axis=-1), fresh)
        budget = jnp.where(valid, policy.max_steps, -1).astype(jnp.int32)  # -1: idle slot
        qp, ep, sp, resp, hp = attempt(
            solver, arm_p, goal_p, start, budget, tol, policy.patience, H
        )
        # the best copy of each lane, if better than what the lane has
        ep_valid = jnp.where(valid, ep, jnp.inf)
        # the winning slot of each lane: the smallest error, scattered per lane
        best_e = jnp.full((B + 1,), jnp.inf, ep.dtype).at[jnp.where(valid, lane, B)].min(ep_valid)
        win = valid & (ep_valid <= best_e[lane]) & (ep_valid < jnp.take(err, lane))
        # ties: the first winning slot of a lane
        win_slot = jnp.full((B + 1,), W, jnp.int32).at[jnp.where(win, lane, B)].min(slot)
        win = win & (slot == win_slot[lane])
        into = jnp.where(win, lane, B)
        head = valid & (copy == 0)  # one slot per lane carries the lane's bookkeeping
        at = jnp.where(head, lane, B)
        total = jnp.zeros((B + 1,), jnp.int32).at[jnp.where(valid, lane, B)].add(sp)[:B]
        new_err = err.at[into].set(ep, mode="drop")
        converged_now = new_err <= tol
        # why the lane's continuation (copy 0) stopped, unless it converged now
        res_head = jnp.full((B + 1,), -1, jnp.int32).at[at].set(resp)[:B]
        result = jnp.where(
            res_head >= 0, jnp.where(converged_now, Result.CONVERGED, res_head), result
        ).astype(jnp.int32)
        if hist is not None:  # attempt 0's history, per lane
            hist = jnp.where(r == 0, hist.at[:, at].set(hp, mode="drop"), hist)
        return (
            q.at[..., into].set(qp, mode="drop"),
            new_err,
            steps + total,
            result,
            rounds.at[at].add((r > 0).astype(jnp.int32), mode="drop"),
            hist,
            pending.at[at].set(False, mode="drop"),
        )

    def one_round(r, c):
        q, err, steps, result, rounds, hist = c
        pending = (err > tol) | (r == 0)
        c = jax.lax.while_loop(lambda c: jnp.any(c[-1]), lambda c: page(r, c), c + (pending,))
        return c[:-1]

    zeros = jnp.zeros((B,), jnp.int32)
    inf = jnp.full((B,), jnp.inf, q0.dtype)
    hist0 = None if H is None else jnp.zeros((H + 1, B), q0.dtype)
    init = (q0, inf, zeros, jnp.full((B,), Result.MAX_STEPS, jnp.int32), zeros, hist0)
    return jax.lax.fori_loop(0, policy.restarts + 1, one_round, init)


def map_arms(fn, arms: Arm, lane_args, shared, chunk: int, devices: tuple):
    """`map_lanes` with an arm: ``fn(arm, lane_chunk, shared)`` gets the arm as `Lanes`
    — a stacked batch (B, n, …) travels with its lanes, one arm is shared by all."""
    batched = arms.joint_types.ndim == 2
    fields = (arms.joint_types, arms.axes, arms.links, arms.lower, arms.upper, arms.ball_limit)
    args = (lane_args, fields if batched else None)
    common = (shared, None if batched else lanes(arms))

    def chunk_fn(args, common):
        arm = Lanes(*args[1]) if batched else common[1]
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

    def lanes_last(x):  # (B, …) → (chunks, …, size), the last lane repeated as padding
        if pad:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)])
        return jnp.moveaxis(x.reshape((n_chunks, size) + x.shape[1:]), 1, -1)

    def batch_first(x):  # (chunks, …, size) → (B, …)
        x = jnp.moveaxis(x, -1, 1)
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
    return jax.tree_util.tree_map(batch_first, out)
