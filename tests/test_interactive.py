"""The viewer's logic through its Python API (`Session`), no browser and no server."""

import math
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import jaxik as jk
from helpers import (
    URDF_SAMPLE,
    fork,
    key,
    numpy_effector,
    numpy_tip_pose,
    numpy_tree,
    slide_branch,
)
from jaxik._batching import compile_count
from jaxik._viewer.session import JointSpec, Session, arm_from_specs

pytestmark = pytest.mark.xdist_group("viewer")  # one worker: compiled frames are shared


def _reachable(code: str, seed: int) -> np.ndarray:
    """A goal known reachable: the effector of a random in-limit pose (float64 FK)."""
    arm = jk.Arm.from_code(code)
    return np.asarray(jk.end_effector(arm, jk.random_pose(key(seed), arm)))


def test_arm_from_specs_matches_from_code_with_types_as_data():
    specs = [JointSpec.default(t) for t in "HPB"]
    arm = arm_from_specs(specs)
    ref = jk.Arm.from_code("HPB")
    assert arm.code is None  # types are data: no static layout
    for field in ("joint_types", "axes", "links", "lower", "upper", "ball_limit"):
        np.testing.assert_allclose(getattr(arm, field), getattr(ref, field), atol=1e-12)
    # degrees in the specs, radians in the arm; a switched-off limit is ±inf
    arm2 = arm_from_specs(
        [JointSpec("H", True, -30.0, 45.0), JointSpec.default("P", limited=False)]
    )
    np.testing.assert_allclose(arm2.lower[0, 0], -math.pi / 6)
    np.testing.assert_allclose(arm2.upper[0, 0], math.pi / 4)
    assert np.isinf(arm2.lower[1, 0]) and np.isinf(arm2.upper[1, 0])


def test_target_moves_the_arm_and_edits_do_not_recompile():
    s = Session("HHH", solver="dls", max_steps=20)
    goal = _reachable("HHH", 1)
    s.move_target(goal)
    for _ in range(20):
        if not s.step():
            break
    assert s.error <= s.tol
    # what the viewer draws is the forward kinematics of the held pose (an FK the
    # session did not compute: NumPy, on an arm built apart from the session's)
    ref = jk.Arm.from_code("HHH")
    np.testing.assert_allclose(s.positions[-1], numpy_effector(ref, s.q), atol=1e-12)
    np.testing.assert_allclose(s.effector, goal, atol=2 * s.tol)
    traces = compile_count("live_frame")
    s.set_joint(1, type="B")
    s.set_joint(2, type="p")  # letters in either case
    s.set_joint(0, lower=-90.0, upper=90.0, length=1.3)
    s.set_solver(damping=0.3, max_steps=3, tol=1e-8)
    assert s.code == "HBP"
    g2 = _reachable("HBP", 2)
    s.move_target(g2)
    for _ in range(200):
        if not s.step():
            break
    assert compile_count("live_frame") == traces  # types, limits, λ, steps are data
    assert bool(jk.within_limits(s.model, s.q))
    assert abs(float(s.q[0, 0])) <= math.pi / 2 + 1e-12
    assert s.error < 0.1  # λ = 0.3 and the new link: near, not necessarily exact


def test_a_new_type_starts_from_its_default_and_keeps_the_other_joints():
    s = Session("HHH", solver="dls")
    s.move_target(_reachable("HHH", 3))
    before = np.asarray(s.q).copy()
    s.set_joint(2, type="B")
    np.testing.assert_array_equal(np.asarray(s.q)[:2], before[:2])
    np.testing.assert_allclose(s.q[2], [0.0, 0.0, 0.0])  # the ball's start: ω = 0
    assert s.specs[2] == JointSpec.default("B")
    s.set_joint(2, type="P")
    assert (s.specs[2].lower, s.specs[2].upper) == jk.DEFAULT_PRISMATIC_LIMITS


