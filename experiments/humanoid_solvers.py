"""The position-goal methods without a Jacobian on the humanoid: `fabrik` (sub-bases)
and `ccd` with their defaults, on the limited humanoid (`jaxik.humanoid()`: box, |ω| and
swing–twist limits) and without its limits, pinned and on a free root, float64, goals
from FK of random poses of the model solved. Success at 1e-6 m for every effector by
the tests' NumPy FK (tests/helpers.numpy_tree), limits by their NumPy check.
Run: python experiments/humanoid_solvers.py [goals]"""

import json
import pathlib
import platform
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import jaxik as jk  # noqa: E402
from helpers import numpy_all_within, numpy_tree  # noqa: E402

N = int(sys.argv[1]) if len(sys.argv) > 1 else 128
TOL = 1e-6


def row(sk, solver: str, goals) -> dict:
    t0 = time.perf_counter()
    jk.solve_batch(sk, goals, solver=solver).q.block_until_ready()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = jk.solve_batch(sk, goals, solver=solver)
    sol.q.block_until_ready()
    wall = time.perf_counter() - t0
    qs = np.asarray(sol.q)
    pairs = zip(qs, goals, strict=True)
    worst = np.array([np.abs(numpy_tree(sk, q)[0] - g).max() for q, g in pairs])
    return dict(
        solver=solver,
        solves_per_s=round(len(goals) / wall, 1),
        success=float(np.mean(worst <= TOL)),
        median_error_m=float(np.median(worst)),
        mean_steps=float(np.mean(np.asarray(sol.steps))),
        limits_held=bool(numpy_all_within(sk, sol.q)),
        first_call_s=round(first, 1),
    )


def main() -> None:
    print(json.dumps(dict(
        date=time.strftime("%Y-%m-%d"), machine=platform.processor() or platform.machine(),
        devices=len(jax.devices()), jax=jax.__version__, goals=N, seed=3, tol=TOL,
    )))  # fmt: skip
    for root in ("pinned", "free"):
        for limits in (True, False):
            sk = jk.humanoid(limits=limits, root=root)
            keys = jax.random.split(jax.random.key(3), N)
            qs = np.asarray(jax.vmap(jk.random_pose, in_axes=(0, None))(keys, sk))
            goals = np.stack([numpy_tree(sk, q)[0] for q in qs])
            for solver in ("fabrik", "ccd"):
                info = dict(root=root, limits=limits)
                print(json.dumps(info | row(sk, solver, goals)), flush=True)


if __name__ == "__main__":
    main()
