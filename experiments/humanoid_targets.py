"""The issue's accuracy targets on the limited humanoid (`jaxik.humanoid()`: 20 joints,
52 DoF, box, |ω| and swing–twist limits): `lm` in float64 on position goals (target
≥ 99.99% at 1e-6 m) and on full poses of all 5 effectors (≥ 99.9% at 1e-6 m and 1e-6
rad), in float32 and float64. Goals: FK of random in-limit poses; every pose scored by
the tests' NumPy FK (tests/helpers.numpy_tree: positions and frames) and limits by
their NumPy check, not by the solver's own error.
Run: XLA_FLAGS=--xla_force_host_platform_device_count=2 \
    python experiments/humanoid_targets.py [goals]"""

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

N = int(sys.argv[1]) if len(sys.argv) > 1 else 10000
TOL = 1e-6


def angle(R: np.ndarray) -> np.ndarray:
    """The rotation angle of each (…, 3, 3) rotation."""
    return np.arccos(np.clip((np.trace(R, axis1=-2, axis2=-1) - 1) / 2, -1.0, 1.0))


def row(dtype, pose: bool, qs) -> dict:
    sk = jk.humanoid(dtype=dtype)
    frames = [numpy_tree(sk, q) for q in qs]
    if pose:
        goals = np.zeros((len(qs), 5, 4, 4))
        goals[..., 3, 3] = 1
        goals[..., :3, :3] = np.stack([f[1] for f in frames])
        goals[..., :3, 3] = np.stack([f[0] for f in frames])
    else:
        goals = np.stack([f[0] for f in frames])
    g = goals.astype(dtype)
    t0 = time.perf_counter()
    sol = jk.solve_batch(sk, g)
    sol.q.block_until_ready()
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = jk.solve_batch(sk, g)
    sol.q.block_until_ready()
    wall = time.perf_counter() - t0
    ok = []
    for q, f in zip(np.asarray(sol.q, np.float64), frames, strict=True):
        pos, rot = numpy_tree(sk, q)
        good = np.linalg.norm(pos - f[0], axis=-1).max() <= TOL  # each effector's distance
        if pose:
            good = good and angle(np.swapaxes(rot, -1, -2) @ f[1]).max() <= TOL
        ok.append(good)
    return dict(
        dtype=np.dtype(dtype).name,
        goals="5 poses" if pose else "5 positions",
        solves_per_s=round(len(qs) / wall),
        success=float(np.mean(ok)),
        solver_converged=float(np.mean(np.asarray(sol.converged))),
        limits_held=bool(numpy_all_within(sk, sol.q)),
        mean_steps=float(np.mean(np.asarray(sol.steps))),
        first_call_s=round(first, 1),
    )


def main() -> None:
    limited = jk.humanoid()
    keys = jax.random.split(jax.random.key(20261218), N)
    qs = np.asarray(jax.vmap(jk.random_pose, in_axes=(0, None))(keys, limited), np.float64)
    out = dict(
        date=time.strftime("%Y-%m-%d"), machine=platform.processor() or platform.machine(),
        devices=len(jax.devices()), jax=jax.__version__, goals=N, seed=20261218, tol=TOL,
    )  # fmt: skip
    print(json.dumps(out))
    for dtype, pose in ((np.float64, False), (np.float32, True), (np.float64, True)):
        print(json.dumps(row(dtype, pose, qs)), flush=True)


if __name__ == "__main__":
    main()
