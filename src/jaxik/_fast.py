"""`fast_solve`: a lean, batch-minor damped-least-squares path for throughput.

The general driver (`solve_batch`) records a history, checks restarts every step and
evaluates FK twice per step; that is right for comparing solvers, not for speed. Here
one step is: FK (keeping each joint's frame), the analytic cross-product Jacobian, a
damped step Jᵀ(JJᵀ + λ²I)⁻¹e with λ² = μ‖e‖² (Levenberg–Marquardt damping that vanishes
at the goal) solved in closed form, a one-pass active set at box limits, a step cap,
ball joints moved by ω + J_l(ω)⁻¹δ (composition to first order, reusing the FK's trig)
and projection. It is written on *batch-minor* arrays — every quantity has the batch as
its last axis and every small sum is spelled out as adds of slices (XLA's CPU
reductions over short non-minor axes are many times slower) — so that XLA fuses a step
into vectorised loops over the batch instead of many tiny matrix ops per lane.

Rounds: round 0 takes every lane from q0; then each of ``rounds`` rounds gathers the
lanes still above ``tol`` (at most ``budget`` of the chunk) into ``starts`` copies each —
copy 0 continues from the lane's best pose, the others restart from random in-limit
poses keyed by (seed, lane, round, copy) — and keeps the best copy. A lane stops moving
once within ``tol``, so its result does not depend on the other lanes. Chunks of the
batch go through `lax.map`, each chunk sharded over the CPU devices with `shard_map`.

The kinematics here are checked against `frames` and `analytic_jacobian` in the tests.
"""

import functools
import math
import operator
from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, PartitionSpec as P
from jaxtyping import Array, Float

from . import _checks as checks
from ._arm import BALL, HINGE, PRISMATIC, Arm
from ._solution import Result, Solution


class _Lanes(eqx.Module):
    """An arm batch with the batch as the last axis: (n, B), (n, 3, B), …"""

    types: Array
    axes: Array
    links: Array
    lower: Array
    upper: Array
    ball_limit: Array


def _soa(arms: Arm, batch: int) -> _Lanes:
    def t(x, trailing):
        x = jnp.asarray(x)
        if x.ndim == trailing:  # one shared arm
            x = jnp.broadcast_to(x, (batch,) + x.shape)
        return jnp.moveaxis(x, 0, -1)

    return _Lanes(
        types=t(arms.joint_types, 1),
        axes=t(arms.axes, 2),
        links=t(arms.links, 2),
        lower=t(arms.lower, 2),
        upper=t(arms.upper, 2),
        ball_limit=t(arms.ball_limit, 1),
    )


# -- batch-minor 3-vector and 3×3 algebra (vectors (3, B), matrices (3, 3, B)) ----------
# Sums over the small axes are written as adds of slices: XLA's CPU reductions over a
# non-minor axis of length 3 are many times slower than the same adds, fused.
def _sum_leading(x):
    """Sum over axis 0 by adding its slices."""
    return functools.reduce(operator.add, [x[i] for i in range(x.shape[0])])


def _mm(A, B):
    return _sum_leading(jnp.moveaxis(A[:, :, None] * B[None, :, :], 1, 0))


def _mv(A, v):
    return _sum_leading(jnp.moveaxis(A * v[None], 1, 0))


def _mtv(A, v):
    return _sum_leading(A * v[:, None])


def _cross(a, b):
    return jnp.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def _dot(a, b):
    return _sum_leading(a * b)


