"""Cyclic coordinate descent (CCD; Wang & Chen 1991, Welman 1993)."""

from typing import ClassVar

import jax.numpy as jnp

from .. import _so3
from .._joints import BALL, HINGE, PRISMATIC
from .._kinematics import chain
from .._limits import project
from ._base import AbstractSolver, max_leading, unmoved


def _norm(v):
    return jnp.sqrt(_so3.dot(v, v))


def _rotate(k, angle, v):
    """v rotated by ``angle`` about the unit axis k (Rodrigues)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return v * c + _so3.cross(k, v) * s + k * (_so3.dot(k, v) * (1 - c))


def _hinge_angle(theta, phi, lo, hi):
    """The best hinge value within [lo, hi] when the goal lies ``phi`` further round:
    the distance to the goal falls monotonically along the shorter arc towards θ + φ,
    so it is θ + φ (mod 2π) inside the range, else the end nearer to it in angle."""
    two_pi = 2 * jnp.pi
    finite = jnp.isfinite(lo) & jnp.isfinite(hi)
    mid = jnp.where(finite, 0.5 * (lo + hi), theta)
    best = theta + phi
    best = best + two_pi * jnp.round((mid - best) / two_pi)  # its turn nearest the range
    inside = (best >= lo) & (best <= hi)

    def gap(x):  # the angle between best and x, in [0, π]
        d = jnp.mod(best - x + jnp.pi, two_pi) - jnp.pi
        return jnp.abs(d)

    end = jnp.where(gap(lo) <= gap(hi), lo, hi)
    return jnp.where(inside | ~finite, jnp.where(finite, best, theta + phi), end)


def _arc(v, w):
    """The shortest-arc rotation vector taking the direction of v to that of w (zero
    when either vanishes; a half-turn about an axis normal to v when they are opposite)."""
    vw = _so3.cross(v, w)
    s, c = _norm(vw), _so3.dot(v, w)
    tiny = jnp.finfo(v.dtype).tiny ** 0.5
    angle = jnp.arctan2(s, c)
    # opposite directions: any normal axis; the coordinate axis least along v
    pick = jnp.abs(v[0]) <= jnp.abs(v[1])
    other = jnp.stack([pick, ~pick, jnp.zeros_like(pick)]).astype(v.dtype)
    normal = _so3.cross(v, other)
    opposite = (s <= 1e-6 * jnp.abs(c)) & (c < 0)
    axis = jnp.where(opposite, normal, vw)
    size = _norm(axis)
    ok = (size > tiny) & (_norm(v) > tiny) & (_norm(w) > tiny)
    return jnp.where(ok, axis / jnp.where(ok, size, 1.0) * angle, 0.0)


class CyclicCoordinateDescent(AbstractSolver):
    """CCD: one step is one sweep over the joints **from the tip to the base**, each
    joint in turn taking its own closed-form best move towards the goal G, with E the
    end effector and c the joint's centre at that moment:

    - a hinge rotates about its axis to align the projections of E − c and G − c on its
      plane — the best angle within its limits (`_hinge_angle`);
    - a prismatic joint slides by the component of G − E along its axis, clipped;
    - a ball joint takes the shortest-arc rotation from E − c to G − c, then is projected
      onto its limit (a move the projection makes worse than none is not taken).

    Tip to base, as Wang & Chen and Welman sweep: a joint's move leaves every joint
    nearer the base where it was, so one forward kinematics serves the whole sweep and
    only E is updated after each move. Each move never increases the error, so a sweep
    never does. The state is the sweep's largest joint change (stalled when it no
    longer moves q). Linear convergence, and the tip joints do most of the work: poses
    differ from the Jacobian methods' on redundant arms.
    """

    default_max_steps: ClassVar[int] = 200
    default_patience: ClassVar[int] = 50  # linear convergence: slow is not stuck

    def init(self, arm, goal, y):
        return jnp.full(goal.shape[1:], jnp.inf, y.dtype)

    def step(self, arm, goal, y, state):
        return self.evaluate_and_step(arm, goal, y, state)[1:]

    def evaluate_and_step(self, arm, goal, y, state):
        ps, Rs = chain(arm, y)
        E = ps[-1]
        e0 = goal - E
        err = _norm(e0)
        rows = [y[j] for j in range(y.shape[0])]
        for j in reversed(range(y.shape[0])):
            t, c, R, row = arm.joint_types[j], ps[j], Rs[j], rows[j]
            k = _so3.mv(R, arm.axes[j])  # the joint's world axis (hinge, prismatic)
            v, w = E - c, goal - c
            lo, hi = arm.lower[j, 0], arm.upper[j, 0]
            # hinge: the angle between the projections on the plane normal to k
            vp, wp = v - k * _so3.dot(k, v), w - k * _so3.dot(k, w)
            phi = jnp.arctan2(_so3.dot(k, _so3.cross(vp, wp)), _so3.dot(vp, wp))
            theta = _hinge_angle(row[0], phi, lo, hi)
            E_hinge = c + _rotate(k, theta - row[0], v)
            # prismatic: slide along k
            d = jnp.clip(row[0] + _so3.dot(k, goal - E), lo, hi)
            E_slide = E + k * (d - row[0])
            # ball: the shortest arc from v to w, composed in the parent frame, projected
            arc_local = _so3.mtv(R, _arc(v, w))
            omega = _so3.compose_rotvec(arc_local, row)
            omega = project(arm, jnp.stack(rows[:j] + [omega] + rows[j + 1 :]))[j]
            turn = _so3.mm(_so3.exp(omega), _so3.exp(-row))  # local new · old⁻¹
            E_ball = c + _so3.mv(R, _so3.mv(turn, _so3.mtv(R, v)))
            one = jnp.stack([theta, row[1], row[2]])
            slid = jnp.stack([d, row[1], row[2]])
            new = jnp.where(t == HINGE, one, jnp.where(t == PRISMATIC, slid, omega))
            E_new = jnp.where(t == HINGE, E_hinge, jnp.where(t == PRISMATIC, E_slide, E_ball))
            if_ball = t == BALL
            worse = if_ball & (_norm(goal - E_new) > _norm(goal - E))
            rows[j] = jnp.where(worse, row, new)
            E = jnp.where(worse, E, E_new)
        y_new = project(arm, jnp.stack(rows))
        return err, y_new, max_leading(jnp.abs(y_new - y))

    def terminate(self, arm, goal, y, state):
        return unmoved(state, y)
