"""The contract every solver passes (one catalogue of problems, one compiled batch per
solver), and the behaviour of `solve` / `solve_batch` around it.

Every number checked here comes from outside the solver: an FK written in NumPy
(`helpers.numpy_effector`), distances worked out by hand, or a dense sampling."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import jaxik as jk
from helpers import CODES, key, numpy_all_within, numpy_effector
from jaxik.robots import ZYY_URDF

ALL_SOLVERS = list(jk.SOLVERS)
OWN = [s for s in ALL_SOLVERS if not s.startswith("optx-")]
OPTX = [s for s in ALL_SOLVERS if s.startswith("optx-")]
TOL = jk.DEFAULT_TOL


def catalogue():
    """One stacked batch of 3-joint arms: (arms, goals, q0, true distance or 0, tags).

    - "reach": a reachable goal of every code from the default pose;
    - "outside": the same goals from a start outside the limits (projected first);
    - "far": HHH goals at distance 5 in its plane (reach 3: the distance is 2);
    - "plane": an HHH goal 0.6 above its plane (the distance is 0.6);
    - "line": a PPP goal 1 off its line of reach (the distance is 1);
    - "cone": reachable goals of ball arms with swing–twist limits, from starts
      outside the limits."""
    arms_r, goals_r, codes = jk.mixed_batch(key(14), CODES, 1)
    q_in = jax.vmap(jk.Arm.default_pose)(arms_r)
    wild = jax.vmap(jk.random_pose)(jax.random.split(key(15), len(CODES)), arms_r)
    q_out = 3.0 * wild + jnp.where(arms_r.joint_types[:, :, None] == jk.HINGE, 2.0, 0.0)
    hhh, ppp = jk.Arm.from_code("HHH"), jk.Arm.from_code("PPP")
    angles = np.asarray([-2.3, -0.7, 0.4, 2.0])
    far = 5.0 * np.stack([-np.sin(angles), np.cos(angles), 0 * angles], axis=1)
    extra_goals = np.concatenate([far, [[0.8, 1.1, 0.6]], [[1.0, 2.5, 0.0]]])
    extra = jk.stack_arms([hhh] * 5 + [ppp])
    cones = [
        jk.Arm.from_code(c, swing_limit=1.0, twist_limits=(-0.6, 0.9))
        for c in ("BBB", "BHB", "HBP", "PBB")
    ]
    cone_q = jnp.stack([jk.random_pose(key(17, i), a) for i, a in enumerate(cones)])
    cone_goals = jnp.stack([jk.end_effector(a, q) for a, q in zip(cones, cone_q, strict=True)])
    arms = jk.concat_arms([arms_r, arms_r, extra, jk.stack_arms(cones)])
    assert arms.has_swing_twist and not arms_r.has_swing_twist
    goals = jnp.concatenate([goals_r, goals_r, jnp.asarray(extra_goals), cone_goals])
    q0 = jnp.concatenate([q_in, q_out, jax.vmap(jk.Arm.default_pose)(extra), 3.0 * cone_q[::-1]])
    dist = np.concatenate([np.zeros(2 * len(CODES)), [2.0] * 4, [0.6], [1.0], [0.0] * 4])
    tags = (
        ["reach"] * len(CODES) + ["outside"] * len(CODES) + ["far"] * 4 + ["plane", "line"]
        + ["cone"] * 4
    )  # fmt: skip
    return arms, goals, q0, dist, np.asarray(tags)


CATALOGUE = catalogue()
# The reachable rows every solver but the fixed-step Jᵀ and CCD reaches within its
# defaults (restarts included): measured, all 58 in float64 (jt: 52 of 58 in its 1000
# steps; ccd: 52 of 54 — its two PPB rows stall at 1.8e-5, two slides and a ball that
# CCD couples slowly, and need ~1000 sweeps).
REACHES_ALL = set(ALL_SOLVERS) - {"jt", "ccd"}
# The largest |error − distance| on the unreachable rows, measured with the defaults
# (float64): jt, jt-buss, sdls, ccd, optx-lm, optx-dogleg, optx-bfgs ≤ 4e-10; lm 4e-16
# (4.3e-3 before its damping adapted: Gauss–Newton's model overshoots the stretched
# pose); fabrik 4.8e-5 (exact on the far goals — the stretched pose in one step — but it
# creeps to the in-plane point of the off-plane goal, its pivot targets off the plane);
# the fixed-λ and rcond steps, whose error clamp tightens as they oscillate about the
# stretched (singular) pose (``settle``), pinv 6.0e-5, dls 2.0e-4 (3.0e-3 and 1.1e-2
# with ``settle=False``); undamped optx-gn stops 0.44–1.06 short (as the restart draws
# fall). Each bound is the measured gap with a margin.
CLOSEST = {
    "jt": 1e-8, "jt-buss": 1e-8, "sdls": 1e-8, "ccd": 1e-8, "optx-lm": 1e-8,
    "optx-dogleg": 1e-8, "optx-bfgs": 1e-8, "lm": 1e-8, "fabrik": 1e-4, "pinv": 2e-4,
    "dls": 5e-4, "optx-gn": 1.5,
}  # fmt: skip


@pytest.mark.parametrize("solver", ALL_SOLVERS)
def test_solver_contract(solver):
    arms, goals, q0, dist, tags = CATALOGUE
    sol = jk.solve_batch(arms, goals, q0, solver=solver)
    q = np.asarray(sol.q)
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(np.asarray(sol.error)))
    # limits hold, whatever q0 was (judged in NumPy, not by jaxik's own check)
    assert numpy_all_within(arms, sol.q)
    # the error is the distance an independent FK gives, and converged says error ≤ tol
    err = np.linalg.norm(numpy_effector(arms, q) - np.asarray(goals), axis=1)
    np.testing.assert_allclose(np.asarray(sol.error), err, rtol=0, atol=1e-12)
    # an arm has one effector: its own error is the error
    np.testing.assert_allclose(np.asarray(sol.effector_errors)[:, 0], err, rtol=0, atol=1e-12)
    conv = np.asarray(sol.converged)
    assert np.all(err[conv] <= TOL + 1e-12) and np.all(err[~conv] > TOL - 1e-12)
    # unreachable goals: never converged, never closer than the true distance
    far = dist > 0
    assert not conv[far].any()
    assert np.all(err[far] >= dist[far] - 1e-9)
    assert np.abs(err[far] - dist[far]).max() < CLOSEST[solver]
    if solver in REACHES_ALL:
        assert conv[~far].all(), tags[~far & ~conv]
    # a lane's result does not depend on the other lanes of its batch: the same rows in
    # reverse order give the same results (float64, to rounding)
    rev = jk.solve_batch(
        jax.tree_util.tree_map(lambda x: x[::-1], arms), goals[::-1], q0[::-1], solver=solver
    )
    np.testing.assert_array_equal(np.asarray(rev.converged)[::-1], conv)
    np.testing.assert_allclose(np.asarray(rev.error)[::-1], err, rtol=1e-6, atol=1e-12)


def test_single_solve_is_a_lane_of_the_batch_and_works_under_jit_and_vmap():
    arm = jk.Arm.from_code("BPH")
    goals, _ = jk.reachable_goals(key(16), arm, 4)
    batch = jk.solve_batch(arm, goals)
    for i in range(2):
        one = jk.solve(arm, goals[i])
        assert one.q.shape == (arm.n_dof,)
        np.testing.assert_allclose(arm.to_padded(one.q), batch.q[i], atol=1e-12)
        assert int(one.steps) == int(batch.steps[i])
    f = jax.jit(jax.vmap(lambda g: jk.solve(arm, g)))
    vm = f(goals)
    np.testing.assert_allclose(vm.error, batch.error, atol=1e-12)
    # `solve` caches a named solver's static key after its first call: the cached path,
    # the solver object, explicit defaults and a padded q0 all agree, and all answer in
    # the arm's flat layout (one rule, whatever q0's layout)
    padded = jk.solve(arm, goals[2], arm.default_pose())
    assert padded.q.shape == (arm.n_dof,)
    padded = eqx.tree_at(lambda s: s.q, padded, arm.to_padded(padded.q))
    for other in (
        jk.solve(arm, goals[2]),
        jk.solve(arm, goals[2], solver=jk.get_solver("lm")),
        jk.solve(arm, goals[2], tol=jk.DEFAULT_TOL, max_restarts=8),
    ):
        np.testing.assert_array_equal(arm.to_padded(other.q), padded.q)
        assert int(other.steps) == int(padded.steps)
    dls = jk.solve(arm, goals[2], solver="dls")  # another name: its own key
    assert int(dls.steps) != int(padded.steps) or not np.array_equal(arm.to_padded(dls.q), padded.q)


def test_a_call_with_keywords_is_cached_yet_checked():
    """`solve` keeps the checked settings of a call with keywords (or an `Options`) for
    the next call with the same ones: the same answer, and a keyword of the wrong type
    is still refused after a call with an equal value of the right type."""
    arm = jk.Arm.from_code("BPH")
    goal = jk.reachable_goals(key(17), arm, 1)[0][0]
    kw = dict(max_steps=2, max_restarts=0)
    first = jk.solve(arm, goal, **kw)
    again = jk.solve(arm, goal, **kw)
    obj = jk.solve(arm, goal, options=jk.Options(**kw))
    listed = jk.solve(arm, goal, devices=[jax.devices()[0]], **kw)  # unhashable: uncached
    for other in (again, obj, listed):
        np.testing.assert_array_equal(other.q, first.q)
        assert int(other.steps) == int(first.steps) <= 2
    full = jk.solve(arm, goal)  # the defaults take more steps than 2 here
    assert int(full.steps) > 2 and float(full.error) < float(first.error)
    with pytest.raises(TypeError, match="max_steps"):
        jk.solve(arm, goal, max_steps=True, max_restarts=0)
    with pytest.raises(TypeError, match="max_steps"):
        jk.solve(arm, goal, max_steps=2.0, max_restarts=0)


def test_the_leaves_solve_keeps_are_each_models_own():
    """`solve` keeps a checked model's leaves per model object: copies edited with
    `eqx.tree_at` (each dropped before the next is made) are solved as themselves — each
    answer scored by the NumPy FK on that arm. (A reused id is guarded by the record's
    weak reference; this test does not force one.)"""
    arm = jk.Arm.from_code("BPH")
    goal = jnp.array([0.9, -0.6, 1.1])
    jk.solve(arm, goal)
    for scale in (1.5, 0.8, 1.2, 0.9):  # each arm dropped before the next is made
        edited = eqx.tree_at(lambda a: a.links, arm, arm.links * scale)
        sol = jk.solve(edited, goal)
        err = np.linalg.norm(numpy_effector(edited, edited.to_padded(sol.q)) - np.asarray(goal))
        assert abs(float(sol.error) - err) < 1e-12 and bool(sol.converged), scale
        del edited, sol
    # a goal only the longer arm reaches: the shorter one answers with its own distance
    far = jnp.array([0.0, 0.0, 4.0])  # BPH reaches 3.5 (3 links and a slide of 0.5)
    longer = eqx.tree_at(lambda a: a.links, arm, arm.links * 1.5)
    assert bool(jk.solve(longer, far).converged) and not bool(jk.solve(arm, far).converged)


def test_lm_reaches_1e6_on_99_percent_for_every_code():
    arms, goals, labels = jk.mixed_batch(key(11), CODES, 40)
    sol = jk.solve_batch(arms, goals)  # the default: jaxik's LM
    err = np.linalg.norm(numpy_effector(arms, sol.q) - np.asarray(goals), axis=1)
    labels = np.asarray(labels)
    rates = {c: float(np.mean(err[labels == c] <= 1e-6)) for c in CODES}
    assert min(rates.values()) >= 0.99, rates


@pytest.mark.parametrize("code", ["HHH", "BHH"])
def test_jacobian_transpose_buss_is_monotone_on_small_steps(code):
    arm = jk.Arm.from_code(code)
    goals, _ = jk.reachable_goals(key(12), arm, 32)
    small = jk.JacobianTranspose(alpha="buss", max_step=0.01)
    sol = jk.solve_batch(arm, goals, solver=small, max_steps=200, max_restarts=0, history=True)
    h = np.asarray(sol.history)
    assert np.all(np.diff(h, axis=1) <= 1e-12), np.max(np.diff(h, axis=1))
    assert np.all(h[:, -1] < h[:, 0])


def test_jacobian_transpose_leaves_the_seeds_gap_on_a_short_budget():
    arm = jk.Arm.from_code("HHH")
    goals, _ = jk.reachable_goals(key(13), arm, 100)
    kw = dict(max_steps=20, max_restarts=0, history=True)
    jt = jk.solve_batch(arm, goals, solver="jt-buss", **kw)
    lm = jk.solve_batch(arm, goals, solver="lm", **kw)
    gap = float(np.median(np.asarray(jt.error)))
    assert gap > 1e-5, gap
    assert gap < float(np.median(np.asarray(jt.history[:, 0])))  # it did make progress
    assert float(np.median(np.asarray(lm.error))) < 1e-6
    assert np.mean(np.asarray(jt.converged)) < np.mean(np.asarray(lm.converged))


@pytest.mark.parametrize("solver", OWN)
def test_float32_in_float32_out_with_x64_on(solver):
    arm32 = jk.Arm.from_code("BPH", dtype=jnp.float32)
    goal = jnp.asarray([0.5, 1.8, 0.3], jnp.float32)
    s32 = jk.solve(arm32, goal, solver=solver, max_steps=20, history=True)
    assert s32.q.dtype == jnp.float32 and s32.error.dtype == jnp.float32
    assert s32.history.dtype == jnp.float32


@pytest.mark.xfail(
    strict=True,
    reason="optimistix 0.1.0 builds parts of its state in the "
    "default float dtype: a float32 problem under x64 fails inside it",
)
def test_optimistix_float32_with_x64_on():
    arm32 = jk.Arm.from_code("BPH", dtype=jnp.float32)
    s32 = jk.solve(arm32, jnp.asarray([0.5, 1.8, 0.3], jnp.float32), solver="optx-lm")
    assert s32.error.dtype == jnp.float32


@st.composite
def problems(draw, n):
    code = draw(st.text(alphabet="HPB", min_size=n, max_size=n))
    lengths = draw(st.lists(st.floats(0.3, 1.5), min_size=n, max_size=n))
    lo = draw(st.floats(-3.0, 0.0))
    hi = draw(st.floats(0.05, 3.0))
    plo = draw(st.floats(-0.8, 0.0))
    phi = draw(st.floats(0.05, 0.8))
    ball = draw(st.floats(0.1, 3.14))
    # a ball joint's limit: an angle, or a swing cone and a twist range
    cone = draw(st.one_of(st.none(), st.tuples(st.floats(0.1, 3.0), st.floats(-3.0, 0.0))))
    kinds = {"ball_limit": ball} if cone is None else {
        "swing_limit": cone[0], "twist_limits": (cone[1], cone[1] + 0.2)
    }  # fmt: skip
    arm = jk.Arm.from_code(
        code, lengths=lengths, hinge_limits=(lo, hi), prismatic_limits=(plo, phi), **kinds
    )
    goal = draw(st.lists(st.floats(-5, 5), min_size=3, max_size=3))
    q0 = jk.random_pose(jax.random.key(draw(st.integers(0, 2**20))), jk.Arm.from_code(code))
    return jk.stack_arms([arm]), np.asarray(goal)[None], q0[None] * 1.5


@settings(max_examples=6, deadline=None)
@given(st.integers(1, 4).flatmap(problems), st.sampled_from(["lm", "dls", "jt-buss", "sdls"]),
       st.booleans())  # fmt: skip
def test_limits_never_violated_no_nan_shapes_and_dtypes(problem, solver, f32):
    arms, goals, q0 = problem
    dtype = jnp.float32 if f32 else jnp.float64
    arms = jax.tree_util.tree_map(
        lambda x: x.astype(dtype) if jnp.issubdtype(x.dtype, jnp.floating) else x, arms
    )
    sol = jk.solve_batch(
        arms, jnp.asarray(goals, dtype), jnp.asarray(q0, dtype), solver=solver, max_steps=30,
        max_restarts=1, history=True,
    )  # fmt: skip
    assert sol.q.shape == (1, arms.n_joints, 3) and sol.q.dtype == dtype
    assert sol.error.dtype == dtype and sol.history.dtype == dtype
    assert bool(jnp.all(jnp.isfinite(sol.q))) and bool(jnp.all(jnp.isfinite(sol.history)))
    assert bool(jnp.all(jax.vmap(jk.within_limits)(arms, sol.q)))  # exact: no slack
    assert numpy_all_within(arms, sol.q)  # and by code the solver did not use


def test_unreachable_off_plane_goal_matches_dense_workspace_sampling():
    arm = jk.Arm.from_code("HHH")
    goal = jnp.asarray([0.8, 1.1, 0.6])  # HHH reaches only the plane z = 0
    sol = jk.solve(arm, goal)
    grid = np.linspace(-5 * np.pi / 6, 5 * np.pi / 6, 90)
    Q = np.stack(np.meshgrid(grid, grid, grid, indexing="ij"), -1).reshape(-1, 3)
    E = jax.vmap(lambda q: jk.end_effector(arm, q))(jnp.asarray(Q))
    best_sampled = float(jnp.min(jnp.linalg.norm(E - goal, axis=1)))
    assert not bool(sol.converged)
    assert float(sol.error) <= best_sampled + 1e-9


def _beyond_reach(distances=(0.5, 2.0, 7.0)):
    """HHH goals in its plane at these distances past its reach 3 (and (6, 8, 0) at 7),
    in directions its ±150° base hinge can point the stretched arm at, and the distance
    to each (worked out by hand: the closest point is the stretched arm's tip)."""
    angles = np.linspace(-2.4, 2.4, 7)
    past = np.repeat(distances, len(angles))
    a = np.tile(angles, len(distances))
    goals = (3 + past)[:, None] * np.stack([-np.sin(a), np.cos(a), 0 * a], axis=1)
    return np.concatenate([goals, [[6.0, 8.0, 0.0]]]), np.concatenate([past, [7.0]])


@pytest.mark.parametrize(
    ("solver", "bar"), [(jk.PseudoInverse, 1e-3), (jk.SelectivelyDampedLeastSquares, 1e-8)]
)
def test_a_settling_error_clamp_brings_fixed_steps_to_the_closest_point(solver, bar):
    """On goals out of reach the textbook steps (a fixed clamp, here none) oscillate
    about the stretched pose and miss the closest point — pinv by 2e-3–7e-3 (#14's bar
    for it is 1e-3), SDLS by up to 0.22 at distance 7 — and with ``settle`` they meet it
    (measured 7e-4 and 2e-11)."""
    arm = jk.Arm.from_code("HHH")
    goals, dist = _beyond_reach()
    for settle in (True, False):
        sol = jk.solve_batch(arm, goals, solver=solver(settle=settle))
        q = np.asarray(sol.q)
        gap = np.linalg.norm(numpy_effector(arm, q) - goals, axis=1) - dist
        assert np.all(gap >= -1e-9) and not np.asarray(sol.converged).any()
        assert (gap.max() < bar) == settle, (settle, gap.max())


def test_lm_curvature_term_brings_goals_just_past_reach_to_the_closest_point():
    """Near the stretched pose the error's curvature (∝ ‖e‖) dwarfs Chan's λ² (∝ ‖e‖²):
    without the curvature term LM ends 3e-6–3.5e-4 past the closest point of goals
    0.001–0.1 past reach (#14's bar: 1e-6); with it at rounding (≤ 1e-15; both measured
    by experiments/unreachable.py on 40 goals per distance, not on these 22)."""
    arm = jk.Arm.from_code("HHH")
    goals, dist = _beyond_reach((0.001, 0.01, 0.1))
    for curvature in (True, False):
        sol = jk.solve_batch(arm, goals, solver=jk.LevenbergMarquardt(curvature=curvature))
        gap = np.linalg.norm(numpy_effector(arm, np.asarray(sol.q)) - goals, axis=1) - dist
        assert np.all(gap >= -1e-9) and not np.asarray(sol.converged).any()
        assert (gap.max() < 1e-6) == curvature, (curvature, gap.max())


def test_the_error_clamp_bounds_each_step_of_the_textbook_dls():
    """``clamp`` c bounds ‖e‖ a step aims at, so a DLS step moves the tip by about c at
    most (to first order): the error (from an FK outside the solver) falls by at most
    c plus a second-order margin per step, and a goal over 2 away is still reached."""
    arm = jk.Arm.from_code("HHH")
    goal = numpy_effector(arm, arm.to_padded(jnp.asarray([0.9, -0.7, 1.1])))
    q0 = np.asarray([-0.6, 0.4, -0.3])
    solver = jk.DampedLeastSquares(clamp=0.1, settle=False)
    sol = jk.solve(arm, goal, q0, solver=solver, max_steps=60, max_restarts=0, history=True)
    assert bool(sol.converged)
    h = np.asarray(sol.history)[: int(sol.steps) + 1]
    assert h[0] > 2.0 and np.all(-np.diff(h) <= 0.1 + 0.01), np.diff(h)
    start = np.linalg.norm(numpy_effector(arm, arm.to_padded(jnp.asarray(q0))) - goal)
    np.testing.assert_allclose(h[0], start, rtol=1e-12)


@pytest.mark.parametrize("solver", ["lm", "dls", "jt-buss", "sdls", "pinv"])
def test_singular_start_and_zero_error_are_nan_free(solver):
    single = [jk.Arm.from_code(c, limits=False) for c in ("HHH", "BBB", "PHB")]
    arms = jk.stack_arms(single * 2)
    straight = jnp.zeros((6, 3, 3))  # the singular straight pose
    at_start = jax.vmap(jk.end_effector)(arms, straight)[:3]
    # rows 0-2: zero-length error at the start; rows 3-5: a real solve from straight
    goals = jnp.concatenate([at_start, jnp.asarray([[0.9, 1.6, 0.4]] * 3)])
    sol = jk.solve_batch(arms, goals, straight, solver=solver, max_steps=50, history=True)
    assert np.all(np.asarray(sol.converged[:3])) and np.all(np.asarray(sol.steps[:3]) == 0)
    assert bool(jnp.all(jnp.isfinite(sol.q))) and bool(jnp.all(jnp.isfinite(sol.history)))
    assert not np.any(np.asarray(sol.result) == jk.Result.NONFINITE)


def test_ball_joint_steps_stay_proper_rotation_vectors():
    arm = jk.Arm.from_code("BBB", limits=False)
    goal = jnp.asarray([2.0, -1.0, 1.2])
    q0 = arm.to_padded(jnp.asarray([0.3, 2.9, 0.1, 0.2, -0.1, 0.4, 0.0, 0.5, 0.2]))
    sol = jk.solve(arm, goal, arm.to_flat(q0), solver="jt-buss", history=True)
    assert bool(sol.converged)
    # every ball vector stays a proper rotation vector (|ω| ≤ π), even started near π
    assert float(jnp.max(jnp.linalg.norm(arm.to_padded(sol.q), axis=1))) <= np.pi + 1e-12


def test_one_compilation_per_solver_for_any_code_mix_and_tol():
    from jaxik._batching import compile_count

    a1, g1, _ = jk.mixed_batch(key(17), CODES, 2, random_lengths=True)
    a2, g2, _ = jk.mixed_batch(key(18), CODES[::-1], 2, random_lengths=True)
    s1 = jk.solve_batch(a1, g1, solver="dls")
    before = compile_count()
    s2 = jk.solve_batch(a2, g2, solver="dls", tol=1e-3)  # other codes, another tol: data
    assert compile_count() == before
    assert s1.q.shape == (54, 3, 3) and s2.q.shape == (54, 3, 3)
    err2 = np.linalg.norm(numpy_effector(a2, s2.q) - np.asarray(g2), axis=1)
    assert np.all(err2 <= 1e-3 + 1e-12) and np.any(err2 > 1e-6)  # the looser tol was used


def test_batch_sizes_in_one_bucket_share_a_compilation():
    """solve_batch compiles per bucket of batch sizes: 100 and 99 goals run one program
    (the padding lanes start converged and change no real lane), 113 compiles again; the
    padding lanes' FK compiles once for every size (at most one trace for these arms)."""
    from jaxik._batching import bucket, compile_count

    sizes = (1, 2, 3, 9, 16, 17, 99, 100, 112, 113, 1000, 1025, 2500)
    expected = [1, 2, 3, 10, 16, 20, 112, 112, 112, 128, 1024, 2048, 3072]
    assert [bucket(b, 1024) for b in sizes] == expected
    arms, goals, _ = jk.mixed_batch(key(19), CODES, 5)  # 135 goals
    # max_steps=37: options no other test compiles with, so the counts are this test's
    before, lane = compile_count(), compile_count("padding lane")
    big = jk.solve_batch(_rows(arms, 100), goals[:100], solver="sdls", max_steps=37)
    small = jk.solve_batch(_rows(arms, 99), goals[:99], solver="sdls", max_steps=37)
    assert compile_count() == before + 1
    assert small.q.shape == (99, 3, 3) and big.steps.shape == (100,)
    np.testing.assert_allclose(np.asarray(small.error), np.asarray(big.error[:99]), atol=1e-12)
    np.testing.assert_array_equal(np.asarray(small.steps), np.asarray(big.steps[:99]))
    jk.solve_batch(_rows(arms, 113), goals[:113], solver="sdls", max_steps=37)
    assert compile_count() == before + 2
    assert compile_count("padding lane") <= lane + 1  # 99 and 113 padded, one FK program


def _rows(arms, count):
    return jax.tree_util.tree_map(lambda x: x[:count], arms)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(solver="newton"), "unknown solver"),
        (dict(max_steps=0), "max_steps"),
        (dict(max_steps=np.int64(0)), "max_steps"),
        (dict(max_steps=2**31), r"max_steps must be an integer 1…1073741824, got 2147483648"),
        (dict(max_steps=2**63), "max_steps must be an integer"),
        (dict(history=True, max_steps=10**9), r"needs ~[0-9.]+ GiB, more than a quarter"),
        (dict(tol=-1.0), "tol"),
        (dict(tol=float("nan")), "tol"),
        (dict(max_restarts=-1), "restarts"),
        (dict(copies=0), "copies"),
        (dict(devices=[]), "devices"),
        (dict(goal=jnp.zeros(2)), "goal must have shape"),
        (dict(goal=jnp.asarray([0.0, jnp.nan, 1.0])), "goal must be finite"),
        (dict(goal=np.asarray([1.0, 1.0, 1.0 + 2.0j])), "real"),
        (dict(goal=["1", "1", "1"]), "numbers"),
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


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda arm, g: jk.solve(arm, g, loop="scan"), r"unknown keyword\(s\) \['loop'\]"),
        (lambda arm, g: jk.solve_batch(arm, g[None], restarts=2), "unknown keyword"),
        (lambda arm, g: jk.solve(arm, g, max_steps=2.5), "max_steps must be an integer"),
        (lambda arm, g: jk.solve(arm, g, history=1), "history must be True or False"),
        (lambda arm, g: jk.solve(arm, g, solver=3), "solver must be a short name"),
        (lambda arm, g: jk.solve(arm, g, options={"tol": 1e-3}), "options must be a jaxik.Options"),
        (lambda arm, g: jk.solve("BHH", g), "arm must be a jaxik.Arm"),
        (lambda arm, g: jk.follow(arm, g[None], steps=3), "unexpected keyword"),
        (lambda arm, g: jk.follow(arm, g[None], max_steps=2.5), "max_steps must be an integer"),
    ],
)
def test_a_wrong_type_or_keyword_raises_type_error(call, match):
    arm = jk.Arm.from_code("BHH")
    with pytest.raises(TypeError, match=match):
        call(arm, jnp.asarray([1.0, 1.0, 1.0]))


