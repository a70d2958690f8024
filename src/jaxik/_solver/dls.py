"""Damped least squares (Levenberg's step with a fixed damping)."""

from typing import ClassVar

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _checks as checks
from ._base import AbstractSettlingSolver, _check_jacobian, transpose_times
from ._gram import add_diagonal, gram, spd_solve


def damped_step(
    C: Float[Array, "n 3 k ..."], e: Float[Array, "k ..."], lam2: Float[Array, "..."]
) -> Float[Array, "n 3 ..."]:
    """Δq = Jᵀ (JJᵀ + λ²I)⁻¹ e, lanes-last (`damped_solve` on J's Gram matrix)."""
    return transpose_times(C, damped_solve(gram(C), e, lam2))


def damped_solve(
    A: list[list[Float[Array, "..."]]], e: Float[Array, "k ..."], lam2: Float[Array, "..."]
) -> Float[Array, "k ..."]:
    """x = (A + λ²I)⁻¹ e for a Gram matrix A = JJᵀ (`gram`). The k×k system is
    symmetric positive definite for λ² > 0: solved in closed form (the adjugate) for a
    position goal's 3×3, by an unrolled Cholesky for a pose goal's 6×6; a lane whose
    determinant (or a pivot) underflows gets x = 0 (no step)."""
    if len(A) != 3:
        return spd_solve(add_diagonal(A, lam2), e)
    (a, b, c), (_, d, f), (_, _, g) = A
    a, d, g = a + lam2, d + lam2, g + lam2
    c00, c01, c02 = d * g - f * f, c * f - b * g, b * f - c * d
    c11, c12, c22 = a * g - c * c, b * c - a * f, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    ok = det > 0
    x = jnp.stack(
        [
            c00 * e[0] + c01 * e[1] + c02 * e[2],
            c01 * e[0] + c11 * e[1] + c12 * e[2],
            c02 * e[0] + c12 * e[1] + c22 * e[2],
        ]
    )
    return jnp.where(ok, x / jnp.where(ok, det, 1.0), 0.0)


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

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not isinstance(self.damping, jax.core.Tracer):
            checks.number("damping λ", self.damping, positive=True)

    def direction(self, C, e, state):
        return damped_step(C, e, jnp.asarray(self.damping, e.dtype) ** 2)