def test_jacobian_transpose_leaves_the_seeds_gap_that_dls_closes():
    """One step per frame along a moving target: Jᵀ lags behind, DLS keeps up."""
    path = [np.asarray(jk.end_effector(jk.Arm.from_code("HHH"), q)) for q in _path_poses()]
    lag = {}
    for solver in ("jt-buss", "dls"):
        s = Session("HHH", solver=solver, max_steps=1)
        errors = []
        for goal in path:
            s.move_target(goal)
            errors.append(s.error)
        lag[solver] = float(np.mean(errors[5:]))
    assert lag["jt-buss"] > 5 * lag["dls"], lag


def _path_poses():
    # a smooth joint-space sweep, so every goal is reachable and the effector moves fast
    t = jnp.linspace(0.0, 1.0, 30)[:, None]
    q = jnp.stack([0.4 + 1.2 * t, 0.4 - 0.8 * t, 0.4 + 0.9 * t], axis=1)
    return jnp.concatenate([q, jnp.zeros((30, 3, 2))], axis=2)


@settings(max_examples=6, deadline=None)
@given(
    code=st.text(alphabet="HPB", min_size=3, max_size=3),
    limited=st.lists(st.booleans(), min_size=3, max_size=3),
    seed=st.integers(0, 2**16),
)
def test_poses_stay_within_limits_and_finite(code, limited, seed):
    s = Session("HHH", solver="dls", max_steps=5)
    for i, (t, on) in enumerate(zip(code, limited, strict=True)):
        s.set_joint(i, type=t, limited=on)
        if t == "H":
            s.set_joint(i, lower=-40.0, upper=60.0)
        elif t == "B" and i % 2:
            s.set_joint(i, ball_limit=35.0)
        elif t == "B":  # a swing cone and a twist range
            s.set_joint(i, ball_kind="swing-twist", swing_limit=40.0, twist_upper=20.0)
    goals = np.asarray(jax.random.normal(key(seed), (4, 3))) * 2.5  # some out of reach
    for g in goals:
        s.move_target(g)
        s.step()
        assert np.isfinite(np.asarray(s.q)).all() and np.isfinite(s.positions).all()
        assert bool(jk.within_limits(s.model, s.q, slack=1e-9))


def test_keys_and_replay_in_joint_and_task_space():
    s = Session("BHH", solver="dls", max_steps=20, frames=12)
    s.move_target(_reachable("BHH", 4))
    for _ in range(30):
        s.step()
    s.store_start()
    start = np.asarray(s.q).copy()
    s.move_target(_reachable("BHH", 5))
    for _ in range(30):
        s.step()
    s.store_end()
    end = np.asarray(s.q).copy()
    m = s.replay("joint")
    assert m.q.shape == (12, 3, 3)
    np.testing.assert_allclose(m.q[0], start, atol=1e-12)
    np.testing.assert_allclose(m.q[-1], end, atol=1e-12)
    assert all(bool(jk.within_limits(s.model, q, slack=1e-9)) for q in m.q)
    np.testing.assert_allclose(s.q, start, atol=1e-12)  # the replay shows frame 0
    s.show(11)
    np.testing.assert_allclose(s.q, end, atol=1e-12)
    np.testing.assert_allclose(s.goal, s.effector, atol=1e-12)  # the target rides along
    m = s.replay("task")
    e_end = np.asarray(jk.end_effector(s.model, jnp.asarray(end)))
    np.testing.assert_allclose(m.goals[-1], e_end, atol=1e-12)
    assert float(m.error[-1]) <= 1e-6  # the last task frame reaches the end key
    s.set_joint(0, type="H")
    with pytest.raises(ValueError, match="arm changed since the start pose"):
        s.replay("joint")


def test_reset_returns_to_the_default_pose_and_clears_keys():
    s = Session("HPH", solver="dls")
    s.move_target(_reachable("HPH", 6))
    s.store_start()
    s.reset()
    np.testing.assert_allclose(s.q, s.model.default_pose())
    assert s.error == 0.0 and s.start is None and s.motion is None
    assert s.step() is False  # nothing to do: no frame is solved


