"""The viewer's frame on the shipped humanoid BVH (`jaxik view --bvh`), through its
`Session` (no browser): the first frame's time (its compile) and the median and p95 of
200 drags of one effector's target by up to 1 cm, 10 steps a frame, float64, for lm and
dls. Run: python experiments/viewer_latency.py"""

import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
import jaxik as jk  # noqa: E402
from jaxik._viewer.session import Session  # noqa: E402

sk, clip = jk.Skeleton.from_bvh(jk.HUMANOID_BVH)
for solver in ("lm", "dls"):
    s = Session(model=sk, solver=solver, max_steps=10)
    t = time.perf_counter()
    s.move_target({"l_wrist_end": s.goal[1] + 0.01})
    first = time.perf_counter() - t
    rng = np.random.default_rng(0)
    times = []
    for i in range(200):
        name = sk.effector_names[i % 5]
        g = s.goal[i % 5] + rng.uniform(-0.01, 0.01, 3)
        t = time.perf_counter()
        s.move_target({name: g})
        times.append(time.perf_counter() - t)
    median, p95 = 1e3 * np.median(times), 1e3 * np.percentile(times, 95)
    print(f"{solver}: first frame {first:.1f} s, then median {median:.2f} ms, p95 {p95:.2f} ms")
