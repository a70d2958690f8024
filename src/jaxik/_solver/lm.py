"""jaxik's Levenberg–Marquardt: damped least squares whose damping follows the error."""

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _checks as checks
from ._base import AbstractDifferentialSolver, _check_jacobian, unmoved
from .dls import damped_step


class _State(eqx.Module):
    change: Float[Array, " B"]  # the last step's largest joint change (the stall test)
    sq: Float[Array, " B"]  # ‖e‖² where the last step started
    factor: Float[Array, " B"]  # the damping's multiplier, ≥ 1


class LevenbergMarquardt(AbstractDifferentialSolver):
    """Δq = Jᵀ (JJᵀ + λ² I)⁻¹ e with λ² = f·μ‖e‖² (``mu``; Chan & Lawrence's error
    damping, roboticstoolbox's ``ik_LM`` default), f ≥ 1 Marquardt's adaptation.

    Far from the goal the step is damped like DLS; as ‖e‖ → 0 the damping vanishes and
    the last steps are Gauss–Newton steps (quadratic convergence), without DLS's
    residual bias on a fixed λ. f starts at 1, is multiplied by ``up`` after a step that
    raised the error and divided by ``down`` (back to 1) after one that lowered it — no
    step is rejected. While the error falls the steps are Chan's; on an unreachable goal
    ‖e‖ stays large and the undamped Gauss–Newton model overshoots the stretched pose
    (its curvature term, which GN drops, is ∝ ‖e‖): f damps the oscillation and LM
    settles at the closest point. A floor of √tiny keeps the system definite at e = 0.
    jaxik's default solver.
    """

    mu: float | jax.Array = 0.1
    jacobian: str = "analytic"
    max_step: float | None = 0.7853981633974483  # 45°
    clamp: float | None = None
    up: float = 4.0
    down: float = 2.0

    default_max_steps: ClassVar[int] = 10

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not isinstance(self.mu, jax.core.Tracer):
            checks.number("mu (λ² = f·μ‖e‖²)", self.mu, positive=True)
        for name, value in (("up", self.up), ("down", self.down)):
            checks.number(f"{name} (LM's damping adaptation)", value, positive=True)
            if value < 1:
                raise ValueError(f"{name} must be ≥ 1 (LM's damping adaptation), got {value}")

    def init(self, arm, goal, y):
        inf = jnp.full(goal.shape[1:], jnp.inf, y.dtype)
        return _State(change=inf, sq=inf, factor=jnp.ones(goal.shape[1:], y.dtype))

    def terminate(self, arm, goal, y, state):
        return unmoved(state.change, y)

    def evaluate_and_step(self, arm, goal, y, state):
        frame, e, err = self.evaluate(arm, goal, y)
        # from ‖e‖² as a reduction, not from err (a chain of adds that XLA would inline
        # into each of the step's uses of λ²: the Panda's pose step cost 33% more so)
        sq = jnp.sum(e * e, axis=0)
        up, down = jnp.asarray(self.up, y.dtype), jnp.asarray(self.down, y.dtype)
        factor = jnp.where(sq > state.sq, state.factor * up, state.factor / down)
        factor = jnp.maximum(factor, 1.0)
        damped = eqx.tree_at(lambda s: s.mu, self, jnp.asarray(self.mu, y.dtype) * factor)
        y_new, change = damped.move(arm, goal, y, frame, e, err)
        return err, y_new, _State(change=change, sq=sq, factor=factor)

    def direction(self, C, e):
        # ‖e‖² as a reduction, not a chain of adds: with one arm shared by the lanes (a
        # Panda) the chain made XLA's fused step 5.4× slower (7.0 → 1.3 µs per
        # lane-step; a barrier on the chain does not help, the reduction does)
        sq = jnp.sum(e * e, axis=0)
        lam2 = jnp.asarray(self.mu, e.dtype) * sq + jnp.finfo(e.dtype).tiny ** 0.5
        return damped_step(C, e, lam2)