def _exp(w):
    """Rodrigues, batch-minor, with the small-angle series. Also returns the
    coefficients a = sin θ/θ, b = (1 − cos θ)/θ² and θ² (reused by `_log_step`)."""
    dtype = w.dtype
    th2 = _dot(w, w)
    small = th2 < (1e-4 if dtype == jnp.float32 else 1e-8)
    safe = jnp.where(small, 1.0, th2)
    th = jnp.sqrt(safe)
    a = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    b = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / safe)
    x, y, z = w
    K = jnp.stack(
        [
            jnp.stack([jnp.zeros_like(x), -z, y]),
            jnp.stack([z, jnp.zeros_like(x), -x]),
            jnp.stack([-y, x, jnp.zeros_like(x)]),
        ]
    )
    eye = jnp.eye(3, dtype=dtype)[:, :, None]
    return eye + a * K + b * _mm(K, K), (a, b, th2)


def _log_step(w, v, coef):
    """ω + J_l(ω)⁻¹ v: the ball update to first order, ω's rotation composed with a
    small world-frame rotation v (in the parent frame). J_l⁻¹ v = v − ½ ω×v + c ω×(ω×v)
    with c = (1 − a/(2b))/θ², its series near 0; the trig comes from the FK."""
    a, b, th2 = coef
    small = th2 < (1e-2 if w.dtype == jnp.float32 else 1e-5)
    safe = jnp.where(small, 1.0, th2)
    c = jnp.where(
        small, 1.0 / 12.0 + th2 / 720.0 + th2 * th2 / 30240.0, (1.0 - a / (2.0 * b)) / safe
    )
    wv = _cross(w, v)
    return w + v - 0.5 * wv + c * _cross(w, wv)


def _fk(L: _Lanes, q):
    """Joint positions (n+1 of (3, B)), frames R_{i-1} (n of (3, 3, B)) and each
    joint's rotation coefficients (see `_exp`)."""
    dtype = q.dtype
    B = q.shape[-1]
    R = jnp.broadcast_to(jnp.eye(3, dtype=dtype)[:, :, None], (3, 3, B))
    p = jnp.zeros((3, B), dtype)
    ps, Rs, coefs = [p], [], []
    for i in range(q.shape[0]):
        t = L.types[i]
        s0 = q[i, 0]
        rot = jnp.where(t == HINGE, s0 * L.axes[i], jnp.where(t == BALL, q[i], 0.0))
        trans = jnp.where(t == PRISMATIC, s0 * L.axes[i], 0.0)
        Rs.append(R)
        E, coef = _exp(rot)
        coefs.append(coef)
        R = _mm(R, E)
        p = p + _mv(R, L.links[i] + trans)
        ps.append(p)
    return ps, Rs, coefs


def effector(L: _Lanes, q):
    return _fk(L, q)[0][-1]


def _columns(L: _Lanes, ps, Rs):
    """Jacobian columns per joint and slot, (n, 3 slots, 3, B): hinge (R a) × lever,
    prismatic R a, ball slot k: e_k × lever (world axes, as `analytic_jacobian`)."""
    E = ps[-1]
    cols = []
    for i in range(len(Rs)):
        t = L.types[i]
        lever = E - ps[i]
        w = _mv(Rs[i], L.axes[i])
        zero = jnp.zeros_like(lever)
        slot0 = jnp.where(t == HINGE, _cross(w, lever), jnp.where(t == PRISMATIC, w, 0.0))
        lx, ly, lz = lever
        ball = jnp.stack(
            [
                jnp.stack([zero[0], -lz, ly]),
                jnp.stack([lz, zero[0], -lx]),
                jnp.stack([-ly, lx, zero[0]]),
            ]
        )  # e_k × lever, row k
        is_ball = t == BALL
        cols.append(
            jnp.stack(
                [
                    jnp.where(is_ball, ball[0], slot0),
                    jnp.where(is_ball, ball[1], zero),
                    jnp.where(is_ball, ball[2], zero),
                ]
            )
        )
    return jnp.stack(cols)