def test_a_non_finite_goal_under_jit_is_a_nonfinite_lane_and_a_scalar_q0_is_refused():
    """Concrete goals are checked at the call (ValueError); under jit a NaN goal cannot
    be, and its lane ends NONFINITE with a NaN error, the other lanes untouched."""
    arm = jk.Arm.from_code("BHH")
    goals = jnp.asarray([[jnp.nan, 1.0, 1.0], [1.0, 1.0, 1.0]])
    sol = jax.jit(lambda g: jk.solve_batch(arm, g))(goals)
    assert int(sol.result[0]) == jk.Result.NONFINITE and bool(jnp.isnan(sol.error[0]))
    assert bool(sol.converged[1]) and not bool(sol.converged[0])
    assert bool(jk.within_limits(arm, sol.q[0]))
    with pytest.raises(ValueError, match=r"q0 must have shape \(batch, n, 3\)"):
        jk.solve_batch(arm, goals[1:], q0=0.5)


def test_options_pass_as_one_object_or_as_keywords_alike():
    arm = jk.Arm.from_code("BHH")
    goal = jnp.asarray([1.0, 1.2, 0.8])
    opts = jk.Options(max_steps=7, max_restarts=0, tol=1e-9)
    a = jk.solve(arm, goal, options=opts)
    b = jk.solve(arm, goal, max_steps=7, max_restarts=0, tol=1e-9)
    c = jk.solve(arm, goal, options=jk.Options(max_steps=3), max_steps=7, max_restarts=0, tol=1e-9)
    for other in (b, c):
        np.testing.assert_array_equal(a.q, other.q)
        assert int(a.steps) == int(other.steps) <= 7
    # tol is data like orientation_weight: a traced one is taken, and means the same
    loose = jax.jit(lambda t: jk.solve(arm, goal, tol=t, max_restarts=0).steps)(1e-2)
    assert int(loose) == int(jk.solve(arm, goal, tol=1e-2, max_restarts=0).steps)


