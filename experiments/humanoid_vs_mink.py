"""jaxik's `lm` beside mink (MuJoCo differential IK, a QP a step) on the same humanoid
(`jaxik.humanoid(limits=False)`, written as MJCF by `Skeleton.to_mjcf`: 20 joints, 52
DoF, 5 position effectors), in one run. Goals from FK of random in-limit poses of the
limited humanoid. jaxik: `solve_batch`, float32, on the CPU devices given; success
scored by a NumPy FK (tests/helpers.numpy_tree). mink, one target at a time as it is
used (the protocol of shared/peers-measured.md): `solve_ik` with daqp, one `FrameTask`
per effector site (position only), `ConfigurationLimit`, dt 1.0, iterated from the rest
pose until every effector is within 1e-6 (MuJoCo's FK) or 200 iterations.
Also jaxik on the limited humanoid (box, |ω| and swing–twist limits, which MJCF cannot
all say). Needs the bench extra (mink, mujoco).
Run: XLA_FLAGS=--xla_force_host_platform_device_count=2 python experiments/humanoid_vs_mink.py
[jaxik batch] [mink goals]"""

import json
import pathlib
import platform
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # the goals and scores in float64; lm in float32
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import jaxik as jk  # noqa: E402
from helpers import numpy_all_within, numpy_tree  # noqa: E402

N = int(sys.argv[1]) if len(sys.argv) > 1 else 10000
M = int(sys.argv[2]) if len(sys.argv) > 2 else 200
TOL = 1e-6


def goals_for(count: int, seed: int) -> np.ndarray:
    limited = jk.humanoid()
    keys = jax.random.split(jax.random.key(seed), count)
    qs = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, limited)
    return np.stack([numpy_tree(limited, limited.to_padded(q))[0] for q in np.asarray(qs)])


def jaxik_row(sk, goals) -> dict:
    g = goals.astype(np.float32)
    t0 = time.perf_counter()
    jk.solve_batch(sk, g).q.block_until_ready()
    first = time.perf_counter() - t0
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        sol = jk.solve_batch(sk, g)
        sol.q.block_until_ready()
        best = min(best, time.perf_counter() - t0)
    q = np.asarray(sol.q, np.float64)
    worst = np.array(
        [np.abs(numpy_tree(sk, x)[0] - t).max() for x, t in zip(q, goals, strict=True)]
    )
    return dict(
        solves_per_s=round(len(goals) / best),
        success=float(np.mean(worst <= TOL)),
        limits_held=bool(numpy_all_within(sk, sol.q)),
        mean_steps=float(np.mean(np.asarray(sol.steps))),
        first_call_s=round(first, 1),
    )


def mink_row(sk, goals) -> dict:
    import mink
    import mujoco

    model = mujoco.MjModel.from_xml_string(sk.to_mjcf())
    config = mink.Configuration(model)
    tasks = [
        mink.FrameTask(name, "site", position_cost=1.0, orientation_cost=0.0)
        for name in sk.effector_names
    ]
    limits = [mink.ConfigurationLimit(model)]
    sites = [model.site(name).id for name in sk.effector_names]
    ok, iters = [], []
    t0 = time.perf_counter()
    for target in goals:
        config.update(model.qpos0)
        for task, p in zip(tasks, target, strict=True):
            task.set_target(mink.SE3.from_translation(p))
        taken = 0
        while np.abs(config.data.site_xpos[sites] - target).max() > TOL and taken < 200:
            vel = mink.solve_ik(config, tasks, 1.0, "daqp", limits=limits)
            config.integrate_inplace(vel, 1.0)
            taken += 1
        ok.append(np.abs(config.data.site_xpos[sites] - target).max() <= TOL)
        iters.append(taken)
    dt = time.perf_counter() - t0
    return dict(solves_per_s=round(len(goals) / dt, 1), success=float(np.mean(ok)),
                mean_iterations=float(np.mean(iters)))  # fmt: skip


goals = goals_for(N, 20261218)
free = jk.humanoid(dtype=np.float32, limits=False)
row = dict(date=time.strftime("%Y-%m-%d"), machine=platform.processor() or platform.machine())
row.update(devices=len(jax.devices()), jax=jax.__version__, jaxik_batch=N, mink_goals=M)
row["mink"] = mink_row(jk.humanoid(limits=False, dtype=np.float64), goals[:M])
row["jaxik_lm_unlimited"] = jaxik_row(free, goals)
row["jaxik_lm_limited"] = jaxik_row(jk.humanoid(dtype=np.float32), goals)
row["ratio_unlimited"] = round(
    row["jaxik_lm_unlimited"]["solves_per_s"] / row["mink"]["solves_per_s"], 1
)
print(json.dumps(row, indent=1))
