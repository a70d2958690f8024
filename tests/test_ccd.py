"""CCD's own promises, beyond the contract every solver passes (`test_solve.py`): each
sweep ends with the base joint at its best value for the rest of the pose, and a sweep
never increases the error. Checked with the NumPy FK of `helpers`, not jaxik's."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import CODES, key, numpy_all_within, numpy_effector

pytestmark = pytest.mark.xdist_group("ccd")


@pytest.fixture(scope="module")
def batch():
    arms, goals, labels = jk.mixed_batch(key(41), CODES, 3)
    wild = jax.vmap(jk.random_pose)(jax.random.split(key(42), len(goals)), arms)
    return arms, goals, wild, np.asarray(labels)


def test_one_sweep_leaves_the_base_joint_at_its_best(batch):
    """The base joint moves last in a tip-to-base sweep: after one sweep no value of it
    (a dense scan of its range, the other joints held) brings E nearer the goal; a ball
    base joint inside its limit points E − base straight at the goal."""
    arms, goals, q0, labels = batch
    sol = jk.solve_batch(arms, goals, q0, solver="ccd", max_steps=1, max_restarts=0)
    q = np.asarray(sol.q)
    g = np.asarray(goals)
    err = np.linalg.norm(numpy_effector(arms, q) - g, axis=1)
    checked = {"H": 0, "P": 0, "B": 0}
    for b, code in enumerate(labels):
        arm = jax.tree_util.tree_map(lambda x, b=b: x[b], arms)
        if code[0] == "B":
            E = numpy_effector(arm, q[b])
            if np.linalg.norm(q[b, 0]) < 0.99 * float(arm.ball_limit[0]):
                cos = E @ g[b] / (np.linalg.norm(E) * np.linalg.norm(g[b]))
                assert cos > 1 - 1e-9, (code, cos)
                checked["B"] += 1
            continue
        lo, hi = float(arm.lower[0, 0]), float(arm.upper[0, 0])
        scan = np.repeat(q[b][None], 2001, axis=0)
        scan[:, 0, 0] = np.linspace(lo, hi, 2001)
        best = np.linalg.norm(numpy_effector(arm, scan) - g[b], axis=1).min()
        assert err[b] <= best + 1e-9, (code, err[b], best)
        checked[code[0]] += 1
    assert min(checked.values()) >= 10, checked  # every base type was checked


def test_a_sweep_never_increases_the_error_and_limits_hold(batch):
    arms, goals, q0, labels = batch
    sol = jk.solve_batch(arms, goals, q0, solver="ccd", max_restarts=0, history=True)
    h = np.asarray(sol.history)
    assert np.all(np.diff(h, axis=1) <= 0.0)
    assert np.all(h[:, -1] < h[:, 0])  # and every lane made progress
    assert numpy_all_within(arms, sol.q)
    err = np.linalg.norm(numpy_effector(arms, np.asarray(sol.q)) - np.asarray(goals), axis=1)
    assert np.mean(err <= jk.DEFAULT_TOL) > 0.8  # most lanes without a restart


def test_the_hinge_move_is_the_best_angle_in_any_range():
    """`_hinge_angle` against a dense scan: the distance to a target φ further round is
    2 − 2cos(x − (θ + φ)), so the best x in [lo, hi] has the smallest angular gap to
    θ + φ; ranges finite, half-infinite or wider than a turn."""
    from jaxik._solver._aim import _hinge_angle

    rng = np.random.default_rng(43)
    cases = []
    for _ in range(400):
        lo = rng.uniform(-4, 1)
        hi = lo + rng.choice([rng.uniform(0.1, 3), rng.uniform(3, 8)])
        lo, hi = rng.choice(
            [(lo, hi), (-np.inf, hi), (lo, np.inf), (-np.inf, np.inf)], p=[0.6, 0.15, 0.15, 0.1]
        )
        theta = np.clip(rng.uniform(-5, 5), lo, hi)
        cases.append((theta, rng.uniform(-np.pi, np.pi), lo, hi))
    th, phi, lo, hi = (jnp.asarray(c) for c in np.asarray(cases).T)
    got = np.asarray(_hinge_angle(th, phi, lo, hi))
    for (t, f, a, b), x in zip(cases, got, strict=True):
        assert a <= x <= b
        grid = np.linspace(max(a, t - 10), min(b, t + 10), 20001)
        best = 1 - np.cos(grid - (t + f))
        assert 1 - np.cos(x - (t + f)) <= best.min() + 1e-9, (t, f, a, b, x)