def test_bad_batch_input_names_the_problem():
    arm = jk.Arm.from_code("HHH")
    with pytest.raises(ValueError, match="batch, 3"):
        jk.solve_batch(arm, jnp.zeros(3))
    with pytest.raises(ValueError, match="batch, 3"):
        jk.solve_batch(arm, 0.0)
    goals = np.ones((6, 3))
    goals[2, 1], goals[4, 0] = np.nan, np.inf
    with pytest.raises(ValueError, match=r"row\(s\) \[2, 4\]"):
        jk.solve_batch(arm, goals)
    arms, goals, _ = jk.mixed_batch(key(19), ["HHH", "BHH"], 2)
    with pytest.raises(ValueError, match="one per goal"):
        jk.solve_batch(arms, goals[:3])
    with pytest.raises(ValueError, match="optimistix"):
        jk.Optimistix(solver="lm")
    with pytest.raises(ValueError, match="alpha"):
        jk.JacobianTranspose(alpha=-1.0)
    with pytest.raises(ValueError, match="damping"):
        jk.DampedLeastSquares(damping=0.0)
    with pytest.raises(ValueError, match="clamp"):
        jk.DampedLeastSquares(clamp=-0.1)
    with pytest.raises(ValueError, match="max_step"):
        jk.PseudoInverse(max_step=float("inf"))
    with pytest.raises(TypeError, match="settle"):
        jk.PseudoInverse(settle="no")
    with pytest.raises(ValueError, match="mu"):
        jk.LevenbergMarquardt(mu=-1.0)
    with pytest.raises(ValueError, match="up must be ≥ 1"):
        jk.LevenbergMarquardt(up=0.5)
    with pytest.raises(ValueError, match="down"):
        jk.LevenbergMarquardt(down=float("nan"))
    with pytest.raises(TypeError, match="curvature"):
        jk.LevenbergMarquardt(curvature=1)


