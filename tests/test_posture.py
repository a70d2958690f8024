"""The posture term (`AbstractModel.with_posture`): goals first, the reference pulled in
their null space. Scored by code the solver does not use: a NumPy FK, a central-
difference Jacobian and its SVD's null space, and the limits' NumPy check."""

import jax
import numpy as np
import pytest

import jaxik as jk
from helpers import central_difference, key, numpy_all_within, numpy_effector, numpy_tree


def _planar():
    """Four hinges about z: a goal in the plane leaves one joint motion free."""
    return jk.Arm.from_code("HHHH", axes=[[0, 0, 1]] * 4, lengths=0.5, limits=False)


def test_the_posture_ends_at_the_reference_nearest_pose_that_meets_the_goal():
    arm = _planar()
    rng = np.random.default_rng(7)
    ref = rng.uniform(-1, 1, 4)
    weights = np.array([0.5, 0.25, 0.125, 0.5])  # the weighted nearest
    held = arm.with_posture(ref, pull=weights)
    for _ in range(4):
        goal = numpy_effector(arm, arm.to_padded(rng.uniform(-1.5, 1.5, 4)))
        sol = jk.solve(held, goal, max_steps=200)
        plain = jk.solve(arm, goal, max_steps=200)
        q = np.asarray(sol.q)
        assert bool(sol.converged)
        np.testing.assert_allclose(numpy_effector(arm, arm.to_padded(q)), goal, atol=1e-6)
        # first-order optimality of min (q − ref)ᵀW(q − ref) s.t. E(q) = G: W(q − ref)
        # has no part in the null space of J (by differences of the NumPy FK)
        J = central_difference(lambda x: numpy_effector(arm, arm.to_padded(x)), q)[:2]
        null = np.linalg.svd(J)[2][2:]
        assert np.abs(null @ (weights * (q - ref))).max() < 1e-5  # settled: moves ≤ tol
        gap = lambda x: np.sum(weights * (np.asarray(x) - ref) ** 2)  # noqa: E731
        assert gap(q) <= gap(plain.q) + 1e-12


def _arms():
    """A torso with two arms (ball shoulders with swing limits, elbows) and a tail whose
    effector has no goal: the tail's joints are all null space."""
    joints = [
        dict(name="chest", parent=None, type="B", offset=(0, 1.2, 0), ball_limit=0.6),
        dict(name="l_shoulder", parent="chest", type="B", offset=(0.2, 0.3, 0), swing_limit=1.6),
        dict(name="l_elbow", parent="l_shoulder", type="H", offset=(0.3, 0, 0),
             axis=(0, 0, 1), limits=(0.0, 2.5)),
        dict(name="r_shoulder", parent="chest", type="B", offset=(-0.2, 0.3, 0), swing_limit=1.6),
        dict(name="r_elbow", parent="r_shoulder", type="H", offset=(-0.3, 0, 0),
             axis=(0, 0, 1), limits=(-2.5, 0.0)),
        dict(name="tail", parent="chest", type="B", offset=(0, -0.3, 0)),
        dict(name="tail_tip", parent="tail", type="H", offset=(0, -0.2, 0), axis=(1, 0, 0)),
    ]  # fmt: skip
    hands = {"l_hand": ("l_elbow", (0.25, 0, 0)), "r_hand": ("r_elbow", (-0.25, 0, 0))}
    return jk.Skeleton.build(joints, hands | {"tail_end": ("tail_tip", (0, -0.2, 0))})


def test_a_skeleton_meets_its_goals_and_its_free_joints_return_to_the_reference():
    body = _arms()
    ref = np.asarray(body.default_pose())
    keys = jax.random.split(key(3, 91), 24)
    qs = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, body)
    starts = jax.vmap(jk.random_pose, in_axes=(0, None))(jax.random.split(key(4, 91), 24), body)
    goals = np.stack([numpy_tree(body, q)[0] for q in qs])
    hands = {"l_hand": goals[:, 0], "r_hand": goals[:, 1]}
    held = body.with_posture(pull=0.5)
    sol = jk.solve_batch(held, hands, q0=starts, max_steps=100)
    plain = jk.solve_batch(body, hands, q0=starts, max_steps=100)
    assert bool(np.all(sol.converged))
    assert numpy_all_within(body, sol.q)
    for q, g in zip(np.asarray(sol.q), goals, strict=True):
        np.testing.assert_allclose(numpy_tree(body, q)[0][:2], g[:2], atol=1e-6)
    # the tail moves no goal: a pull halves its gap. Most lanes settle it at the
    # reference; one whose goals LM meets only late may end with its budget unspent on
    # it (docs/skeleton.md), but none ends farther away than it started
    tail = [body.joint_names.index(j) for j in ("tail", "tail_tip")]
    gap = np.abs(np.asarray(sol.q)[:, tail] - ref[tail]).max(axis=(1, 2))
    start = np.abs(np.asarray(starts)[:, tail] - ref[tail]).max(axis=(1, 2))
    assert np.mean(gap < 1e-4) >= 0.8 and np.all(gap <= start + 1e-12)
    # the pull shortens the way from the reference (the plain solve leaves the tail where
    # it started); judged joint by joint for the arms' joints, on average
    arms = [i for i in range(body.n_joints) if i not in tail]
    far = lambda s: np.mean(np.linalg.norm(np.asarray(s.q)[:, arms] - ref[arms], axis=-1))  # noqa: E731
    assert far(sol) < far(plain)


def test_a_locked_joint_stays_locked_under_a_posture():
    body = _arms()
    at = jk.random_pose(key(5, 91), body)
    locked = body.lock(["l_shoulder"], at).with_posture()
    goal = numpy_tree(body, at)[0]
    sol = jk.solve(locked, {"l_hand": goal[0], "r_hand": goal[1]}, max_steps=60)
    assert bool(sol.converged)
    i = body.joint_names.index("l_shoulder")
    np.testing.assert_array_equal(np.asarray(body.to_padded(sol.q))[i], np.asarray(at)[i])


def test_posture_errors_are_clear():
    body = _arms()
    with pytest.raises(ValueError, match=r"pull must be in \[0, 1\]"):
        body.with_posture(pull=1.5)
    with pytest.raises(ValueError, match="pull is a scalar, one per joint"):
        body.with_posture(pull=[0.5, 0.5])
    with pytest.raises(ValueError, match="no joint 'wing' to pull"):
        body.with_posture(pull={"wing": 0.5})
    held = body.with_posture()
    assert float(held.posture_pull[body.joint_names.index("tail")]) == 0.5
    named = body.with_posture(pull={"tail": 1.0})
    assert np.asarray(named.posture_pull).tolist() == [0, 0, 0, 0, 0, 1, 0]
    posed, goal = _planar().with_posture(), np.array([0.5, 0.5, 0.0])
    assert bool(jk.solve(posed, goal).converged)  # lm and this model pass (and `solve` keeps that)
    for solver in ("ccd", "fabrik", "optx-lm"):  # the same model is checked for each solver
        with pytest.raises(ValueError, match="does not apply a posture term"):
            jk.solve(posed, goal, solver=solver)
    with pytest.raises(ValueError, match="with a posture term or none"):
        jk.stack_arms([_planar(), _planar().with_posture()])
    with pytest.raises(ValueError, match="come together"):
        body.replace(posture=body.default_pose())