@pytest.mark.parametrize(
    "call, fragment",
    [
        (lambda s: s.set_joint(3, type="H"), "joint index must be 0…2"),
        (lambda s: s.set_joint(0, type="X"), "type must be H, P or B"),
        (lambda s: s.set_joint(0, lower=10.0, upper=-10.0), "lower limit 10.0 > upper limit"),
        (lambda s: s.set_joint(0, lower=float("nan")), "lower limit must be a finite"),
        (lambda s: s.set_joint(1, type="B", ball_limit=200.0), "ball limit must be ≤ 180°"),
        (lambda s: s.set_joint(1, type="B", ball_kind="cone"), "ball limit kind must be"),
        (
            lambda s: s.set_joint(1, type="B", ball_kind="swing-twist", swing_limit=190.0),
            "swing limit must be ≤ 180°",
        ),
        (
            lambda s: s.set_joint(1, type="B", ball_kind="swing-twist", twist_lower=100.0),
            "lower < upper",
        ),
        (lambda s: s.set_joint(2, length=0.0), "link length must be a positive"),
        (lambda s: s.set_solver("newton"), "unknown live solver"),
        (lambda s: s.set_solver(alpha=-1.0), "α (alpha) must be a positive"),
        (lambda s: s.set_solver(max_steps=0), "max_steps must be an integer 1…10000"),
        (lambda s: s.set_solver(tol=0.0), "tolerance must be a positive"),
        (lambda s: s.move_target([1.0, 2.0]), "the target must be 3 finite numbers"),
        (lambda s: s.move_target([1.0, np.inf, 0.0]), "the target must be 3 finite numbers"),
        (lambda s: s.replay("joint"), "store a start pose first"),
        (lambda s: s.replay("sideways"), "replay mode must be"),
        (lambda s: s.show(0), "play a replay first"),
    ],
)
def test_bad_input_is_rejected_and_changes_nothing(call, fragment):
    _rejected(call, fragment, ValueError)


def test_a_wrong_type_is_a_type_error_and_changes_nothing():
    _rejected(lambda s: s.set_solver(max_steps=2.5), "max_steps must be an integer", TypeError)


def _rejected(call, fragment, error):
    s = Session("HHH")
    specs, q, goal = s.specs, np.asarray(s.q).copy(), s.goal.copy()
    with pytest.raises(error, match=fragment.replace("(", r"\(").replace(")", r"\)")):
        call(s)
    assert s.specs == specs
    np.testing.assert_array_equal(np.asarray(s.q), q)
    np.testing.assert_array_equal(s.goal, goal)
    assert s.solver_name == jk.DEFAULT_SOLVER and s.max_steps == 10


def test_a_swing_twist_ball_joint_is_the_arm_the_spec_says_and_shares_the_frame():
    from jaxik import _batching

    s = Session("HBH", solver="dls", max_steps=5)
    s.move_target([1.4, 1.1, 0.7])  # a frame to run (a session at rest runs none)
    s.step()
    traces = dict(_batching.TRACES)
    assert traces.get("live_frame", 0) >= 1  # compiled before the limit changes
    s.set_joint(1, ball_kind="swing-twist", swing_limit=30.0, twist_lower=-10.0, twist_upper=45.0)
    np.testing.assert_allclose(s.model.swing_limit[1], np.radians(30.0))
    twist = [s.model.twist_lower[1], s.model.twist_upper[1]]
    np.testing.assert_allclose(twist, np.radians([-10, 45]))
    assert np.isinf(s.model.ball_limit[1])
    s.move_target([1.5, 1.0, 0.8])
    for _ in range(20):
        s.step()
        assert bool(jk.within_limits(s.model, s.q, slack=1e-9))
    assert _batching.TRACES == traces  # no new compile for the new kind of limit


def _sample_session(**kwargs) -> Session:
    """A fixed URDF arm (every joint kind of the parser) with a pose target."""
    arm = jk.Arm.from_urdf(URDF_SAMPLE, tip="tool")
    return Session(model=arm, pose=True, solver="dls", **kwargs)


