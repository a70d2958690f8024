"""Keyframe motion and tracking: keys, limits, the ball geodesic, task-space frames,
batched tracking against a step-by-step reference, GIF writing and bad input."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import jaxik as jk
from helpers import key, numpy_all_within, numpy_tip_pose, poses
from jaxik import _so3
from jaxik._jobs.render import save_animation
from jaxik._kinematics import lanes
from jaxik._motion import follow, follow_batch, interpolate, slerp_rotvec

ARM_BHP = jk.Arm.from_code("BHP")


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), timing=st.sampled_from(["linear", "minimum-jerk"]))
def test_joint_frames_hit_the_keys_and_stay_in_limits(seed, timing):
    q0, q1 = poses(ARM_BHP, 2, seed)
    q = interpolate(ARM_BHP, q0, q1, 12, timing=timing)
    assert q.shape == (12, 3, 3)
    np.testing.assert_array_equal(q[0], q0)
    np.testing.assert_array_equal(q[-1], q1)
    assert bool(jnp.all(jnp.isfinite(q)))
    assert numpy_all_within(ARM_BHP, q)
    # hinge and prismatic slots move linearly in the path fraction
    s = (q[:, 1, 0] - q0[1, 0]) / (q1[1, 0] - q0[1, 0])
    np.testing.assert_allclose((q[:, 2, 0] - q0[2, 0]) / (q1[2, 0] - q0[2, 0]), s, atol=1e-9)


def test_ball_slerp_is_the_geodesic():
    """Constant angular velocity in the body frame, and log(R0ᵀ R_k) = (k/(T−1))·δ for
    keys R1 = R0·exp(δ). With |ω0| ≤ 1 and |δ| = 1 both keys' quaternions have w > 0
    and a positive dot product, so the arc is the short one, of angle |δ|."""
    arm = jk.Arm.from_code("BBB")
    w = poses(arm, 2, seed=3)
    q0 = w[0] / jnp.maximum(1.0, jnp.linalg.norm(w[0], axis=1, keepdims=True))
    delta = w[1] / jnp.linalg.norm(w[1], axis=1, keepdims=True)
    q1 = jax.vmap(_so3.compose_rotvec)(q0, delta)  # exp(q1) = exp(q0)·exp(δ)
    T = 17
    q = interpolate(arm, q0, q1, T, timing="linear")
    for j in range(3):
        R = jax.vmap(_so3.exp)(q[:, j])
        inc = jax.vmap(lambda a, b: _so3.log(a.T @ b))(R[:-1], R[1:])
        np.testing.assert_allclose(inc, np.broadcast_to(inc[0], inc.shape), atol=1e-10)
        rel = jax.vmap(lambda a, b: _so3.log(a.T @ b), in_axes=(None, 0))(R[0], R)
        np.testing.assert_allclose(rel, np.linspace(0, 1, T)[:, None] * delta[j], atol=1e-10)


def test_ball_slerp_stays_inside_a_wide_limit():
    """Keys at |ω| = 2 on opposite axes: the shortest rotation between them passes
    |ω| = π, outside the 2π/3 limit; jaxik's arc stays inside it."""
    arm = jk.Arm.from_code("BHH")
    axis = jnp.array([0.6, 0.0, 0.8])
    q0 = jnp.zeros((3, 3)).at[0].set(2.0 * axis)
    q1 = jnp.zeros((3, 3)).at[0].set(-2.0 * axis)
    q = interpolate(arm, q0, q1, 21, timing="linear")
    norms = jnp.linalg.norm(q[:, 0], axis=-1)
    assert float(norms.max()) <= arm.ball_limit[0]
    assert float(norms.min()) < 1e-9  # it passes through the identity
    # the other way round the quaternion circle would have been shorter
    assert float(jnp.linalg.norm(_so3.log(_so3.exp(q0[0]).T @ _so3.exp(q1[0])))) < 4.0 - 1.0
    mid = slerp_rotvec(q0[0], q1[0], 0.5)
    np.testing.assert_allclose(mid, 0.0, atol=1e-12)


