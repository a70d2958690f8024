"""The entry points' checks of what a call is given: goals and start poses as real, finite
float arrays of the arm's dtype and the right shape (a bad row named), pose goals packed
for the driver (`_goal`). Concrete values are checked at the call; a traced one (under
jit) is taken as it is."""

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from . import _goal
from ._registry import pose_solvers
from ._solver import AbstractSolver


def float_input(name: str, x, dtype, shape_text: str, ndim: int) -> Array:
    """A real float array of ``ndim`` dims in ``dtype``; concrete values are checked
    now (a bad row is named), traced ones at run time."""
    if isinstance(x, str) or (isinstance(x, list | tuple) and any(isinstance(v, str) for v in x)):
        raise ValueError(f"{name} must be numbers, got {x!r}")
    arr: Any
    if isinstance(x, jax.core.Tracer):
        arr = x
    else:
        try:
            arr = np.asarray(x)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a numeric array, got {x!r}") from None
        if arr.dtype.kind == "c":
            raise ValueError(f"{name} must be real, got complex values")
        if arr.dtype.kind not in "biuf":
            raise ValueError(f"{name} must be numbers, got dtype {arr.dtype}")
    if arr.ndim != ndim:
        raise ValueError(f"{name} must have shape {shape_text}, got {tuple(arr.shape)}")
    if (
        (
            arr.dtype.kind == "f"
            if isinstance(arr, np.ndarray)
            else jnp.issubdtype(arr.dtype, jnp.floating)
        )
        and arr.dtype != dtype
        and not isinstance(x, list | tuple | float | int)
    ):
        raise ValueError(f"{name} dtype {arr.dtype} does not match the arm's {jnp.dtype(dtype)}")
    if isinstance(arr, jax.core.Tracer):  # a value under jit: a non-finite one is
        return arr.astype(dtype)  # the driver's NONFINITE result, with a NaN error
    if not np.isfinite(arr).all():
        rows = arr.reshape(len(arr), int(np.prod(arr.shape[1:]))) if ndim > 1 else arr[None]
        bad = ~np.isfinite(rows).all(axis=-1)
        if ndim > 1:
            rows = np.nonzero(bad)[0]
            more = f" (and {len(rows) - 5} more)" if len(rows) > 5 else ""
            raise ValueError(f"{name} must be finite: row(s) {rows[:5].tolist()}{more} are not")
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr.astype(dtype, copy=False)  # NumPy: the compiled call moves it (faster)


def goal_input(name: str, x, solver: AbstractSolver, weight, dtype, lead=()) -> Array:
    """Checked goals in the driver's form: positions (*lead, 3) as they are, pose goals
    (*lead, 4, 4) packed with the orientation ``weight`` (*lead, 13) (`_goal`). ``lead``
    names the leading axes: () for one goal, ("batch",) for a batch, ("T",) for a path."""
    k = len(lead)
    shape = ", ".join(lead)
    shapes = f"({shape}, 3) or ({shape}, 4, 4)" if k else "(3,) (a position) or (4, 4) (a pose)"
    nd = x.ndim if isinstance(x, jax.core.Tracer) else np.ndim(x)
    if nd == k + 2:  # pose goals
        arr = float_input(name, x, dtype, shapes, nd)
        if arr.shape[-2:] != (4, 4):
            raise ValueError(f"{name} must have shape {shapes}, got {tuple(arr.shape)}")
        if not solver.pose_goals:
            raise ValueError(
                f"{type(solver).__name__} solves position goals only (shape "
                f"{f'({shape}, 3)' if k else '(3,)'}); "
                f"for pose goals use one of {', '.join(pose_solvers())}"
            )
        _goal.check_pose(name, arr, dtype)
        return _goal.pack(arr, weight)
    arr = float_input(name, x, dtype, shapes, k + 1)
    if arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape {shapes}, got {tuple(arr.shape)}")
    if not isinstance(weight, jax.core.Tracer) and weight != 1:
        raise ValueError(
            "orientation_weight weighs a pose goal's orientation error; these goals are "
            f"positions (shape {tuple(arr.shape)})"
        )
    return arr
