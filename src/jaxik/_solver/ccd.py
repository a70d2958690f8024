"""Cyclic coordinate descent (CCD; Wang & Chen 1991, Welman 1993)."""

from typing import ClassVar

import jax.numpy as jnp

from .. import _goal
from .._goal import layout, split
from .._kinematics import ancestors, chain, parent_rotation
from .._limits import project
from ._aim import aim
from ._base import AbstractSolver, max_leading, unmoved


class CyclicCoordinateDescent(AbstractSolver):
    """CCD: one step is one sweep over the joints **from the tips to the root**, each
    joint in turn taking its own closed-form best move of the effectors below it
    towards their goals within its limits (`_aim.aim`: the move that minimises their
    weighted squared error Σ c‖G − E‖² — for a chain's one effector, a hinge aligns the
    projections of E − c and G − c on its plane, c its centre; a prismatic joint slides
    along its axis; a ball joint takes the shortest arc from E − c to G − c; for several
    effectors the weighted best angle, slide or rotation).

    Tips to root (Wang & Chen and Welman's order; a tree's joints in reverse index
    order, children after parents): a joint's move leaves every joint before it where
    it was, so one forward kinematics serves the whole sweep and only the effectors
    below the joint are updated after each move. No move raises the weighted error, so
    a sweep never does. The state is the sweep's largest joint change (stalled when it
    no longer moves q). Linear convergence; the joints near the tips do most of the
    work. Position goals only.
    """

    default_max_steps: ClassVar[int] = 200
    default_patience: ClassVar[int] = 50  # linear convergence: slow is not stuck

    def init(self, arm, goal, y):
        return jnp.full(goal.shape[1:], jnp.inf, y.dtype)

    def step(self, arm, goal, y, state):
        ps, Rs = chain(arm, y)
        n = y.shape[0]
        parts = split(arm, goal)
        targets = [g[:3] for g in parts]
        weighted = layout(arm, goal)[2]
        cs = [g[-1] for g in parts] if weighted else [jnp.ones((), y.dtype)] * len(parts)
        E = list(ps[n:])
        err = _goal.norm(_goal.residual(arm, goal, ps, Rs))
        rows = [y[j] for j in range(n)]
        below = [
            [i for i, j in enumerate(arm.effector_joints) if joint in ancestors(arm.parents, j)]
            for joint in range(n)
        ]
        for j in reversed(range(n)):
            if not below[j]:  # moves no effector
                continue
            c = ps[j]
            rows[j], moved = aim(
                arm,
                j,
                rows,
                parent_rotation(arm, Rs, j),
                [E[i] - c for i in below[j]],
                [targets[i] - c for i in below[j]],
                [cs[i] for i in below[j]],
            )
            for i, v in zip(below[j], moved, strict=True):
                E[i] = c + v
        y_new = project(arm, jnp.stack(rows))
        return err, y_new, max_leading(jnp.abs(y_new - y))

    def terminate(self, arm, goal, y, state):
        return unmoved(state, y)
