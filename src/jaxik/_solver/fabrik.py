"""FABRIK, forward and backward reaching inverse kinematics (Aristidou & Lasenby 2011),
on the arm's own joints: the reaching passes move *pivots*, the joint values are read
back in the forward pass, so the result is a pose in the arm's parameters within its
limits.

Pivots are the centres of the rotational joints (hinge, ball) and the end effector. A
prismatic joint is not a pivot: it does not turn, so the links from a rotational joint
to the next pivot form one rigid *segment* whose length the slides in it vary within
their ranges (`_segments`). With joint types as data, each lane has its own pivots.
"""

from typing import ClassVar

import jax.numpy as jnp
import numpy as np

from .. import _goal, _so3
from .._goal import layout, split
from .._joints import BALL, HINGE, PRISMATIC, joint_type
from .._kinematics import chain, joint_motion, local_motion, tree
from .._limits import project, project_joint
from ._aim import _hinge_angle, _rotate, aim, norm
from ._base import AbstractSolver, max_leading, unmoved

# Unit axes count as parallel when their cosine is within this of 1 (and a link lies on
# an axis when its off-axis part is this small a fraction): above float32's rounding of
# a normalised axis, well below any axis a user would mean as different.
_PARALLEL = 1e-6


def _segments(arm, rows):
    """Per joint j, the vector from its centre to the next pivot in its child frame
    (its own link, then those of the prismatic joints straight after it, which turn with
    it), and that segment's shortest and longest length over the slides in it —
    exact when the slides lie along the segment (the default arms), to first order
    otherwise. ``rows``: the pose as a list of (3, *lanes) rows."""
    n, t = len(rows), arm.joint_types
    _, trans = local_motion(arm, jnp.stack(rows))
    own = [arm.links[k] + trans[k] for k in range(n)]
    segs = list(own)
    for j in reversed(range(n - 1)):
        segs[j] = own[j] + jnp.where(t[j + 1] == PRISMATIC, segs[j + 1], 0.0)
    shortest, longest = [], []
    for j in range(n):
        size = norm(segs[j])
        unit = segs[j] / jnp.where(size > 0, size, 1.0)
        give = take = jnp.zeros_like(size)  # how far the slides can lengthen / shorten it
        inside = jnp.ones_like(size, bool)
        for k in range(j + 1, n):
            inside = inside & (t[k] == PRISMATIC)
            along = jnp.abs(_so3.dot(unit, arm.axes[k]))
            d, lo, hi = rows[k][0], arm.lower[k, 0], arm.upper[k, 0]
            give = give + jnp.where(inside & (along > 0), along * (hi - d), 0.0)
            take = take + jnp.where(inside & (along > 0), along * (d - lo), 0.0)
        shortest.append(jnp.maximum(size - take, 0.0))
        longest.append(size + give)
    return segs, shortest, longest


def _on_base_line(arm, rows, j, pivot, target, shortest, longest):
    """Where joint j's centre should go when the joints before it are slides along one
    line (the base is fixed, so that line is where its centre can be): the point of the
    line, within the slides' ranges, whose distance to ``target`` (its next pivot's) is
    nearest the segment's length range [shortest, longest] — the nearer-to-now one of
    the two crossings of line and sphere where there are two. Also whether it applies
    (joints 0 … j−1 all slides with parallel axes)."""
    t = arm.joint_types
    a = arm.axes[0]
    ok = jnp.ones_like(t[0] == t[0], bool)
    s_lo = s_hi = jnp.zeros_like(rows[0][0])  # how far the centre can move along a, back and forth
    for k in range(j):
        ok = ok & (t[k] == PRISMATIC)
        sign = _so3.dot(arm.axes[k], a)
        ok = ok & (jnp.abs(sign) >= 1 - _PARALLEL)
        d, lo, hi = rows[k][0], arm.lower[k, 0], arm.upper[k, 0]
        up, down = jnp.where(sign > 0, hi - d, d - lo), jnp.where(sign > 0, d - lo, hi - d)
        s_hi, s_lo = s_hi + up, s_lo - down
    rel = pivot - target
    b, dist_sq = _so3.dot(a, rel), _so3.dot(rel, rel)

    def reach(s):  # distance from the target at pivot + s·a
        return jnp.sqrt(jnp.maximum(dist_sq + 2 * s * b + s * s, 0.0))

    def miss(s):
        r = reach(s)
        return jnp.maximum(shortest - r, 0.0) + jnp.maximum(r - longest, 0.0)

    best = jnp.clip(-b, s_lo, s_hi)  # the point nearest the target
    for size in (shortest, longest):
        disc = b * b - (dist_sq - size * size)
        root = jnp.sqrt(jnp.maximum(disc, 0.0))
        for s in (-b + root, -b - root):
            s = jnp.clip(jnp.where(disc >= 0, s, -b), s_lo, s_hi)
            better = (miss(s) < miss(best)) | (
                (miss(s) <= miss(best)) & (jnp.abs(s) < jnp.abs(best))
            )
            best = jnp.where(better, s, best)
    return pivot + a * best, ok


