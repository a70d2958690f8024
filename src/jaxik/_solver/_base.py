"""The solver contract: a step over a pytree state, driven by one loop in `_solve.py`.

A solver works on its own iterate ``y`` (jaxik's solvers: the padded joint vector q;
optimistix: unconstrained variables, see `_limits`), and maps it to and from q. It
never runs its own loop: `jaxik.solve` counts steps, records the error history and
applies the one stopping rule (error ≤ tol, max steps, stalled, non-finite).
"""

import abc
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._arm import Arm
from .._jacobian import analytic_jacobian, retract
from .._kinematics import end_effector, frames
from .._limits import project

_JACOBIANS = ("analytic", "autodiff", "heuristic")


class AbstractSolver(eqx.Module):
    """A position-IK method: ``init``/``step``/``terminate`` over its own state."""

    #: The step budget `jaxik.solve` uses when ``max_steps`` is not given.
    default_max_steps: ClassVar[int] = 400
    #: Steps an attempt may take without halving its error before it restarts.
    default_patience: ClassVar[int] = 20

    def from_q(self, arm: Arm, q: Float[Array, "n 3"]) -> Any:
        return q

    def to_q(self, arm: Arm, y: Any) -> Float[Array, "n 3"]:
        return y

    @abc.abstractmethod
    def init(self, arm: Arm, goal: Float[Array, "3"], y: Any, tol: float) -> Any:
        """The initial solver state at iterate y."""

    @abc.abstractmethod
    def step(self, arm: Arm, goal: Float[Array, "3"], y: Any, state: Any) -> tuple[Any, Any]:
        """One iteration: the next iterate and state."""

    @abc.abstractmethod
    def terminate(self, arm: Arm, goal: Float[Array, "3"], y: Any, state: Any) -> Bool[Array, ""]:
        """True when the method has stalled (no further progress possible)."""


def _check_jacobian(method: str) -> None:
    if method not in _JACOBIANS:
        raise ValueError(f"unknown jacobian {method!r}; choose one of {_JACOBIANS}")


class AbstractDifferentialSolver(AbstractSolver):
    """Solvers of the form Δq = D(J, e) with e = G − E(q), then q ← project(q ⊕ Δq).

    ``⊕`` is `retract`: additive for hinge and prismatic joints, a rotation composed
    on the manifold for ball joints (additive in ω with ``jacobian="autodiff"``).
    ``max_step`` caps the largest joint change of one step (the whole step is scaled,
    as in Buss's reference code); ``clamp`` caps ‖e‖ (Buss & Kim's target clamping).
    A joint held at a box limit by the step is frozen for that step (one active-set
    pass). The state is the size of the last step: the solve has stalled when it no longer
    moves q in floating point.
    """

    jacobian: eqx.AbstractVar[str]
    max_step: eqx.AbstractVar[float | None]
    clamp: eqx.AbstractVar[float | None]

    @abc.abstractmethod
    def direction(self, J: Float[Array, "3 m"], e: Float[Array, "3"]) -> Float[Array, " m"]:
        """The joint step Δq for Jacobian J and (clamped) error e."""

    def init(self, arm, goal, y, tol):
        return jnp.asarray(jnp.inf, y.dtype)

    def step(self, arm, goal, y, state):
        fr = frames(arm, y)
        e = goal - fr.positions[-1]
        if self.clamp is not None:
            norm = jnp.linalg.norm(e)
            e = e * jnp.minimum(1.0, self.clamp / jnp.where(norm > 0, norm, 1.0))
        if self.jacobian == "autodiff":
            J = jax.jacfwd(lambda x: end_effector(arm, x))(y).reshape(3, -1)
            axes = None
        else:
            J, axes = analytic_jacobian(arm, fr, self.jacobian, goal)
        dq = self.direction(J, e).reshape(y.shape)
        # Active set, one pass: a joint at a box limit that the step pushes outward is
        # frozen (its column removed) and the step recomputed, so the other joints take
        # up its share instead of losing it to the projection.
        blocked = ((y <= arm.lower) & (dq < 0)) | ((y >= arm.upper) & (dq > 0))
        free = (~blocked).reshape(-1)
        dq = jnp.where(blocked, 0.0, self.direction(J * free[None, :], e).reshape(y.shape))
        if self.max_step is not None:
            biggest = jnp.max(jnp.abs(dq))
            dq = dq * jnp.minimum(1.0, self.max_step / jnp.where(biggest > 0, biggest, 1.0))
        y_new = project(arm, retract(arm, y, dq, fr, axes))
        return y_new, jnp.max(jnp.abs(y_new - y))

    def terminate(self, arm, goal, y, state):
        eps = jnp.finfo(y.dtype).eps
        return state <= 4 * eps * (1.0 + jnp.max(jnp.abs(y)))
