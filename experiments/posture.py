"""What the posture term costs and gives on the limited humanoid (`jaxik.humanoid()`,
5 position effectors, goals from FK of random in-limit poses, float32, `lm` from the
default pose): success scored by a NumPy FK (tests/helpers.numpy_tree), limits by the
tests' NumPy check, the steps a goal, and how far the pose is from the reference (the
default pose) along the goals' null space — the norm of N(q_ref − q) per lane, N from a
central-difference Jacobian of the NumPy FK (additive in ω; a measure, not the solver's
metric) — without a posture and with `with_posture(pull=0.5)` at two step budgets.
Run: python experiments/posture.py [goals]"""

import json
import pathlib
import platform
import sys
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)  # the goals and scores in float64; lm in float32
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
import jaxik as jk  # noqa: E402
from helpers import central_difference, numpy_all_within, numpy_tree  # noqa: E402

N = int(sys.argv[1]) if len(sys.argv) > 1 else 256
TOL = 1e-6


def null_gap(sk, q, ref) -> float:
    """‖N(q_ref − q)‖ over the joints' used slots, N the null space of the position rows."""
    used = (np.asarray(sk.joint_types) == jk.BALL)[:, None] | (np.arange(3) == 0)[None]
    flat = np.asarray(q, np.float64)[used]

    def fk(x):
        full = np.zeros((sk.n_joints, 3))
        full[used] = x
        return numpy_tree(sk, full)[0].reshape(-1)

    J = central_difference(fk, flat)
    _, s, vt = np.linalg.svd(J)
    null = vt[int(np.sum(s > 1e-8 * s[0])) :]
    return float(np.linalg.norm(null @ (np.asarray(ref, np.float64)[used] - flat)))


def main() -> None:
    sk = jk.humanoid(dtype=np.float32)
    keys = jax.random.split(jax.random.key(11), N)
    qs = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, jk.humanoid())
    goals = np.stack([numpy_tree(sk, q)[0] for q in np.asarray(qs)]).astype(np.float32)
    ref = np.asarray(sk.default_pose())
    rows = []
    for label, model, steps in (
        ("lm", sk, 10),
        ("lm + posture 0.5, 40 steps", sk.with_posture(pull=0.5), 40),
        ("lm + posture 0.5, 200 steps", sk.with_posture(pull=0.5), 200),
    ):
        jk.solve_batch(model, goals, max_steps=steps).q.block_until_ready()  # compile
        t = time.perf_counter()
        sol = jk.solve_batch(model, goals, max_steps=steps)
        sol.q.block_until_ready()
        wall = time.perf_counter() - t
        q = np.asarray(sol.q)
        hit = [np.abs(numpy_tree(sk, x)[0] - g).max() <= TOL for x, g in zip(q, goals, strict=True)]
        rows.append(
            dict(
                row=label,
                max_steps=steps,
                solves_per_s=round(N / wall),
                success=float(np.mean(hit)),
                within_limits=bool(numpy_all_within(sk, q)),
                steps=float(np.mean(sol.steps)),
                null_gap=float(np.mean([null_gap(sk, x, ref) for x in q[:64]])),
            )
        )
        print(json.dumps(rows[-1]))
    meta = dict(
        goals=N, dtype="float32", seed=11, jax=jax.__version__, jaxik=jk.__version__,
        device=str(jax.devices()[0]), machine=platform.processor() or platform.machine(),
    )  # fmt: skip
    print(json.dumps(meta))


if __name__ == "__main__":
    main()
