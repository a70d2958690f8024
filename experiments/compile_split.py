"""Where a cold `solve_batch` compile goes: tracing and lowering, then XLA's compile,
timed apart for one problem and solver at 10,000 goals (float32), with the optimised
program's fusion and while-loop counts (the program an eager call compiles). With
``--first-call``: instead a first `solve_batch` call less the best of five warm ones, as
`jaxik bench`'s compile column reads it, with the answer's steps and success. With
``--new-sizes``: a first call on 9,990 goals, then calls on 10,000, 9,980 and 9,970 (the
same bucket: what a batch size new to a compiled bucket costs).

Run: python experiments/compile_split.py [--problem HHH|mixed|zyy|panda-position|...]
[--solver lm] [--first-call | --new-sizes]
(Set XLA_FLAGS=--xla_force_host_platform_device_count=2 for the bench's two devices.)
"""

import argparse
import re
import time

import jax
import jax.numpy as jnp

import jaxik as jk
from jaxik._batching import bucket, padded
from jaxik._jobs.bench import BenchConfig
from jaxik._jobs.timing import _problem
from jaxik._solve import _solve_batch_jit, prepare_batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--problem", default="HHH")
    parser.add_argument("--solver", default="lm")
    parser.add_argument("--first-call", action="store_true", help="time a first call")
    parser.add_argument("--new-sizes", action="store_true", help="time new batch sizes")
    args = parser.parse_args()
    arm, goals = _problem(BenchConfig(), args.problem, 10_000, jnp.float32)
    if args.new_sizes:
        times = []
        for n in (9_990, 10_000, 9_980, 9_970):
            t0 = time.perf_counter()
            jax.block_until_ready(jk.solve_batch(arm, goals[:n], solver=args.solver))
            times.append(f"{time.perf_counter() - t0:.2f}")
        print(f"{args.problem} {args.solver}: 9,990 / 10,000 / 9,980 / 9,970 goals:", times, "s")
        return
    if args.first_call:
        t0 = time.perf_counter()
        sol = jax.block_until_ready(jk.solve_batch(arm, goals, solver=args.solver))
        first = time.perf_counter() - t0
        warm = []
        for _ in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(jk.solve_batch(arm, goals, solver=args.solver))
            warm.append(time.perf_counter() - t0)
        print(
            f"{args.problem} {args.solver}: first call {first:.2f} s, warm {min(warm) * 1e3:.1f}"
            f" ms, compile {first - min(warm):.2f} s; success {float(jnp.mean(sol.converged)):.4f},"
            f" {float(jnp.mean(sol.steps)):.2f} steps"
        )
        return
    inputs = prepare_batch(arm, goals, solver=args.solver)
    inputs = padded(inputs, bucket(10_000, inputs[6]))
    t0 = time.perf_counter()
    lowered = _solve_batch_jit.lower(*inputs, False)  # type: ignore[attr-defined]
    t1 = time.perf_counter()
    compiled = lowered.compile()
    t2 = time.perf_counter()
    text = compiled.compiled.as_text()
    fusions = len(re.findall(r"= \S+ fusion\(", text))
    loops = len(re.findall(r" while\(", text))
    print(
        f"{args.problem} {args.solver}: trace and lower {t1 - t0:.2f} s, compile {t2 - t1:.2f} s;"
        f" {fusions} fusions, {loops} while loops"
    )


if __name__ == "__main__":
    main()