def test_an_empty_batch_gives_empty_results():
    sol = jk.solve_batch(jk.Arm.from_code("HHH"), np.zeros((0, 3)), history=True)
    assert sol.q.shape == (0, 3, 3) and sol.error.shape == (0,) and sol.history.shape[0] == 0
    assert sol.effector_errors.shape == (0, 1)


def test_a_far_goal_reports_its_true_distance():
    """|G| past 1e154 squares to inf in float64: the error is still the distance (from an
    independent FK), or inf where the distance itself overflows — never NaN."""
    arm = jk.Arm.from_code("HHH")
    goals = np.array([[1e155, 1.0, 0.0], [1e300, -1e300, 1e300], [1.7e308, 1.7e308, 0.0]])
    sol = jk.solve_batch(arm, goals)
    tip = numpy_effector(arm, np.asarray(sol.q))
    for i in range(2):
        scale = np.abs(goals[i]).max()
        assert float(sol.error[i]) == pytest.approx(
            scale * np.linalg.norm((goals[i] - tip[i]) / scale), rel=1e-12
        )
    assert np.isposinf(sol.error[2])
    assert not np.any(sol.converged)
    np.testing.assert_array_equal(sol.effector_errors[:, 0], sol.error)
    # an eager call fills the distance in after its program, a traced one inside it:
    # one goal, the batch under jit and the single solve under jit all agree
    one = jk.solve(arm, goals[0])
    assert float(one.error) == pytest.approx(float(sol.error[0]), rel=1e-12)
    assert float(one.effector_errors[0]) == float(one.error)
    traced = jax.jit(lambda g: jk.solve_batch(arm, g).error)(goals)
    np.testing.assert_allclose(traced, sol.error, rtol=1e-12)
    traced_one = jax.jit(lambda g: jk.solve(arm, g).error)(goals[1])
    assert float(traced_one) == pytest.approx(float(sol.error[1]), rel=1e-12)