def _twist_roots(u, n, w, c):
    """The two turns ψ about the unit axis u that bring the unit normal n to
    n(ψ)·w = c (each wrapped to [−π, π); the same one twice, the closest, where no exact
    one exists), and whether any turn matters (False when n is (nearly) along u)."""
    along = _so3.dot(u, n)
    n_perp = n - u * along
    A, B = _so3.dot(n_perp, w), _so3.dot(_so3.cross(u, n_perp), w)
    D = c - along * _so3.dot(u, w)
    r = jnp.sqrt(A * A + B * B)
    ok = r > jnp.finfo(r.dtype).eps * (1.0 + norm(w))
    phase = jnp.arctan2(B, A)
    delta = jnp.arccos(jnp.clip(D / jnp.where(ok, r, 1.0), -1.0, 1.0))

    def wrap(x):
        return jnp.mod(x + jnp.pi, 2 * jnp.pi) - jnp.pi

    return wrap(phase + delta), wrap(phase - delta), ok


def _twist_onto_plane(u, n, w, c):
    """The turn ψ about the unit axis u that brings the unit normal n to n(ψ)·w = c
    (a hinge with axis n then reaches a point w from its centre when its segment's
    component along its axis is c): the root nearer zero of A cos ψ + B sin ψ = D, or
    where none exists the ψ that comes closest. Zero when n is (nearly) along u."""
    one, two, ok = _twist_roots(u, n, w, c)
    return jnp.where(ok, jnp.where(jnp.abs(one) <= jnp.abs(two), one, two), 0.0)


