"""Which of the humanoid's limits cost its solvers steps: the limited humanoid
(`jaxik.humanoid`) with each kind of limit taken off in turn, on the same goals (FK of
random poses within all of its limits, so every variant can reach them).

Run: python experiments/humanoid_limits.py [goals (2000)] [solver (lm)]
Prints per variant the mean and median steps a goal, success at 1e-6 (the solver's own
error) and the share of goals that needed a restart round; float32, the defaults.
"""

import sys

import jax.numpy as jnp
import numpy as np

import jaxik as jk
from jaxik._jobs.peers import humanoid_goals


def variants(sk):
    """(label, skeleton): the limited humanoid and its variants, by `Skeleton.replace`."""
    inf = jnp.full_like(sk.swing_limit, jnp.inf)
    cone = jnp.isfinite(sk.swing_limit)
    no_st = dict(swing_limit=inf, twist_lower=-inf, twist_upper=inf)
    no_omega = dict(ball_limit=inf)
    no_box = dict(lower=jnp.full_like(sk.lower, -jnp.inf), upper=jnp.full_like(sk.upper, jnp.inf))
    as_omega = dict(ball_limit=jnp.where(cone, sk.swing_limit, sk.ball_limit), **no_st)
    return [
        ("all limits", sk),
        ("swing–twist as |ω| ≤ σmax", sk.replace(**as_omega)),
        ("no swing–twist", sk.replace(**no_st)),
        ("no |ω|", sk.replace(**no_omega)),
        ("boxes only", sk.replace(**no_st, **no_omega)),
        ("none", sk.replace(**no_st, **no_omega, **no_box)),
    ]  # fmt: skip


def main() -> None:
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 2000
    solver = sys.argv[2] if len(sys.argv) > 2 else "lm"
    goals = jnp.asarray(humanoid_goals(0, count, False), jnp.float32)
    print(f"{count} goals, {solver}, float32")
    for label, sk in variants(jk.humanoid(jnp.float32)):
        sol = jk.solve_batch(sk, goals, solver=solver)
        steps = np.asarray(sol.steps)
        print(
            f"{label:>26}: steps {steps.mean():5.1f} (median {np.median(steps):3.0f}), "
            f"success {np.mean(np.asarray(sol.error) <= 1e-6):.4f}, "
            f"restarted {np.mean(np.asarray(sol.restarts) > 0):.3f}",
            flush=True,
        )


if __name__ == "__main__":
    main()