def test_a_skeletons_far_goal_reports_its_true_distance_and_each_effectors():
    """A tree's error past overflow comes from the same FK as its per-effector errors:
    both the distances by an independent FK, the near effector's finite and small."""
    from helpers import fork, numpy_tree

    sk = fork()
    goals = np.array([[[1e155, 1.0, 0.0], [-0.4, 0.5, 0.1]]])
    sol = jk.solve_batch(sk, goals)
    ends = numpy_tree(sk, np.asarray(sol.q[0]))[0]
    scale = 1e155
    far = scale * np.linalg.norm((goals[0, 0] - ends[0]) / scale)
    near = np.linalg.norm(goals[0, 1] - ends[1])
    np.testing.assert_allclose(np.asarray(sol.effector_errors[0]), [far, near], rtol=1e-12)
    assert float(sol.error[0]) == pytest.approx(np.hypot(far, near), rel=1e-12)
    assert near < 1.0 and not bool(sol.converged[0])
    # a distance past the dtype's range is inf, each effector's error still its own
    past = jk.solve_batch(sk, np.array([[[1.7e308, 1.7e308, 0.0], [-0.4, 0.5, 0.1]]]))
    assert np.isposinf(past.error[0]) and past.effector_errors.shape == (1, 2)
    assert np.isposinf(past.effector_errors[0, 0]) and past.effector_errors[0, 1] < 1.0