def _sample_target(s: Session, seed: int) -> np.ndarray:
    """A reachable tip pose a drag away: the NumPy FK (not jaxik's kernel) of the current
    pose moved by up to 0.3 per joint, within limits (a 4-joint arm cannot reach most
    poses: a far one may leave DLS in a local minimum of the pose error)."""
    step = jax.random.uniform(key(seed), s.q.shape, s.dtype, -0.3, 0.3)
    return numpy_tip_pose(s.model, jk.project(s.model, s.q + step.at[:, 1:].set(0.0)))


def test_a_pose_target_on_a_urdf_arm_is_reached_in_an_independent_fk():
    s = _sample_session(max_steps=20, frames=6)
    assert not s.editable and s.code == "HPHH"
    np.testing.assert_allclose(s.goal_rotation, s.effector_rotation)  # reset: the target on the tip
    assert s.orientation_error == pytest.approx(0.0, abs=1e-7)
    for seed in (11, 12):
        T = _sample_target(s, seed)
        s.move_target(T[:3, 3], T[:3, :3])
        for _ in range(40):
            if not s.step():
                break
        reached = numpy_tip_pose(s.model, s.q)
        assert np.linalg.norm(reached[:3, 3] - T[:3, 3]) <= 1e-6, seed
        cos = (np.trace(T[:3, :3] @ reached[:3, :3].T) - 1.0) / 2.0
        assert math.acos(min(cos, 1.0)) <= 2e-6, seed
        assert s.orientation_error == pytest.approx(math.acos(min(cos, 1.0)), abs=1e-6)
        assert bool(jk.within_limits(s.model, s.q, slack=1e-9))
        (s.store_start if seed == 11 else s.store_end)()
    m = s.replay("task")  # the tip pose moves between the keys' (position and orientation)
    assert m.goals.shape == (6, 4, 4) and m.effector.shape == (6, 4, 4)
    np.testing.assert_allclose(m.goals[0], numpy_tip_pose(s.model, s.start.q), atol=1e-9)
    np.testing.assert_allclose(m.goals[-1], numpy_tip_pose(s.model, s.end.q), atol=1e-9)
    # a 4-joint arm cannot follow the interpolated poses exactly: each frame's error is
    # the pose residual's norm √(d² + θ²) in the NumPy FK, and the last frame reaches the key
    for q, goal, error in zip(m.q, np.asarray(m.goals), m.error, strict=True):
        T = numpy_tip_pose(s.model, q)
        cos = (np.trace(goal[:3, :3] @ T[:3, :3].T) - 1.0) / 2.0
        d, theta = np.linalg.norm(goal[:3, 3] - T[:3, 3]), math.acos(np.clip(cos, -1.0, 1.0))
        assert float(error) == pytest.approx(math.hypot(d, theta), abs=1e-6)
    assert float(m.error[-1]) <= 1e-6
    s.show(3)
    np.testing.assert_allclose(s.goal_rotation, np.asarray(m.goals[3, :3, :3]))
    np.testing.assert_allclose(s.goal, np.asarray(m.goals[3, :3, 3]))


def test_a_fixed_arm_and_a_pose_target_reject_what_does_not_apply():
    s = _sample_session()
    with pytest.raises(ValueError, match="joints come from its file"):
        s.set_joint(0, type="P")
    with pytest.raises(ValueError, match="ccd solves position targets only"):
        s.set_solver("ccd")
    with pytest.raises(ValueError, match="must be a rotation matrix"):
        s.move_target(s.goal, np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="3×3 matrix"):
        s.move_target(s.goal, np.eye(4))
    assert s.solver_name == "dls" and np.allclose(s.goal_rotation, s.effector_rotation)
    with pytest.raises(ValueError, match="has no orientation"):
        Session("HHH").move_target(np.zeros(3), np.eye(3))
    with pytest.raises(ValueError, match="not a stacked batch"):
        Session(model=jk.stack_arms([jk.Arm.from_code("HH")] * 2))
    with pytest.raises(ValueError, match="a code or a model, not both"):
        Session("BHB", model=s.model)


def _settle(s: Session, frames: int = 60) -> None:
    for _ in range(frames):
        if not s.step():
            return


