"""``jaxik bench``: throughput, compile time and success, against optimistix, against
peer libraries and against the machine.

One child process per dtype (float32 needs x64 off, float64 on; each child gets as
many CPU devices as the machine has cores, so the driver shards every batch over them)
measures every solver on the same goals: FK of random in-limit poses with a fixed seed, for the
standard "HHH" arm alone and for a batch mixing all 27 codes. Success is scored by an
independent float64 NumPy FK (`numpy_fk`), not by the solver's own error. The parent
runs the peers (ikpy, roboticstoolbox-python, optional ``bench`` extra) one target at a
time on the same HHH goals, reading a URDF written for the arm, and merges everything
into ``bench.json`` and ``throughput.png``.

Timing: ``first`` is the first call (compilation + run), ``steady`` the best of the
repeated calls after it; compile_s = first − steady. solves/s = batch / steady.
"""

import functools
import json
import os
import resource
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

SIZES = (1, 100, 10_000, 1_000_000)
QUICK_SIZES = (100, 10_000)
# jaxik's solvers under its one driver (the names of `jaxik.SOLVERS`), and "optimistix":
# optimistix's own least_squares with its LevenbergMarquardt, vmapped (the baseline)
GENERAL = (
    "lm", "jt", "jt-buss", "pinv", "dls", "sdls",
    "optx-lm", "optx-gn", "optx-dogleg", "optx-bfgs",
)  # fmt: skip
BASELINE = "optimistix"
URDF_HHH = """<?xml version="1.0"?>
<robot name="jaxik_hhh">
  <link name="base"/><link name="link1"/><link name="link2"/><link name="link3"/>
  <link name="tip"/>
{joints}
  <joint name="tip_joint" type="fixed">
    <parent link="link3"/><child link="tip"/><origin xyz="0 {l3} 0" rpy="0 0 0"/>
  </joint>
</robot>
"""
JOINT = """  <joint name="j{i}" type="revolute">
    <parent link="{parent}"/><child link="link{i}"/>
    <origin xyz="0 {offset} 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/>
  </joint>"""


@dataclass(frozen=True)
class BenchConfig:
    quick: bool = False
    dtypes: tuple[str, ...] = ("float32", "float64")
    problems: tuple[str, ...] = ("HHH", "mixed")
    solvers: tuple[str, ...] = GENERAL + (BASELINE,)
    sizes: tuple[int, ...] = SIZES
    peers: tuple[str, ...] = ("ikpy", "rtb")
    peer_goals: int = 1000
    seed: int = 0
    time_cap: float = 30.0  # skip a solver's larger batches once a call takes longer
    devices: int = 0  # CPU devices per child; 0: one per core

    @classmethod
    def quick_config(cls) -> "BenchConfig":
        return cls(
            quick=True,
            dtypes=("float32",),
            solvers=("lm", "dls", BASELINE),
            sizes=QUICK_SIZES,
            peer_goals=200,
            time_cap=8.0,
        )

    def validate(self) -> None:
        bad = [d for d in self.dtypes if d not in ("float32", "float64")]
        if bad or not self.dtypes:
            raise ValueError(f"--dtypes must be float32 and/or float64, got {list(self.dtypes)}")
        from . import _checks as checks

        for name, values in [("--dtypes", self.dtypes), ("--solvers", self.solvers),
                             ("--sizes", self.sizes), ("--problems", self.problems)]:  # fmt: skip
            checks.distinct(name, values)
        known = GENERAL + (BASELINE,)
        unknown = [s for s in self.solvers if s not in known]
        if unknown or not self.solvers:
            raise ValueError(f"unknown solver(s) {unknown}; choose from {list(known)}")
        if not self.sizes or min(self.sizes) < 1:
            raise ValueError(f"--sizes must be positive integers, got {list(self.sizes)}")
        bad = [p for p in self.peers if p not in ("ikpy", "rtb")]
        if bad:
            raise ValueError(f"unknown peer(s) {bad}; choose from ikpy, rtb")
        bad = [p for p in self.problems if p not in ("HHH", "mixed")]
        if bad or not self.problems:
            raise ValueError(f"--problems must be HHH and/or mixed, got {list(self.problems)}")


# -- an independent FK (NumPy, float64) for scoring ---------------------------------------
def _rodrigues(w: np.ndarray) -> np.ndarray:
    """exp([w]×) for rotation vectors w (B, 3), by the unit-axis form."""
    th = np.linalg.norm(w, axis=-1)
    k = w / np.where(th > 1e-300, th, 1.0)[:, None]
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def numpy_fk(types, axes, links, q) -> np.ndarray:
    """End effectors for padded poses q (B, n, 3) of arms given as (B, n[, 3]) arrays."""
    types, axes, links, q = (np.asarray(x, np.float64) for x in (types, axes, links, q))
    B, n = q.shape[:2]
    R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    p = np.zeros((B, 3))
    for i in range(n):
        t = types[:, i, None]
        rot = np.where(t == 0, q[:, i, :1] * axes[:, i], np.where(t == 2, q[:, i], 0.0))
        trans = np.where(t == 1, q[:, i, :1] * axes[:, i], 0.0)
        R = R @ _rodrigues(rot)
        p = p + np.einsum("bij,bj->bi", R, links[:, i] + trans)
    return p