def _dls_direction(C, e, lam2):
    """Δ = Jᵀ (JJᵀ + λ²I)⁻¹ e with J's columns C (n, 3, 3, B); the 3×3 solve by the
    adjugate (symmetric positive definite, λ² > 0)."""
    cols = C.reshape((-1,) + C.shape[2:])  # (m, 3, B)
    A = (
        _sum_leading(cols[:, :, None] * cols[:, None, :])
        + lam2 * jnp.eye(3, dtype=e.dtype)[:, :, None]
    )
    a, b, c, d, f, g = A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2]
    c00, c01, c02 = d * g - f * f, c * f - b * g, b * f - c * d
    c11, c12, c22 = a * g - c * c, b * c - a * f, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    ok = det > 0  # λ² > 0 keeps A positive definite unless det underflows
    x = jnp.stack(
        [
            c00 * e[0] + c01 * e[1] + c02 * e[2],
            c01 * e[0] + c11 * e[1] + c12 * e[2],
            c02 * e[0] + c12 * e[1] + c22 * e[2],
        ]
    )
    x = jnp.where(ok, x / jnp.where(ok, det, 1.0), 0.0)
    return _sum_leading(jnp.moveaxis(C * x[None, None], 2, 0))  # (n, 3, B)


def _project(L: _Lanes, q):
    q = jnp.clip(q, L.lower, L.upper)
    n2 = _sum_leading(jnp.moveaxis(q * q, 1, 0))
    n = jnp.sqrt(jnp.where(n2 > 0, n2, 1.0))
    inside = 1.0 - 4 * jnp.finfo(q.dtype).eps
    scale = jnp.where(n <= L.ball_limit, 1.0, inside * L.ball_limit / n)
    return jnp.where((L.types == BALL)[:, None], q * scale[:, None], q)


_barrier = jax.lax.optimization_barrier


def _step(L: _Lanes, goals, q, damping: float, max_step: float):
    """One DLS step: the error before it, and the next pose."""
    # The barriers keep XLA from fusing (and so recomputing) the FK into every consumer.
    ps, Rs, coefs = _barrier(_fk(L, q))
    e = goals - ps[-1]
    err = jnp.sqrt(_dot(e, e))
    C = _barrier(_columns(L, ps, Rs))
    lam2 = damping * err * err + jnp.finfo(q.dtype).tiny ** 0.5
    dq = _dls_direction(C, e, lam2)
    blocked = ((q <= L.lower) & (dq < 0)) | ((q >= L.upper) & (dq > 0))
    dq = jnp.where(blocked, 0.0, _dls_direction(jnp.where(blocked[:, :, None], 0.0, C), e, lam2))
    biggest = functools.reduce(jnp.maximum, list(jnp.abs(dq).reshape((-1,) + dq.shape[2:])))
    dq = dq * jnp.minimum(1.0, max_step / jnp.where(biggest > 0, biggest, 1.0))
    ball = (L.types == BALL)[:, None]
    local = jnp.stack([_mtv(Rs[i], dq[i]) for i in range(q.shape[0])])  # R_{i-1}ᵀ δ
    omega = jnp.stack([_log_step(q[i], local[i], coefs[i]) for i in range(q.shape[0])])
    return err, _project(L, jnp.where(ball, omega, q + dq))


def _random_pose(L: _Lanes, lane_ids, round_: int, seed: int, dtype):
    """In-limit poses from (seed, lane, round), as `random_pose` draws them."""
    n = L.types.shape[0]

    def one(i):
        k = jax.random.fold_in(jax.random.fold_in(jax.random.key(seed), round_), i)
        k_box, k_dir, k_rad = jax.random.split(k, 3)
        return (
            jax.random.uniform(k_box, (n, 3), dtype),
            jax.random.normal(k_dir, (n, 3), dtype),
            jax.random.uniform(k_rad, (n,), dtype),
        )

    u, d, r = jax.vmap(one, out_axes=-1)(lane_ids)
    hinge = (L.types == HINGE)[:, None]
    off = jnp.where(hinge, jnp.pi, 0.5).astype(dtype)
    lo = jnp.where(jnp.isfinite(L.lower), L.lower, -off)
    hi = jnp.where(jnp.isfinite(L.upper), L.upper, off)
    box = lo + u * (hi - lo)
    d = d / jnp.sqrt(_sum_leading(jnp.moveaxis(d * d, 1, 0)))[:, None]
    radius = jnp.minimum(L.ball_limit, jnp.pi) * r ** (1.0 / 3.0)
    return _project(L, jnp.where((L.types == BALL)[:, None], d * radius[:, None], box))