@pytest.mark.parametrize("code", ["BHH", "PHB"])
def test_task_frames_follow_the_straight_path(code):
    arm = jk.Arm.from_code(code)
    q0, q1 = poses(arm, 2, seed=11)
    m = jk.animate(arm, q0, q1, 30, mode="task", solver="dls", max_steps=50, tol=1e-6)
    np.testing.assert_array_equal(m.q[0], q0)
    np.testing.assert_allclose(m.goals[-1], jk.end_effector(arm, q1), atol=1e-12)
    assert float(m.error[0]) < 1e-12 and int(m.steps[0]) == 0  # frame 0 is the start key
    assert float(m.error[-1]) <= 1e-6
    np.testing.assert_allclose(
        m.error,
        jnp.linalg.norm(m.goals - jax.vmap(lambda x: jk.end_effector(arm, x))(m.q), axis=1),
        atol=1e-12,
    )
    # the goals lie on the segment between the keys' end effectors, in order
    e0, e1 = jk.end_effector(arm, q0), jk.end_effector(arm, q1)
    s = (m.goals - e0) @ (e1 - e0) / jnp.sum((e1 - e0) ** 2)
    np.testing.assert_allclose(m.goals, e0 + s[:, None] * (e1 - e0), atol=1e-12)
    assert bool(jnp.all(jnp.diff(s) >= 0))
    assert numpy_all_within(arm, m.q)
    # no flips: warm-started frames move the joints by a bounded amount
    assert float(jnp.abs(jnp.diff(m.q, axis=0)).max()) < 0.5


def test_goal_keys_are_solved_first():
    arm = jk.Arm.from_code("BHH")
    g0, g1 = jnp.array([0.8, 1.6, 0.4]), jnp.array([-1.0, 1.2, -0.6])
    m = jk.animate(arm, g0, g1, 8, mode="joint", keys="goal")
    assert float(jnp.linalg.norm(m.effector[0] - g0)) < 1e-6
    assert float(jnp.linalg.norm(m.effector[-1] - g1)) < 1e-6


def _reference_follow(solver, arm, goals, q, steps, tol):
    """The same tracking, step by step in Python (the solver's step on one lane): each
    frame stops at error ≤ tol or after ``steps`` steps and keeps its best pose."""
    L = lanes(arm)
    errs = []
    for g in goals:
        y = solver.from_q(L, q[..., None])
        state = solver.init(L, g[:, None], y)
        best_q, best_e = q, float(jnp.linalg.norm(g - jk.end_effector(arm, q)))
        for _ in range(steps):
            if best_e <= tol:
                break
            _, y, state = solver.step(L, g[:, None], y, state)
            qk = solver.to_q(L, y)[..., 0]
            e = float(jnp.linalg.norm(g - jk.end_effector(arm, qk)))
            if e < best_e:
                best_q, best_e = qk, e
        q = best_q
        errs.append(best_e)
    return q, np.asarray(errs)


