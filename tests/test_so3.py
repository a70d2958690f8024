import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jaxik import _so3

vec = st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.asarray)


@settings(max_examples=60, deadline=None)
@given(vec)
def test_exp_matches_matrix_exponential_and_is_a_rotation(w):
    R = np.asarray(_so3.exp(jnp.asarray(w)))
    ref = np.asarray(jsl.expm(_so3.hat(jnp.asarray(w))))
    np.testing.assert_allclose(R, ref, atol=1e-12)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(vec)
def test_log_inverts_exp_below_pi(w):
    w = np.asarray(w)
    if np.linalg.norm(w) > 3.1:
        w = w / np.linalg.norm(w) * 3.1
    np.testing.assert_allclose(_so3.log(_so3.exp(jnp.asarray(w))), w, atol=1e-9)
    q = _so3.quat_from_rotvec(jnp.asarray(w))
    np.testing.assert_allclose(_so3.rotvec_from_quat(q), w, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(vec, vec)
def test_compose_rotvec_is_the_product(a, b):
    c = _so3.compose_rotvec(jnp.asarray(a), jnp.asarray(b))
    np.testing.assert_allclose(
        _so3.exp(c), _so3.exp(jnp.asarray(a)) @ _so3.exp(jnp.asarray(b)), atol=1e-9
    )
    assert np.linalg.norm(c) <= np.pi + 1e-9


@settings(max_examples=40, deadline=None)
@given(vec)
def test_left_jacobian_is_the_derivative_of_exp(w):
    w = jnp.asarray(w)
    # d/dt exp(w + t v) exp(w)ᵀ = [J_l(w) v]×
    dR = jax.jacfwd(_so3.exp)(w)  # (3, 3, 3): dR[:, :, k]
    R = _so3.exp(w)
    Jl = _so3.left_jacobian(w)
    for k in range(3):
        skew = dR[:, :, k] @ R.T
        np.testing.assert_allclose(skew, _so3.hat(Jl[:, k]), atol=1e-10)


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
@pytest.mark.parametrize("scale", [0.0, 1e-9, 1e-4, 1e-2])
def test_values_and_gradients_are_finite_near_zero(dtype, scale):
    w = jnp.asarray([1.0, -2.0, 0.5], dtype) * scale
    for f in (_so3.exp, _so3.left_jacobian, _so3.quat_from_rotvec):
        out = f(w)
        assert out.dtype == dtype
        assert jnp.all(jnp.isfinite(out))
        g = jax.jacfwd(f)(w)
        assert jnp.all(jnp.isfinite(g)), f.__name__
        g2 = jax.jacrev(lambda x, f=f: jnp.sum(f(x) ** 2))(w)
        assert jnp.all(jnp.isfinite(g2)), f.__name__
    q = _so3.quat_from_rotvec(w)
    assert jnp.all(jnp.isfinite(jax.jacfwd(_so3.rotvec_from_quat)(q)))
    # exp at zero rotation: identity, derivative = the generators
    if scale == 0.0:
        np.testing.assert_allclose(_so3.exp(w), np.eye(3))
        np.testing.assert_allclose(jax.jacfwd(_so3.exp)(w)[:, :, 2], _so3.hat(jnp.eye(3)[2]))


def test_log_near_pi_is_finite_and_correct():
    w = jnp.asarray([0.0, 0.0, np.pi - 1e-7])
    np.testing.assert_allclose(_so3.log(_so3.exp(w)), w, atol=1e-6)
    w = jnp.asarray([np.pi, 0.0, 0.0])
    out = _so3.log(_so3.exp(w))
    assert abs(np.linalg.norm(out) - np.pi) < 1e-6