def _descend(L, goals, q, max_steps, tol, damping, max_step):
    """Up to max_steps steps (may be traced); stops when every lane is within tol.
    Returns each lane's best pose, its error and the steps it was live for."""
    # built from the inputs, so that under shard_map they vary along the mesh as they do
    inf = jnp.full_like(goals[0], jnp.inf)

    def cond(c):
        k, _, _, best_e, _ = c
        return (k < max_steps) & jnp.any(best_e > tol)

    def body(c):
        k, q, best_q, best_e, used = c
        err, q1 = _step(L, goals, q, damping, max_step)
        better = err < best_e
        used = used + (best_e > tol).astype(used.dtype)
        best_q = jnp.where(better, q, best_q)
        best_e = jnp.where(better, err, best_e)
        # a converged lane stops where it is: its result never depends on how long
        # the other lanes keep the loop running
        return k + 1, jnp.where(best_e > tol, q1, q), best_q, best_e, used

    zero = jnp.zeros_like(goals[0], jnp.int32)
    _, q, best_q, best_e, used = jax.lax.while_loop(cond, body, (jnp.asarray(0), q, q, inf, zero))
    e = goals - effector(L, q)
    err = jnp.sqrt(_dot(e, e))
    better = err < best_e
    return jnp.where(better, q, best_q), jnp.where(better, err, best_e), used


def _take(tree, idx):
    return jax.tree_util.tree_map(lambda x: jnp.take(x, idx, axis=-1), tree)


def _solve_chunk(L, goals, q0, lane_ids, cfg: "_Config"):
    """Round 0 on every lane; then ``cfg.rounds`` rounds, each on at most
    ⌈budget·B⌉ of the lanes still above tol, gathered, each lane in ``cfg.starts``
    copies: copy 0 continues from the lane's best pose, the others restart from random
    poses keyed by (seed, lane, round, copy); the best copy wins. One compiled body for
    round 0 and one for all later rounds."""
    dtype = goals.dtype
    B = goals.shape[-1]
    S = cfg.starts
    q, err, used = _descend(L, goals, q0, cfg.first_steps, cfg.tol, cfg.damping, cfg.max_step)
    attempts = jnp.zeros_like(used)
    lanes = max(1, min(B, math.ceil(cfg.budget * B)))

    def one_round(r, c):
        q, err, used, attempts = c
        (idx,) = jnp.nonzero(err > cfg.tol, size=lanes, fill_value=B)
        valid = idx < B
        safe = jnp.minimum(idx, B - 1)
        slot = jnp.repeat(safe, S)  # slot j holds lane idx[j // S], copy j % S
        copy = jnp.tile(jnp.arange(S), lanes)
        Lr, gr = _take(L, slot), jnp.take(goals, slot, axis=-1)
        best = jnp.take(q, slot, axis=-1)
        fresh = _random_pose(Lr, jnp.take(lane_ids, slot) * S + copy, r, cfg.seed, dtype)
        start = jnp.where(copy == 0, best, fresh)
        # unused slots (fill) get their own end effector as goal: converged, never
        # holding the loop
        gr = jnp.where(jnp.repeat(valid, S), gr, effector(Lr, start))
        qr, er, ur = _descend(Lr, gr, start, cfg.round_steps, cfg.tol, cfg.damping, cfg.max_step)
        er = er.reshape(lanes, S)
        pick = jnp.argmin(er, axis=1)
        er_best = jnp.take_along_axis(er, pick[:, None], axis=1)[:, 0]
        qr_best = jnp.take(qr, jnp.arange(lanes) * S + pick, axis=-1)
        better = valid & (er_best < jnp.take(err, safe))
        target = jnp.where(better, idx, B)  # index B is out of range: dropped
        live = jnp.where(valid, idx, B)
        return (
            q.at[..., target].set(qr_best, mode="drop"),
            err.at[target].set(er_best, mode="drop"),
            used.at[live].add(ur.reshape(lanes, S).sum(axis=1).astype(used.dtype), mode="drop"),
            attempts.at[live].add(S - 1, mode="drop"),
        )

    if cfg.rounds > 0:
        q, err, used, attempts = jax.lax.fori_loop(
            0, cfg.rounds, one_round, (q, err, used, attempts)
        )
    return q, err, used, attempts


