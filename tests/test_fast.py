"""`fast_solve`: its batch-minor kinematics against `frames` and the analytic Jacobian,
its ball update against SO(3) composition, its solves against an independent FK, and
the sharded path against the unsharded one (2 forced CPU devices, in a subprocess)."""

import json
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import CODES, key
from jaxik import _fast, _jacobian, _so3

PER_CODE = 6
ARMS, GOALS, LABELS = jk.mixed_batch(key(40), CODES, PER_CODE)


def _lanes(x):
    """A batch-first array as the fast path holds it: lanes last."""
    return jnp.moveaxis(x, 0, -1)


def test_batch_minor_kinematics_match_frames_and_the_analytic_jacobian():
    B = len(GOALS)
    L = _fast._soa(ARMS, B)
    q = jax.vmap(jk.random_pose)(jax.random.split(key(41), B), ARMS)
    ps, Rs, _ = _fast._fk(L, _lanes(q))
    fr = jax.vmap(jk.frames)(ARMS, q)
    np.testing.assert_allclose(jnp.moveaxis(jnp.stack(ps), -1, 0), fr.positions, atol=1e-13)
    np.testing.assert_allclose(jnp.moveaxis(jnp.stack(Rs), -1, 0), fr.rotations[:, :-1], atol=1e-13)
    C = _fast._columns(L, ps, Rs)  # (n, slot, 3, B)
    J = jax.vmap(lambda a, f: _jacobian.analytic_jacobian(a, f)[0])(ARMS, fr)  # (B, 3, n*3)
    cols = jnp.moveaxis(C, -1, 0).reshape(B, -1, 3).transpose(0, 2, 1)
    np.testing.assert_allclose(cols, J, atol=1e-13)


def test_ball_update_is_composition_to_first_order():
    w = jnp.array([0.7, -0.4, 1.1])
    v = jnp.array([0.3, 0.5, -0.2])
    th2 = jnp.sum(w * w)
    th = jnp.sqrt(th2)
    coef = (jnp.sin(th) / th, (1 - jnp.cos(th)) / th2, th2)
    gaps = []
    for eps in (1e-2, 1e-3):
        exact = _so3.compose_rotvec(eps * v, w)
        approx = _fast._log_step(w[:, None], eps * v[:, None], tuple(c[None] for c in coef))
        gaps.append(float(jnp.abs(approx[:, 0] - exact).max()))
    assert gaps[1] < gaps[0] / 50  # second order: ×100 for a tenth of the step
    assert gaps[1] < 1e-5


def test_fast_solve_reaches_mixed_goals_within_limits():
    sol = jk.fast_solve(ARMS, GOALS)
    assert sol.q.shape == (len(GOALS), 3, 3) and sol.history.shape == (len(GOALS), 0)
    # an independent check of the reported error: the library's own FK
    err = jnp.linalg.norm(GOALS - jax.vmap(jk.end_effector)(ARMS, sol.q), axis=1)
    np.testing.assert_allclose(sol.error, err, atol=1e-12)
    np.testing.assert_array_equal(sol.converged, err <= 1e-6)
    assert float(jnp.mean(sol.converged)) >= 0.99
    assert bool(jnp.all(jax.vmap(jk.within_limits)(ARMS, sol.q)))
    assert bool(jnp.all(sol.steps >= 0)) and int(sol.steps.max()) > 0


def test_fast_solve_float32_and_a_shared_arm():
    arm = jk.Arm.from_code("BHH", dtype=jnp.float32)
    goals, _ = jk.reachable_goals(key(42), arm, 64)
    sol = jk.fast_solve(arm, goals)
    assert sol.q.dtype == jnp.float32 and sol.error.dtype == jnp.float32
    assert bool(jnp.all(jnp.isfinite(sol.q)))
    assert float(jnp.mean(sol.error <= 1e-5)) >= 0.98
    stacked = jk.stack_arms([arm] * 64)
    assert bool(jnp.all(jax.vmap(jk.within_limits)(stacked, sol.q)))


def test_restart_rounds_rescue_what_round_zero_misses():
    first = jk.fast_solve(ARMS, GOALS, rounds=0)
    full = jk.fast_solve(ARMS, GOALS)
    assert float(jnp.mean(full.converged)) > float(jnp.mean(first.converged))
    assert bool(jnp.all(full.error <= first.error))  # a lane only ever improves
    assert int(full.restarts.max()) > 0 and int(first.restarts.max()) == 0


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        (dict(rounds=-1), "rounds"),
        (dict(first_steps=0), "first_steps"),
        (dict(budget=0.0), "budget"),
        (dict(tol=float("nan")), "tol"),
        (dict(damping=-1.0), "damping"),
    ],
)
def test_bad_settings_are_rejected(kwargs, fragment):
    with pytest.raises(ValueError, match=fragment):
        jk.fast_solve(ARMS, GOALS, **kwargs)


def test_bad_batches_are_rejected():
    with pytest.raises(ValueError, match="shape"):
        jk.fast_solve(ARMS, GOALS[:, :2])
    with pytest.raises(ValueError, match="arms for"):
        jk.fast_solve(ARMS, GOALS[:5])
    with pytest.raises(ValueError, match="dtype"):
        jk.fast_solve(ARMS, GOALS.astype(jnp.float32))
    with pytest.raises(ValueError, match="padded"):
        jk.fast_solve(ARMS, GOALS, jnp.zeros((len(GOALS), 5)))


SHARDED = textwrap.dedent(
    """
    import json, jax, numpy as np
    jax.config.update("jax_num_cpu_devices", 2)
    jax.config.update("jax_enable_x64", True)
    import jaxik as jk
    arms, goals, _ = jk.mixed_batch(jax.random.key(7), jk.all_codes(), 12)
    one = jk.fast_solve(arms, goals, chunk=64, devices=jax.devices()[:1])
    two = jk.fast_solve(arms, goals, chunk=128)  # the same 64-lane groups, one per device
    print(json.dumps({
        "devices": len(jax.devices()),
        "q_gap": float(np.abs(np.asarray(one.q) - np.asarray(two.q)).max()),
        "same_converged": bool(np.array_equal(one.converged, two.converged)),
        "same_steps": bool(np.array_equal(one.steps, two.steps)),
        "success": float(np.mean(two.converged)),
    }))
    """
)


def test_sharded_over_two_devices_matches_one_device():
    """XLA's CPU code differs with the device count, so agreement is to rounding
    (measured: 6e-15 in float64), not bit for bit."""
    proc = subprocess.run(
        [sys.executable, "-c", SHARDED], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["devices"] == 2
    assert out["q_gap"] < 1e-10
    assert out["same_converged"] and out["same_steps"]
    assert out["success"] >= 0.99
