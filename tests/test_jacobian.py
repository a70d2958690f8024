import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import CODES, central_difference, flat_poses, key, numpy_effector, poses
from jaxik import _jacobian, _so3
from jaxik._kinematics import chain


def test_autodiff_and_analytic_agree_through_the_ball_map_for_all_27_codes():
    per_code = 100
    arms = jk.stack_arms([jk.Arm.from_code(c) for c in CODES for _ in range(per_code)])
    keys = jax.random.split(key(1), len(CODES) * per_code)

    @jax.jit
    @jax.vmap
    def gaps(arm, k):
        q = jk.random_pose(k, arm)  # padded: a column per slot
        Ja = jk.jacobian(arm, q, "autodiff")
        Jn = jk.jacobian(arm, q, "analytic")
        M = jk.ball_jacobian_map(arm, q)
        return jnp.max(jnp.abs(Ja - Jn @ M)), jnp.max(jnp.abs(Ja - Jn))

    auto_vs_map, plain = (np.asarray(x).reshape(27, per_code) for x in gaps(arms, keys))
    for i, code in enumerate(CODES):
        assert auto_vs_map[i].max() < 1e-10, code
        if "B" not in code:  # no ball joint: the two are the same matrix
            assert plain[i].max() < 1e-10, code
        else:  # with one, they differ by the map (so the map is not vacuous)
            assert plain[i].max() > 1e-3, code


def test_flat_layout_jacobians_and_map():
    arm = jk.Arm.from_code("BPB")

    @jax.jit
    def three(q):
        return (
            jk.jacobian(arm, q, "autodiff"),
            jk.jacobian(arm, q, "analytic"),
            (jk.ball_jacobian_map(arm, q)),
        )

    for q in flat_poses(arm, 5, seed=4):
        Ja, Jn, M = three(q)
        assert Ja.shape == (3, 7) and M.shape == (7, 7)
        np.testing.assert_allclose(Ja, Jn @ M, atol=1e-12)


@pytest.mark.parametrize("code", ["HHH", "PHB", "BHH", "BBB", "HPB", "PPP"])
def test_both_jacobians_match_central_differences(code):
    arm = jk.Arm.from_code(code)
    for q in flat_poses(arm, 5, seed=2):
        fd = central_difference(lambda x: jk.end_effector(arm, x), q)
        np.testing.assert_allclose(jk.jacobian(arm, q, "autodiff"), fd, atol=1e-8)
        # analytic = derivative along the manifold step (world-frame ball rotations)
        qp = arm.to_padded(q)
        Rs = list(jk.frames(arm, qp).rotations)

        def along(step, qp=qp, Rs=Rs):
            full = arm.to_padded(step)
            return jk.end_effector(arm, _jacobian.retract(arm, qp, full, Rs))

        fd_t = central_difference(along, np.zeros(arm.n_dof))
        np.testing.assert_allclose(jk.jacobian(arm, q, "analytic"), fd_t, atol=1e-8)
        # the tangent-space autodiff Jacobian equals the analytic one exactly
        np.testing.assert_allclose(
            jk.jacobian(arm, q, "tangent"), jk.jacobian(arm, q, "analytic"), atol=1e-12
        )


def test_ball_map_is_identity_at_zero_and_left_jacobian_otherwise():
    arm = jk.Arm.from_code("HBH")
    q = jnp.asarray([0.3, 0.0, 0.0, 0.0, -0.2])
    M = jk.ball_jacobian_map(arm, q)
    R_parent = jk.frames(arm, q).rotations[1]
    np.testing.assert_allclose(M[1:4, 1:4], R_parent, atol=1e-14)
    q = jnp.asarray([0.3, 0.4, -0.5, 0.6, -0.2])
    M = jk.ball_jacobian_map(arm, q)
    np.testing.assert_allclose(M[1:4, 1:4], R_parent @ _so3.left_jacobian(q[1:4]), atol=1e-14)
    np.testing.assert_allclose(M[0, 0], 1.0)


