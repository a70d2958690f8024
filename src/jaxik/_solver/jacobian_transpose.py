"""The report's method: Jacobian transpose, Δq = α Jᵀ e."""

from typing import ClassVar, Literal

import jax
import jax.numpy as jnp

from .. import _checks as checks
from ._base import AbstractSettlingSolver, _check_jacobian, transpose_times
from ._gram import gram


class JacobianTranspose(AbstractSettlingSolver):
    """Δq = α Jᵀ e, gradient descent on ½‖e‖².

    ``alpha`` is a fixed step, or ``"buss"`` for Buss's (2004) greedy step
    α = ⟨e, JJᵀe⟩ / ⟨JJᵀe, JJᵀe⟩, the α that minimises ‖e − α JJᵀ e‖² under the
    linearisation. Buss caps the step at 30° (``max_step``). Jᵀ is cheap but converges
    linearly; on a short budget it leaves the report's "gap" between goal and effector.
    A fixed ``alpha`` may be a JAX scalar: it is then data, and changing it does not
    recompile (the interactive viewer relies on this).
    """

    alpha: float | jax.Array | Literal["buss"] = 0.05
    jacobian: str = "analytic"
    max_step: float | None = 0.5235987755982988  # 30°, Buss's MaxAngleJtranspose
    clamp: float | None = None
    settle: bool = True  # the error clamp tightens where ‖e‖ stops falling

    default_max_steps: ClassVar[int] = 1000
    sparse_columns: ClassVar[bool] = True
    default_patience: ClassVar[int] = 100  # linear convergence: slow is not stuck

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if isinstance(self.alpha, str):
            if self.alpha != "buss":
                raise ValueError(f"alpha must be a positive number or 'buss', got {self.alpha!r}")
        elif not isinstance(self.alpha, jax.core.Tracer):
            checks.number("alpha (a fixed step; or 'buss')", self.alpha, positive=True)

    def direction(self, C, e, state):
        if not isinstance(self.alpha, str):
            return jnp.asarray(self.alpha, e.dtype) * transpose_times(C, e, reduce=True)
        g = transpose_times(C, e)
        A = gram(C)  # JJᵀe from the Gram matrix's reductions (once, not per use of g)
        k = len(A)
        if isinstance(A, list):
            Jg = [sum((A[i][j] * e[j] for j in range(1, k)), A[i][0] * e[0]) for i in range(k)]
        else:  # a skeleton's (k, k, …) array
            Jg = list(jnp.einsum("ij...,j...->i...", A, e))
        denom = sum((Jg[i] * Jg[i] for i in range(1, k)), Jg[0] * Jg[0])
        num = sum((e[i] * Jg[i] for i in range(1, k)), e[0] * Jg[0])
        alpha = num / jnp.where(denom > 0, denom, 1.0)
        return jnp.where(denom > 0, alpha, 0.0) * g
