"""One ``jaxik bench`` child: one dtype, every jaxik / optimistix solver on the same goals,
each timed (first call, best steady call, CPU per wall), scored by the independent FK,
plus XLA's flop count for one step and this machine's measured ceilings. Run as
``python -m jaxik._jobs.timing CONFIG DTYPE PATH`` so that each dtype gets its own x64
setting and device count."""

import functools
import json
import os
import resource
import sys
import time
from typing import Any

import numpy as np

from .._registry import pose_solvers
from .bench import BASELINE, HUMANOID_PROBLEMS, BenchConfig
from .peers import UrdfChain, cpu_seconds, hhh_goals, humanoid_goals, numpy_fk, tree_errors


def _problem(config: BenchConfig, name: str, size: int, dtype):
    import jax
    import jax.numpy as jnp

    import jaxik as jk

    seed = config.seed
    spec = config.urdf_problem(name)
    if spec is not None:  # FK of uniform in-limit poses, by the independent FK
        urdf, tip, pose = spec
        poses, _ = UrdfChain(urdf, tip).goals(seed, size)
        target = poses if pose else poses[:, :3, 3]
        return jk.Arm.from_urdf(urdf, tip=tip, dtype=dtype), jnp.asarray(target, dtype)
    if name in HUMANOID_PROBLEMS:
        body = humanoid_goals(seed, size, pose=name == "humanoid-pose")
        return jk.humanoid(dtype=dtype), jnp.asarray(body, dtype)
    if name == "HHH":
        hhh, _ = hhh_goals(seed, size)
        return jk.Arm.from_code("HHH", dtype=dtype), jnp.asarray(hhh, dtype)
    codes = jk.all_codes()
    per = -(-size // len(codes))
    arms, goals, _ = jk.mixed_batch(jax.random.key(seed), codes, per, dtype=dtype)
    take = lambda x: x[:size]  # noqa: E731
    return jax.tree_util.tree_map(take, arms), goals[:size]


@functools.cache
def _optx_lm_fn(batched: bool):
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import optimistix as optx

    import jaxik as jk
    from jaxik._so3 import log

    def one(arm, goal):
        def residual(u, args):
            q = jk.from_unconstrained(arm, u)
            if goal.ndim == 1:
                return goal - jk.end_effector(arm, q)
            T = jk.end_pose(arm, q)  # a pose goal: position, then world rotation vector
            return jnp.concatenate([goal[:3, 3] - T[:3, 3], log(goal[:3, :3] @ T[:3, :3].T)])

        u0 = jk.to_unconstrained(arm, arm.default_pose())
        sol: Any = optx.least_squares(
            residual, optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8), u0, throw=False
        )
        q = jk.project(arm, jk.from_unconstrained(arm, sol.value))
        return q, sol.stats["num_steps"]

    return eqx.filter_jit(jax.vmap(one, in_axes=(0 if batched else None, 0)))


def _optx_lm(arms, goals):
    """optimistix's LevenbergMarquardt through its own driver, defaults (max_steps 256),
    on the unconstrained reparameterisation of the limits (a pose goal: its 6-row
    residual, as jaxik's); vmapped, compiled once."""
    return _optx_lm_fn(arms.joint_types.ndim == 2)(arms, goals)


def _runner(solver: str):
    """(arms, goals) → (padded q, steps) for a solver name."""
    import jax

    import jaxik as jk

    if solver == BASELINE:
        return _optx_lm

    def general(arms, goals):
        s = jk.solve_batch(arms, goals, solver=solver)
        q = jax.vmap(arms.to_padded)(s.q) if s.q.ndim == 2 else s.q  # a coded arm: flat q
        return q, s.steps

    return general


def _arm_arrays(arms, size):
    def b(x, nd):
        x = np.asarray(x)
        return np.broadcast_to(x, (size,) + x.shape) if x.ndim == nd else x

    return b(arms.joint_types, 1), b(arms.axes, 2), b(arms.links, 2)


