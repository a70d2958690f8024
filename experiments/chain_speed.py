"""Chain speed, one tree against another: `solve_batch` throughput on HHH, the mixed
27-code batch and Panda positions and poses, float32, 10k goals; best of 5 warm calls.
Run with PYTHONPATH=<a checkout>/src python experiments/chain_speed.py
(docs/performance.md)."""

import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxik as jk

N = 10000
out = {}


def bench(name, arms, goals):
    jk.solve_batch(arms, goals).q.block_until_ready()
    times = []
    for _ in range(5):
        t = time.perf_counter()
        sol = jk.solve_batch(arms, goals)
        sol.q.block_until_ready()
        times.append(time.perf_counter() - t)
    success = float(np.mean(np.asarray(sol.converged)))
    steps = float(np.mean(np.asarray(sol.steps)))
    out[name] = dict(per_s=len(goals) / min(times), success=success, steps=steps)


keys = jax.random.split(jax.random.key(0), N)
arm = jk.Arm.from_code("HHH", dtype=jnp.float32)
qs = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, arm)
bench("HHH", arm, jax.vmap(lambda q: jk.end_effector(arm, q))(qs))
arms, goals, _ = jk.mixed_batch(jax.random.key(1), jk.all_codes(3), 370, dtype=jnp.float32)
bench("mixed", arms, goals)
panda = jk.Arm.from_urdf(jk.PANDA_URDF, tip="panda_hand", dtype=jnp.float32)
qs = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, panda)
bench("panda-position", panda, jax.vmap(lambda q: jk.end_effector(panda, q))(qs))
bench("panda-pose", panda, jax.vmap(lambda q: jk.end_pose(panda, q))(qs))
print(json.dumps(out))
