"""jaxik's Levenberg–Marquardt: damped least squares whose damping follows the error."""

from typing import ClassVar

import jax
import jax.numpy as jnp

from .. import _checks as checks
from ._base import AbstractDifferentialSolver, _check_jacobian
from .dls import damped_step


class LevenbergMarquardt(AbstractDifferentialSolver):
    """Δq = Jᵀ (JJᵀ + λ² I)⁻¹ e with λ² = μ‖e‖² (``mu``; Chan & Lawrence's error
    damping, roboticstoolbox's ``ik_LM`` default).

    Far from the goal the step is damped like DLS; as ‖e‖ → 0 the damping vanishes and
    the last steps are Gauss–Newton steps (quadratic convergence), without DLS's
    residual bias on a fixed λ. A floor of √tiny keeps the system definite at e = 0.
    jaxik's default solver.
    """

    mu: float | jax.Array = 0.1
    jacobian: str = "analytic"
    max_step: float | None = 0.7853981633974483  # 45°
    clamp: float | None = None

    default_max_steps: ClassVar[int] = 10

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not isinstance(self.mu, jax.core.Tracer):
            checks.number("mu (λ² = μ‖e‖²)", self.mu, positive=True)

    def direction(self, C, e):
        # ‖e‖² as a reduction, not a chain of adds: with one arm shared by the lanes (a
        # Panda) the chain made XLA's fused step 5.4× slower (7.0 → 1.3 µs per
        # lane-step; a barrier on the chain does not help, the reduction does)
        sq = jnp.sum(e * e, axis=0)
        lam2 = jnp.asarray(self.mu, e.dtype) * sq + jnp.finfo(e.dtype).tiny ** 0.5
        return damped_step(C, e, lam2)
