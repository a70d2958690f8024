"""Selectively damped least squares (Buss & Kim 2005)."""

from typing import ClassVar

import jax.numpy as jnp

from ._base import AbstractSettlingSolver, _check_jacobian, max_leading, transpose_times
from ._gram import combine, eigh, gram, resolved


class SelectivelyDampedLeastSquares(AbstractSettlingSolver):
    """Buss & Kim's SDLS: each singular direction of J gets its own step cap.

    With J = Σ σᵢ uᵢ vᵢᵀ, the pseudo-inverse term φᵢ = σᵢ⁻¹ (uᵢᵀe) vᵢ is clipped to a
    largest joint change γᵢ = min(1, Nᵢ/Mᵢ)·γ_max, where Nᵢ = Σ_ℓ ‖uᵢ,ℓ‖ and
    Mᵢ = σᵢ⁻¹ Σⱼ |vⱼᵢ| Σ_ℓ ‖Jⱼ,ℓ‖ over the error's 3-row blocks ℓ (a position goal: one,
    Nᵢ = 1; a pose goal: position and orientation, Buss & Kim's several "end effectors"),
    the joint-space motion that moving the effector by one unit along uᵢ costs. The sum
    is clipped again to γ_max (``max_step``, 45°).
    The singular triplets come from JJᵀ's eigen-decomposition (`_gram`), elementwise
    over the batch; σᵢ below ``rcond``·σ_max or below what JJᵀ resolves are dropped.
    """

    max_step: float | None = 0.7853981633974483
    jacobian: str = "analytic"
    clamp: float | None = None
    settle: bool = True  # the error clamp tightens where ‖e‖ stops falling
    rcond: float = 1e-6

    default_max_steps: ClassVar[int] = 50
    sparse_columns: ClassVar[bool] = True

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if self.max_step is None or not self.max_step > 0:
            raise ValueError("SDLS needs a positive max_step (its γ_max)")

    def direction(self, C, e, state):
        gamma_max = self.max_step
        if gamma_max is None:  # excluded by __check_init__; narrows the type
            raise ValueError("SDLS needs a positive max_step (its γ_max)")
        w, U = eigh(gram(C))
        keep = resolved(w, self.rcond)
        rows = len(w)
        blocks = [slice(b, b + 3) for b in range(0, rows, 3)]
        # ρⱼ = Σ_ℓ ‖J_{j,ℓ}‖ over the 3-row blocks ℓ, (n, 3 slots, …)
        col_norms = sum(jnp.sqrt(jnp.sum(C[:, :, b] * C[:, :, b], axis=2)) for b in blocks)
        coef = []  # the step is Jᵀ Σₖ coefₖ uₖ: φₖ = (uₖᵀe / σₖ²) Jᵀuₖ, each clipped
        for k in range(rows):
            uk = jnp.stack([U[i][k] for i in range(rows)])
            Ju = transpose_times(C, uk)  # Jᵀuₖ = σₖ vₖ
            safe_w = jnp.where(keep[k], w[k], 1.0)
            alpha = sum((uk[i] * e[i] for i in range(1, rows)), uk[0] * e[0])  # uₖᵀ e
            M = jnp.sum(jnp.abs(Ju) * col_norms, axis=(0, 1)) / safe_w  # Σⱼ |vⱼₖ| ρⱼ / σₖ
            # Nₖ: 1 for one block (uₖ is a unit vector)
            N = 1.0 if rows == 3 else sum(jnp.sqrt(jnp.sum(uk[b] ** 2, axis=0)) for b in blocks)
            gamma = jnp.minimum(1.0, N / jnp.where(M > 0, M, 1.0)) * gamma_max
            biggest = jnp.abs(alpha / safe_w) * max_leading(jnp.abs(Ju))  # max |φₖ|
            scale = jnp.minimum(1.0, gamma / jnp.where(biggest > 0, biggest, 1.0))
            coef.append(jnp.where(keep[k], scale * alpha / safe_w, 0.0))
        return transpose_times(C, combine(U, coef))
