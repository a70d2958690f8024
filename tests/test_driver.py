"""The one driver (`_driver`) with scripted solvers: convergence, the step budget,
stalls, NaN steps, restarts and histories, against numbers worked out by hand.

The scripted solver moves the three slides of a PPP arm (limits off, links 1 along +y)
so that the end effector closes a fixed fraction of its distance to a goal on the y
axis each step: after k steps the error is exactly s·factorᵏ for a start error s."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk

ARM = jk.Arm.from_code("PPP", limits=False)  # E = (0, 3 + d1 + d2 + d3, 0)


class Scripted(jk.AbstractSolver):
    factor: float = 0.1
    nan_at: int = -1  # the step that returns NaN (-1: never)

    def init(self, arm, goal, y):
        return jnp.zeros(goal.shape[1:], jnp.int32)

    def step(self, arm, goal, y, state):
        residual = goal[1] - (3.0 + y[0, 0] + y[1, 0] + y[2, 0])
        y1 = y.at[:, 0].add((1.0 - self.factor) * residual / 3.0)
        y1 = jnp.where(state + 1 == self.nan_at, jnp.nan, y1)
        return self.error(arm, goal, y), y1, state + 1

    def terminate(self, arm, goal, y, state):
        return jnp.zeros(goal.shape[1:], bool)


def goals(*s):
    """Goals at start error s from the default pose (unbounded slides at 0: E_y = 3)."""
    return jnp.asarray([[0.0, 3.0 + v, 0.0] for v in s])


def test_convergence_steps_and_history_are_exact():
    sol = jk.solve_batch(ARM, goals(0.5, -0.05), solver=Scripted(0.1), history=True, max_steps=20)
    # 0.5·0.1⁶ = 5e-7 ≤ 1e-6 after 6 steps; 0.05·0.1⁵ = 5e-7 after 5
    np.testing.assert_array_equal(sol.steps, [6, 5])
    np.testing.assert_array_equal(sol.converged, [True, True])
    np.testing.assert_array_equal(sol.result, [jk.Result.CONVERGED] * 2)
    np.testing.assert_array_equal(sol.restarts, [0, 0])
    expect = 0.5 * 0.1 ** np.arange(7)
    np.testing.assert_allclose(sol.history[0, :7], expect, rtol=1e-9)
    np.testing.assert_allclose(sol.history[0, 7:], expect[-1], rtol=1e-9)  # padded
    np.testing.assert_allclose(sol.error, [5e-7, 5e-7], rtol=1e-9)


def test_budget_runs_out_and_the_last_pose_is_scored():
    sol = jk.solve_batch(
        ARM, goals(0.5), solver=Scripted(0.9), max_steps=5, max_restarts=0, patience=100
    )
    assert int(sol.steps[0]) == 5 and int(sol.result[0]) == jk.Result.MAX_STEPS
    np.testing.assert_allclose(sol.error[0], 0.5 * 0.9**5, rtol=1e-9)
    assert not bool(sol.converged[0])


def test_an_attempt_that_does_not_halve_its_error_stalls():
    # 0.9ᵏ first drops below 1/2 at k = 7: with patience 3 the attempt stops first
    sol = jk.solve_batch(
        ARM, goals(0.5), solver=Scripted(0.9), max_steps=50, max_restarts=0, patience=3
    )
    assert int(sol.result[0]) == jk.Result.STALLED
    assert 3 <= int(sol.steps[0]) <= 4
    np.testing.assert_allclose(sol.error[0], 0.5 * 0.9 ** int(sol.steps[0]), rtol=1e-9)


def test_a_nan_step_keeps_the_best_finite_pose():
    sol = jk.solve_batch(
        ARM, goals(0.5), solver=Scripted(0.5, nan_at=3), max_steps=50, max_restarts=0
    )
    assert int(sol.result[0]) == jk.Result.NONFINITE
    assert bool(jnp.all(jnp.isfinite(sol.q)))
    np.testing.assert_allclose(sol.error[0], 0.5 * 0.5**2, rtol=1e-9)  # the pose after 2
    e = abs(3.0 + 0.5 - (3.0 + float(jnp.sum(sol.q[0, :, 0]))))
    np.testing.assert_allclose(sol.error[0], e, rtol=1e-9)


def test_restart_rounds_run_only_for_the_lanes_above_tol():
    solver = Scripted(0.9)
    sol = jk.solve_batch(
        ARM, goals(0.5, 0.0), solver=solver, max_steps=4, max_restarts=2, copies=3, patience=100
    )
    # lane 0 never reaches tol: attempt 0 (4 steps) + round 1's 2 copies and round 2's
    # 3 (min(copies, 2^r)) × 4 steps
    assert int(sol.restarts[0]) == 2 and int(sol.steps[0]) == 4 + (2 + 3) * 4
    # lane 1 starts on its goal: converged with no step and no restart
    assert int(sol.restarts[1]) == 0 and int(sol.steps[1]) == 0 and bool(sol.converged[1])
    # restarting never makes a lane worse than its first attempt
    first = jk.solve_batch(
        ARM, goals(0.5), solver=solver, max_steps=4, max_restarts=0, patience=100
    )
    assert float(sol.error[0]) <= float(first.error[0])
    np.testing.assert_allclose(first.error[0], 0.5 * 0.9**4, rtol=1e-9)


def test_a_lane_does_not_depend_on_the_other_lanes():
    solver = Scripted(0.9)
    kw = dict(solver=solver, max_steps=4, max_restarts=2, copies=3, patience=100)
    alone = jk.solve_batch(ARM, goals(0.3), **kw)
    mixed = jk.solve_batch(ARM, goals(0.7, 0.3, 0.0, -0.2), **kw)
    for field in ("error", "steps", "restarts", "result"):
        np.testing.assert_allclose(getattr(mixed, field)[1], getattr(alone, field)[0])
    np.testing.assert_allclose(mixed.q[1], alone.q[0], atol=1e-14)


def test_a_solver_setting_passed_as_an_option_is_an_unknown_keyword():
    with pytest.raises(TypeError, match=r"unknown keyword\(s\) \['max_step'\]"):
        jk.solve_batch(ARM, goals(0.1), solver=Scripted(), max_step=3)


def test_a_lane_that_stops_between_its_target_and_tol_is_restarted():
    """float32: an attempt aims at tol less an FK's rounding (5e-7 for tol 1e-6 here); an
    attempt whose budget ends at 7.2e-7 — converged by its own FK, but not by the margin
    that makes another FK agree — gets a restart round, which takes it below the target."""
    arm = jk.Arm.from_code("PPP", limits=False, dtype=jnp.float32)
    g = jnp.asarray([[0.0, 3.5, 0.0]], jnp.float32)
    kw = dict(solver=Scripted(0.5), max_steps=19, copies=2, patience=100)
    once = jk.solve_batch(arm, g, max_restarts=0, **kw)
    assert 5e-7 < float(once.error[0]) <= 1e-6 and bool(once.converged[0])
    sol = jk.solve_batch(arm, g, max_restarts=1, **kw)
    assert int(sol.restarts[0]) == 1 and float(sol.error[0]) <= 5e-7


def test_a_lane_still_halving_its_error_continues_with_fewer_copies():
    """Error ×0.4 a step from 0.5: within tol (1e-6) after 15 steps, 2 an attempt. Each
    attempt ends on its budget having just halved the error, so each round takes the
    last round's copies (`round_copies` of r − 1): 1, 2, then 3 — copy 0 continues, the
    others start at random and spend their 2 steps far away. Attempt 0 and rounds 1–6
    take 14 steps of copy 0; round 7's copy 0 converges in its first."""
    sol = jk.solve_batch(
        ARM, goals(0.5), solver=Scripted(0.4), max_steps=2, max_restarts=8, copies=3
    )
    assert bool(sol.converged[0]) and int(sol.restarts[0]) == 7
    copies = [1, 1, 2, 3, 3, 3, 3]  # attempt 0, then rounds 1–6 (each 2 steps a copy)
    assert int(sol.steps[0]) == 2 * sum(copies) + 1 + 2 * 2  # round 7: 1 + 2 others × 2
    np.testing.assert_allclose(sol.error[0], 0.5 * 0.4**15, rtol=1e-9)
