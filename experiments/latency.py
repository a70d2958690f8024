"""Single-call latency of `jaxik.solve`: one arm, one goal, warm (after the first call).

Run: python experiments/latency.py [--solvers lm,dls,jt-buss,optx-lm] [--goals 50] [--sync]
[--keywords]
Prints the first call (compilation) and the median and p90 of warm calls, float64.
``--keywords`` passes the default settings as keywords (``max_steps``, ``max_restarts``,
``tol``), as a caller who sets any of them does.
``--sync`` runs CPU computations in the calling thread
(``jax_cpu_enable_async_dispatch=False``, set before JAX starts): for one small program
at a time the asynchronous hand-off to XLA's worker threads costs more than the program.
"""

import argparse
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
if "--sync" in sys.argv:  # before any computation: it is the CPU client's setting
    jax.config.update("jax_cpu_enable_async_dispatch", False)

import numpy as np  # noqa: E402

import jaxik as jk  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--solvers", default="lm,dls,jt-buss,optx-lm")
    parser.add_argument("--goals", type=int, default=50)
    parser.add_argument("--sync", action="store_true", help="inline CPU dispatch")
    parser.add_argument("--keywords", action="store_true", help="settings as keywords")
    args = parser.parse_args()
    arm = jk.Arm.from_code("BHH")
    goals, _ = jk.reachable_goals(jax.random.key(0), arm, args.goals)
    mode = "inline (--sync)" if args.sync else "asynchronous (default)"
    mode += ", settings as keywords" if args.keywords else ""
    print(f"BHH, {args.goals} reachable goals, float64, {jax.devices()[0].device_kind}, {mode}")
    for name in args.solvers.split(","):
        kw = {}
        if args.keywords:
            solver = jk.get_solver(name)
            kw = dict(max_steps=solver.default_max_steps, max_restarts=8, tol=jk.DEFAULT_TOL)
        t0 = time.perf_counter()
        jax.block_until_ready(jk.solve(arm, goals[0], solver=name, **kw))
        first = time.perf_counter() - t0
        times = []
        for g in goals:
            t0 = time.perf_counter()
            jax.block_until_ready(jk.solve(arm, g, solver=name, **kw))
            times.append(time.perf_counter() - t0)
        med, p90 = np.median(times) * 1e6, np.percentile(times, 90) * 1e6
        print(f"{name:>8}: first call {first:5.1f} s, warm median {med:6.0f} µs, p90 {p90:6.0f} µs")


if __name__ == "__main__":
    main()
