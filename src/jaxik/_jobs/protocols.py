"""The field's own benchmark protocols, for ``jaxik bench --protocol NAME``: the same
arm, goals, success rule and timing as the published numbers, so jaxik's row can stand
beside them.

- **pyroki**: PyRoki's ``benchmark/ik_benchmark.py`` (after cuRobo's): the Franka Panda,
  FK-sampled full-pose goals of the hand, one batch call each of 1, 10, 100, 1,000 and
  2,000 goals; success is position < 5 mm and rotation < 0.05 rad; reported per batch:
  the call's time, the success rate and the 98th percentiles of the position and rotation
  errors of the successes. PyRoki's tip is ``panda_hand_tcp`` (10.34 cm past
  ``panda_hand``, a fixed offset); jaxik's Panda ends at ``panda_hand``.
- **trac-ik**: TRAC-IK's: 10,000 FK-sampled configurations, full pose within 1e-5 (m and
  rad), one query at a time from the mid-limit pose (jaxik's start pose), 5 ms a query
  (a slower answer counts as a miss), on the Panda and the KUKA iiwa14; reported: the
  success rate and the mean time a query.

Goals are FK of uniform in-limit joint vectors by the benchmark's own URDF FK
(`peers.UrdfChain`), which also scores every answer. jaxik runs with its defaults
(``tol`` 1e-6, its start pose — every joint at the middle of its limits, TRAC-IK's seed —
and restart rounds).
"""

import json
import time
from dataclasses import asdict, dataclass

import numpy as np

from ..robots import IIWA14_URDF, PANDA_URDF


@dataclass(frozen=True)
class Protocol:
    name: str
    arms: tuple[tuple[str, str, str], ...]  # (label, URDF file, tip link)
    sizes: tuple[int, ...]  # batch sizes, one call each (one_at_a_time: the query count)
    position_tol: float  # m
    angle_tol: float  # rad
    one_at_a_time: bool
    budget_s: float | None  # per query; a slower answer is a miss
    percentile: float  # the error percentile reported, over the successes
    source: str

    def describe(self) -> dict:
        return asdict(self) | {"arms": [a[0] for a in self.arms]}


PANDA = ("panda", PANDA_URDF, "panda_hand")
IIWA14 = ("iiwa14", IIWA14_URDF, "lbr_iiwa_link_7")
PROTOCOLS = {
    "pyroki": Protocol(
        "pyroki",
        (PANDA,),
        (1, 10, 100, 1000, 2000),
        5e-3,
        0.05,
        False,
        None,
        98.0,
        "PyRoki benchmark/ik_benchmark.py (cuRobo's protocol)",
    ),
    "trac-ik": Protocol(
        "trac-ik",
        (PANDA, IIWA14),
        (10_000,),
        1e-5,
        1e-5,
        True,
        5e-3,
        99.0,
        "TRAC-IK's README (10,000 configurations, 1e-5, 5 ms, mid-limit seed)",
    ),
}
#: ``--quick``: the same rules on fewer goals.
QUICK_SIZES = {"pyroki": (1, 100, 1000), "trac-ik": (1000,)}


def score(protocol: Protocol, chain, q: np.ndarray, goals: np.ndarray, times=None) -> dict:
    """A protocol's metrics for joint vectors q (B, n) against pose goals (B, 4, 4), by
    the URDF FK ``chain`` (`peers.UrdfChain`); ``times`` (B,) each query's seconds, for a
    one-at-a-time protocol (a query over the budget is a miss)."""
    q = np.asarray(q)
    pos, ang = chain.errors(q.astype(np.float64), goals)
    # within the file's limits up to their rounding to q's dtype (a float32 solver holds
    # the float32 bound, which can lie ~1e-7 outside the file's decimal one)
    slack = 4 * np.finfo(q.dtype).eps if np.issubdtype(q.dtype, np.floating) else 0.0
    inside = chain.within(q.astype(np.float64), slack)
    met = (pos < protocol.position_tol) & (ang < protocol.angle_tol) & inside
    out = {"goals": len(goals), "success_ignoring_time": float(np.mean(met))}
    if times is not None:
        times = np.asarray(times, np.float64)
        if protocol.budget_s is not None:
            out["over_budget"] = int(np.sum(times > protocol.budget_s))
            met = met & (times <= protocol.budget_s)
        out |= {
            "mean_query_ms": float(np.mean(times) * 1e3),
            "median_query_ms": float(np.median(times) * 1e3),
            "p99_query_ms": float(np.percentile(times, 99) * 1e3),
        }
    pct = protocol.percentile

    def percentile(x):  # over the successes, as PyRoki's script reports it
        return float(np.percentile(x[met], pct)) if met.any() else None

    p_pos = percentile(pos)
    return out | {
        "success": float(np.mean(met)),
        f"p{pct:g}_position_error_mm": None if p_pos is None else p_pos * 1e3,
        f"p{pct:g}_angle_error_rad": percentile(ang),
        "max_position_error_mm": float(pos.max() * 1e3),
        "max_angle_error_rad": float(ang.max()),
    }