class ForwardAndBackwardReaching(AbstractSolver):
    """FABRIK: one step is one backward and one forward reaching pass.

    - **Backward** (tip to base, positions only): the end effector's target is the goal;
      each pivot's target lies on the line from the next pivot's target to the pivot's
      current position, at its segment's length (clipped to the range its slides give).
      A first pivot behind base slides along one line goes to the point of that line at
      its segment's length from its target (`_on_base_line`); a goal beyond the arm's
      reach is every pivot's target, which stretches the arm towards it.
    - **Forward** (base to tip, in the arm's parameters): each joint in turn takes its
      closed-form best move bringing its next pivot to that pivot's target within its
      limits (`_aim.aim`: a hinge turns in its plane, a slide moves along its axis, a
      ball takes the shortest arc), and the frames after it follow by the kinematics.
      A ball joint whose next pivot is a hinge then turns about its segment (which leaves
      the pivot where it is) until the plane of that hinge — and of the parallel hinges
      after it — holds their last target (`_twist_onto_plane`); so does a hinge whose
      segment lies on its axis (it cannot move its pivot, only turn the next plane).
      Without this a chain of balls and hinges would never set its twist.

    On a tree (a skeleton of hinges and balls, pinned or on a free root) the passes run
    over its branches with sub-bases (`_tree_step`).

    On a chain of free ball joints a step is Aristidou & Lasenby's iteration exactly;
    with hinges and limits the constraints enter the forward pass, so a step can be
    worse than the last (the driver keeps the best iterate). Defined for every code.
    The state is the step's largest joint change (stalled when it no longer moves q).
    """

    default_max_steps: ClassVar[int] = 100
    default_patience: ClassVar[int] = 30

    def check_model(self, arm):
        if arm.is_chain:
            return
        view = tree(arm)
        trunk = free_root(view)
        slides = np.flatnonzero(np.asarray(view.joint_types) == PRISMATIC)
        if any(int(j) not in trunk for j in slides):
            raise ValueError(
                "jaxik's FABRIK solves chains and trees of hinges and balls, pinned or on "
                "a free root (`Skeleton`'s root='free'); for a tree with other slides use a "
                "Jacobian solver (lm, dls, pinv, sdls, jt, jt-buss) or ccd"
            )

    def init(self, arm, goal, y):
        return jnp.full(goal.shape[1:], jnp.inf, y.dtype)

    def step(self, arm, goal, y, state):
        if not arm.is_chain:
            return _tree_step(arm, goal, y)
        n, t = y.shape[0], arm.joint_types
        rows = [y[j] for j in range(n)]
        ps, _ = chain(arm, y)
        err = norm(goal - ps[-1])
        segs, shortest, longest = _segments(arm, rows)

        # backward: ahead[j] is the target of joint j's next pivot; a goal beyond the
        # arm's reach (a bound by the triangle inequality) is every pivot's target, so
        # the forward pass stretches the arm towards it (the paper's unreachable case)
        ahead = [goal] * n
        reach = sum(
            norm(arm.links[k])
            + jnp.where(
                t[k] == PRISMATIC,
                jnp.maximum(jnp.abs(arm.lower[k, 0]), jnp.abs(arm.upper[k, 0])),
                0.0,
            )
            for k in range(n)
        )
        beyond = norm(goal - ps[0]) > reach
        for j in reversed(range(1, n)):
            u = ps[j] - ahead[j]
            dist = norm(u)
            size = jnp.clip(dist, shortest[j], longest[j])
            here = ahead[j] + u * (size / jnp.where(dist > 0, dist, 1.0))
            on_line, slid = _on_base_line(arm, rows, j, ps[j], ahead[j], shortest[j], longest[j])
            here = jnp.where(slid, on_line, here)
            ahead[j - 1] = jnp.where((t[j] == PRISMATIC) | beyond, ahead[j], here)

        # forward: each joint brings its next pivot to that pivot's target
        R, p = _so3.eye(y.dtype, y.shape[2:]), ps[0]  # from the base (`Arm.base`)
        for j in range(n):  # (segs[j:] still hold: joints j… have not moved yet)
            rot, _ = local_motion(arm, jnp.stack(rows))
            v = _so3.mv(_so3.mm(R, _so3.exp(rot[j])), segs[j])
            rows[j], _ = aim(arm, j, rows, R, [v], [ahead[j] - p])
            if j + 1 < n:
                rows[j] = self._twist(arm, j, rows, R, p, segs, ahead)
            rot, trans = local_motion(arm, jnp.stack(rows))
            R = _so3.mm(R, _so3.exp(rot[j]))
            p = p + _so3.mv(R, arm.links[j] + trans[j])
        y_new = project(arm, jnp.stack(rows))
        return err, y_new, max_leading(jnp.abs(y_new - y))

    @staticmethod
    def _twist(arm, j, rows, R, p, segs, ahead):
        """Joint j's value after turning about its segment so that its next pivot's
        hinge (if that pivot is a hinge) can reach its own target (see the class)."""
        t, n = arm.joint_types, len(rows)
        # joint j's next pivot h, if a hinge, and the run of hinges parallel to it (a
        # planar sub-chain: every pivot in it stays in h's plane): its last target and
        # the run's offset along the axis, selected over the candidates k > j
        found = jnp.zeros_like(t[j] == t[j], bool)
        run = found
        axis_h = jnp.zeros_like(arm.axes[j])
        c_h = jnp.zeros_like(rows[j][0])
        ahead_h = jnp.zeros_like(ahead[j])
        hinge_next = found
        for k in range(j + 1, n):
            turns = t[k] != PRISMATIC
            first = ~found & turns
            axis_h = jnp.where(first, arm.axes[k], axis_h)
            hinge_next = hinge_next | (first & (t[k] == HINGE))
            parallel = _so3.dot(arm.axes[k], axis_h) >= 1 - _PARALLEL
            more = first | (found & run & (t[k] == HINGE) & parallel)
            run = jnp.where(first, t[k] == HINGE, run & (more | ~turns))
            c_h = jnp.where(more, jnp.where(first, 0.0, c_h) + _so3.dot(axis_h, segs[k]), c_h)
            ahead_h = jnp.where(more, ahead[k], ahead_h)
            found = found | turns
        rot, _ = local_motion(arm, jnp.stack(rows))
        child = _so3.mm(R, _so3.exp(rot[j]))
        seg = _so3.mv(child, segs[j])
        pivot = p + seg
        k_j = _so3.mv(R, arm.axes[j])
        seg_size = norm(seg)
        off_axis = norm(seg - k_j * _so3.dot(k_j, seg))
        on_axis = off_axis <= _PARALLEL * seg_size
        ball = t[j] == BALL
        u = jnp.where(ball, seg / jnp.where(seg_size > 0, seg_size, 1.0), k_j)
        psi = _twist_onto_plane(u, _so3.mv(child, axis_h), ahead_h - pivot, c_h)
        row = rows[j]
        omega = project_joint(arm, j, _so3.compose_rotvec(_so3.mtv(R, u * psi), row))
        theta = _hinge_angle(row[0], psi, arm.lower[j, 0], arm.upper[j, 0])
        hinge = jnp.stack([theta, row[1], row[2]])
        turned = jnp.where(ball, omega, jnp.where((t[j] == HINGE) & on_axis, hinge, row))
        return jnp.where(hinge_next & (seg_size > 0), turned, row)

    def terminate(self, arm, goal, y, state):
        return unmoved(state, y)


