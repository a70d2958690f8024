"""Derivatives of IK solutions: implicit (default) against central differences of the
full solve and against analytic derivatives (J⁻¹ of a square arm, the stretched arm of
an unreachable goal); the minimum-norm derivative of a redundant arm; finite
derivatives at singular and limit-active solutions; grad, jacfwd, jacrev and vmap;
float32."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import central_difference, key

# One worker for the file: the tests share the compiled DLS solve and its derivatives
# (HHH arms share a compile whatever their axes).
pytestmark = pytest.mark.xdist_group("implicit")

# A spatial 3R arm (z, x, x axes): three DoF for a 3-D goal, so q*(G) is locally unique.
SPATIAL = jk.Arm.from_code("HHH", axes=[[0, 0, 1], [1, 0, 0], [1, 0, 0]])


def _interior_goals(arm, count, seed):
    """Goals whose generating poses stay clear of the hinge limits (no active limit)."""
    keys = jax.random.split(key(seed), count)
    q = jax.vmap(jk.random_pose, in_axes=(0, None))(keys, arm) * 0.6
    return jax.vmap(jk.end_effector, in_axes=(None, 0))(arm, q), q


def _solve_q(arm, goal, **kw):
    return jk.solve(arm, goal, tol=1e-13, solver="dls", **kw).q


def test_goal_derivative_matches_central_differences_of_the_solve():
    goals, _ = _interior_goals(SPATIAL, 1, 1)
    for g in goals:
        D = jax.jacfwd(lambda g: _solve_q(SPATIAL, g))(g)  # (3 flat joints, 3)
        np.testing.assert_allclose(
            D, central_difference(lambda g: _solve_q(SPATIAL, g), g), atol=1e-6
        )
        np.testing.assert_allclose(jax.jacrev(lambda g: _solve_q(SPATIAL, g))(g), D, atol=1e-12)


def test_link_derivative_matches_central_differences_of_the_solve():
    goals, _ = _interior_goals(SPATIAL, 1, 2)

    def objective(links, g):
        arm = eqx.tree_at(lambda a: a.links, SPATIAL, links)
        return jnp.sum(jnp.sin(_solve_q(arm, g)))

    for g in goals:
        grad = jax.grad(objective)(SPATIAL.links, g)
        fd = central_difference(lambda lk, g=g: objective(lk, g), SPATIAL.links)
        np.testing.assert_allclose(grad, fd.reshape(grad.shape), atol=1e-6)
        assert float(jnp.abs(grad).max()) > 1e-2  # not vacuous


def test_square_arm_derivative_is_the_inverse_jacobian():
    """SPATIAL has 3 DoF for a 3-D goal: at a bent, interior solution dq*/dG = J⁻¹."""
    poses = jnp.array([[-0.7, -0.5, 1.2]])  # bent
    for g in jax.vmap(lambda q: jk.end_effector(SPATIAL, q))(poses):
        q = _solve_q(SPATIAL, g)
        D = np.asarray(jax.jacfwd(lambda g: _solve_q(SPATIAL, g))(g))
        J = np.asarray(jk.jacobian(SPATIAL, q, "autodiff"))
        np.testing.assert_allclose(D, np.linalg.inv(J), atol=1e-8)


@pytest.mark.parametrize("code", ["BHH", "HHH"])
def test_redundant_arm_gets_the_minimum_norm_derivative(code):
    """BHH has 5 DoF; the planar HHH has 3 for a 2-D task. dq*/dG is J⁺ restricted to
    the reachable directions: J·D = the projector onto range(J), D ⟂ null(J)."""
    arm = jk.Arm.from_code(code)
    goals, _ = _interior_goals(arm, 3, 4)
    for g in goals:
        q = _solve_q(arm, g)
        D = np.asarray(jax.jacfwd(lambda g: _solve_q(arm, g))(g))  # (n_dof, 3)
        J = np.asarray(jk.jacobian(arm, q, "autodiff"))  # flat, (3, n_dof)
        Jp = np.linalg.pinv(J, rcond=1e-10)
        np.testing.assert_allclose(J @ D, J @ Jp, atol=1e-8)
        np.testing.assert_allclose(D, Jp, atol=1e-8)  # minimum norm: in the row space


def test_derivative_is_finite_at_a_singular_and_at_a_limit_active_solution():
    arm = jk.Arm.from_code("HHH")
    stretched = jnp.array([0.0, 3.0, 0.0])  # full stretch: J loses rank
    D = jax.jacfwd(lambda g: _solve_q(arm, g))(stretched)
    assert bool(jnp.all(jnp.isfinite(D)))
    # beyond reach behind the base: the base hinge sits at its −150° limit (jaxik's own
    # solvers project onto the bound exactly; optimistix's sigmoid only approaches it)
    far = jnp.array([0.3, -4.0, 0.0])
    solve = _solve_q
    q = solve(arm, far)
    assert float(q[0]) == float(arm.lower[0, 0])
    D = jax.jacfwd(lambda g: solve(arm, g))(far)
    assert bool(jnp.all(jnp.isfinite(D)))
    np.testing.assert_array_equal(D[0], 0.0)  # the clamped joint does not move
    # ... but it follows its bound when the bound moves
    moved = lambda lo: solve(eqx.tree_at(lambda a: a.lower, arm, lo), far)[0]  # noqa: E731
    lower = jax.jacfwd(moved)(arm.lower)
    assert float(lower[0, 0]) == pytest.approx(1.0)


def test_vmap_of_grad_and_float32():
    """float32, vmapped: the derivative of the solution moves the tip with the goal —
    d E(q*(G)) / dG = I at a reached goal, whatever the (redundant) arm's minimum-norm
    choice — and a vmapped reverse-mode grad is each lane's forward-mode derivative
    contracted (two modes of autodiff through the implicit rule, compiled apart)."""
    arm = jk.Arm.from_code("BHH", dtype=jnp.float32)
    goals, _ = _interior_goals(arm, 6, 5)
    solved = lambda g: jk.solve(arm, g, solver="dls").q  # noqa: E731
    # dq*/dG per lane, forward mode (6, 5, 3), and q* itself as the auxiliary output
    D, q = jax.vmap(jax.jacfwd(lambda g: (solved(g),) * 2, has_aux=True))(goals)
    assert D.shape == (6, 5, 3) and D.dtype == jnp.float32
    J = jax.vmap(lambda q: jk.jacobian(arm, q))(q)  # dE/dq at the solutions (6, 3, 5)
    tip = J @ D
    np.testing.assert_allclose(tip, np.broadcast_to(np.eye(3), (6, 3, 3)), atol=2e-3)
    grads = jax.vmap(jax.grad(lambda g: jnp.sum(solved(g) ** 2)))(goals)
    assert grads.shape == (6, 3) and bool(jnp.all(jnp.isfinite(grads)))
    expect = 2 * jnp.einsum("bi,bij->bj", q, D)
    np.testing.assert_allclose(grads, expect, rtol=1e-4, atol=1e-5)


def test_unreachable_goal_derivatives_are_the_analytic_ones():
    """HHH and a goal G in its plane beyond its reach 3: the closest point is the
    stretched arm along G, E* = 3 G/|G|, so error = |G| − 3 with d error/dG = G/|G|
    (the envelope theorem), and only the base hinge moves with G: θ₁ = atan2(−G_x,
    G_y), dθ₁/dG = (−G_y, G_x, 0)/(G_x² + G_y²), the other joints stay at 0."""
    arm = jk.Arm.from_code("HHH")
    g = jnp.array([0.6, 4.0, 0.0])
    solve = lambda g: jk.solve(arm, g, tol=1e-12, solver="sdls")  # noqa: E731
    sol = solve(g)
    np.testing.assert_allclose(sol.error, jnp.linalg.norm(g) - 3.0, atol=1e-9)
    grad = jax.grad(lambda g: solve(g).error)(g)
    np.testing.assert_allclose(grad, g / jnp.linalg.norm(g), atol=1e-6)
    D = np.asarray(jax.jacfwd(lambda g: solve(g).q)(g))  # (3 hinges, 3)
    gx, gy = float(g[0]), float(g[1])
    np.testing.assert_allclose(D[0], np.array([-gy, gx, 0.0]) / (gx**2 + gy**2), atol=1e-5)
    np.testing.assert_allclose(D[1:], 0.0, atol=1e-5)
