"""How close each solver ends to a goal out of reach: |error − distance| by distance;
and what the same solver costs on reachable goals (success and mean steps).

HHH (links 1, reach 3, hinges ±150°) and goals in its plane at a distance d past its
reach, in directions its base hinge can point the stretched arm at: the closest point is
the stretched arm's tip and the distance is d (worked out by hand, not by a solver). The
error is scored by a planar FK written here (hinge i turns the arm by q_i about z, links
along y), not jaxik's; the solvers' defaults (restarts included).

The reachable goals: `mixed_batch`, 100 per code over the 27 codes, success at 1e-6 by
jaxik's own error.

Run: python experiments/unreachable.py [--per-distance N] [--seed S] [--float32]
Prints a Markdown table (the largest gap per distance); docs/solvers.md quotes it.
"""

import argparse
import sys

import jax

jax.config.update("jax_enable_x64", "--float32" not in sys.argv)

import numpy as np  # noqa: E402

import jaxik as jk  # noqa: E402

DISTANCES = (0.001, 0.01, 0.1, 0.5, 2.0, 7.0)
SOLVERS = {
    "lm": "lm",
    "lm, curvature=True": jk.LevenbergMarquardt(curvature=True),
    "dls": jk.DampedLeastSquares(),
    "dls, settle=False": jk.DampedLeastSquares(settle=False),
    "dls, clamp=0.2, settle=False": jk.DampedLeastSquares(clamp=0.2, settle=False),
    "dls, damping=0.2": jk.DampedLeastSquares(damping=0.2),
    "pinv": jk.PseudoInverse(),
    "pinv, settle=False": jk.PseudoInverse(settle=False),
    "pinv, clamp=0.2, settle=False": jk.PseudoInverse(clamp=0.2, settle=False),
    "sdls": "sdls",
    "sdls, settle=False": jk.SelectivelyDampedLeastSquares(settle=False),
    "jt-buss": "jt-buss",
    "jt-buss, settle=False": jk.JacobianTranspose("buss", settle=False),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--per-distance", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--float32", action="store_true")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    dist = np.repeat(DISTANCES, args.per_distance)
    angle = rng.uniform(-2.5, 2.5, dist.shape)  # the base hinge reaches ±2.618
    goals = (3 + dist)[:, None] * np.stack([-np.sin(angle), np.cos(angle), 0 * angle], 1)
    dtype = "float32" if args.float32 else "float64"
    goals = goals.astype(dtype)
    arm = jk.Arm.from_code("HHH", dtype=dtype)
    print(f"{len(goals)} HHH goals past its reach, {dtype}, seed {args.seed}, jaxik defaults")
    key = jax.random.key(args.seed)
    arms, reachable, _ = jk.mixed_batch(key, jk.all_codes(), 100, dtype=dtype)
    head = " | ".join(f"d = {d:g}" for d in DISTANCES)
    print(f"| solver | {head} | mean steps | reachable: success | mean steps |")
    print("|---" * (len(DISTANCES) + 4) + "|")
    for name, solver in SOLVERS.items():
        sol = jk.solve_batch(arm, goals, solver=solver)
        turn = np.cumsum(np.asarray(sol.q, np.float64)[:, :, 0], axis=1)  # hinge angles
        tip = np.stack([-np.sin(turn).sum(1), np.cos(turn).sum(1), 0 * turn[:, 0]], 1)
        error = np.linalg.norm(tip - goals, axis=1)
        gap = np.abs(error - dist)
        cells = [f"{gap[dist == d].max():.1e}" for d in DISTANCES]
        ok = jk.solve_batch(arms, reachable, solver=solver)
        cells += [
            f"{np.mean(np.asarray(sol.steps)):.0f}",
            f"{np.mean(np.asarray(ok.converged)):.4f}",
        ]
        cells += [f"{np.mean(np.asarray(ok.steps)):.2f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
