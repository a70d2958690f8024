"""CCD's own promises, beyond the contract every solver passes (`test_solve.py`): each
sweep ends with the base joint at its best value for the rest of the pose, and a sweep
never increases the error. Checked with the NumPy FK of `helpers`, not jaxik's."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import jaxik as jk
from helpers import CODES, fork, key, numpy_all_within, numpy_effector, numpy_rotation, numpy_tree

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


def _tree_poses(body, count, seed):
    return jax.vmap(jk.random_pose, in_axes=(0, None))(jax.random.split(key(seed, 5), count), body)


def test_on_a_tree_a_sweep_never_raises_the_weighted_error_and_the_root_ends_at_its_best():
    body = fork().replace(weights=[1.0, 2.5])
    c = np.asarray(body.weights, np.float64)
    goals = np.stack([numpy_tree(body, q)[0] for q in _tree_poses(body, 32, 1)])
    q0 = np.asarray(_tree_poses(body, 32, 2))

    def cost(q, g):  # Σ c‖G − E‖², by the NumPy FK
        return np.sum(c * np.sum((numpy_tree(body, q)[0] - g) ** 2, 1))

    before = [cost(q, g) for q, g in zip(q0, goals, strict=True)]
    sol = jk.solve_batch(body, goals, q0, solver="ccd", max_steps=1, max_restarts=0)
    rng = np.random.default_rng(3)
    for q, g, b in zip(np.asarray(sol.q), goals, before, strict=True):
        after = cost(q, g)
        assert after <= b + 1e-12
        # the root moved last: no small turn of it lowers the weighted error (its limit
        # is off), by the NumPy FK and rotations composed here
        for _ in range(8):
            turn = rng.normal(size=3) * 1e-3
            R = numpy_rotation(turn) @ numpy_rotation(q[0])
            w = np.array(Rotation.from_matrix(R).as_rotvec())
            moved = q.copy()
            moved[0] = w
            assert cost(moved, g) >= after - 1e-12


def test_ccd_solves_a_tree_within_its_limits():
    body = fork(root_limit=1.5)
    # ~98.7% converge (960 goals, 3 seeds); the first 48 hold two that miss on most seeds
    goals = np.stack([numpy_tree(body, q)[0] for q in _tree_poses(body, 96, 4)])
    sol = jk.solve_batch(body, goals, solver="ccd")
    assert float(np.mean(sol.converged)) >= 0.95
    assert numpy_all_within(body, sol.q)
    for q, g, ok in zip(np.asarray(sol.q), goals, np.asarray(sol.converged), strict=True):
        if ok:
            np.testing.assert_allclose(numpy_tree(body, q)[0], g, atol=1e-6)
    free = jk.solve(body, {"left": goals[0, 0]}, solver="ccd")  # the right end free
    assert bool(free.converged) and float(free.effector_errors[1]) == 0.0