def goals_for(protocol: Protocol, chain, seed: int, count: int) -> np.ndarray:
    """The protocol's goals: tip poses of uniform in-limit joint vectors."""
    return chain.goals(seed, count)[0]


def measure(protocol: Protocol, sizes, solvers, seed: int, dtype_name: str) -> list[dict]:
    """jaxik's rows of one protocol (run in a bench child, with its dtype and devices)."""
    import jax
    import jax.numpy as jnp

    import jaxik as jk

    from .peers import UrdfChain

    dtype = jnp.float64 if dtype_name == "float64" else jnp.float32
    rows = []
    for label, urdf, tip in protocol.arms:
        chain = UrdfChain(urdf, tip)
        arm = jk.Arm.from_urdf(urdf, tip=tip, dtype=dtype)
        all_goals = goals_for(protocol, chain, seed, max(sizes))
        for solver in solvers:
            for size in sizes:
                goals = all_goals[:size]
                row = dict(protocol=protocol.name, arm=label, solver=solver, dtype=dtype_name)
                if protocol.one_at_a_time:
                    q, times, steps = _one_at_a_time(jk, jax, arm, goals, solver, dtype)
                    row |= score(protocol, chain, q, goals, times)
                    row["solves_per_s"] = size / float(np.sum(times))
                else:
                    q, steps, first, calls = _batch(jk, jax, arm, goals, solver, dtype)
                    row |= score(protocol, chain, q, goals) | {
                        "batch": size,
                        "first_call_s": first,
                        "median_call_ms": float(np.median(calls) * 1e3),
                        "best_call_ms": float(np.min(calls) * 1e3),
                        "solves_per_s": size / float(np.median(calls)),
                    }
                row["mean_steps"] = float(np.mean(steps))
                rows.append(row)
                print(json.dumps(row), flush=True)
    return rows


def _batch(jk, jax, arm, goals, solver, dtype):
    """One `solve_batch` call of the goals: the first call (compile and run), then the
    time of each of 5 more (the protocol times one call after a warm-up; the median of
    5 is reported, the best beside it)."""
    g = jax.numpy.asarray(goals, dtype)
    t0 = time.perf_counter()
    s = jax.block_until_ready(jk.solve_batch(arm, g, solver=solver))
    first = time.perf_counter() - t0
    calls = []
    for _ in range(5):
        t0 = time.perf_counter()
        s = jax.block_until_ready(jk.solve_batch(arm, g, solver=solver))
        calls.append(time.perf_counter() - t0)
    return np.asarray(jax.vmap(arm.to_flat)(s.q)), np.asarray(s.steps), first, calls


def _one_at_a_time(jk, jax, arm, goals, solver, dtype):
    """`jk.solve` of each goal from the mid-limit pose, warm (one untimed call first),
    each query timed to its answer on the host."""
    q0 = np.asarray(arm.to_flat(arm.default_pose()), np.dtype(dtype))
    goals = np.asarray(goals, np.dtype(dtype))
    jax.block_until_ready(jk.solve(arm, goals[0], q0, solver=solver))
    qs, times, steps = [], [], []
    for g in goals:
        t0 = time.perf_counter()
        s = jk.solve(arm, g, q0, solver=solver)
        q = np.asarray(s.q)  # on the host: the answer a caller can use
        times.append(time.perf_counter() - t0)
        qs.append(q)
        steps.append(int(s.steps))
    return np.stack(qs), np.asarray(times), np.asarray(steps)


def peer_rows(protocol: Protocol, peers, seed: int, count: int, folder: str) -> list[dict]:
    """The peers (roboticstoolbox, ikpy) on the protocol's goals, one query at a time
    (as they are used), each query timed, from jaxik's start pose (the middle of the
    limits); each reads its arm's chain alone, written into ``folder``."""
    import os

    import jaxik as jk

    from .peers import UrdfChain, peer_solve

    rows: list[dict] = []
    for label, urdf, tip in protocol.arms:
        chain = UrdfChain(urdf, tip)
        goals = goals_for(protocol, chain, seed, count)
        pruned = os.path.join(folder, f"{label}.urdf")  # ikpy follows a link's first child
        chain.write_chain(pruned)
        arm = jk.Arm.from_urdf(urdf, tip=tip)
        q0 = np.asarray(arm.to_flat(arm.default_pose()), np.float64)
        for name in peers:
            try:
                q, times, _, about = peer_solve(name, chain, pruned, goals, q0)
            except ImportError as exc:
                why = f"not installed ({exc.name}); pip install -e '.[bench]'"
                rows.append(dict(protocol=protocol.name, arm=label, peer=name, skipped=why))
                continue
            row = dict(protocol=protocol.name, arm=label) | about
            row |= score(protocol, chain, q, goals, times)
            row["solves_per_s"] = len(goals) / float(np.sum(times))
            rows.append(row)
    return rows
