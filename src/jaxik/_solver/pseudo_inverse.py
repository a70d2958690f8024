"""Pseudo-inverse steps, Δq = J⁺ e, through lineax's SVD with an rcond cut."""

from typing import ClassVar

import lineax as lx

from ._base import AbstractDifferentialSolver, _check_jacobian


class PseudoInverse(AbstractDifferentialSolver):
    """Δq = J⁺ e, the minimum-norm Newton step (Gauss–Newton on ‖e‖²).

    J⁺ comes from an SVD (`lineax.SVD`) that drops singular values below
    ``rcond``·σ_max (Buss's threshold 0.01), never from an explicit (JJᵀ)⁻¹. Without
    damping the step is large near singular poses, so it is capped (``max_step``).
    """

    rcond: float = 0.01
    jacobian: str = "analytic"
    max_step: float | None = 0.5
    clamp: float | None = None

    default_max_steps: ClassVar[int] = 400

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not 0 < self.rcond < 1:
            raise ValueError(f"rcond must lie in (0, 1), got {self.rcond}")

    def direction(self, J, e):
        op = lx.MatrixLinearOperator(J)
        return lx.linear_solve(op, e, lx.SVD(rcond=self.rcond), throw=False).value
