"""Damped least squares (Levenberg's step with a fixed damping)."""

from typing import ClassVar

import jax
import jax.numpy as jnp

from .. import _checks as checks
from ._base import AbstractDifferentialSolver, _check_jacobian


class DampedLeastSquares(AbstractDifferentialSolver):
    """Δq = Jᵀ (JJᵀ + λ² I)⁻¹ e.

    A 3×3 symmetric positive-definite solve per step, well defined at singular poses.
    Larger λ is smoother and slower near the goal; Buss uses λ = 0.6 for his chains.
    λ may be a JAX scalar: then it is data, and changing it does not recompile.
    """

    damping: float | jax.Array = 0.05  # chosen by experiments/tune_dls.py (README)
    jacobian: str = "analytic"
    max_step: float | None = 0.7853981633974483  # 45°, Buss's MaxAngleDLS
    clamp: float | None = None

    default_max_steps: ClassVar[int] = 400

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not isinstance(self.damping, jax.core.Tracer):
            checks.number("damping λ", self.damping, positive=True)

    def direction(self, J, e):
        A = J @ J.T + (self.damping**2) * jnp.eye(3, dtype=J.dtype)
        return J.T @ jnp.linalg.solve(A, e)
