"""What one solver step costs, alone: `step` compiled on its own over a
benchmark problem (default: the mixed 27-code batch), lanes-last as the driver runs it
(a problem's one arm shared by every lane, a mixed batch's arms one per lane), float32,
one device.

Run: python experiments/step_cost.py [--solvers lm,dls,jt-buss,pinv,sdls] [--lanes 128,8192]
[--problem mixed|HHH|panda-position|panda-pose]
Prints per solver and lane count: µs per lane-step (best of a few timed loops), the
fusions and multiplies in XLA's optimised step, and XLA's flop count per lane. The
driver steps 128 slots at a time (`_driver._SLOTS`); at that width each fusion's fixed
cost dominates, at 8,192 lanes the arithmetic does.
"""

import argparse
import re
import time

import jax
import jax.numpy as jnp

import jaxik as jk
from jaxik._jobs.bench import BenchConfig
from jaxik._jobs.timing import step_inputs


def measure(name: str, n: int, problem: str) -> str:
    L, goals, q = step_inputs(BenchConfig(), problem, n, jnp.float32)
    s = jk.get_solver(name)

    def step(L, g, q):
        return s.step(L, g, q, s.init(L, g, q))

    compiled = jax.jit(step).lower(L, goals, q).compile()
    text = compiled.as_text()
    body = text[text.index("ENTRY") :]
    fusions = len(re.findall(r"= \S+ fusion\(", body))
    multiplies = len(re.findall(r"= \S+ multiply\(", text))
    cost = compiled.cost_analysis()
    cost = cost[0] if isinstance(cost, list) else cost
    jax.block_until_ready(compiled(L, goals, q))
    reps, best = max(20, 400_000 // n), float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(reps):
            out = compiled(L, goals, q)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t0) / reps / n * 1e6)
    return (
        f"{name:>8} {n:>6} lanes: {best:6.3f} µs/lane-step, {fusions:4d} fusions, "
        f"{multiplies:5d} multiplies, {cost['flops'] / n:7.0f} flops/lane"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--solvers", default="lm,dls,jt-buss,pinv,sdls")
    parser.add_argument("--lanes", default="128,8192")
    parser.add_argument("--problem", default="mixed")
    args = parser.parse_args()
    print(f"{args.problem}, float32, {jax.devices()[0].device_kind}")
    for n in (int(x) for x in args.lanes.split(",")):
        for name in args.solvers.split(","):
            print(measure(name, n, args.problem), flush=True)


if __name__ == "__main__":
    main()
