"""Argument checks shared by the public functions: one message style, raised early — a
``TypeError`` for a value of the wrong type, a ``ValueError`` for a bad value of the
right one (as Python's own functions do).

Each returns the value as a plain Python int or float, so that callers can pass it on to
jit as data or as a static setting without a second conversion.
"""

import math

import jax
import numpy as np


def integer(name: str, value, least: int = 1, most: int | None = None) -> int:
    """``value`` as an int in [least, most]; bools and floats are refused (TypeError)."""
    ok = isinstance(value, int | np.integer) and not isinstance(value, bool | np.bool_)
    if ok and value >= least and (most is None or value <= most):
        return int(value)
    span = f"≥ {least}" if most is None else f"{least}…{most}"
    error = ValueError if ok else TypeError
    raise error(f"{name} must be an integer {span}, got {value!r}")


def number(name: str, value, *, positive: bool = False) -> float:
    """``value`` as a finite float (``positive``: also > 0): a Python or NumPy number or a
    concrete 0-d JAX array of a real dtype; bools and traced values are refused."""
    given = value
    if isinstance(value, jax.Array) and not isinstance(value, jax.core.Tracer):
        value = np.asarray(value)[()] if value.shape == () else None
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool | np.bool_
    )
    if ok and math.isfinite(value) and (not positive or value > 0):
        return float(value)
    kind = "a positive finite number" if positive else "a finite number"
    error = ValueError if ok else TypeError
    raise error(f"{name} must be {kind}, got {given!r}")


def distinct(name: str, values) -> None:
    """A list option must not name an entry twice (it would double the work silently)."""
    values = list(values)
    twice = sorted({v for v in values if values.count(v) > 1})
    if twice:
        raise ValueError(f"{name} names {twice} more than once")
