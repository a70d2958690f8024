"""The shared argument checks: what they accept, what they refuse, and their messages."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxik import _checks as checks


def test_integer_accepts_python_and_numpy_ints_in_range():
    assert checks.integer("n", 3) == 3
    assert type(checks.integer("n", np.int32(4))) is int
    assert checks.integer("n", 0, least=0) == 0
    assert checks.integer("n", 10, most=10) == 10


@pytest.mark.parametrize("value", [True, 2.0, "3", None, np.bool_(True)])
def test_integer_refuses_non_integers_with_a_type_error(value):
    with pytest.raises(TypeError, match=r"n must be an integer 1…10, got"):
        checks.integer("n", value, most=10)


@pytest.mark.parametrize("value", [0, 11, np.int64(-3)])
def test_integer_refuses_out_of_range_with_a_value_error(value):
    with pytest.raises(ValueError, match=r"n must be an integer 1…10, got"):
        checks.integer("n", value, most=10)


def test_number_accepts_finite_numbers():
    assert checks.number("x", -2) == -2.0 and type(checks.number("x", np.float32(0.5))) is float
    assert checks.number("x", 1e-300, positive=True) == 1e-300
    assert checks.number("x", jnp.asarray(0.25)) == 0.25  # a concrete 0-d JAX array
    with pytest.raises(TypeError, match="x must be a finite number"):
        checks.number("x", jnp.ones(2))


@pytest.mark.parametrize("value", [float("nan"), float("inf"), 0.0, -1])
def test_number_refuses_non_finite_and_non_positive_with_a_value_error(value):
    with pytest.raises(ValueError, match="x must be a positive finite number, got"):
        checks.number("x", value, positive=True)


@pytest.mark.parametrize("value", [True, "1", None])
def test_number_refuses_non_numbers_with_a_type_error(value):
    with pytest.raises(TypeError, match="x must be a positive finite number, got"):
        checks.number("x", value, positive=True)
