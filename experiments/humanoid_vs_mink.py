"""jaxik's `lm` beside mink (MuJoCo differential IK, a QP a step) on the same humanoid
(`jaxik.humanoid(limits=False)`, written as MJCF by `Skeleton.to_mjcf`: 20 joints, 52
DoF, 5 position effectors), in one run. Goals from FK of random in-limit poses of the
limited humanoid. jaxik: `solve_batch`, float32, on the CPU devices given; success
scored by a NumPy FK (`jaxik._jobs.peers.numpy_tree`). mink (`peers.mink_peer`, the
bench's row), one target at a time as it is used (the protocol of
shared/peers-measured.md): `solve_ik` with daqp, one `FrameTask` per effector site
(position only), `ConfigurationLimit`, dt 1.0, iterated from the rest pose until every
effector is within 1e-6 (MuJoCo's FK) or 200 iterations.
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
from helpers import numpy_all_within  # noqa: E402
from jaxik._jobs.peers import humanoid_goals, mink_peer, numpy_tree  # noqa: E402

N = int(sys.argv[1]) if len(sys.argv) > 1 else 10000
M = int(sys.argv[2]) if len(sys.argv) > 2 else 200
TOL = 1e-6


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


goals = humanoid_goals(20261218, N, pose=False)
free = jk.humanoid(dtype=np.float32, limits=False)
row = dict(date=time.strftime("%Y-%m-%d"), machine=platform.processor() or platform.machine())
row.update(devices=len(jax.devices()), jax=jax.__version__, jaxik_batch=N, mink_goals=M)
row["mink"] = mink_peer(goals[:M])  # the bench's own mink row
row["jaxik_lm_unlimited"] = jaxik_row(free, goals)
row["jaxik_lm_limited"] = jaxik_row(jk.humanoid(dtype=np.float32), goals)
row["ratio_unlimited"] = round(
    row["jaxik_lm_unlimited"]["solves_per_s"] / row["mink"]["solves_per_s"], 1
)
print(json.dumps(row, indent=1))
