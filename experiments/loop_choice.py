"""While-loop or fixed-step scan? Time both for every solver on one mixed 27-code batch.

Under vmap a while-loop runs until its slowest lane stops (finished lanes are masked);
a scan always runs max_steps. Run: python experiments/loop_choice.py [--per-code N]
Prints a table (the README quotes it); ratios, measured in one run.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxik as jk  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--per-code", type=int, default=40)
    parser.add_argument("--max-steps", type=int, default=60)
    parser.add_argument("--solvers", default=",".join(jk.SOLVERS))
    args = parser.parse_args()
    arms, goals, _ = jk.mixed_batch(jax.random.key(0), jk.all_codes(), args.per_code)
    print(f"{len(goals)} reachable goals, 27 codes, float64, max_steps={args.max_steps}")
    print("| solver | while s | scan s | scan/while | while success@1e-6 | scan success@1e-6 |")
    print("|---|---|---|---|---|---|")
    for name in args.solvers.split(","):
        row = []
        for loop in ("while", "scan"):
            kw = dict(solver=name, max_steps=args.max_steps, loop=loop)
            compiled = jk.compile_batch(arms, goals, **kw)
            call = jk.prepare_batch(arms, goals, **kw)
            jax.block_until_ready(compiled(*call))
            t = time.perf_counter()
            sol = jax.block_until_ready(compiled(*call))
            row.append((time.perf_counter() - t, float(np.mean(np.asarray(sol.error) < 1e-6))))
        (tw, sw), (ts, ss) = row
        print(f"| {name} | {tw:.2f} | {ts:.2f} | {ts / tw:.2f} | {sw:.4f} | {ss:.4f} |", flush=True)


if __name__ == "__main__":
    main()