def hhh_goals(seed: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Goals of the standard HHH arm (links 1 along +y, hinges about z, ±150°): FK of
    uniform in-limit poses. Returns (goals (count, 3), poses (count, 3))."""
    lim = 5 * np.pi / 6
    q = np.random.default_rng(seed).uniform(-lim, lim, (count, 3))
    a = np.cumsum(q, axis=1)
    return np.stack([-np.sin(a).sum(1), np.cos(a).sum(1), np.zeros(count)], axis=1), q


# -- the child: one dtype, every jaxik/optimistix solver --------------------------------
def _problem(name: str, size: int, seed: int, dtype):
    import jax
    import jax.numpy as jnp

    import jaxik as jk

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
    import optimistix as optx

    import jaxik as jk

    def one(arm, goal):
        def residual(u, args):
            return goal - jk.end_effector(arm, jk.from_unconstrained(arm, u))

        u0 = jk.to_unconstrained(arm, arm.default_pose())
        sol: Any = optx.least_squares(
            residual, optx.LevenbergMarquardt(rtol=1e-8, atol=1e-8), u0, throw=False
        )
        q = jk.project(arm, jk.from_unconstrained(arm, sol.value))
        return q, sol.stats["num_steps"]

    return eqx.filter_jit(jax.vmap(one, in_axes=(0 if batched else None, 0)))


def _optx_lm(arms, goals):
    """optimistix's LevenbergMarquardt through its own driver, defaults (max_steps 256),
    on the unconstrained reparameterisation of the limits; vmapped, compiled once."""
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


def _cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _measure(solver, arms, goals, min_time: float):
    import jax

    run = _runner(solver)
    t0 = time.perf_counter()
    q, steps = jax.block_until_ready(run(arms, goals))
    first = time.perf_counter() - t0
    best, cpu_ratio, reps, spent = np.inf, 0.0, 0, 0.0
    while reps < 1 or (spent < min_time and reps < 20):
        c0, t0 = _cpu_seconds(), time.perf_counter()
        q, steps = jax.block_until_ready(run(arms, goals))
        wall = time.perf_counter() - t0
        if wall < best:
            best, cpu_ratio = wall, (_cpu_seconds() - c0) / wall
        spent += wall
        reps += 1
    return q, steps, first, best, cpu_ratio


def _flops_per_step(dtype, problem, seed) -> float:
    """XLA's cost analysis of one step of the default solver ("lm") per lane, lanes-last
    as the driver runs it (XLA counts a loop body once, so the benchmark multiplies by
    the steps taken)."""
    import jax
    import jax.numpy as jnp

    import jaxik as jk

    from ._kinematics import lanes

    arms, goals = _problem(problem, 1024, seed, dtype)
    B = goals.shape[0]
    if arms.joint_types.ndim == 1:
        arms = jk.stack_arms([arms] * B)
    L = lanes(arms)
    q = jnp.moveaxis(jax.vmap(jk.Arm.default_pose)(arms), 0, -1)
    lm = jk.get_solver("lm")
    step = lambda L, g, q: lm.evaluate_and_step(L, g, q, lm.init(L, g, q))  # noqa: E731
    cost: Any = jax.jit(step).lower(L, goals.T, q).compile().cost_analysis()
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
    for problem in config.problems:
        for solver in config.solvers:
            for size in sorted(config.sizes):
                row: dict = dict(problem=problem, solver=solver, dtype=dtype_name, batch=size)
                done = [
                    r for r in rows
                    if (r["problem"], r["solver"]) == (problem, solver) and "steady_s" in r
                ]  # fmt: skip
                # project from the largest batch measured so far (small ones are overhead)
                if done and done[-1]["steady_s"] * size / done[-1]["batch"] > config.time_cap:
                    row["skipped"] = f"projected > {config.time_cap:g} s per call"
                    rows.append(row)
                    continue
                arms, goals = _problem(problem, size, config.seed, dtype)
                min_time = 0.5 if config.quick else 2.0
                q, steps, first, steady, cpu_ratio = _measure(solver, arms, goals, min_time)
                types, axes, links = _arm_arrays(arms, size)
                err = np.linalg.norm(
                    numpy_fk(types, axes, links, np.asarray(q, np.float64))
                    - np.asarray(goals, np.float64),
                    axis=1,
                )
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
    flops = {p: _flops_per_step(dtype, p, config.seed) for p in config.problems}
    return {
        "rows": rows,
        "lm_flops_per_step": flops,
        "ceiling": _ceiling(dtype),
        "devices": [str(d) for d in jax.devices()],
    }


# -- the parent: peers, merging, the table and the plot ----------------------------------
def write_urdf(path: str) -> None:
    """The standard HHH arm as a URDF (what the peers read)."""
    import jaxik as jk

    arm = jk.Arm.from_code("HHH")
    lo, hi = np.asarray(arm.lower[:, 0]), np.asarray(arm.upper[:, 0])
    ys = np.asarray(arm.links[:, 1])
    parents = ["base", "link1", "link2"]
    offsets = [0.0, ys[0], ys[1]]
    joints = "\n".join(
        JOINT.format(i=i + 1, parent=parents[i], offset=offsets[i], lo=lo[i], hi=hi[i])
        for i in range(3)
    )
    with open(path, "w") as f:
        f.write(URDF_HHH.format(joints=joints, l3=ys[2]))


def _peer(name: str, urdf: str, goals: np.ndarray) -> dict:
    """One target at a time from the default start (0.4 rad per hinge), after a warm-up."""
    start = np.full(3, 0.4)
    if name == "ikpy":
        import warnings

        from ikpy.chain import Chain

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            chain = Chain.from_urdf_file(
                urdf, base_elements=["base"], active_links_mask=[False, True, True, True, False]
            )
        init = np.concatenate([[0.0], start, [0.0]])

        def solve(g):
            return chain.inverse_kinematics(target_position=g, initial_position=init)[1:4]

        settings = "inverse_kinematics defaults (scipy least_squares)"
        version = __import__("ikpy").__version__
    else:
        import roboticstoolbox as rtb
        from spatialmath import SE3

        robot = rtb.Robot.URDF(urdf)
        mask = np.array([1, 1, 1, 0, 0, 0], float)

        def solve(g):
            return robot.ik_LM(SE3.Trans(*g), q0=start, tol=1e-12, mask=mask, joint_limits=True)[0]

        settings = "ik_LM (C++) tol=1e-12, position mask, joint_limits=True"
        version = __import__("roboticstoolbox").__version__
    solve(goals[0])
    c0, t0 = _cpu_seconds(), time.perf_counter()
    qs = np.stack([solve(g) for g in goals])
    wall = time.perf_counter() - t0
    cpu = _cpu_seconds() - c0
    ones = np.ones((len(goals), 3))
    links = np.broadcast_to(np.array([0.0, 1.0, 0.0]), (len(goals), 3, 3))
    axes = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (len(goals), 3, 3))
    q_pad = np.zeros((len(goals), 3, 3))
    q_pad[:, :, 0] = qs
    err = np.linalg.norm(numpy_fk(0 * ones, axes, links, q_pad) - goals, axis=1)
    lim = 5 * np.pi / 6 + 1e-9
    return dict(
        peer=name,
        version=version,
        settings=settings,
        goals=len(goals),
        solves_per_s=len(goals) / wall,
        cpu_per_wall=cpu / wall,
        success_1e6=float(np.mean(err <= 1e-6)),
        success_1e4=float(np.mean(err <= 1e-4)),
        median_error=float(np.median(err)),
        within_limits=float(np.mean(np.all(np.abs(qs) <= lim, axis=1))),
    )


def _best(rows, **match):
    rs = [r for r in rows if all(r.get(k) == v for k, v in match.items()) and "solves_per_s" in r]
    return max(rs, key=lambda r: r["batch"]) if rs else None


def _ratios(rows, peers) -> dict:
    """Speedups measured in this run, float32: every solver against the optimistix
    baseline at the largest batch both measured (mixed codes, and HHH), and the default
    "lm" against the peers (one target at a time) at its largest HHH batch. Each ratio
    records the batch and the success both reached."""
    keep = ("batch", "solves_per_s", "success_1e6")
    out: dict = {}
    for problem in ("mixed", "HHH"):
        mine = dict(dtype="float32", problem=problem)
        ratios = {}
        for solver in dict.fromkeys(r["solver"] for r in rows):
            if solver == BASELINE:
                continue
            batches = [
                b for b in {r["batch"] for r in rows}
                if _best(rows, solver=solver, batch=b, **mine)
                and _best(rows, solver=BASELINE, batch=b, **mine)
            ]  # fmt: skip
            if batches:
                ours = _best(rows, solver=solver, batch=max(batches), **mine)
                theirs = _best(rows, solver=BASELINE, batch=max(batches), **mine)
                ratios[solver] = {
                    "ratio": ours["solves_per_s"] / theirs["solves_per_s"],
                    solver: {k: ours[k] for k in keep},
                    BASELINE: {k: theirs[k] for k in keep},
                }
        if ratios:
            out["speedups_vs_optimistix" + ("" if problem == "mixed" else "_hhh")] = ratios
    lm = _best(rows, solver="lm", dtype="float32", problem="HHH")
    for p in peers:
        if lm and "solves_per_s" in p:
            out[f"speedup_vs_{p['peer']}"] = {
                "ratio": lm["solves_per_s"] / p["solves_per_s"],
                "lm": {k: lm[k] for k in keep},
                p["peer"]: {k: p[k] for k in ("solves_per_s", "success_1e6")},
            }
    return out


def run_bench(config: BenchConfig, out: str, *, overwrite: bool = False) -> dict:
    """Run the children and the peers; write ``out``/bench.json and throughput.png."""
    from ._results import provenance, results_folder

    config.validate()
    with results_folder(out, "bench", overwrite) as tmp:
        children = {}
        for dtype in config.dtypes:
            path = os.path.join(tmp, f"child-{dtype}.json")
            cmd = [sys.executable, "-m", "jaxik._bench", json.dumps(asdict(config)), dtype, path]
            proc = subprocess.run(cmd, text=True, capture_output=True)
            if proc.returncode != 0:
                tail = proc.stderr.strip().splitlines()[-1:] or ["(no output)"]
                raise RuntimeError(f"bench child for {dtype} failed: {tail[0]}")
            with open(path) as f:
                children[dtype] = json.load(f)
            os.remove(path)
        peers = []
        urdf = os.path.join(tmp, "hhh.urdf")
        write_urdf(urdf)
        goals, _ = hhh_goals(config.seed, config.peer_goals)
        for name in config.peers:
            try:
                peers.append(_peer(name, urdf, goals))
            except ImportError as exc:
                why = f"not installed ({exc.name}); pip install -e '.[bench]'"
                peers.append(dict(peer=name, skipped=why))
        rows = [r for c in children.values() for r in c["rows"]]
        against = {}
        for dtype, c in children.items():
            for problem, per_step in c["lm_flops_per_step"].items():
                best = _best(rows, solver="lm", dtype=dtype, problem=problem)
                if best is None:
                    continue
                per_solve = per_step * best["mean_steps"]
                achieved = per_solve * best["solves_per_s"]
                against[f"{problem}/{dtype}"] = {
                    "flops_per_step": per_step,
                    "flops_per_solve": per_solve,
                    "achieved_flops_per_s": achieved,
                    "fraction_of_matmul": achieved / c["ceiling"]["matmul_flops_per_s"],
                    "fraction_of_fma_chain": achieved / c["ceiling"]["fma_chain_flops_per_s"],
                    **c["ceiling"],
                }
        results = {
            "provenance": provenance(config)
            | {"child_devices": {d: c["devices"] for d, c in children.items()}},
            "rows": rows,
            "peers": peers,
            "against_machine": against,
            **_ratios(rows, peers),
        }
        with open(os.path.join(tmp, "bench.json"), "w") as f:
            json.dump(results, f, indent=1)
        plot_bench(results, tmp)
    return results


def plot_bench(results: dict, folder: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in results["rows"] if "solves_per_s" in r]
    panels = sorted({(r["problem"], r["dtype"]) for r in rows})
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4), squeeze=False)
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    for ax, (problem, dtype) in zip(axes[0], panels, strict=True):
        for c, s in enumerate(solvers):
            mine = (
                r for r in rows if (r["solver"], r["problem"], r["dtype"]) == (s, problem, dtype)
            )
            rs = sorted(mine, key=lambda r: r["batch"])
            if rs:
                ax.loglog([r["batch"] for r in rs], [r["solves_per_s"] for r in rs], "o-",
                          color=f"C{c % 10}", label=s)  # fmt: skip
        for p in results["peers"]:
            if "solves_per_s" in p and problem == "HHH":
                ax.axhline(p["solves_per_s"], ls=":", color="k", lw=1)
                ax.text(1, p["solves_per_s"] * 1.1, p["peer"], fontsize=7)
        ax.set_title(f"{problem}, {dtype}", fontsize=10)
        ax.set_xlabel("batch size")
        ax.set_ylabel("solves / s")
    axes[0][0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    path = os.path.join(folder, "throughput.png")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _main(argv: list[str]) -> int:
    raw, dtype, path = argv
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in json.loads(raw).items()}
    config = BenchConfig(**fields)  # type: ignore[arg-type]
    import jax

    jax.config.update("jax_num_cpu_devices", config.devices or os.cpu_count() or 1)
    jax.config.update("jax_enable_x64", dtype == "float64")
    result = child(config, dtype)
    with open(path, "w") as f:
        json.dump(result, f)
    return 0


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