def test_a_ball_on_its_limit_steps_along_the_limit_sphere():
    """`tangent_at_rim`: where a ball joint sits on |ω| = θmax and the step pushes it
    outward, every step from the new columns leaves |ω| unchanged to first order —
    checked through the retraction's own first-order change of ω, J_l(ω)⁻¹R_{i-1}ᵀδ,
    computed here from the closed-form J_l (not the kernel's inverse) — and the columns
    of every other joint (inside its limit, or pushed inward) are unchanged."""
    from jaxik import _so3
    from jaxik._kinematics import chain, lanes
    from jaxik._solver._base import tangent_at_rim

    arm = jk.Arm.from_code("BHB")
    B = 64
    rng = np.random.default_rng(3)
    q = np.array(jax.vmap(lambda k: jk.random_pose(k, arm))(jax.random.split(key(40), B)))
    rim = rng.random((B, 2)) < 0.7  # joints 0 and 2 (the balls) on the limit, or not
    for j, col in ((0, 0), (2, 1)):
        w = q[:, j]
        on = w * (float(arm.ball_limit[j]) / np.linalg.norm(w, axis=1))[:, None]
        q[:, j] = np.where(rim[:, col, None], on, 0.5 * w)
    y = jnp.asarray(np.moveaxis(q, 0, -1))  # (n, 3, B)
    L = lanes(arm)
    _, Rs = chain(L, y)
    C = jnp.asarray(rng.normal(size=(3, 3, 3, B)))
    dq = jnp.asarray(rng.normal(size=(3, 3, B)))
    C2 = np.asarray(tangent_at_rim(L, y, Rs, dq, C))
    x = rng.normal(size=(3, B))
    step = np.einsum("nskb,kb->nsb", C2, x)  # a step Jᵀx from the new columns
    for j, col in ((0, 0), (2, 1)):
        R = np.asarray(Rs[j])  # (3, 3, B)
        w = q[:, j]
        radial_world = np.einsum("abk,bk->ak", R, (w / np.linalg.norm(w, axis=1)[:, None]).T)
        outward = rim[:, col] & (np.einsum("ab,ab->b", radial_world, np.asarray(dq[j])) > 0)
        local = np.einsum("abk,ak->bk", R, step[j])  # R_{i-1}ᵀ δ
        Jl = np.asarray(jax.vmap(_so3.left_jacobian)(jnp.asarray(w)))  # (B, 3, 3)
        dw = np.linalg.solve(Jl, local.T[:, :, None])[:, :, 0]
        radial_change = np.einsum("ba,ba->b", w / np.linalg.norm(w, axis=1)[:, None], dw)
        assert outward.sum() > 5 and (~outward).sum() > 5
        np.testing.assert_allclose(radial_change[outward], 0.0, atol=1e-12)
        np.testing.assert_array_equal(C2[j][..., ~outward], np.asarray(C[j])[..., ~outward])
        assert np.abs(radial_change[~outward]).max() > 1e-3  # the check can fail
    np.testing.assert_array_equal(C2[1], np.asarray(C[1]))  # the hinge


