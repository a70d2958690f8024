"""An adapter that runs optimistix's own solvers under jaxik's driver.

The residual is r(u) = G − E(q(u)), with q(u) the smooth bijective reparameterisation
of the joint limits (`_limits.from_unconstrained`): optimistix has no bounds for least
squares. The adapter calls the optimistix solver's ``init``/``step``/``terminate``
— optimistix's own algorithm, step for step — so that jaxik can record the error after
every step and apply its own success test. (optimistix's rtol/atol test detects a
*stall*, not a small residual: a stalled solve of an unreachable goal reports
"successful". jaxik reports ``converged`` only for error ≤ tol.)

A least-squares solver (LM, Gauss–Newton, Dogleg) gets the residual vector; a
minimiser (BFGS) gets ½‖r‖², as `optimistix.least_squares` itself does for minimisers.
"""

from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import optimistix as optx

from .._arm import Arm
from .._kinematics import end_effector
from .._limits import from_unconstrained, project, to_unconstrained
from ._base import AbstractSolver


def _residual(u, args):
    arm, goal = args
    return goal - end_effector(arm, from_unconstrained(arm, u)), None


def _half_squared(u, args):
    r, _ = _residual(u, args)
    return 0.5 * jnp.sum(r * r), None


class Optimistix(AbstractSolver):
    """Wrap an `optimistix` least-squares solver or minimiser, e.g.
    ``Optimistix(optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10))``."""

    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser

    default_max_steps: ClassVar[int] = 400

    def __check_init__(self):
        if not isinstance(self.solver, optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser):
            raise ValueError(
                "Optimistix(...) takes an optimistix least-squares solver or minimiser, "
                f"got {type(self.solver).__name__}"
            )

    @property
    def _fn(self):
        if isinstance(self.solver, optx.AbstractMinimiser):
            return _half_squared
        return _residual

    def from_q(self, arm: Arm, q):
        return to_unconstrained(arm, q)

    def to_q(self, arm: Arm, y):
        return project(arm, from_unconstrained(arm, y))

    def init(self, arm, goal, y, tol) -> Any:
        args = (arm, goal)
        f_struct, aux_struct = jax.eval_shape(self._fn, y, args)
        return self.solver.init(self._fn, y, args, {}, f_struct, aux_struct, frozenset())

    def step(self, arm, goal, y, state):
        y, state, _ = self.solver.step(self._fn, y, (arm, goal), {}, state, frozenset())
        return y, state

    def terminate(self, arm, goal, y, state):
        done, _ = self.solver.terminate(self._fn, y, (arm, goal), {}, state, frozenset())
        return done