def test_follow_batch_matches_a_step_by_step_reference():
    codes = ["HHH", "BHH", "PHB"]
    singles = [jk.Arm.from_code(c) for c in codes]
    arms = jk.stack_arms(singles)
    t = jnp.linspace(0, 1, 6)[:, None]
    goals = jnp.stack([jk.end_effector(a, a.default_pose()) + t * 0.3 for a in singles])
    ks = jnp.array([1, 3, 2])
    m = follow_batch(arms, goals, solver="dls", max_steps=ks, tol=1e-6)
    assert m.q.shape == (3, 6, 3, 3) and m.error.shape == (3, 6)
    solver = jk.get_solver("dls")
    for i, arm in enumerate(singles):
        q_ref, e_ref = _reference_follow(
            solver, arm, goals[i], arm.default_pose(), int(ks[i]), 1e-6
        )
        np.testing.assert_allclose(m.error[i], e_ref, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(m.q[i, -1], q_ref, atol=1e-10)
        assert int(m.steps[i].max()) <= int(ks[i])


def test_nearby_batch_sizes_share_a_tracking_compilation():
    """follow_batch pads to `_batching.bucket` sizes (padding runs take no steps): 13 and
    14 runs share one program, with the same results for the runs they share."""
    from jaxik._batching import compile_count

    arms, starts, _ = jk.mixed_batch(key(40), ["BHH", "PHB"], 7)
    t = jnp.linspace(0, 1, 5)[None, :, None]
    goals = starts[:, None, :] + 0.2 * t
    before = compile_count("follow_batch")
    full = follow_batch(arms, goals, solver="sdls", max_steps=3)
    part = follow_batch(jax.tree_util.tree_map(lambda x: x[:13], arms), goals[:13],
                        solver="sdls", max_steps=3)  # fmt: skip
    assert compile_count("follow_batch") - before == 1
    assert part.q.shape == (13, 5, 3, 3) and part.steps.shape == (13, 5)
    np.testing.assert_allclose(part.error, full.error[:13], rtol=1e-9, atol=1e-12)
    assert int(full.steps.sum()) > 0


def test_more_steps_track_closer_and_jt_lags_dls():
    """The report's Jᵀ gap: at one step per frame Jᵀ trails the goal, DLS keeps up."""
    arm = jk.Arm.from_code("HHH")
    a = jnp.linspace(0, 2 * jnp.pi, 40)
    goals = jnp.stack([0.6 * jnp.sin(a), 1.65 - 0.6 * jnp.cos(a), 0 * a], axis=1)
    q0 = jk.solve(arm, goals[0]).q
    err = {
        (s, k): float(follow(arm, goals, q0, solver=s, max_steps=k).error.mean())
        for s in ("jt", "dls")
        for k in (1, 8)
    }
    assert err[("jt", 8)] < err[("jt", 1)]
    assert err[("dls", 1)] < 0.2 * err[("jt", 1)]
    assert err[("dls", 8)] < 1e-3


def test_optimistix_moves_on_every_frame_and_resumes_its_trust_region():
    """optimistix's first step only evaluates its start; the adapter takes it at init,
    so one step a frame moves the arm (before, optx-lm at k = 1 never moved). A frame
    resumes the last one's trust-region size, capped at optimistix's initial 1."""
    arm = jk.Arm.from_code("HHH")
    a = jnp.linspace(0, 2 * jnp.pi, 40)
    goals = jnp.stack([0.6 * jnp.sin(a), 1.65 - 0.6 * jnp.cos(a), 0 * a], axis=1)
    q0 = jk.solve(arm, goals[0], jnp.full(3, 0.4)).q  # from a bent start: bent
    m = follow(arm, goals, q0, solver="optx-lm", max_steps=1)
    moved = np.abs(np.diff(np.asarray(m.q), axis=0)).max(axis=(1, 2)) > 0
    assert moved.mean() > 0.9, moved
    frozen = np.linalg.norm(np.asarray(goals) - np.asarray(jk.end_effector(arm, q0)), axis=1)
    assert float(m.error.mean()) < 0.2 * frozen.mean()

    solver, arms = jk.get_solver("optx-lm"), lanes(arm)
    g, y = goals[3][:, None], solver.from_q(arms, arm.to_padded(q0)[..., None])
    carried = solver.carry(solver.init(arms, g, y))
    np.testing.assert_array_equal(carried.step_size, [1.0])
    for size, kept in [(0.01, 0.01), (100.0, 1.0)]:
        state = solver.resume(
            arms, g, y, eqx.tree_at(lambda c: c.step_size, carried, jnp.array([size]))
        )
        np.testing.assert_allclose(solver.carry(state).step_size, [kept])


def test_gif_is_written_headless(tmp_path):
    arm = jk.Arm.from_code("BHH")
    q = poses(arm, 3, seed=5)
    pos = jax.vmap(lambda x: jk.forward(arm, x))(q)
    paths = save_animation(
        str(tmp_path / "anim"), [dict(positions=pos, goals=pos[:, -1], code="BHH", title="t")]
    )
    from PIL import Image

    with Image.open(paths[0]) as im:
        assert im.n_frames == 3
        assert im.size[0] > 100


def test_bad_input_is_rejected():
    arm = jk.Arm.from_code("BHH")
    q0, q1 = poses(arm, 2, seed=1)
    with pytest.raises(ValueError, match="frames"):
        interpolate(arm, q0, q1, 1)
    with pytest.raises(ValueError, match="start pose"):
        interpolate(arm, q0[:2], q1, 5)
    with pytest.raises(ValueError, match="outside the joint limits"):
        interpolate(arm, q0, q1.at[1, 0].set(3.0), 5)
    with pytest.raises(ValueError, match="finite"):
        interpolate(arm, q0.at[0, 0].set(jnp.nan), q1, 5)
    with pytest.raises(ValueError, match="timing"):
        interpolate(arm, q0, q1, 5, timing="cubic")
    with pytest.raises(ValueError, match="mode"):
        jk.animate(arm, q0, q1, 5, mode="cartesian")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="max_steps"):
        follow(arm, jnp.ones((4, 3)), max_steps=0)
    with pytest.raises(ValueError, match="goals must have shape"):
        follow(arm, jnp.ones((4, 2)))
    with pytest.raises(ValueError, match="arms for"):
        follow_batch(jk.stack_arms([arm, arm]), jnp.ones((3, 4, 3)))
    with pytest.raises(ValueError, match="frames"):
        save_animation(
            "x", [dict(positions=np.zeros((2, 4, 3))), dict(positions=np.zeros((3, 4, 3)))]
        )