def test_goals_with_a_ball_on_its_limit_converge_in_the_first_attempt():
    """Goals from poses with every ball on |ω| = θmax (the solution on the limit
    sphere): LM's first attempt reaches 96.3% of 400 within 1e-6 (measured; 87.7% before
    its steps kept to the sphere, when the projection took their outward part; other
    draws of 200: 92.5–94% against 82–85.5%), scored by the NumPy FK."""
    codes = ["BHH", "HBP", "BBB", "PPB", "BPB"]
    arms = jk.stack_arms([jk.Arm.from_code(c) for c in codes for _ in range(80)])
    q = np.asarray(jax.vmap(jk.random_pose)(jax.random.split(key(7), 400), arms))
    ball = np.asarray(arms.joint_types) == jk.BALL
    norm = np.linalg.norm(q, axis=2)
    scale = np.where(ball, np.asarray(arms.ball_limit), 1.0) / np.where(norm > 0, norm, 1.0)
    q = np.where(ball[:, :, None], q * scale[:, :, None], q)
    goals = numpy_effector(arms, q)
    sol = jk.solve_batch(arms, goals, max_restarts=0)
    err = np.linalg.norm(numpy_effector(arms, np.asarray(sol.q)) - goals, axis=1)
    assert np.mean(err <= 1e-6) >= 0.93, np.mean(err <= 1e-6)


