"""Pose goals: the 6×n Jacobian, pose solves scored by an FK the solver did not compute
(Pinocchio for the Panda, a NumPy FK for a ball-joint chain), the implicit derivative,
and the errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pinocchio as pin
import pytest

import jaxik as jk
from helpers import CODES, central_difference, flat_poses, key, numpy_rotation, numpy_tip_pose
from jaxik import _goal, _so3


def _angle(Ra: np.ndarray, Rb: np.ndarray) -> float:
    """The rotation angle between two rotation matrices (float64, NumPy)."""
    c = (np.trace(Ra @ Rb.T) - 1) / 2
    s = np.linalg.norm(np.array([*(Ra @ Rb.T - Rb @ Ra.T)[[2, 0, 1], [1, 2, 0]]])) / 2
    return float(np.arctan2(s, c))


def test_pose_jacobian_autodiff_and_analytic_agree_for_all_27_codes():
    per_code = 20
    arms = jk.stack_arms([jk.Arm.from_code(c) for c in CODES for _ in range(per_code)])
    keys = jax.random.split(key(21), len(CODES) * per_code)

    @jax.jit
    @jax.vmap
    def gap(arm, k):
        q = jk.random_pose(k, arm)
        Ja = jk.jacobian(arm, q, "autodiff", pose=True)
        Jn = jk.jacobian(arm, q, "analytic", pose=True)
        return jnp.max(jnp.abs(Ja - Jn @ jk.ball_jacobian_map(arm, q))), Jn.shape[0]

    gaps, rows = gap(arms, keys)
    assert np.all(np.asarray(rows) == 6)
    assert np.asarray(gaps).max() < 1e-10


@pytest.mark.parametrize("code", ["HHH", "PBH", "BHB"])
def test_pose_jacobian_angular_rows_match_central_differences(code):
    """The analytic angular rows against central differences of the NumPy FK's tip
    rotation along the manifold step: ω = vee(dR·Rᵀ)."""
    arm = jk.Arm.from_code(code)
    for q in flat_poses(arm, 3, seed=5):
        qp = np.asarray(arm.to_padded(q))
        J = np.asarray(jk.jacobian(arm, qp, "analytic", pose=True))
        R0 = numpy_tip_pose(arm, qp)[:3, :3]
        Rs = np.asarray(jk.frames(arm, qp).rotations)

        def moved(step, qp=qp, Rs=Rs):
            # the analytic columns' step: hinge/slide additive, ball a world rotation
            step = np.asarray(step).reshape(qp.shape)
            q1 = qp + step
            for i, t in enumerate(np.asarray(arm.joint_types)):
                if t == jk.BALL:
                    world = numpy_rotation(step[i])
                    local = Rs[i].T @ world @ Rs[i] @ numpy_rotation(qp[i])
                    q1[i] = np.asarray(_so3.log(jnp.asarray(local)))
            return numpy_tip_pose(arm, q1)

        dT = central_difference(lambda s: moved(s).reshape(-1), np.zeros(qp.size))
        dR = dT.reshape(4, 4, -1)[:3, :3]
        W = np.einsum("abm,cb->acm", dR, R0)
        spin = np.stack([W[2, 1], W[0, 2], W[1, 0]])
        np.testing.assert_allclose(J[3:], spin, atol=1e-7)
        np.testing.assert_allclose(J[:3], dT.reshape(4, 4, -1)[:3, 3], atol=1e-7)


def test_residual_is_zero_at_the_goal_and_the_world_rotation_still_to_apply():
    arm = jk.Arm.from_code("BHB")
    q = arm.to_padded(flat_poses(arm, 1, seed=3)[0])
    T = np.asarray(jk.end_pose(arm, q))
    from jaxik._kinematics import chain

    ps, Rs = chain(arm, q)
    at = _goal.residual(arm, _goal.pack(jnp.asarray(T), 1.0), ps, Rs)
    np.testing.assert_allclose(np.asarray(at), 0.0, atol=1e-12)
    turn = np.array([0.2, -0.3, 0.1])
    G = T.copy()
    G[:3, :3] = numpy_rotation(turn) @ T[:3, :3]
    G[:3, 3] += [0.1, 0.0, -0.2]
    r = np.asarray(_goal.residual(arm, _goal.pack(jnp.asarray(G), 2.5), ps, Rs))
    np.testing.assert_allclose(r, np.concatenate([[0.1, 0.0, -0.2], 2.5 * turn]), atol=1e-12)


def _panda_goals(arm, count, seed):
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(arm.lower[:, 0]), np.asarray(arm.upper[:, 0])
    qs = rng.uniform(lo, hi, size=(count, 7))
    return np.stack([numpy_tip_pose(arm, arm.to_padded(q)) for q in qs])


def _pinocchio_hand(q7: np.ndarray) -> np.ndarray:
    model = pin.buildModelFromUrdf(jk.PANDA_URDF)
    data = model.createData()
    x = pin.neutral(model)
    for i, value in enumerate(q7):
        x[model.joints[model.getJointId(f"panda_joint{i + 1}")].idx_q] = value
    pin.forwardKinematics(model, data, x)
    pin.updateFramePlacements(model, data)
    return np.asarray(data.oMf[model.getFrameId("panda_hand")].homogeneous)


def test_panda_pose_goals_are_reached_in_pinocchios_fk():
    arm = jk.Arm.from_urdf(jk.PANDA_URDF, tip="panda_hand")
    goals = _panda_goals(arm, 24, seed=31)
    # goal 10 lies by joint 1's limit: from ~0.6% of uniform starts, so the default 46
    # random restarts miss it on a quarter of seeds; 32 rounds reached it on all 12 tried
    sol = jk.solve_batch(arm, goals, solver="lm", max_restarts=32)
    assert bool(np.all(sol.converged))
    for q, G in zip(np.asarray(sol.q), goals, strict=True):
        T = _pinocchio_hand(np.asarray(arm.to_flat(q)))
        assert np.linalg.norm(T[:3, 3] - G[:3, 3]) <= 1e-6
        assert _angle(T[:3, :3], G[:3, :3]) <= 1e-6
    lo, hi = np.asarray(arm.lower), np.asarray(arm.upper)
    assert np.all((np.asarray(sol.q) >= lo) & (np.asarray(sol.q) <= hi))


POSE_SOLVERS = ["lm", "dls", "pinv", "sdls", "jt-buss", "optx-lm"]


@pytest.mark.parametrize("name", POSE_SOLVERS)
def test_every_pose_solver_reaches_pose_goals_of_a_ball_chain(name):
    """Pose goals from FK of random in-limit poses of a ball–hinge–ball chain (limits
    on), scored by the NumPy FK; one shared batch shape."""
    arm = jk.Arm.from_code("BHB", lengths=[1.0, 0.8, 0.5])
    goals = np.stack([numpy_tip_pose(arm, q) for q in jk_poses(arm, 16, seed=41)])
    sol = jk.solve_batch(arm, goals, solver=name, max_steps=200, max_restarts=6)
    rate = float(np.mean(sol.converged))
    assert rate >= (0.8 if name == "jt-buss" else 1.0), (name, rate)
    for i, (q, G) in enumerate(zip(np.asarray(sol.q), goals, strict=True)):
        T = numpy_tip_pose(arm, q)
        # w = 1: the error is √(‖position error‖² + angle²), here from the NumPy FK
        err = np.sqrt(np.sum((T[:3, 3] - G[:3, 3]) ** 2) + _angle(T[:3, :3], G[:3, :3]) ** 2)
        np.testing.assert_allclose(float(sol.error[i]), err, rtol=1e-6, atol=1e-12)
        assert err <= 1e-6 or not sol.converged[i], (name, err)
        assert jk.within_limits(arm, q)


def jk_poses(arm, count, seed):
    keys = jax.random.split(key(seed), count)
    return np.asarray(jax.vmap(lambda k: jk.random_pose(k, arm))(keys))


# The implicit derivative at a pose goal — the tip's pose tangent equals the goal's, for
# a translation and a world rotation — is checked on the Panda by the README's example
# (tests/test_docs.py runs it), which shares its compilation with docs/robots.md.


def test_orientation_weight_is_data_and_trades_position_for_orientation():
    arm = jk.Arm.from_code("HH")  # planar, 2 joints: a position fixes the orientation
    G = np.eye(4)
    G[:3, 3] = [1.2, 0.9, 0.0]
    G[:3, :3] = numpy_rotation([0.0, 0.0, 2.5])
    from jaxik._batching import compile_count

    light = jk.solve(arm, G, orientation_weight=0.01)
    before = compile_count("solve")
    heavy = jk.solve(arm, G, orientation_weight=100.0)
    assert compile_count("solve") == before  # the weight is data
    pose_l = np.asarray(jk.end_pose(arm, light.q))
    pose_h = np.asarray(jk.end_pose(arm, heavy.q))
    d_l, d_h = np.linalg.norm(pose_l[:3, 3] - G[:3, 3]), np.linalg.norm(pose_h[:3, 3] - G[:3, 3])
    a_l, a_h = _angle(pose_l[:3, :3], G[:3, :3]), _angle(pose_h[:3, :3], G[:3, :3])
    assert d_l < d_h and a_h < a_l, (d_l, d_h, a_l, a_h)


@pytest.mark.parametrize(
    ("goal", "kwargs", "message"),
    [
        (np.eye(4) * 2, {}, "must be a rotation matrix"),
        (np.diag([1.0, 1.0, -1.0, 1.0]), {}, "must be a rotation matrix"),
        (np.vstack([np.eye(4)[:3], [0, 0, 1, 1]]), {}, "last row must be (0, 0, 0, 1)"),
        (np.zeros((4, 3)), {}, "goal must have shape (3,) (a position) or (4, 4) (a pose)"),
        (np.eye(4), {"solver": "ccd"}, "CyclicCoordinateDescent solves position goals only"),
        (np.eye(4), {"solver": "fabrik"}, "solves position goals only"),
        (np.ones(3), {"orientation_weight": 2.0}, "these goals are positions"),
        (np.eye(4), {"orientation_weight": 0.0}, "orientation_weight"),
    ],
)
def test_pose_goal_errors(goal, kwargs, message):
    arm = jk.Arm.from_code("HHH")
    with pytest.raises(ValueError) as err:
        jk.solve(arm, goal, **kwargs)
    assert message in str(err.value), str(err.value)


def test_end_pose_is_the_numpy_fk_with_base_and_tip():
    arm = jk.Arm.from_urdf(jk.PANDA_URDF, tip="panda_hand")
    rng = np.random.default_rng(2)
    q = rng.uniform(np.asarray(arm.lower[:, 0]), np.asarray(arm.upper[:, 0]))
    np.testing.assert_allclose(
        np.asarray(jk.end_pose(arm, q)), numpy_tip_pose(arm, arm.to_padded(q)), atol=1e-12
    )
    np.testing.assert_allclose(np.asarray(jk.end_pose(arm, q)), _pinocchio_hand(q), atol=1e-9)


def test_one_pose_goal_is_judged_as_in_a_batch():
    """`check_pose` judges one goal in Python floats and a batch in NumPy: on random near
    rotations (off by up to ~1e-4, some reflected, some with a wrong last row) one goal
    raises exactly where the same goal as row 1 of a batch does, with the same kind of
    message."""
    from jaxik._goal import check_pose

    rng = np.random.default_rng(21)
    good = np.eye(4)
    verdicts = []
    for _ in range(400):
        Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        Q *= np.sign(np.linalg.det(Q))  # a rotation
        if rng.random() < 0.2:
            Q[:, 0] *= -1.0  # a reflection
        g = np.eye(4)
        g[:3, :3] = Q + rng.normal(size=(3, 3)) * 10.0 ** rng.uniform(-8, -4)
        g[:3, 3] = rng.normal(size=3)
        if rng.random() < 0.2:
            g[3, rng.integers(4)] += 10.0 ** rng.uniform(-7, -5)

        def verdict(goals, row):
            try:
                check_pose("goal", goals, np.float64)
            except ValueError as err:
                assert f"row(s) [{row}]" in str(err)
                return "rotation" if "rotation matrix" in str(err) else "last row"
            return None

        one, batch = verdict(g, 0), verdict(np.stack([good, g]), 1)
        assert one == batch, (one, batch, g)
        verdicts.append(one)
    assert {None, "rotation", "last row"} <= set(verdicts)  # every outcome was met


def test_pack_is_the_goals_position_rotation_and_weight_for_numpy_jax_and_traced_weights():
    """`_goal.pack` against the layout written out here, for NumPy goals, JAX goals and a
    NumPy goal with a weight traced under jit."""
    from jaxik._goal import pack

    g = np.random.default_rng(22).normal(size=(2, 4, 4))
    ref = np.concatenate([g[:, :3, 3], g[:, :3, :3].reshape(2, 9), np.full((2, 1), 0.7)], -1)
    np.testing.assert_array_equal(pack(g, 0.7), ref)
    np.testing.assert_array_equal(np.asarray(pack(jnp.asarray(g), 0.7)), ref)
    traced = jax.jit(lambda w: pack(g, w))(jnp.asarray(0.7))
    np.testing.assert_array_equal(np.asarray(traced), ref)
