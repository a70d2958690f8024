"""jaxik's Levenberg–Marquardt: damped least squares whose damping follows the error."""

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _checks as checks
from .._jacobian import tip_curvature
from ._base import AbstractDifferentialSolver, _check_jacobian, transpose_times, unmoved
from ._gram import damped_solve, gram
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
    step is rejected.

    On a goal out of reach, e at the closest (stretched) pose is normal to what the
    joints can move the tip along, and the error's curvature there is ½ΔqᵀSΔq with
    S = −Σₖ eₖ∇²Eₖ, the term Gauss–Newton drops: ∝ ‖e‖, where λ² ∝ ‖e‖² is far smaller,
    so the step overshoots the stretched pose and oscillates about it. f damps that:
    LM ends at the closest point on goals 0.5 or more past reach, within 3.5e-4 of it on
    goals just past (docs/solvers.md). With ``curvature`` (position goals, analytic or
    heuristic columns) λ² is at least the curvature along the step,
    s = −(λ²x)ᵀD²E[Δq, Δq]/‖Δq‖², λ²x = e − JΔq the part of e the damped model leaves
    (x = (JJᵀ + λ²I)⁻¹e; D²E from the columns, `tip_curvature`), by two fixed-point
    passes: Newton's step along the bend the model cannot see, no change where J
    removes e (a reachable goal's e − JΔq → 0). It ends at the closest point to rounding
    on every goal out of reach but costs 27–41% of the throughput, so it is off by
    default. A floor of √tiny keeps the system definite at e = 0.
    jaxik's default solver.
    """

    mu: float | jax.Array = 0.1
    jacobian: str = "analytic"
    max_step: float | None = 0.7853981633974483  # 45°
    clamp: float | None = None
    up: float = 4.0
    down: float = 2.0
    curvature: bool = False

    default_max_steps: ClassVar[int] = 10
    sparse_columns: ClassVar[bool] = True

    def __check_init__(self):
        _check_jacobian(self.jacobian)
        if not isinstance(self.mu, jax.core.Tracer):
            checks.number("mu (λ² = f·μ‖e‖²)", self.mu, positive=True)
        for name, value in (("up", self.up), ("down", self.down)):
            checks.number(f"{name} (LM's damping adaptation)", value, positive=True)
            if value < 1:
                raise ValueError(f"{name} must be ≥ 1 (LM's damping adaptation), got {value}")
        if not isinstance(self.curvature, bool):
            raise TypeError(f"curvature must be True or False, got {self.curvature!r}")

    def spin_rows(self):
        return self.curvature

    def init(self, arm, goal, y):
        inf = jnp.full(goal.shape[1:], jnp.inf, y.dtype)
        return _State(change=inf, sq=inf, factor=jnp.ones(goal.shape[1:], y.dtype))

    def terminate(self, arm, goal, y, state):
        return unmoved(state.change, y)

    def step(self, arm, goal, y, state):
        frame, e, err = self.evaluate(arm, goal, y)
        # ‖e‖² as a reduction, not from err's chain of adds (`_so3`'s rule)
        sq = jnp.sum(e * e, axis=0)
        up, down = jnp.asarray(self.up, y.dtype), jnp.asarray(self.down, y.dtype)
        factor = jnp.where(sq > state.sq, state.factor * up, state.factor / down)
        factor = jnp.maximum(factor, 1.0)
        new = _State(change=state.change, sq=sq, factor=factor)
        y_new, change = self.move(arm, goal, y, frame, e, err, state=new)
        return err, y_new, eqx.tree_at(lambda s: s.change, new, change)

    def lam2(self, e, state):
        """Chan's λ² = f·μ‖e‖² + √tiny, f the lane's damping factor (``state.factor``)."""
        # ‖e‖² as a reduction: λ² is read by every op of the step (`_so3`'s rule)
        sq = jnp.sum(e * e, axis=0)
        mu = jnp.asarray(self.mu, e.dtype) * state.factor
        return mu * sq + jnp.finfo(e.dtype).tiny ** 0.5

    def trial_direction(self, C, e, state):
        # the active set's trial step: Chan's, without the curvature passes (the
        # step's signs, not its length, are what the trial is for)
        rows = e.shape[0]  # a chain's spin rows dropped (a tree has none)
        return damped_step(C if C.shape[2] == rows else C[:, :, :rows], e, self.lam2(e, state))

    def direction(self, C, e, state):
        lam2 = self.lam2(e, state)
        k = e.shape[0]
        if C.shape[2] == k:  # a pose goal, or autodiff columns: Chan's damping alone
            return damped_step(C, e, lam2)
        A = gram(C[:, :, :k])
        damp = lam2
        for _ in range(2):  # λ² ← max(Chan's, the curvature along the step at λ²)
            x = damped_solve(A, e, damp)
            dq = transpose_times(C, x)
            u = jnp.sum(C[:, :, :k] * dq[:, :, None], axis=1)  # each joint's tip velocity
            w = jnp.sum(C[:, :, k:] * dq[:, :, None], axis=1)  # and angular velocity
            bend = jnp.sum(x * tip_curvature(u, w), axis=0)
            norm2 = jnp.sum(dq * dq, axis=(0, 1))
            s = -damp * bend / jnp.where(norm2 > 0, norm2, 1.0)
            damp = jnp.maximum(lam2, s)
        return transpose_times(C, damped_solve(A, e, damp))