@pytest.mark.parametrize("code", ["HPH", "BPH"])
def test_a_coded_arm_takes_the_general_steps(code):
    """A coded arm's step is traced for its own joint types (static: `_joints.pick`; an
    arm without balls moves slot 0 alone and traces no ball work, `Arm.has_balls`):
    its steps are the general step's — the same arm stacked (``code=None``: types as
    data, `has_balls` True) takes the same steps to the same poses, for position and
    pose goals."""
    arm = jk.Arm.from_code(code)
    assert arm.has_balls == ("B" in code)
    stacked = jk.stack_arms([arm] * 24)
    assert stacked.has_balls
    q = jax.vmap(jk.random_pose, in_axes=(0, None))(jax.random.split(key(41), 24), arm)
    poses = jnp.stack([jk.end_pose(arm, x) for x in q])
    start = jnp.broadcast_to(arm.default_pose(), (24, 3, 3)) + 0.3  # away from the goal
    for goals in (poses[:, :3, 3], poses):  # positions, then full poses
        lone = jk.solve_batch(arm, goals, start, solver="lm")
        general = jk.solve_batch(stacked, goals, start, solver="lm")
        assert float(jnp.mean(lone.converged)) > 0.5  # the steps went somewhere
        np.testing.assert_array_equal(np.asarray(lone.steps), np.asarray(general.steps))
        np.testing.assert_allclose(np.asarray(lone.q), np.asarray(general.q), atol=1e-10)
        np.testing.assert_allclose(np.asarray(lone.error), np.asarray(general.error), atol=1e-12)


def test_float32_goals_at_the_z_y_y_arms_fold_converge():
    """The bench's ``zyy`` arm (hinges about z, y, y; 1 m links; ±π) in float32, goals
    whose elbow folds to within 1e-3–5e-3 of its limit (the end within ~2e-3 of the
    second joint, where JJᵀ's small eigenvalues are ~d²): every one within 1e-6 by the
    NumPy FK. With the 3×3 solve by the adjugate, float32 stalled on 14 of the 20 such
    goals in 10,000 uniform ones (`experiments/hard_goals.py`)."""
    arm = jk.Arm.from_urdf(ZYY_URDF, tip="tip", dtype=jnp.float32)
    rng = np.random.default_rng(17)
    n = 64
    fold = np.pi - rng.uniform(1e-3, 5e-3, n)
    theta = np.stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-np.pi, np.pi, n),
                      np.where(rng.random(n) < 0.5, fold, -fold)], axis=1)  # fmt: skip
    arm64 = jk.Arm.from_urdf(ZYY_URDF, tip="tip", dtype=jnp.float64)
    padded = lambda t: np.stack([t, 0 * t, 0 * t], axis=-1)  # noqa: E731 (hinges: slot 0)
    goals = numpy_effector(arm64, padded(theta))
    sol = jk.solve_batch(arm, jnp.asarray(goals, jnp.float32))
    err = np.linalg.norm(numpy_effector(arm64, np.asarray(sol.q)) - goals, axis=1)
    assert np.all(err <= 1e-6), np.sort(err)[-5:]


def test_a_float32_step_of_a_few_ulps_is_not_a_stall():
    """The stall test (`unmoved`): a float32 lane whose largest joint (~2 rad) still
    moved by 3 ulps is moving — 4 eps of its size had called steps up to ~1.4e-6 rad,
    the size of the last steps to a 1e-6 tol, a stall; a lane that did not move is."""
    from jaxik._solver._base import unmoved

    y = jnp.zeros((3, 3, 2), jnp.float32).at[0, 0].set(2.0)
    ulp = float(np.spacing(np.float32(2.0)))
    stalled = unmoved(jnp.asarray([3 * ulp, 0.0], jnp.float32), y)
    assert stalled.tolist() == [False, True]