def _measure(solver, arms, goals, min_time: float):
    import jax

    run = _runner(solver)
    t0 = time.perf_counter()
    q, steps = jax.block_until_ready(run(arms, goals))
    first = time.perf_counter() - t0
    best, cpu_ratio, reps, spent = np.inf, 0.0, 0, 0.0
    while reps < 2 or (spent < min_time and reps < 20):  # best of ≥ 2: one call can be noise
        c0, t0 = cpu_seconds(), time.perf_counter()
        q, steps = jax.block_until_ready(run(arms, goals))
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu_ratio = wall, (cpu_seconds() - c0) / wall
        spent += wall
        reps += 1
    return q, steps, first, best, cpu_ratio


def _latency(config: BenchConfig, problem: str, solver: str, dtype) -> dict:
    """Warm `jk.solve` of one goal at a time on the problem's arm: median and p90 (µs)
    over ``config.latency_goals`` goals (after one untimed call)."""
    import jax

    import jaxik as jk

    arm, goals = _problem(config, problem, config.latency_goals, dtype)
    goals = np.asarray(goals)
    jax.block_until_ready(jk.solve(arm, goals[0], solver=solver))
    times = []
    for g in goals:
        t0 = time.perf_counter()
        jax.block_until_ready(jk.solve(arm, g, solver=solver))
        times.append(time.perf_counter() - t0)
    us = np.asarray(times) * 1e6
    return {
        "latency_median_us": float(np.median(us)),
        "latency_p90_us": float(np.percentile(us, 90)),
    }


def step_inputs(config: BenchConfig, problem: str, n: int, dtype):
    """A problem's arm, goals and start poses as the driver steps them, lanes-last: a
    problem's one arm shared by every lane (HHH, the Panda: its code fixes the joint
    types, so the step traced is the type-specialised one the driver runs), a mixed
    batch's arms one per lane; pose goals packed. Returns (lanes, goals (k, n), q)."""
    import jax
    import jax.numpy as jnp

    import jaxik as jk

    from .._goal import pack
    from .._kinematics import lanes

    arms, goals = _problem(config, problem, n, dtype)
    if problem in HUMANOID_PROBLEMS:  # the driver's packed per-effector goals
        from .._inputs import goal_input

        goals = goal_input("goals", goals, jk.get_solver("lm"), 1.0, arms, ("batch",))
    elif goals.ndim == 3:
        goals = pack(goals, 1.0)
    if arms.joint_types.ndim == 1:
        pose = arms.default_pose()
        q = jnp.broadcast_to(pose[..., None], pose.shape + (n,))
    else:
        q = jnp.moveaxis(jax.vmap(jk.Arm.default_pose)(arms), 0, -1)
    return lanes(arms), goals.T, q


def _flops_per_step(config: BenchConfig, dtype, problem) -> float:
    """XLA's cost analysis of one step of the default solver ("lm") per lane, on the
    lanes the driver steps (`step_inputs`; XLA counts a loop body once, so the benchmark
    multiplies by the steps taken)."""
    import jax

    import jaxik as jk

    B = 1024
    L, goals, q = step_inputs(config, problem, B, dtype)
    lm = jk.get_solver("lm")
    step = lambda L, g, q: lm.step(L, g, q, lm.init(L, g, q))  # noqa: E731
    cost: Any = jax.jit(step).lower(L, goals, q).compile().cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    return float(cost["flops"]) / B


def _ceiling(dtype) -> dict:
    """This machine's measured ceilings: a large matmul and an elementwise FMA chain."""
    import jax
    import jax.numpy as jnp

    n = 2048
    a = jnp.ones((n, n), dtype)
    mm = jax.jit(lambda x: x @ x)
    mm(a).block_until_ready()
    t0 = time.perf_counter()
    for _ in range(3):
        out = mm(a)
    out.block_until_ready()
    matmul = 3 * 2 * n**3 / (time.perf_counter() - t0)
    x = jnp.linspace(0.0, 1.0, 1 << 20, dtype=dtype)

    def chain(x):
        return jax.lax.fori_loop(0, 64, lambda i, y: y * 0.999 + 0.001, x)

    f = jax.jit(chain)
    f(x).block_until_ready()
    t0 = time.perf_counter()
    for _ in range(3):
        out = f(x)
    out.block_until_ready()
    fma = 3 * 64 * 2 * x.size / (time.perf_counter() - t0)
    return {"matmul_flops_per_s": matmul, "fma_chain_flops_per_s": fma}


