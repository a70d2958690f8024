"""The entry points' checks of what a call is given: goals and start poses as real, finite
float arrays of the arm's dtype and the right shape (a bad row named), pose goals packed
for the driver (`_goal`). Concrete values are checked at the call; a traced one (under
jit) is taken as it is."""

import math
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
    if not _finite(arr):
        rows = arr.reshape(len(arr), int(np.prod(arr.shape[1:]))) if ndim > 1 else arr[None]
        bad = ~np.isfinite(rows).all(axis=-1)
        if ndim > 1:
            rows = np.nonzero(bad)[0]
            more = f" (and {len(rows) - 5} more)" if len(rows) > 5 else ""
            raise ValueError(f"{name} must be finite: row(s) {rows[:5].tolist()}{more} are not")
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr.astype(dtype, copy=False)  # NumPy: the compiled call moves it (faster)


def _finite(arr: np.ndarray) -> bool:
    """Whether every entry is finite. A goal's few entries by `math.isfinite`: a NumPy
    ufunc right after a compiled call costs several times more (docs/performance.md,
    "one goal at a time")."""
    if arr.size <= 16:
        return all(map(math.isfinite, arr.ravel().tolist()))
    return bool(np.isfinite(arr).all())


def model_input(solver: AbstractSolver, model) -> None:
    """Refuses a solver that cannot solve ``model`` (`check_model`, the posture term)."""
    type(solver).check_model(solver, model)  # through the class: see `check_model`
    if model.posture is not None and not solver.posture_term:
        raise ValueError(
            f"{type(solver).__name__} does not apply a posture term; solve this model with "
            "a Jacobian solver (lm, dls, pinv, sdls, jt, jt-buss) or without its posture"
        )


def goal_input(
    name: str, x, solver: AbstractSolver, weight, model, lead=(), model_checked=False, dtype=None
) -> Array:
    """Checked goals in the driver's form: positions (*lead, 3) as they are, pose goals
    (*lead, 4, 4) packed with the orientation ``weight`` (*lead, 13) (`_goal`). ``lead``
    names the leading axes: () for one goal, ("batch",) for a batch, ("T",) for a path.
    A model with named effectors (a `Skeleton`) takes one goal per effector
    (`skeleton_goals`). Refuses a solver that cannot solve ``model`` (`model_input`),
    unless the caller has (``model_checked``; ``dtype``: the model's, where the caller
    has read it)."""
    if not model_checked:
        model_input(solver, model)
    if getattr(model, "effector_names", None) is not None:
        return skeleton_goals(name, x, solver, weight, model, lead)
    dtype = model.dtype if dtype is None else dtype
    k = len(lead)
    shape = ", ".join(lead)
    shapes = f"({shape}, 3) or ({shape}, 4, 4)" if k else "(3,) (a position) or (4, 4) (a pose)"
    nd = x.ndim if isinstance(x, jax.core.Tracer) else np.ndim(x)
    if nd == k + 2:  # pose goals
        arr = float_input(name, x, dtype, shapes, nd)
        if arr.shape[-2:] != (4, 4):
            raise ValueError(f"{name} must have shape {shapes}, got {tuple(arr.shape)}")
        _pose_solver(solver, f"({shape}, 3)" if k else "(3,)")
        _goal.check_pose(name, arr, dtype)
        return _goal.pack(arr, weight)
    arr = float_input(name, x, dtype, shapes, k + 1)
    if arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape {shapes}, got {tuple(arr.shape)}")
    _position_weight(weight, arr.shape)
    return arr


def _pose_solver(solver: AbstractSolver, shape: str) -> None:
    if not solver.pose_goals:
        raise ValueError(
            f"{type(solver).__name__} solves position goals only (shape {shape}); "
            f"for pose goals use one of {', '.join(pose_solvers())}"
        )


def _position_weight(weight, shape) -> None:
    if not isinstance(weight, jax.core.Tracer) and weight != 1:
        raise ValueError(
            "orientation_weight weighs a pose goal's orientation error; these goals are "
            f"positions (shape {tuple(shape)})"
        )


