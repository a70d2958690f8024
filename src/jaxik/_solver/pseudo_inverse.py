"""Pseudo-inverse steps, Δq = J⁺ e, with an rcond cut."""

from typing import ClassVar

import jax.numpy as jnp

from ._base import AbstractSettlingSolver, _check_jacobian, transpose_times
from ._gram import combine, eigh, gram, resolved


class PseudoInverse(AbstractSettlingSolver):
    """Δq = J⁺ e, the minimum-norm Newton step (Gauss–Newton on ‖e‖²).

    J⁺e = Jᵀ Σₖ (uₖᵀe / wₖ) uₖ over the eigenpairs (wₖ = σₖ², uₖ) of JJᵀ (`_gram`,
    elementwise over the batch), dropping singular values below ``rcond``·σ_max (Buss's
    threshold 0.01; as `lineax.SVD` does). Without damping the step is large near
    singular poses, so it is capped (``max_step``).
    """

    rcond: float = 0.01
    jacobian: str = "analytic"
    max_step: float | None = 0.5
    clamp: float | None = None
    settle: bool = True  # the error clamp tightens where ‖e‖ stops falling

    default_max_steps: ClassVar[int] = 50
    sparse_columns: ClassVar[bool] = True

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not 0 < self.rcond < 1:
            raise ValueError(f"rcond must lie in (0, 1), got {self.rcond}")

    def direction(self, C, e, state):
        w, U = eigh(gram(C))
        keep = resolved(w, self.rcond)
        coef = []
        rows = range(1, len(w))
        for k in range(len(w)):
            uk_e = sum((U[i][k] * e[i] for i in rows), U[0][k] * e[0])
            coef.append(jnp.where(keep[k], uk_e / jnp.where(keep[k], w[k], 1.0), 0.0))
        return transpose_times(C, combine(U, coef))
