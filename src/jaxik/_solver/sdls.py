"""Selectively damped least squares (Buss & Kim 2005)."""

from typing import ClassVar

import jax.numpy as jnp

from .._jacobian import as_matrix
from ._base import AbstractDifferentialSolver, _check_jacobian, per_lane


class SelectivelyDampedLeastSquares(AbstractDifferentialSolver):
    """Buss & Kim's SDLS: each singular direction of J gets its own step cap.

    With J = Σ σᵢ uᵢ vᵢᵀ, the pseudo-inverse term φᵢ = σᵢ⁻¹ (uᵢᵀe) vᵢ is clipped to a
    largest joint change γᵢ = min(1, Nᵢ/Mᵢ)·γ_max, where Nᵢ = ‖uᵢ‖ (one end effector:
    1) and Mᵢ = σᵢ⁻¹ Σⱼ |vⱼᵢ| ‖Jⱼ‖, the joint-space motion that moving the effector by
    one unit along uᵢ costs. The sum is clipped again to γ_max (``max_step``, 45°).
    The SVD runs per lane.
    """

    max_step: float | None = 0.7853981633974483
    jacobian: str = "analytic"
    clamp: float | None = None
    rcond: float = 1e-6

    default_max_steps: ClassVar[int] = 50
    # a batched per-lane SVD (LAPACK) split over two CPU devices ran > 100 s where one
    # device takes 8 s (10,000 lanes, JAX 0.10): these solvers stay on one device
    shardable: ClassVar[bool] = False

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if self.max_step is None or not self.max_step > 0:
            raise ValueError("SDLS needs a positive max_step (its γ_max)")

    def _one(self, J, e):
        gamma_max = self.max_step
        if gamma_max is None:  # excluded by __check_init__; narrows the type
            raise ValueError("SDLS needs a positive max_step (its γ_max)")
        U, s, Vt = jnp.linalg.svd(J, full_matrices=False)  # U (3,3), s (3,), Vt (3, m)
        col_norms = jnp.linalg.norm(J, axis=0)  # ‖J_j‖
        keep = s > self.rcond * s[0]
        safe_s = jnp.where(keep, s, 1.0)
        alpha = U.T @ e  # uᵢᵀ e
        M = jnp.abs(Vt) @ col_norms / safe_s  # Σⱼ |vⱼᵢ| ‖Jⱼ‖ / σᵢ
        N = 1.0  # ‖uᵢ‖ for one end effector
        gamma = jnp.minimum(1.0, N / jnp.where(M > 0, M, 1.0)) * gamma_max
        phi = (alpha / safe_s)[:, None] * Vt  # (3, m)
        biggest = jnp.max(jnp.abs(phi), axis=1)
        scale = jnp.minimum(1.0, gamma / jnp.where(biggest > 0, biggest, 1.0))
        return jnp.sum(jnp.where(keep[:, None], scale[:, None] * phi, 0.0), axis=0)

    def direction(self, C, e):
        return per_lane(lambda C1, e1: self._one(as_matrix(C1), e1).reshape(C1.shape[:2]), C, e)
