"""Choose the damped-least-squares λ: success at 1e-6 and steps over a 27-code batch,
with the settling error clamp (the default) and without it (``settle=False``).

Run: python experiments/tune_dls.py [--per-code N] [--seed S]
Prints a table; the README quotes its output.
"""

import argparse
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import jaxik as jk  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--per-code", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--lambdas", type=float, nargs="+", default=[0.02, 0.05, 0.1, 0.2, 0.4, 0.6]
    )
    args = parser.parse_args()
    arms, goals, _ = jk.mixed_batch(jax.random.key(args.seed), jk.all_codes(), args.per_code)
    print(f"{len(goals)} reachable goals, 27 codes, float64, default start pose and restarts")
    print("| λ | settle | success@1e-6 | success@1e-3 | median steps | p95 steps | mean steps "
          "| restarts/goal | s |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for lam, settle in [(lam, settle) for lam in args.lambdas for settle in (True, False)]:
        t = time.perf_counter()
        solver = jk.DampedLeastSquares(damping=lam, settle=settle)
        sol = jk.solve_batch(arms, goals, solver=solver)
        err = np.asarray(sol.error)
        steps = np.asarray(sol.steps)
        dt = time.perf_counter() - t
        print(
            f"| {lam} | {settle} | {np.mean(err < 1e-6):.4f} | {np.mean(err < 1e-3):.4f} | "
            f"{np.median(steps):.0f} | {np.percentile(steps, 95):.0f} | {np.mean(steps):.2f} | "
            f"{np.mean(np.asarray(sol.restarts)):.3f} | {dt:.1f} |"
        )


if __name__ == "__main__":
    main()
