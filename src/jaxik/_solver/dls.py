"""Damped least squares (Levenberg's step with a fixed damping)."""

from typing import ClassVar

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _checks as checks
from ._base import AbstractSettlingSolver, _check_jacobian, transpose_times
from ._gram import damped_solve, gram


def damped_step(
    C: Float[Array, "n 3 k ..."], e: Float[Array, "k ..."], lam2: Float[Array, "..."]
) -> Float[Array, "n 3 ..."]:
    """Δq = Jᵀ (JJᵀ + λ²I)⁻¹ e, lanes-last (`damped_solve` on J's Gram matrix)."""
    return transpose_times(C, damped_solve(gram(C), e, lam2))


class DampedLeastSquares(AbstractSettlingSolver):
    """Δq = Jᵀ (JJᵀ + λ² I)⁻¹ e with a fixed λ (``damping``).

    A 3×3 symmetric positive-definite solve per step, well defined at singular poses.
    Larger λ is smoother and slower near the goal; Buss uses λ = 0.6 for his chains.
    λ may be a JAX scalar: then it is data, and changing it does not recompile.
    """

    damping: float | jax.Array = 0.05  # chosen by experiments/tune_dls.py (docs/solvers.md)
    jacobian: str = "analytic"
    max_step: float | None = 0.7853981633974483  # 45°, Buss's MaxAngleDLS
    clamp: float | None = None
    settle: bool = True  # the error clamp tightens where ‖e‖ stops falling

    default_max_steps: ClassVar[int] = 50
    sparse_columns: ClassVar[bool] = True

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not isinstance(self.damping, jax.core.Tracer):
            checks.number("damping λ", self.damping, positive=True)

    def direction(self, C, e, state):
        return damped_step(C, e, jnp.asarray(self.damping, e.dtype) ** 2)