def _tree_step(arm, goal, y):
    """FABRIK on a tree (Aristidou & Lasenby 2011, several end effectors): the chain's
    step with sub-bases. Backward, from the tips to the root: each joint's target is the
    weighted centroid of where each of its branches puts it — its child pivot's (or
    effector's) target, moved towards the joint's centre to their current distance —
    weighted by the effector weights below the branch. Forward, from the root: each joint
    takes its closed-form best move (`_aim.aim`, several points at once) bringing its
    branches' pivots to their targets; a ball whose one branch is a hinge then turns
    about that segment until the hinge's plane holds the hinge's own next target
    (`_twist_onto_plane`), as in the chain. A pinned root stays where it is; a free
    root's slides and ball (`free_root`) move the whole body rigidly, so each takes its
    best move bringing the effectors themselves to their goals (exact for a rigid body:
    the weighted mean offset, then the weighted best rotation). Joints with no effector
    below are left."""
    n, k = y.shape[0], len(arm.effector_joints)
    parts = split(arm, goal)
    weighted = layout(arm, goal)[2]
    one = jnp.ones(y.shape[2:], y.dtype)
    cs = [g[-1] * one for g in parts] if weighted else [one] * k
    ps, Rs = chain(arm, y)
    err = _goal.norm(_goal.residual(arm, goal, ps, Rs))
    # the static topology: each joint's branches (child joints with an effector below,
    # then its own effectors, as node indices: joints j, effectors n + i) and weights
    kids: list[list[int]] = [[] for _ in range(n)]
    for c in range(n):
        if arm.parents[c] >= 0:
            kids[arm.parents[c]].append(c)
    for i, j in enumerate(arm.effector_joints):
        kids[j].append(n + i)
    weight: list = [None] * n + cs
    for j in reversed(range(n)):
        live = [c for c in kids[j] if weight[c] is not None]
        kids[j] = live
        weight[j] = sum(weight[c] for c in live) if live else None
    # backward
    target: list = [None] * n + [g[:3] for g in parts]
    for j in reversed(range(n)):
        if not kids[j]:
            continue
        total, acc = weight[j], jnp.zeros_like(ps[j])
        for c in kids[j]:
            size = norm(ps[c] - ps[j])
            u = ps[j] - target[c]
            dist = norm(u)
            acc = acc + weight[c] * (target[c] + u * (size / jnp.where(dist > 0, dist, 1.0)))
        target[j] = jnp.where(total > 0, acc / jnp.where(total > 0, total, 1.0), ps[j])
    # forward: every joint's pivot and frames from its (already moved) parent; a free
    # root's joints move the whole body rigidly, so each takes its best move bringing
    # the effectors themselves to their goals (the body below follows, `ends`)
    trunk = free_root(arm)
    ends = [ps[n + i] for i in range(k)]
    rows = [y[j] for j in range(n)]
    q = jnp.stack(rows)
    p_new: list = [None] * n
    R_new: list = [None] * (n + 1)
    R_new[0] = _so3.eye(y.dtype, y.shape[2:])
    for j in range(n):
        par = arm.parents[j]
        R_par = R_new[par + 1]
        if par < 0:
            p_new[j] = jnp.broadcast_to(arm.offsets[j], ps[j].shape).astype(y.dtype)
        else:
            slid = joint_motion(arm, q, par)[1]
            offset = arm.offsets[j] if slid is None else arm.offsets[j] + slid
            p_new[j] = p_new[par] + _so3.mv(R_par, offset)
        if j in trunk:
            vs = [e - p_new[j] for e in ends]
            ws = [g[:3] - p_new[j] for g in parts]
            rows[j], moved = aim(arm, j, rows, R_par, vs, ws, cs)
            ends = [p_new[j] + m for m in moved]
            q = jnp.stack(rows)
        elif kids[j]:
            R_now = _so3.mm(R_par, _so3.exp(joint_motion(arm, q, j)[0]))
            vs = [_so3.mv(R_now, _node_offset(arm, c, n)) for c in kids[j]]
            ws = [target[c] - p_new[j] for c in kids[j]]
            rows[j], moved = aim(arm, j, rows, R_par, vs, ws, [weight[c] for c in kids[j]])
            if len(kids[j]) == 1 and kids[j][0] < n:
                h = kids[j][0]
                rows[j] = _tree_twist(arm, j, h, kids, rows, R_par, moved[0], p_new[j], target)
            q = jnp.stack(rows)
        rot = joint_motion(arm, q, j)[0]
        R_new[j + 1] = R_par if rot is None else _so3.mm(R_par, _so3.exp(rot))
    y_new = project(arm, q)
    return err, y_new, max_leading(jnp.abs(y_new - y))