def test_largest_move_of_a_linear_joint_motion_is_the_largest_key_change_per_frame():
    arm = jk.Arm.from_code("HHH")
    m = jk.animate(arm, jnp.zeros(3), jnp.asarray([0.9, -0.6, 0.3]), 7, timing="linear")
    np.testing.assert_allclose(float(m.largest_move()), 0.9 / 6, rtol=1e-12)


def test_a_path_of_tip_poses_is_tracked_and_scored_in_an_independent_fk():
    # a 7-dof ball–hinge–ball arm follows the tip poses of a joint-space motion (every
    # pose reachable); the NumPy FK scores each frame and Motion carries poses
    arm = jk.Arm.from_code("BHB", lengths=[0.5, 0.4, 0.2])
    q0, q1 = poses(arm, 2, seed=21)
    path = np.stack([numpy_tip_pose(arm, q) for q in interpolate(arm, q0, q1, 8)])
    runs = np.stack([path, path[::-1]])  # two runs: there and back
    starts = jnp.stack([q0, q1])
    m = follow_batch(arm, runs, starts, solver="lm", max_steps=60)  # the back run needs 44
    assert m.goals.shape == m.effector.shape == (2, 8, 4, 4)
    np.testing.assert_allclose(m.goals, runs, atol=1e-12)
    for run in range(2):
        for t in range(8):
            reached = numpy_tip_pose(arm, m.q[run, t])
            np.testing.assert_allclose(m.effector[run, t], reached, atol=1e-12)
            goal = runs[run, t]
            d = np.linalg.norm(goal[:3, 3] - reached[:3, 3])
            cos = (np.trace(goal[:3, :3] @ reached[:3, :3].T) - 1.0) / 2.0
            theta = np.arccos(np.clip(cos, -1.0, 1.0))
            assert float(m.error[run, t]) == pytest.approx(np.hypot(d, theta), abs=1e-7)
    assert float(m.error.max()) <= 1e-6
    one = follow(arm, path, q0, solver="lm", max_steps=60)  # one run: the batch's first lane
    np.testing.assert_allclose(one.q, m.q[0], atol=1e-12)
    with pytest.raises(ValueError, match="solves position goals only"):
        follow(arm, path, solver="ccd")
    with pytest.raises(ValueError, match="rotation matrix"):
        follow(arm, path * np.array([1.0, 1.0, -1.0, 1.0])[:, None])
    with pytest.raises(ValueError, match="keys are tip poses"):
        jk.animate(arm, path[0, :3, 3], path[-1], keys="goal", pose=True)
