"""Where a cold `solve_batch` compile goes: tracing and lowering, then XLA's compile,
timed apart for one problem and solver at 10,000 goals (float32), with the optimised
program's fusion and while-loop counts.

Run: python experiments/compile_split.py [--problem HHH|mixed|zyy|panda-position|...]
[--solver lm]
(Set XLA_FLAGS=--xla_force_host_platform_device_count=2 for the bench's two devices.)
"""

import argparse
import re
import time

import jax.numpy as jnp

from jaxik._batching import bucket, padded
from jaxik._jobs.bench import BenchConfig
from jaxik._jobs.timing import _problem
from jaxik._solve import _solve_batch_jit, prepare_batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--problem", default="HHH")
    parser.add_argument("--solver", default="lm")
    args = parser.parse_args()
    arm, goals = _problem(BenchConfig(), args.problem, 10_000, jnp.float32)
    inputs = prepare_batch(arm, goals, solver=args.solver)
    inputs = padded(inputs, bucket(10_000, inputs[6]))
    t0 = time.perf_counter()
    lowered = _solve_batch_jit.lower(*inputs)  # type: ignore[attr-defined]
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