def free_root(arm) -> tuple[int, ...]:
    """A tree's free root (`Skeleton`'s floating base; static, read from the model's
    code): the slides from the root down, each the one parent of the next, and the ball
    under the last; () for a tree whose root is not a slide (pinned), or without a code.
    Every effector is below each of these joints, so each moves the body rigidly."""
    code, parents = arm.code, arm.parents
    roots = [j for j, p in enumerate(parents) if p < 0]
    if not code or arm.is_chain or len(roots) != 1:
        return ()
    out, j = [], roots[0]
    while code[j] == "P":
        out.append(j)
        below = [c for c, p in enumerate(parents) if p == j]
        if len(below) != 1:
            return tuple(out)
        j = below[0]
    if out and code[j] == "B":
        out.append(j)
    return tuple(out)


def _node_offset(arm, c: int, n: int):
    """Tree node c's offset in its joint's frame: joint c's from its parent (c < n), or
    effector c − n's point."""
    return arm.offsets[c] if c < n else arm.points[c - n]


def _tree_twist(arm, j, h, kids, rows, R_par, seg, pivot, target):
    """Ball j's value after turning about its one branch's segment ``seg`` (world, from
    its centre ``pivot``) so that the plane of that branch's hinge h holds the target of
    h's first branch: of the two such turns, the one nearer zero unless only the other
    lets the hinge swing onto its target within its limits (a knee bends one way); other
    joint types, or an h that is not a hinge, keep their value."""
    row, n = rows[j], len(rows)
    ball, hinge = joint_type(arm, j) == BALL, joint_type(arm, h) == HINGE
    if not kids[h] or ball is False or hinge is False:  # static types: nothing to turn
        return row
    c = kids[h][0]
    point = _node_offset(arm, c, n)
    child = _so3.mm(R_par, _so3.exp(row))
    size = norm(seg)
    u = seg / jnp.where(size > 0, size, 1.0)
    k0 = _so3.mv(child, arm.axes[h])
    w = target[c] - (pivot + seg)
    one, two, ok = _twist_roots(u, k0, w, _so3.dot(arm.axes[h], point))
    theta, lo, hi = rows[h][0], arm.lower[h, 0], arm.upper[h, 0]
    v0 = _so3.mv(_so3.mm(child, _so3.exp(theta * arm.axes[h])), point)

    def reachable(psi):  # whether hinge h's swing onto w after the turn is in its range
        k, v = _rotate(u, psi, k0), _rotate(u, psi, v0)
        vp, wp = v - k * _so3.dot(k, v), w - k * _so3.dot(k, w)
        phi = jnp.arctan2(_so3.dot(k, _so3.cross(vp, wp)), _so3.dot(vp, wp))
        gap = _hinge_angle(theta, phi, lo, hi) - (theta + phi)
        return jnp.abs(jnp.mod(gap + jnp.pi, 2 * jnp.pi) - jnp.pi) <= 1e-6

    nearer = jnp.where(jnp.abs(one) <= jnp.abs(two), one, two)
    other = jnp.where(jnp.abs(one) <= jnp.abs(two), two, one)
    psi = jnp.where(reachable(nearer) | ~reachable(other), nearer, other)
    psi = jnp.where(ok, psi, 0.0)
    turned = _so3.compose_rotvec(_so3.mtv(R_par, u * psi), row)
    omega = project_joint(arm, j, turned)
    return jnp.where(ball & hinge & (size > 0), omega, row)
