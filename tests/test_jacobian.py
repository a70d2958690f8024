import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import CODES, central_difference, flat_poses, poses
from jaxik import _jacobian, _so3


@pytest.mark.parametrize("code", CODES)
def test_autodiff_and_analytic_agree_through_the_ball_map(code):
    arm = jk.Arm.from_code(code)
    Q = flat_poses(arm, 100, seed=1)
    Ja = jax.vmap(lambda q: jk.jacobian(arm, q, "autodiff"))(Q)
    Jn = jax.vmap(lambda q: jk.jacobian(arm, q, "analytic"))(Q)
    Jt = jax.vmap(lambda q: jk.jacobian(arm, q, "tangent"))(Q)
    M = jax.vmap(lambda q: jk.ball_jacobian_map(arm, q))(Q)
    assert Ja.shape == (100, 3, arm.n_dof)
    assert float(jnp.max(jnp.abs(Ja - Jn @ M))) < 1e-10
    assert float(jnp.max(jnp.abs(Jt - Jn))) < 1e-10
    if "B" not in code:  # no ball joint: the two are the same matrix
        assert float(jnp.max(jnp.abs(Ja - Jn))) < 1e-10


@pytest.mark.parametrize("code", ["HHH", "PHB", "BHH", "BBB", "HPB", "PPP"])
def test_both_jacobians_match_central_differences(code):
    arm = jk.Arm.from_code(code)
    for q in flat_poses(arm, 5, seed=2):
        fd = central_difference(lambda x: jk.end_effector(arm, x), q)
        np.testing.assert_allclose(jk.jacobian(arm, q, "autodiff"), fd, atol=1e-8)
        # analytic = derivative along the manifold step (world-frame ball rotations)
        qp = arm.to_padded(q)
        fr = jk.frames(arm, qp)
        axes = _jacobian.ball_axes_for(arm, fr, "analytic", None)

        def along(step, qp=qp, fr=fr, axes=axes):
            full = arm.to_padded(step)
            return jk.end_effector(arm, _jacobian.retract(arm, qp, full, fr, axes))

        fd_t = central_difference(along, np.zeros(arm.n_dof))
        np.testing.assert_allclose(jk.jacobian(arm, q, "analytic"), fd_t, atol=1e-8)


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
    for code in ("BBB", "HBP", "BHH"):
        arm = jk.Arm.from_code(code, dtype=dtype)
        q = jnp.zeros(arm.n_dof, dtype)
        for method in ("autodiff", "analytic", "tangent"):
            J = jk.jacobian(arm, q, method)
            assert J.dtype == dtype and bool(jnp.all(jnp.isfinite(J)))
        H = jax.jacfwd(lambda x, arm=arm: jk.jacobian(arm, x, "autodiff"))(q)
        assert bool(jnp.all(jnp.isfinite(H)))
        g = jax.grad(lambda x, arm=arm: jnp.sum(jk.end_effector(arm, x) ** 2))(q)
        assert bool(jnp.all(jnp.isfinite(g)))