def test_seed_heuristic_ball_axis_property():
    arm = jk.Arm.from_code("BHH")
    goal = jnp.asarray([1.2, 0.7, -0.9])
    for qp in poses(arm, 20, seed=3):
        fr = jk.frames(arm, qp)
        A = _jacobian.heuristic_ball_axis(fr, goal)[0]
        V = fr.positions[1] - fr.positions[0]
        V = V / jnp.linalg.norm(V)
        to_goal = goal - fr.positions[0]
        np.testing.assert_allclose(jnp.linalg.norm(A), 1.0, atol=1e-12)
        np.testing.assert_allclose([A @ V, A @ to_goal], [0.0, 0.0], atol=1e-12)
        # rotating the segment about A turns it toward the goal direction
        before = jnp.arccos(V @ to_goal / jnp.linalg.norm(to_goal))
        V2 = _so3.exp(1e-3 * A) @ V
        after = jnp.arccos(V2 @ to_goal / jnp.linalg.norm(to_goal))
        assert after < before
        J = jk.jacobian(arm, qp, "heuristic", goal=goal)
        lever = fr.positions[-1] - fr.positions[0]
        np.testing.assert_allclose(J[:, 0], jnp.cross(A, lever), atol=1e-12)
        np.testing.assert_allclose(J[:, 1:3], 0.0)
    # a segment pointing straight at the goal has no preferred axis: zero, not NaN
    fr = jk.frames(arm, jnp.zeros((3, 3)))
    A = _jacobian.heuristic_ball_axis(fr, jnp.asarray([0.0, 5.0, 0.0]))
    assert np.all(np.isfinite(A)) and np.allclose(A[0], 0.0)


def test_heuristic_needs_goal_and_unknown_method_raises():
    arm = jk.Arm.from_code("BHH")
    with pytest.raises(ValueError, match="needs the goal"):
        jk.jacobian(arm, jnp.ones(5) * 0.1, "heuristic")
    with pytest.raises(ValueError, match="unknown Jacobian method"):
        jk.jacobian(arm, jnp.ones(5) * 0.1, "numeric")


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_nan_free_at_the_straight_zero_pose(dtype):
    arms = jk.stack_arms([jk.Arm.from_code(c, dtype=dtype) for c in ("BBB", "HBP", "BHH")])
    q = jnp.zeros((3, 3, 3), dtype)

    @jax.jit
    @jax.vmap
    def everything(arm, x):
        Js = [jk.jacobian(arm, x, m) for m in ("autodiff", "analytic", "tangent")]
        H = jax.jacfwd(lambda y: jk.jacobian(arm, y, "autodiff"))(x)
        g = jax.grad(lambda y: jnp.sum(jk.end_effector(arm, y) ** 2))(x)
        return Js, H, g

    Js, H, g = everything(arms, q)
    for out in [*Js, H, g]:
        assert out.dtype == dtype and bool(jnp.all(jnp.isfinite(out)))


@pytest.mark.parametrize("code", ["HHH", "HPH", "PHB", "BHB"])
def test_tip_curvature_is_the_second_difference_along_the_step(code):
    """D²E[v, v] from the columns with their spin rows (`tip_curvature`, LM's curvature
    term) against a central second difference of the NumPy FK along the step's curve:
    q + t·v for hinges and slides, for a ball joint the rotation about its step's fixed
    axis, ω(t) = log(exp(t R_{i-1}ᵀδ)·exp(ω)) (composed by quaternions)."""
    arm = jk.Arm.from_code(code)
    rng = np.random.default_rng(5)
    balls = np.asarray(arm.joint_types) == jk.BALL
    for q in poses(arm, 4, seed=7):
        ps, Rs = chain(arm, q)
        C = _jacobian.columns(arm, ps, Rs, None, jnp.ones(()))
        v = arm.to_padded(jnp.asarray(rng.normal(size=arm.n_dof)))
        local = [np.asarray(Rs[i]).T @ np.asarray(v[i]) for i in range(arm.n_joints)]

        def curve(t, q=q, v=v, local=local):
            moved = np.array(q + t * v)
            for i in np.flatnonzero(balls):
                moved[i] = np.asarray(_so3.compose_rotvec(jnp.asarray(t * local[i]), q[i]))
            return numpy_effector(arm, moved)

        h = 1e-4
        second = (curve(h) - 2 * curve(0.0) + curve(-h)) / h**2
        u, w = (jnp.sum(C[:, :, r] * v[:, :, None], axis=1) for r in (slice(0, 3), slice(3, 6)))
        got = np.asarray(_jacobian.tip_curvature(u, w))
        np.testing.assert_allclose(got, second, atol=2e-6)
        assert np.linalg.norm(second) > 1e-2  # not a vacuous zero
