"""The solvers through `jaxik.solve` / `solve_batch`: convergence, limits, honesty."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import jaxik as jk
from helpers import CODES, key

ALL_SOLVERS = sorted(jk.SOLVERS)


def test_lm_reaches_1e6_on_99_percent_for_every_code():
    per_code = 100
    arms, goals, labels = jk.mixed_batch(key(11), CODES, per_code)
    sol = jk.solve_batch(arms, goals, solver="lm")
    err = np.asarray(sol.error)
    labels = np.asarray(labels)
    rates = {c: float(np.mean(err[labels == c] < 1e-6)) for c in CODES}
    assert all(r >= 0.99 for r in rates.values()), rates
    assert np.all(np.asarray(sol.converged) == (err <= jk.DEFAULT_TOL))


@pytest.mark.parametrize("code", ["HHH", "BHH", "PHH"])
def test_jacobian_transpose_buss_is_monotone_on_small_steps(code):
    arm = jk.Arm.from_code(code)
    goals, _ = jk.reachable_goals(key(12), arm, 32)
    small = jk.JacobianTranspose(alpha="buss", max_step=0.01)
    sol = jk.solve_batch(arm, goals, solver=small, max_steps=200, restarts=0)
    h = np.asarray(sol.history)
    assert np.all(np.diff(h, axis=1) <= 1e-12), np.max(np.diff(h, axis=1))
    assert np.all(h[:, -1] < h[:, 0])


def test_jacobian_transpose_leaves_the_seeds_gap_on_a_short_budget():
    arm = jk.Arm.from_code("HHH")
    goals, _ = jk.reachable_goals(key(13), arm, 200)
    budget = 20
    jt = jk.solve_batch(arm, goals, solver="jt-buss", max_steps=budget, restarts=0)
    lm = jk.solve_batch(arm, goals, solver="lm", max_steps=budget, restarts=0)
    gap = float(np.median(np.asarray(jt.error)))
    assert gap > 1e-5, gap
    assert gap < float(np.median(np.asarray(jt.history[:, 0])))  # it did make progress
    assert float(np.median(np.asarray(lm.error))) < 1e-6
    assert np.mean(np.asarray(jt.converged)) < np.mean(np.asarray(lm.converged))


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_solver_contract(solver):
    arm = jk.Arm.from_code("BPH")
    goals, _ = jk.reachable_goals(key(14), arm, 6)
    goals = goals.at[-1].set(jnp.asarray([0.0, 9.0, 0.0]))  # one unreachable
    max_steps = 60
    f = jax.jit(jax.vmap(lambda g: jk.solve(arm, g, solver=solver, max_steps=max_steps)))
    sol = f(goals)
    assert sol.q.shape == (6, arm.n_dof) and sol.history.shape == (6, max_steps + 1)
    assert sol.q.dtype == jnp.float64 and sol.error.dtype == jnp.float64
    for i in range(6):
        k = int(sol.steps[i])
        h = np.asarray(sol.history[i])
        assert 0 <= k <= max_steps
        np.testing.assert_allclose(sol.error[i], h[: k + 1].min(), rtol=0, atol=0)
        np.testing.assert_allclose(h[k + 1 :], h[k])
        recomputed = jnp.linalg.norm(goals[i] - jk.end_effector(arm, sol.q[i]))
        np.testing.assert_allclose(sol.error[i], recomputed, atol=1e-12)
        assert bool(sol.converged[i]) == (float(sol.error[i]) <= jk.DEFAULT_TOL)
        assert bool(sol.converged[i]) == (int(sol.result[i]) == jk.Result.CONVERGED)
        assert bool(jk.within_limits(arm, arm.to_padded(sol.q[i])))
    assert not bool(sol.converged[-1])


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_float32_in_float32_out_with_x64_on(solver):
    if isinstance(jk.get_solver(solver), jk.Optimistix):
        # optimistix 0.1.0 builds parts of its solver state in the default float dtype,
        # so a float32 problem with x64 *on* fails inside optimistix (dtype mismatches
        # in a cond or a linear solve). Plain float32 (x64 off) works for every solver:
        # tests/test_dtypes.py runs it in a subprocess.
        pytest.xfail("optimistix: float32 problem under jax_enable_x64")
    arm32 = jk.Arm.from_code("BPH", dtype=jnp.float32)
    goal = jnp.asarray([0.5, 1.8, 0.3], jnp.float32)
    s32 = jk.solve(arm32, goal, solver=solver, max_steps=20)
    assert s32.q.dtype == jnp.float32 and s32.error.dtype == jnp.float32
    assert s32.history.dtype == jnp.float32


def test_while_and_scan_loops_agree():
    arm = jk.Arm.from_code("HBH")
    goals, _ = jk.reachable_goals(key(15), arm, 16)
    for solver in ("dls",):
        a = jk.solve_batch(arm, goals, solver=solver, max_steps=80, loop="while")
        b = jk.solve_batch(arm, goals, solver=solver, max_steps=80, loop="scan")
        np.testing.assert_array_equal(a.steps, b.steps)
        np.testing.assert_allclose(a.q, b.q, atol=1e-12)
        np.testing.assert_allclose(a.history, b.history, atol=1e-12)


@st.composite
def problems(draw, n):
    code = draw(st.text(alphabet="HPB", min_size=n, max_size=n))
    lengths = draw(st.lists(st.floats(0.3, 1.5), min_size=n, max_size=n))
    lo = draw(st.floats(-3.0, 0.0))
    hi = draw(st.floats(0.05, 3.0))
    plo = draw(st.floats(-0.8, 0.0))
    phi = draw(st.floats(0.05, 0.8))
    ball = draw(st.floats(0.1, 3.14))
    arm = jk.Arm.from_code(
        code, lengths=lengths, hinge_limits=(lo, hi), prismatic_limits=(plo, phi), ball_limit=ball
    )
    goal = draw(st.lists(st.floats(-5, 5), min_size=3, max_size=3))
    q0 = jk.random_pose(jax.random.key(draw(st.integers(0, 2**20))), jk.Arm.from_code(code))
    return jk.stack_arms([arm]), np.asarray(goal)[None], q0[None] * 1.5


def _check_property(arms, goals, q0, solver, dtype):
    if dtype == jnp.float32:
        arms = jax.tree_util.tree_map(
            lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, arms
        )
    # a stacked one-arm batch: the compiled solve is reused across examples
    sol = jk.solve_batch(
        arms,
        jnp.asarray(goals, dtype),
        jnp.asarray(q0, dtype),
        solver=solver,
        max_steps=30,
        restarts=1,
    )
    assert sol.q.shape == (1, arms.n_joints, 3) and sol.q.dtype == dtype
    assert sol.error.dtype == dtype and sol.history.dtype == dtype
    assert bool(jnp.all(jnp.isfinite(sol.q))) and bool(jnp.all(jnp.isfinite(sol.history)))
    assert bool(jnp.all(jax.vmap(jk.within_limits)(arms, sol.q)))  # exact: no slack


OWN = [s for s in ALL_SOLVERS if not isinstance(jk.get_solver(s), jk.Optimistix)]
OPTX = [s for s in ALL_SOLVERS if s not in OWN]


@settings(max_examples=4, deadline=None)
@given(st.integers(1, 4).flatmap(problems), st.sampled_from(OWN), st.booleans())
def test_limits_never_violated_no_nan_shapes_and_dtypes(problem, solver, f32):
    _check_property(*problem, solver, jnp.float32 if f32 else jnp.float64)


@settings(max_examples=3, deadline=None)
@given(problems(3), st.sampled_from(OPTX))
def test_limits_never_violated_optimistix(problem, solver):
    # optimistix cannot run float32 problems with x64 on (test_float32_in_float32_out…)
    _check_property(*problem, solver, jnp.float64)


# |error − 2| after a default solve of 12 goals at distance 5 (HHH reaches 3), measured
# in float64: lm 9e-16, bfgs 1e-15, sdls 2e-11, jt-buss 3e-13, jt 5e-8; fixed-damping
# dls 1.6e-2 and pinv 1.1e-2 oscillate near the stretched (singular) pose; undamped
# gn (2.1) and dogleg (0.8) do not find it at all.
REACH_CLOSEST = {"lm": 1e-9, "bfgs": 1e-9, "sdls": 1e-8, "jt-buss": 1e-8, "jt": 1e-6}
OSCILLATE = {"dls": 0.05, "pinv": 0.05}


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_unreachable_goal_gives_the_closest_point_fully_stretched(solver):
    arm = jk.Arm.from_code("HHH")
    angles = np.linspace(-2.4, 2.4, 12)  # within the base hinge's ±150°
    directions = np.stack([-np.sin(angles), np.cos(angles), 0 * angles], axis=1)
    sol = jk.solve_batch(arm, jnp.asarray(5.0 * directions), solver=solver)
    assert not np.any(np.asarray(sol.converged))
    assert np.all(np.isin(np.asarray(sol.result), [jk.Result.STALLED, jk.Result.MAX_STEPS]))
    gap = np.abs(np.asarray(sol.error) - 2.0)
    assert np.all(np.asarray(sol.error) >= 2.0 - 1e-12)  # nothing beats the true distance
    if solver in REACH_CLOSEST:
        assert gap.max() < REACH_CLOSEST[solver], gap.max()
        E = jax.vmap(lambda q: jk.end_effector(arm, q))(sol.q)
        np.testing.assert_allclose(E, 3.0 * directions, atol=1e-3)
    elif solver in OSCILLATE:
        assert gap.max() < OSCILLATE[solver], gap.max()
    else:
        assert np.all(np.isfinite(np.asarray(sol.error)))


def test_unreachable_off_plane_goal_matches_dense_workspace_sampling():
    arm = jk.Arm.from_code("HHH")
    goal = jnp.asarray([0.8, 1.1, 0.6])  # HHH reaches only the plane z = 0
    sol = jk.solve(arm, goal, solver="lm")
    grid = np.linspace(-5 * np.pi / 6, 5 * np.pi / 6, 90)
    Q = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), -1).reshape(-1, 3)
    E = jax.vmap(lambda q: jk.end_effector(arm, q))(jnp.asarray(Q))
    best_sampled = float(jnp.min(jnp.linalg.norm(E - goal, axis=1)))
    assert not bool(sol.converged)
    assert float(sol.error) <= best_sampled + 1e-9
    np.testing.assert_allclose(sol.error, 0.6, atol=1e-6)  # the distance to the plane


def test_ppp_reaches_only_a_line():
    arm = jk.Arm.from_code("PPP")
    sol = jk.solve(arm, jnp.asarray([1.0, 2.5, 0.0]), solver="lm")
    assert not bool(sol.converged)
    np.testing.assert_allclose(sol.error, 1.0, atol=1e-6)
    sol = jk.solve(arm, jnp.asarray([0.0, 3.2, 0.0]), solver="lm")
    assert bool(sol.converged)


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_singular_start_and_zero_error_are_nan_free(solver):
    single = [jk.Arm.from_code(c, limits=False) for c in ("HHH", "BBB", "PHB")]
    arms = jk.stack_arms(single * 2)
    straight = jnp.zeros((6, 3, 3))  # the singular straight pose
    at_start = jax.vmap(jk.end_effector)(arms, straight)[:3]
    # rows 0-2: zero-length error at the start; rows 3-5: a real solve from straight
    goals = jnp.concatenate([at_start, jnp.asarray([[0.9, 1.6, 0.4]] * 3)])
    sol = jk.solve_batch(arms, goals, straight, solver=solver, max_steps=50)
    assert np.all(np.asarray(sol.converged[:3])) and np.all(np.asarray(sol.steps[:3]) == 0)
    assert bool(jnp.all(jnp.isfinite(sol.q))) and bool(jnp.all(jnp.isfinite(sol.history)))
    assert not np.any(np.asarray(sol.result) == jk.Result.NONFINITE)


def test_ball_joint_steps_compose_rotations_on_the_manifold():
    arm = jk.Arm.from_code("BBB", limits=False)
    goal = jnp.asarray([2.0, -1.0, 1.2])
    step = jk.JacobianTranspose(alpha="buss", jacobian="analytic")
    q0 = arm.to_padded(jnp.asarray([0.3, 2.9, 0.1, 0.2, -0.1, 0.4, 0.0, 0.5, 0.2]))
    q1, _ = step.step(arm, goal, q0, step.init(arm, goal, q0, 1e-6))
    # every ball vector stays a proper rotation vector (|ω| ≤ π), even past π
    assert float(jnp.max(jnp.linalg.norm(q1, axis=1))) <= np.pi + 1e-12
    sol = jk.solve(arm, goal, arm.to_flat(q0), solver=step)
    assert bool(sol.converged)


def test_default_solve_converges_on_reachable_goals():
    for code in ("BHH", "PHP"):
        arm = jk.Arm.from_code(code)
        goals, _ = jk.reachable_goals(key(16, len(code)), arm, 5)
        for g in goals:
            assert bool(jk.solve(arm, g).converged)


def test_one_compilation_per_solver_for_any_code_mix():
    before = jk.compile_count()
    a1, g1, _ = jk.mixed_batch(key(17), CODES, 2, random_lengths=True)
    a2, g2, _ = jk.mixed_batch(key(18), CODES[::-1], 2, random_lengths=True)
    s1 = jk.solve_batch(a1, g1, solver="dls", max_steps=30)
    s2 = jk.solve_batch(a2, g2, solver="dls", max_steps=30)
    assert jk.compile_count() - before == 1
    assert s1.q.shape == (54, 3, 3) and s2.q.shape == (54, 3, 3)
    assert bool(jnp.all(jax.vmap(jk.within_limits)(a2, s2.q)))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(solver="newton"), "unknown solver"),
        (dict(max_steps=0), "max_steps"),
        (dict(tol=-1.0), "tol"),
        (dict(tol=float("nan")), "tol"),
        (dict(loop="for"), "loop"),
        (dict(restarts=-1), "restarts"),
        (dict(goal=jnp.zeros(2)), "goal must have shape"),
        (dict(goal=jnp.asarray([0.0, jnp.nan, 1.0])), "goal must be finite"),
        (dict(q0=jnp.zeros(4)), "shape"),
        (dict(q0=jnp.zeros(5, jnp.float32)), "dtype"),
        (dict(q0=jnp.asarray([0.1, 0.2, jnp.inf, 0.0, 0.0])), "finite"),
    ],
)
def test_bad_input_raises_value_error(kwargs, match):
    arm = jk.Arm.from_code("BHH")
    goal = kwargs.pop("goal", jnp.asarray([1.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match=match):
        jk.solve(arm, goal, **kwargs)


def test_bad_batch_input():
    arm = jk.Arm.from_code("HHH")
    with pytest.raises(ValueError, match="batch, 3"):
        jk.solve_batch(arm, jnp.zeros(3))
    arms, goals, _ = jk.mixed_batch(key(19), ["HHH", "BHH"], 2)
    with pytest.raises(ValueError, match="one per goal"):
        jk.solve_batch(arms, goals[:3])
    with pytest.raises(ValueError, match="optimistix"):
        jk.Optimistix(solver="lm")
    with pytest.raises(ValueError, match="alpha"):
        jk.JacobianTranspose(alpha=-1.0)
    with pytest.raises(ValueError, match="damping"):
        jk.DampedLeastSquares(damping=0.0)
