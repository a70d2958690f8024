"""An adapter that runs optimistix's own solvers under jaxik's driver.

The residual is r(u) = G − E(q(u)) (or a pose goal's 6 rows, `_goal`), with q(u) the
smooth bijective reparameterisation of the joint limits (`_limits.from_unconstrained`):
optimistix has no bounds for least squares. The adapter calls the optimistix solver's
``init``/``step``/``terminate`` — optimistix's own algorithm, step for step — so that
jaxik can record the error after
every step and apply its own success test. (optimistix's rtol/atol test detects a
*stall*, not a small residual: a stalled solve of an unreachable goal reports
"successful". jaxik reports ``converged`` only for error ≤ tol.)

A least-squares solver (LM, Gauss–Newton, Dogleg) gets the residual vector; a
minimiser (BFGS) gets ½‖r‖², as `optimistix.least_squares` itself does for minimisers.
"""

from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .. import _goal
from .._kinematics import chain
from .._limits import from_unconstrained, project, to_unconstrained
from ._base import AbstractSolver, per_lane


def _residual(u, args):
    arm, goal = args
    return _goal.residual(arm, goal, *chain(arm, from_unconstrained(arm, u))), None


def _half_squared(u, args):
    r, _ = _residual(u, args)
    return 0.5 * jnp.sum(r * r), None


class Optimistix(AbstractSolver):
    """Wrap an `optimistix` least-squares solver or minimiser, e.g.
    ``Optimistix(optx.LevenbergMarquardt(rtol=1e-10, atol=1e-10))``."""

    solver: optx.AbstractLeastSquaresSolver | optx.AbstractMinimiser

    default_max_steps: ClassVar[int] = 50
    # lineax (inside optimistix) compares its operator's and vector's structures, and
    # under shard_map the vector's carries the mesh (JAX 0.10, lineax 0.1.1): one device
    shardable: ClassVar[bool] = False
    pose_goals: ClassVar[bool] = True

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

    def from_q(self, arm, q):
        return per_lane(to_unconstrained, q, arm=arm)

    def to_q(self, arm, y):
        return per_lane(lambda a, u: project(a, from_unconstrained(a, u)), y, arm=arm)

    # optimistix's init / step / terminate, lane by lane (its state is per problem)
    def init(self, arm, goal, y) -> Any:
        return self._begin(arm, goal, y, None)

    def carry(self, state):
        """The search's state (LM's and Dogleg's trust-region size, BFGS's line-search
        step): a tracking frame resumes it (see `_begin`)."""
        return getattr(state, "search_state", None)

    def resume(self, arm, goal, y, carried):
        return self._begin(arm, goal, y, carried)

    def _begin(self, arm, goal, y, search_state):
        """optimistix's ``init``, then its first ``step``, which only evaluates fn (and
        its Jacobian) at the start, accepts it and proposes the first point: so each
        driver step evaluates a new point, as a step of jaxik's own solvers does. With
        ``search_state``, the search resumes from it (the first step keeps its size),
        capped at optimistix's initial size: uncapped, LM's trust region grows 3.5× on
        every accepted step across frames (to 1e57 by frame 40 of a figure-eight), its
        steps turn into undamped Gauss–Newton steps and frames of 10 steps stalled at a
        mean error of 7e-4 instead of 2e-7."""

        def one(a, g, u, *carried):
            args = (a, g)
            f_struct, aux_struct = jax.eval_shape(self._fn, u, args)
            s = self.solver.init(self._fn, u, args, {}, f_struct, aux_struct, frozenset())
            if carried:
                capped = jax.tree_util.tree_map(jnp.minimum, carried[0], s.search_state)
                s = eqx.tree_at(lambda s: s.search_state, s, capped)
            _, s, _ = self.solver.step(self._fn, u, args, {}, s, frozenset())
            return s

        extra = () if search_state is None else (search_state,)
        return per_lane(one, goal, y, *extra, arm=arm)

    def step(self, arm, goal, y, state):
        def one(a, g, u, s):
            u, s, _ = self.solver.step(self._fn, u, (a, g), {}, s, frozenset())
            return u, s

        return self.error(arm, goal, y), *per_lane(one, goal, y, state, arm=arm)

    def terminate(self, arm, goal, y, state):
        def one(a, g, u, s):
            return self.solver.terminate(self._fn, u, (a, g), {}, s, frozenset())[0]

        return per_lane(one, goal, y, state, arm=arm)