def skeleton_goals(name: str, x, solver: AbstractSolver, weight, skeleton, lead=()) -> Array:
    """A skeleton's goals packed: an array (*lead, k, 3) of positions or (*lead, k, 4, 4)
    of poses, one per effector in ``skeleton.effector_names`` order, or a dict from
    effector names to goals (*lead, 3) or (*lead, 4, 4) — an effector not named is
    free, and a dict of both kinds gives its position goals no orientation weight. Each
    effector's row block ends in its weight (`Skeleton.weights`; 0 where free)."""
    dtype, names = skeleton.dtype, skeleton.effector_names
    K, d = len(names), len(lead)
    lead_text = ", ".join(lead + ("k",))
    shapes = f"({lead_text}, 3) or ({lead_text}, 4, 4), or a dict of effector names"
    c = np.asarray(skeleton.weights) if _concrete(skeleton.weights) else skeleton.weights
    if isinstance(x, dict):
        unknown = sorted(set(map(str, x)) - set(names))
        if unknown or not all(isinstance(key, str) for key in x):
            raise ValueError(
                f"{name}: unknown effector(s) {unknown or list(x)}; this skeleton's are "
                f"{list(names)}"
            )
        if not x:
            raise ValueError(f"{name}: name at least one effector ({list(names)})")
        parts: dict[str, Any] = {
            key: float_input(f"{name}[{key!r}]", v, dtype, "(*lead, 3) or (*lead, 4, 4)",
                             np.ndim(v) if not isinstance(v, jax.core.Tracer) else v.ndim)
            for key, v in x.items()
        }  # fmt: skip
        pose = any(p.ndim == d + 2 for p in parts.values())
        for key, p in parts.items():
            want = (4, 4) if p.ndim == d + 2 else (3,)
            if p.ndim not in (d + 1, d + 2) or p.shape[d:] != want:
                raise ValueError(
                    f"{name}[{key!r}] must have shape ({', '.join(lead + ('3',))}) or "
                    f"({', '.join(lead + ('4', '4'))}), got {tuple(p.shape)}"
                )
        shape = {p.shape[:d] for p in parts.values()}
        if len(shape) != 1:
            raise ValueError(f"{name}: the effectors' goals have different lengths {shape}")
        (lead_shape,) = shape
        numpy = all(isinstance(p, np.ndarray) for p in parts.values()) and _concrete(c)
        xp = np if numpy else jnp
        blocks = []
        for k, key in enumerate(names):
            p = parts.get(key)
            present = p is not None
            if p is None:
                p = xp.zeros(lead_shape + ((4, 4) if pose else (3,)), dtype)
                if pose:
                    p = p + xp.eye(4, dtype=dtype)
            w_o = weight
            if pose and p.ndim == d + 1:  # a position goal among poses: no orientation
                eye = xp.broadcast_to(xp.eye(3, dtype=dtype), lead_shape + (3, 3))
                p = xp.concatenate([xp.concatenate([eye, p[..., :, None]], -1),
                                    xp.broadcast_to(xp.asarray([[0, 0, 0, 1]], dtype),
                                                    lead_shape + (1, 4))], -2)  # fmt: skip
                w_o = 0.0
            if pose:
                _goal.check_pose(f"{name}[{key!r}]", p, dtype) if present else None
                p = _goal.pack(p, w_o)
            cw = c[..., k, None] if present else 0.0  # a stacked batch's weights: (B, k)
            blocks.append(
                xp.concatenate([p, xp.broadcast_to(xp.asarray(cw, dtype), lead_shape + (1,))], -1)
            )
        if pose:
            _pose_solver(solver, "(k, 3)")
        else:
            _position_weight(weight, (K, 3))
        return xp.concatenate(blocks, -1).astype(dtype)
    nd = x.ndim if isinstance(x, jax.core.Tracer) else np.ndim(x)
    arr = float_input(name, x, dtype, shapes, nd if nd in (d + 2, d + 3) else d + 2)
    pose = arr.ndim == d + 3
    if arr.shape[d:] != ((K, 4, 4) if pose else (K, 3)):
        raise ValueError(
            f"{name} must have shape {shapes} for this skeleton's {K} effector(s), got "
            f"{tuple(arr.shape)}"
        )
    xp = np if isinstance(arr, np.ndarray) and _concrete(c) else jnp
    if pose:
        _pose_solver(solver, "(k, 3)")
        _goal.check_pose(name, arr, dtype)
        arr = _goal.pack(arr, weight)
    else:
        _position_weight(weight, arr.shape)
    cw = xp.broadcast_to(xp.asarray(c, dtype)[..., None], arr.shape[:-1] + (1,))
    packed = xp.concatenate([arr, cw], -1)
    return packed.reshape(packed.shape[:d] + (-1,)).astype(dtype)


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)