def child(config: BenchConfig, dtype_name: str) -> dict:
    """Measure every solver for one dtype (run in its own process)."""
    import jax
    import jax.numpy as jnp

    dtype = jnp.float64 if dtype_name == "float64" else jnp.float32
    rows: list[dict] = []
    if config.protocol is not None:
        from .protocols import PROTOCOLS, measure

        protocol = PROTOCOLS[config.protocol]
        rows = measure(protocol, config.sizes, config.solvers, config.seed, dtype_name)
    for problem in config.problems:
        for solver in config.solvers:
            for size in sorted(config.sizes):
                row: dict = dict(problem=problem, solver=solver, dtype=dtype_name, batch=size)
                spec = config.urdf_problem(problem)
                pose = (spec is not None and spec[2]) or problem == "humanoid-pose"
                skeleton = problem in HUMANOID_PROBLEMS
                if pose and solver not in pose_solvers() + (BASELINE,):
                    row["skipped"] = "position goals only"
                    rows.append(row)
                    continue
                if skeleton and solver == BASELINE:
                    row["skipped"] = "arms only (the baseline's residual is an arm's)"
                    rows.append(row)
                    continue
                done = [
                    r for r in rows
                    if (r["problem"], r["solver"]) == (problem, solver) and "steady_s" in r
                ]  # fmt: skip
                # project from the largest batch measured so far (small ones are overhead)
                if done and done[-1]["steady_s"] * size / done[-1]["batch"] > config.time_cap:
                    row["skipped"] = f"projected > {config.time_cap:g} s per call"
                    rows.append(row)
                    continue
                arms, goals = _problem(config, problem, size, dtype)
                min_time = 0.5 if config.quick else 2.0
                q, steps, first, steady, cpu_ratio = _measure(solver, arms, goals, min_time)
                if skeleton:  # every effector's position (and angle), by the NumPy tree FK
                    err = tree_errors(arms, np.asarray(q), np.asarray(goals))
                elif spec is not None:  # position and angle, both within tol
                    urdf, tip, _ = spec
                    flat = np.asarray(jax.vmap(arms.to_flat)(q), np.float64)
                    pos, ang = UrdfChain(urdf, tip).errors(flat, np.asarray(goals, np.float64))
                    err = np.maximum(pos, ang)
                else:
                    types, axes, links = _arm_arrays(arms, size)
                    err = np.linalg.norm(
                        numpy_fk(types, axes, links, np.asarray(q, np.float64))
                        - np.asarray(goals, np.float64),
                        axis=1,
                    )
                if size == 1 and arms.joint_types.ndim == 1 and solver != BASELINE:
                    row.update(_latency(config, problem, solver, dtype))
                row.update(
                    first_s=first,
                    steady_s=steady,
                    compile_s=max(first - steady, 0.0),
                    solves_per_s=size / steady,
                    cpu_per_wall=cpu_ratio,
                    success_1e6=float(np.mean(err <= 1e-6)),
                    success_1e4=float(np.mean(err <= 1e-4)),
                    median_error=float(np.median(err)),
                    mean_steps=float(np.mean(np.asarray(steps))),
                    peak_rss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                )
                rows.append(row)
                print(json.dumps(row), flush=True)
    flops = {p: _flops_per_step(config, dtype, p) for p in config.problems}
    return {
        "rows": rows,
        "lm_flops_per_step": flops,
        "ceiling": _ceiling(dtype),
        "devices": [str(d) for d in jax.devices()],
        "async_dispatch": bool(jax.config.read("jax_cpu_enable_async_dispatch")),
    }


def _main(argv: list[str]) -> int:
    raw, dtype, path = argv
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(raw).items()}
    config = BenchConfig(**fields)  # type: ignore[arg-type]
    import jax

    jax.config.update("jax_num_cpu_devices", config.devices or os.cpu_count() or 1)
    jax.config.update("jax_enable_x64", dtype == "float64")
    jax.config.update("jax_cpu_enable_async_dispatch", not config.inline_dispatch)
    result = child(config, dtype)
    with open(path, "w") as f:
        json.dump(result, f)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
