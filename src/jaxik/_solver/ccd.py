"""Cyclic coordinate descent (CCD; Wang & Chen 1991, Welman 1993)."""

from typing import ClassVar

import jax.numpy as jnp

from .._kinematics import chain
from .._limits import project
from ._aim import aim, norm
from ._base import AbstractSolver, max_leading, unmoved


class CyclicCoordinateDescent(AbstractSolver):
    """CCD: one step is one sweep over the joints **from the tip to the base**, each
    joint in turn taking its own closed-form best move of the end effector E towards
    the goal G within its limits (`_aim.aim`: a hinge aligns the projections of E − c
    and G − c on its plane, c its centre; a prismatic joint slides along its axis; a
    ball joint takes the shortest arc from E − c to G − c).

    Tip to base, as Wang & Chen and Welman sweep: a joint's move leaves every joint
    nearer the base where it was, so one forward kinematics serves the whole sweep and
    only E is updated after each move. No move takes E further from G, so a sweep never
    increases the error. The state is the sweep's largest joint change (stalled when it
    no longer moves q). Linear convergence; the joints near the tip do most of the work.
    """

    default_max_steps: ClassVar[int] = 200
    default_patience: ClassVar[int] = 50  # linear convergence: slow is not stuck

    def check_model(self, arm):
        if not arm.is_chain:
            raise ValueError(
                "jaxik's CCD solves chains (one branch, one effector) so far; for a "
                "skeleton use a Jacobian solver (lm, dls, pinv, sdls, jt, jt-buss)"
            )

    def init(self, arm, goal, y):
        return jnp.full(goal.shape[1:], jnp.inf, y.dtype)

    def step(self, arm, goal, y, state):
        ps, Rs = chain(arm, y)
        E = ps[-1]
        err = norm(goal - E)
        rows = [y[j] for j in range(y.shape[0])]
        for j in reversed(range(y.shape[0])):
            rows[j], moved = aim(arm, j, rows, Rs[j], E - ps[j], goal - ps[j])
            E = ps[j] + moved
        y_new = project(arm, jnp.stack(rows))
        return err, y_new, max_leading(jnp.abs(y_new - y))

    def terminate(self, arm, goal, y, state):
        return unmoved(state, y)
