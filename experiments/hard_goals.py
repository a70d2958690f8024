"""#14's accuracy arm: a spatial 3-revolute arm (axes z, y, y; 1 m links along z; limits
±π), goals from FK of uniform random joints, solved by one `solve_batch` and scored by
an independent float64 NumPy FK (`jaxik._jobs.peers.numpy_fk`, not the solver's own).

Run: python experiments/hard_goals.py [--dtype float32|float64] [--goals 10000]
[--solvers lm,dls] [--seed 0]
Prints per solver: success at 1e-4 and 1e-6, the misses' errors, and for the goals
within 5e-3 of the second joint (0, 0, 1) — the "folded at a limit" class, where the
elbow must fold to within ~5e-3 of ±π — their count, success and share of the misses.
"""

import argparse
import dataclasses
import time

import jax


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--dtype", default="float32", choices=("float32", "float64"))
    parser.add_argument("--goals", type=int, default=10_000)
    parser.add_argument("--solvers", default="lm,dls")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    jax.config.update("jax_enable_x64", args.dtype == "float64")
    jax.config.update("jax_num_cpu_devices", 2)
    import jax.numpy as jnp
    import numpy as np

    import jaxik as jk
    from jaxik._jobs.peers import numpy_fk

    dtype = jnp.float64 if args.dtype == "float64" else jnp.float32
    base = jk.Arm.from_code(
        "HHH", axes=[[0, 0, 1], [0, 1, 0], [0, 1, 0]], hinge_limits=(-np.pi, np.pi), dtype=dtype
    )
    arm = dataclasses.replace(base, links=jnp.asarray([[0.0, 0.0, 1.0]] * 3, dtype))
    n = args.goals
    theta = np.random.default_rng(args.seed).uniform(-np.pi, np.pi, (n, 3))
    q = np.zeros((n, 3, 3))
    q[:, :, 0] = theta
    types = np.broadcast_to(np.asarray(arm.joint_types), (n, 3))
    axes = np.broadcast_to(np.asarray(arm.axes, np.float64), (n, 3, 3))
    links = np.broadcast_to(np.asarray(arm.links, np.float64), (n, 3, 3))
    goals = numpy_fk(types, axes, links, q)  # float64, independent of jaxik's FK
    near = np.linalg.norm(goals - np.array([0.0, 0.0, 1.0]), axis=1) < 5e-3  # the folded class
    print(
        f"spatial z-y-y arm, ±π, {n} goals (seed {args.seed}), {args.dtype}, "
        f"{jax.device_count()} CPU devices; {int(near.sum())} goals within 5e-3 of joint 2"
    )
    g = jnp.asarray(goals, dtype)
    for name in args.solvers.split(","):
        jax.block_until_ready(jk.solve_batch(arm, g, solver=name))  # compile
        t0 = time.perf_counter()
        sol = jax.block_until_ready(jk.solve_batch(arm, g, solver=name))
        wall = time.perf_counter() - t0
        qs = np.asarray(sol.q, np.float64)
        err = np.linalg.norm(numpy_fk(types, axes, links, qs) - goals, axis=1)
        miss = np.sort(err[err > 1e-6])[::-1]
        print(
            f"{name:>5}: success@1e-4 {np.mean(err <= 1e-4):.4f}, @1e-6 {np.mean(err <= 1e-6):.4f}"
            f" ({miss.size} misses at 1e-6, largest {miss[:3].tolist()}); near joint 2:"
            f" @1e-4 {np.mean(err[near] <= 1e-4) if near.any() else float('nan'):.4f},"
            f" {int(np.sum(near & (err > 1e-6)))} of the misses;"
            f" mean steps {float(np.mean(np.asarray(sol.steps))):.1f}; {n / wall:,.0f} solves/s"
        )


if __name__ == "__main__":
    main()