class _Config(eqx.Module):
    first_steps: int = eqx.field(static=True)
    rounds: int = eqx.field(static=True)
    round_steps: int = eqx.field(static=True)
    starts: int = eqx.field(static=True)
    budget: float = eqx.field(static=True)
    tol: float = eqx.field(static=True)
    damping: float = eqx.field(static=True)
    max_step: float = eqx.field(static=True)
    seed: int = eqx.field(static=True)


def fast_solve(
    arms: Arm,
    goals: Float[Array, "batch 3"],
    q0: Float[Array, "batch n 3"] | None = None,
    *,
    tol: float = 1e-6,
    first_steps: int = 10,
    rounds: int = 6,
    round_steps: int = 10,
    starts: int = 8,
    budget: float = 1 / 32,
    damping: float = 0.1,
    max_step: float = math.pi / 4,
    seed: int = 0,
    chunk: int = 16384,
    devices: Sequence | None = None,
) -> Solution:
    """Solve a batch fast: ``arms`` one Arm or a stacked batch (any code mix); q padded.

    Damped least squares with λ² = ``damping``·‖e‖² (Levenberg–Marquardt damping that
    vanishes at the goal, so the last steps are Gauss–Newton steps), the step capped
    at ``max_step`` rad. Round 0 takes up to ``first_steps`` steps from q0 (default
    `Arm.default_pose`); then ``rounds`` rounds each take the lanes still above ``tol``
    (at most ``budget`` of the chunk) in ``starts`` copies — one continues from the
    best pose, the others restart from random poses — for up to ``round_steps`` steps
    and keep the best. Batches run in chunks of ``chunk``
    lanes (small chunks keep the step's intermediates in cache), sharded over
    ``devices`` (default: all of ``jax.devices()``).

    Returns a `Solution` (padded q, error, steps summed over rounds and copies, random
    restarts); ``history`` is empty (use `solve_batch` for histories).
    """
    for name, value, least in (
        ("first_steps", first_steps, 1),
        ("rounds", rounds, 0),
        ("round_steps", round_steps, 1),
        ("starts", starts, 1),
        ("chunk", chunk, 1),
        ("seed", seed, 0),
    ):
        checks.integer(name, value, least)
    for name, number in (("tol", tol), ("damping", damping), ("max_step", max_step)):
        checks.number(name, number, positive=True)
    if not 0 < budget <= 1:
        raise ValueError(f"budget must be in (0, 1], got {budget!r}")
    goals = jnp.asarray(goals)
    if goals.ndim != 2 or goals.shape[1] != 3:
        raise ValueError(f"goals must have shape (batch, 3), got {goals.shape}")
    if not jnp.issubdtype(goals.dtype, jnp.floating):
        goals = goals.astype(arms.dtype)
    if goals.dtype != arms.dtype:
        raise ValueError(f"goals dtype {goals.dtype} does not match the arms' {arms.dtype}")
    B = goals.shape[0]
    batched = arms.joint_types.ndim == 2
    if batched and arms.joint_types.shape[0] != B:
        raise ValueError(f"{arms.joint_types.shape[0]} arms for {B} goals")
    n = arms.n_joints
    if q0 is None:
        q0 = jax.vmap(Arm.default_pose)(arms) if batched else arms.default_pose()[None]
    q0 = jnp.asarray(q0, arms.dtype)
    if q0.shape[-2:] != (n, 3) or q0.ndim not in (2, 3) or q0.ndim == 3 and len(q0) not in (1, B):
        raise ValueError(
            f"q0 must be padded poses, shape ({B}, {n}, 3) or ({n}, 3), got {q0.shape}"
        )
    q0 = jnp.broadcast_to(q0, (B, n, 3))
    devices = tuple(jax.devices() if devices is None else devices)
    size = min(chunk, B)
    size = -(-size // len(devices)) * len(devices)  # a multiple of the device count
    n_chunks = -(-B // size)
    cfg = _Config(
        first_steps, rounds, round_steps, starts, float(budget), float(tol),
        float(damping), float(max_step), seed,
    )  # fmt: skip
    fn = _compiled(B, size, n_chunks, batched, devices, cfg)
    fields = (arms.joint_types, arms.axes, arms.links, arms.lower, arms.upper, arms.ball_limit)
    q, err, used, attempts = fn(_Lanes(*fields), goals, q0)
    converged = err <= tol
    result = jnp.where(converged, Result.CONVERGED, Result.MAX_STEPS).astype(jnp.int32)
    return Solution(
        q=q,
        error=err,
        steps=used,
        result=result,
        converged=converged,
        history=jnp.zeros((B, 0), goals.dtype),
        restarts=attempts,
    )


_CACHE: dict = {}


def _compiled(B: int, size: int, n_chunks: int, batched: bool, devices: tuple, cfg: _Config):
    """One jitted call for the whole batch: lanes moved last and padded to ``n_chunks``
    chunks of ``size``, `lax.map` over the chunks, each chunk sharded with `shard_map`
    along its lanes over a 1-D device mesh; then back to batch-first."""
    key = (B, size, n_chunks, batched, devices, cfg)
    if key in _CACHE:
        return _CACHE[key]
    pad = n_chunks * size - B

    def chunk_fn(args):
        L, goals, q0, ids = args
        return _solve_chunk(L, goals, q0, ids, cfg)

    # shard_map even on one device: the per-device program is then the same whatever
    # the device count, and so are the results
    mesh = Mesh(np.asarray(devices), ("b",))
    lane = lambda nd: P(*([None] * (nd - 1) + ["b"]))  # noqa: E731
    lanes_spec = _Lanes(lane(2), lane(3), lane(3), lane(3), lane(3), lane(2))  # type: ignore[arg-type]
    in_specs = ((lanes_spec, lane(2), lane(3), lane(1)),)
    out_specs = (lane(3), lane(1), lane(1), lane(1))
    chunk_fn = jax.shard_map(chunk_fn, mesh=mesh, in_specs=in_specs, out_specs=out_specs)

    def lanes_last(x):  # (B, ...) → (chunks, ..., size), the last lane repeated as padding
        if pad:
            x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)])
        return jnp.moveaxis(x.reshape((n_chunks, size) + x.shape[1:]), 1, -1)

    def whole(arms: _Lanes, goals, q0):
        if not batched:
            arms = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (B,) + x.shape), arms)
        L = jax.tree_util.tree_map(lanes_last, arms)
        ids = jnp.arange(n_chunks * size).reshape(n_chunks, size)
        q, err, used, attempts = jax.lax.map(chunk_fn, (L, lanes_last(goals), lanes_last(q0), ids))
        q = jnp.moveaxis(q, -1, 1).reshape((n_chunks * size,) + q.shape[1:-1])[:B]
        return (q, *(x.reshape(-1)[:B] for x in (err, used, attempts)))

    fn = jax.jit(whole)
    _CACHE[key] = fn
    return fn
