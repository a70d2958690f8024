"""Pseudo-inverse steps, Δq = J⁺ e, through an SVD with an rcond cut."""

from typing import ClassVar

import jax.numpy as jnp

from .._jacobian import as_matrix
from ._base import AbstractDifferentialSolver, _check_jacobian, per_lane


class PseudoInverse(AbstractDifferentialSolver):
    """Δq = J⁺ e, the minimum-norm Newton step (Gauss–Newton on ‖e‖²).

    J⁺ comes from an SVD (per lane) that drops singular values below ``rcond``·σ_max
    (Buss's threshold 0.01; as `lineax.SVD` does), never from an explicit (JJᵀ)⁻¹. Without
    damping the step is large near singular poses, so it is capped (``max_step``).
    """

    rcond: float = 0.01
    jacobian: str = "analytic"
    max_step: float | None = 0.5
    clamp: float | None = None

    default_max_steps: ClassVar[int] = 50
    # a batched per-lane SVD (LAPACK) split over two CPU devices ran > 100 s where one
    # device takes 8 s (10,000 lanes, JAX 0.10): these solvers stay on one device
    shardable: ClassVar[bool] = False

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not 0 < self.rcond < 1:
            raise ValueError(f"rcond must lie in (0, 1), got {self.rcond}")

    def direction(self, C, e):
        def one(C1, e1):
            U, s, Vt = jnp.linalg.svd(as_matrix(C1), full_matrices=False)
            keep = s > self.rcond * s[0]
            coef = jnp.where(keep, (U.T @ e1) / jnp.where(keep, s, 1.0), 0.0)
            return (Vt.T @ coef).reshape(C1.shape[:2])

        return per_lane(one, C, e)