def test_a_skeleton_has_one_target_per_effector_and_a_named_move_keeps_the_others():
    body = fork()
    s = Session(model=body, solver="lm", max_steps=20, frames=6)
    assert s.effector_names == ("left", "right") and s.goal.shape == (2, 3)
    np.testing.assert_allclose(s.goal, numpy_tree(body, np.asarray(s.q))[0], atol=1e-12)
    # both targets at a pose near the default (the NumPy FK, not the session's kernel)
    nudge = jax.random.uniform(key(21), s.q.shape, s.dtype, -0.4, 0.4)
    qa = np.asarray(jk.project(body, s.q + nudge))
    s.move_target(numpy_tree(body, qa)[0])
    _settle(s)
    reached = numpy_tree(body, np.asarray(s.q))[0]
    assert np.abs(reached - s.goal).max() <= 1e-6 and s.error <= 1e-6
    np.testing.assert_allclose(s.errors, np.linalg.norm(reached - s.goal, axis=1), atol=1e-12)
    assert bool(jk.within_limits(body, s.q, slack=1e-9))
    s.store_start()
    # the right branch alone moves (joints r, r_ball): the left target stays where it was
    qb = qa.copy()
    qb[3:] = np.asarray(jk.project(body, jnp.asarray(qa) + 0.3))[3:]
    left = s.goal[0].copy()
    s.move_target({"right": numpy_tree(body, qb)[0][1]})
    np.testing.assert_array_equal(s.goal[0], left)
    _settle(s)
    reached = numpy_tree(body, np.asarray(s.q))[0]
    assert np.abs(reached - numpy_tree(body, qb)[0]).max() <= 1e-6
    s.store_end()
    m = s.replay("task")  # every effector's target moves from the start key's to the end's
    assert m.goals.shape == (6, 2, 3) and m.effector.shape == (6, 2, 3)
    np.testing.assert_allclose(m.goals[0], numpy_tree(body, s.start.q)[0], atol=1e-9)
    np.testing.assert_allclose(m.goals[-1], numpy_tree(body, s.end.q)[0], atol=1e-9)
    np.testing.assert_allclose(m.goals[:, 0], np.broadcast_to(left, (6, 3)), atol=2e-6)
    for q, eff in zip(np.asarray(m.q), np.asarray(m.effector), strict=True):
        np.testing.assert_allclose(eff, numpy_tree(body, q)[0], atol=1e-9)
        assert bool(jk.within_limits(body, jnp.asarray(q), slack=1e-9))
    s.show(3)
    np.testing.assert_allclose(s.goal, m.goals[3])


@pytest.mark.parametrize(
    "goal, fragment",
    [
        ({"head": [0.0, 0.0, 0.0]}, "unknown effector(s) ['head']"),
        (np.zeros(3), "one row per effector, shape (2, 3)"),
        ({"left": [0.0, 0.0]}, "the target of 'left' must be 3 finite numbers"),
        ({"left": [np.nan, 0.0, 0.0]}, "the target of 'left' must be 3 finite numbers"),
        ("left", "one row per effector"),
    ],
)
def test_a_skeletons_bad_targets_are_named_and_change_nothing(goal, fragment):
    s = Session(model=fork(), solver="lm", max_steps=20)
    before = s.goal.copy()
    with pytest.raises(ValueError, match=re.escape(fragment)):
        s.move_target(goal)
    np.testing.assert_array_equal(s.goal, before)


def test_the_solvers_offered_are_those_that_solve_the_model():
    s = Session(model=slide_branch(), solver="lm")  # FABRIK's slides: a free root's only
    with pytest.raises(ValueError, match="fabrik cannot solve this model"):
        s.set_solver("fabrik")
    s.set_solver("ccd")
    Session(model=fork(root="free"), solver="lm").set_solver("fabrik")  # a free root
    with pytest.raises(ValueError, match="an arm has one effector"):
        Session("HHH").move_target({"tip": [0.0, 0.0, 0.0]})
    with pytest.raises(ValueError, match="not a stacked batch"):
        Session(model=jk.stack_arms([fork(), fork()]))
