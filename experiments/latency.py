"""Single-call latency of `jaxik.solve`: one arm, one goal, warm (after the first call).

Run: python experiments/latency.py [--solvers lm,dls,jt-buss,optx-lm] [--goals 50] [--sync]
Prints the first call (compilation) and the median and p90 of warm calls, float64.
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
    args = parser.parse_args()
    arm = jk.Arm.from_code("BHH")
    goals, _ = jk.reachable_goals(jax.random.key(0), arm, args.goals)
    mode = "inline (--sync)" if args.sync else "asynchronous (default)"
    print(f"BHH, {args.goals} reachable goals, float64, {jax.devices()[0].device_kind}, {mode}")
    for name in args.solvers.split(","):
        t0 = time.perf_counter()
        jax.block_until_ready(jk.solve(arm, goals[0], solver=name))
        first = time.perf_counter() - t0
        times = []
        for g in goals:
            t0 = time.perf_counter()
            jax.block_until_ready(jk.solve(arm, g, solver=name))
            times.append(time.perf_counter() - t0)
        med, p90 = np.median(times) * 1e6, np.percentile(times, 90) * 1e6
        print(f"{name:>8}: first call {first:5.1f} s, warm median {med:6.0f} µs, p90 {p90:6.0f} µs")


if __name__ == "__main__":
    main()
