"""The seed's method: Jacobian transpose, Δq = α Jᵀ e."""

from typing import ClassVar, Literal

import jax.numpy as jnp

from ._base import AbstractDifferentialSolver, _check_jacobian


class JacobianTranspose(AbstractDifferentialSolver):
    """Δq = α Jᵀ e, gradient descent on ½‖e‖².

    ``alpha`` is a fixed step, or ``"buss"`` for Buss's (2004) greedy step
    α = ⟨e, JJᵀe⟩ / ⟨JJᵀe, JJᵀe⟩, the α that minimises ‖e − α JJᵀ e‖² under the
    linearisation. Buss caps the step at 30° (``max_step``). Jᵀ is cheap but converges
    linearly; on a short budget it leaves the seed's "gap" between goal and effector.
    """

    alpha: float | Literal["buss"] = "buss"
    jacobian: str = "analytic"
    max_step: float | None = 0.5235987755982988  # 30°, Buss's MaxAngleJtranspose
    clamp: float | None = None

    default_max_steps: ClassVar[int] = 1000
    default_patience: ClassVar[int] = 100  # linear convergence: slow is not stuck

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if self.alpha != "buss" and not (isinstance(self.alpha, int | float) and self.alpha > 0):
            raise ValueError(f"alpha must be a positive number or 'buss', got {self.alpha!r}")

    def direction(self, J, e):
        g = J.T @ e
        if self.alpha != "buss":
            return self.alpha * g
        Jg = J @ g
        denom = jnp.dot(Jg, Jg)
        alpha = jnp.dot(e, Jg) / jnp.where(denom > 0, denom, 1.0)
        return jnp.where(denom > 0, alpha, 0.0) * g
