"""The humanoid (`jaxik.humanoid`: 20 joints, 52 DoF, 5 position effectors) solved by
`lm`: throughput of `solve_batch` on goals from FK of random in-limit poses, success at
1e-6 on every effector scored by a NumPy FK (not jaxik's), limits judged in NumPy.
Run: XLA_FLAGS=--xla_force_host_platform_device_count=2 python experiments/humanoid_speed.py
[float32|float64] [batch]"""

import json
import pathlib
import platform
import sys
import time

import jax
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
dtype = sys.argv[1] if len(sys.argv) > 1 else "float32"
jax.config.update("jax_enable_x64", dtype == "float64")
import jaxik as jk  # noqa: E402
from helpers import numpy_all_within, numpy_tree  # noqa: E402

N = int(sys.argv[2]) if len(sys.argv) > 2 else 10000
sk = jk.humanoid()
keys = jax.random.split(jax.random.key(20261218), N)
qs = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, sk)
goals = np.asarray(jax.vmap(lambda q: jk.effector_positions(sk, q))(qs))
t0 = time.perf_counter()
jk.solve_batch(sk, goals).q.block_until_ready()
first = time.perf_counter() - t0
times = []
for _ in range(3):
    t0 = time.perf_counter()
    sol = jk.solve_batch(sk, goals)
    sol.q.block_until_ready()
    times.append(time.perf_counter() - t0)
q = np.asarray(sol.q, np.float64)
worst = np.array([np.abs(numpy_tree(sk, x)[0] - g).max() for x, g in zip(q, goals, strict=True)])
row = dict(dtype=dtype, batch=N, devices=len(jax.devices()), machine=platform.processor())
row.update(first_call_s=round(first, 1), solves_per_s=round(N / min(times)))
row.update(success=float(np.mean(worst <= 1e-6)), limits=bool(numpy_all_within(sk, sol.q)))
print(json.dumps({**row, "mean_steps": float(np.mean(np.asarray(sol.steps)))}))
