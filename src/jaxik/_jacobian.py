"""Position Jacobians of the end effector: autodiff, the report's cross-product form, and
the report's ball-axis heuristic; plus the maps that relate them and the matching step.

Slot columns (padded layout, a column per slot, zero for unused slots):

- hinge i:     (R_{i-1} a_i) × (E − p_{i-1})
- prismatic i: R_i a_i
- ball i:      e_k × (E − p_{i-1}) for the world axes e_x, e_y, e_z ("analytic"), or one
  column A × (E − p_{i-1}) with A = V × (G − p_{i-1}) normalised ("heuristic", the
  report's choice: V the unit direction of the segment after the joint, G the goal).

``autodiff`` differentiates E with respect to the rotation vector ω itself, so its ball
columns are the analytic ones times R_{i-1}·J_l(ω) (`ball_jacobian_map`). The analytic
columns are instead the derivative along a world-frame rotation of the child, so a step
taken with them is applied on the manifold by `retract`:
ω ← ω + J_l(ω)⁻¹ R_{i-1}ᵀ δ (log(exp(R_{i-1}ᵀ δ) · exp(ω)) to first order).

`columns`, `heuristic_axes` and `retract` are kernel functions on the lanes-last layout
of `_kinematics.chain` (no lane axes for one arm); `jacobian` is the public face.
"""

from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import _so3
from ._arm import Arm
from ._dispatch import compiled
from ._joints import BALL, HINGE, PRISMATIC, joint_type, pick
from ._kinematics import (
    Frames,
    Lanes,
    ancestors,
    chain,
    effector_rotations,
    parent_rotation,
    pose_input,
    tree,
)

JacobianMethod = Literal["autodiff", "analytic", "heuristic", "tangent"]
_METHODS = ("autodiff", "analytic", "heuristic", "tangent")


def _safe_unit(v: Float[Array, "3 ..."]) -> Float[Array, "3 ..."]:
    sq = _so3.dot(v, v)
    tiny = sq < jnp.finfo(v.dtype).eps ** 2
    n = jnp.sqrt(jnp.where(tiny, jnp.ones_like(sq), sq))
    return jnp.where(tiny, 0.0, v / n)


def heuristic_axes(ps: list, goal: Float[Array, "3 ..."]) -> Float[Array, "n 3 ..."]:
    """The report's ball axis per joint: A_i = unit(V_i × (G − p_{i-1})), 0 if parallel."""
    axes = []
    for i in range(len(ps) - 1):
        V = _safe_unit(ps[i + 1] - ps[i])
        axes.append(_safe_unit(_so3.cross(V, goal - ps[i])))
    return jnp.stack(axes)


def heuristic_ball_axis(fr: Frames, goal: Float[Array, "3"]) -> Float[Array, "n 3"]:
    """`heuristic_axes` of one pose's frames (rows: joints)."""
    return heuristic_axes(list(fr.positions), goal)


def columns(
    model,
    ps: list,
    Rs: list,
    ball_axis: Float[Array, "n 3 ..."] | None = None,
    weight=None,
    scale: list | None = None,
    moves: tuple | None = None,
) -> Float[Array, "n 3 k ..."]:
    """Jacobian columns per joint and slot, (n, 3 slots, k, *lanes): per effector 3
    position rows, or with ``weight`` (a pose goal's orientation weight w; one, or a
    list with one per effector) 6, the world angular velocity rows times w after them
    (hinge: its axis; slide: 0; ball: the world axes, or about ``ball_axis``), the
    effectors' rows stacked, each times its ``scale`` (√c of a weighted goal). A ball
    joint's slots rotate about the world axes, or (``ball_axis``, the heuristic) slot 0
    about that axis and the other two not at all. A joint that is not above an
    effector has zero columns for it, decided from the static topology; given a tree's
    ``moves`` (`_solver._columns.sparsity`) only the other blocks are built, packed
    (b, 3 slots, rows, *lanes) in `_solver._columns.blocks` order."""
    arm = tree(model)
    n = len(Rs) - 1
    K = len(arm.effector_joints)
    weights = weight if isinstance(weight, list | tuple) else [weight] * K
    above = [ancestors(arm.parents, j) for j in arm.effector_joints]
    cols, packed = [], []
    for i in range(n):
        t = joint_type(arm, i)  # static for a coded arm: only its type's columns traced
        w = _so3.mv(parent_rotation(arm, Rs, i), arm.axes[i])
        rows: list[list] = [[], [], []]
        for k in range(K):
            lever = ps[n + k] - ps[i]
            zero = jnp.zeros_like(lever)
            pose = weights[k] is not None
            if i not in above[k]:  # the effector does not move with this joint
                block = jnp.concatenate([zero, zero]) if pose else zero
                for slot in range(3):
                    rows[slot].append(block)
                continue
            slot0 = pick(t == HINGE, _so3.cross(w, lever), pick(t == PRISMATIC, w, zero))
            spin0 = pick(t == HINGE, w, zero)
            slots, spins = [slot0, zero, zero], [spin0, zero, zero]
            if arm.has_balls:  # static (`Lanes.has_balls`): no ball-slot work without
                if ball_axis is None:
                    ball = _so3.hat(lever)  # row k: e_k × lever
                    turn = _so3.eye(lever.dtype, lever.shape[1:])  # row k: e_k
                else:
                    ball = jnp.stack([_so3.cross(ball_axis[i], lever), zero, zero])
                    turn = jnp.stack([ball_axis[i], zero, zero])
                is_ball = t == BALL
                slots = [pick(is_ball, ball[r], slots[r]) for r in range(3)]
                spins = [pick(is_ball, turn[r], spins[r]) for r in range(3)]
            if pose:
                slots = [
                    jnp.concatenate([a, weights[k] * b]) for a, b in zip(slots, spins, strict=True)
                ]
            if scale is not None:
                slots = [scale[k] * a for a in slots]
            for slot in range(3):
                rows[slot].append(slots[slot])
            if moves is not None:
                packed.append(jnp.stack(slots))
        if moves is None:
            cols.append(jnp.stack([r[0] if K == 1 else jnp.concatenate(r) for r in rows]))
    return jnp.stack(cols) if moves is None else jnp.stack(packed)


def tip_curvature(u: Float[Array, "n 3 ..."], w: Float[Array, "n 3 ..."]) -> Float[Array, "3 ..."]:
    """D²E[v, v], the tip's second derivative along a slot direction v, from each joint's
    tip and angular velocity along v (uⱼ, ωⱼ: its slots' position and spin rows of
    `columns` times v): Σⱼ (2Ω₍<ⱼ₎ + ωⱼ) × uⱼ, Ω₍<ⱼ₎ the joints before j turning the rest
    of the chain (∂col_j/∂q_i = ω_min(i,j) × col_max(i,j)). Exact for hinges and
    slides; a ball joint counts as a hinge about its step's axis (a world rotation
    exp(tδ)·R, not the first-order `retract`)."""
    before = jnp.cumsum(w, axis=0) - w  # Ω₍<ⱼ₎
    return jnp.sum(_so3.cross(jnp.moveaxis(2 * before + w, 0, 1), jnp.moveaxis(u, 0, 1)), axis=1)


def as_matrix(cols: Float[Array, "n 3 k"]) -> Float[Array, "k n*3"]:
    """One arm's columns as the (k, 3n) padded Jacobian."""
    return cols.reshape(-1, cols.shape[-1]).T


def retract(
    arm: "Arm | Lanes",
    q: Float[Array, "n 3 ..."],
    step: Float[Array, "n 3 ..."],
    Rs: list,
    ball_axis: Float[Array, "n 3 ..."] | None = None,
    manifold: bool = True,
) -> Float[Array, "n 3 ..."]:
    """Apply a slot step: additive for hinge/prismatic (and for ω when not ``manifold``,
    the autodiff convention); for a ball joint otherwise, the world rotation δ (slots
    about the world axes, or slot 0 about ``ball_axis``) taken into ω to first order,
    ω ← ω + J_l(ω)⁻¹ R_{i-1}ᵀ δ — the retraction whose derivative at δ = 0 is the
    analytic columns' (log(exp(R_{i-1}ᵀ δ)·exp(ω)) to first order, without its
    trigonometry) — wrapped back to an angle ≤ π."""
    q_add = q + step
    if not manifold or not arm.has_balls:  # no ball: no rotation-vector update to trace
        return q_add
    arm = tree(arm)
    n = q.shape[0]
    types = [joint_type(arm, i) for i in range(n)]
    if all(isinstance(t, int) for t in types):  # a coded model: its balls at once
        balls = [i for i, t in enumerate(types) if t == BALL]
        if not balls:
            return q_add
        # joints as a lane axis (3, balls, …): one fused update, not one per joint; each
        # ball's R_{i-1}ᵀδ first (stacking those, not the rotations: a third of the copy)
        turns = [step[i] if ball_axis is None else ball_axis[i] * step[i, 0] for i in balls]
        local = jnp.stack(
            [_so3.mtv(parent_rotation(arm, Rs, i), d) for i, d in zip(balls, turns, strict=True)],
            axis=1,
        )
        w = jnp.moveaxis(q[np.asarray(balls)], 0, 1)
        omega = _so3.wrap_rotvec(w + _so3.left_jacobian_inverse_times(w, local))
        return q_add.at[np.asarray(balls)].set(jnp.moveaxis(omega, 1, 0))
    rows = []
    for i in range(n):
        delta = step[i] if ball_axis is None else ball_axis[i] * step[i, 0]
        local = _so3.mtv(parent_rotation(arm, Rs, i), delta)
        omega = _so3.wrap_rotvec(q[i] + _so3.left_jacobian_inverse_times(q[i], local))
        rows.append(pick(joint_type(arm, i) == BALL, omega, q_add[i]))
    return jnp.stack(rows)


def ball_jacobian_map(arm: Arm, q) -> Float[Array, "m m"]:
    """Block-diagonal M with J_autodiff = J_analytic · M (block R_{i-1}·J_l(ω_i) for a
    ball joint, identity otherwise); shape (n_dof, n_dof) for flat q, (3n, 3n) padded."""
    qp = pose_input(arm, q)
    _, Rs = chain(arm, qp)
    view = tree(arm)
    n = arm.n_joints
    M = jnp.zeros((3 * n, 3 * n), qp.dtype)
    for i in range(n):
        ball = _so3.mm(parent_rotation(view, Rs, i), _so3.left_jacobian(qp[i]))
        block = jnp.where(arm.joint_types[i] == BALL, ball, jnp.eye(3, dtype=qp.dtype))
        M = M.at[3 * i : 3 * i + 3, 3 * i : 3 * i + 3].set(block)
    if jnp.ndim(q) == 1:
        idx = arm._flat_index()
        M = M[idx][:, idx]
    return M


def _world_spin(dR: Float[Array, "3 3 m"], R: Float[Array, "3 3"]) -> Float[Array, "3 m"]:
    """The world angular velocities ω_j of a rotation's derivatives: [ω_j]× = dR_j·Rᵀ."""
    W = jnp.einsum("abm,cb->acm", dR, R)
    return jnp.stack([W[2, 1], W[0, 2], W[1, 0]])


def jacobian(
    arm: Arm,
    q,
    method: JacobianMethod = "autodiff",
    goal: Float[Array, "3"] | None = None,
    pose: bool = False,
) -> Float[Array, "k m"]:
    """∂E/∂q, shape (3, n_dof) for flat q or (3, 3n) for padded q (a column per slot);
    with ``pose=True`` the tip's 6×m Jacobian: below the position rows, the tip's world
    angular velocity per unit of each coordinate (hinge: its axis; slide: 0; ball: the
    world axes, for the analytic columns). A model with k effectors (a `Skeleton`):
    their rows stacked, effector by effector (3k, or 6k with ``pose``).

    ``"autodiff"``: `jax.jacfwd` of `end_effector` (and of the tip's rotation R, the
    angular rows from dR·Rᵀ), any joint mix. ``"analytic"``: the report's cross-product
    columns, world axes for ball joints. ``"heuristic"``: analytic, but a ball joint has
    the single seed column about A = V × (G − p) (needs ``goal``). ``"tangent"``:
    autodiff along `retract` at a zero step; equals ``"analytic"``.
    """
    if method not in _METHODS:
        raise ValueError(f"unknown Jacobian method {method!r}; choose one of {_METHODS}")
    if not isinstance(pose, bool):
        raise TypeError(f"pose must be True or False, got {pose!r}")
    flat = jnp.ndim(q) == 1
    qp = pose_input(arm, q)
    if goal is not None:
        goal = jnp.asarray(goal, qp.dtype)
        if goal.shape != (3,):
            raise ValueError(f"goal must have shape (3,) (the position), got {goal.shape}")
    if method == "heuristic" and goal is None:
        raise ValueError("method='heuristic' needs the goal (the report's ball axis uses it)")
    if method == "heuristic" and not tree(arm).is_chain:
        raise ValueError("method='heuristic' is the report's ball axis of a chain")
    return _compiled_jacobian(arm, qp, goal, method=method, pose=pose, flat=flat)


@compiled
def _compiled_jacobian(arm, qp: Float[Array, "n 3"], goal, method: str, pose: bool, flat: bool):
    """`jacobian`'s kernel, compiled once per model structure and method (run op by op,
    a humanoid's is thousands of dispatched ops)."""
    view = tree(arm)
    n, K = qp.shape[0], len(view.effector_joints)

    def tip(x):  # the positions, and for a pose Jacobian the effectors' rotations
        ps, Rs = chain(view, x)
        E = jnp.concatenate(ps[n:])
        return (E, jnp.stack(effector_rotations(view, Rs))) if pose else (E,)

    if method in ("autodiff", "tangent"):
        if method == "autodiff":
            f, at = tip, qp
        else:
            _, Rs = chain(arm, qp)
            f, at = (lambda s: tip(retract(arm, qp, s, Rs))), jnp.zeros_like(qp)
        d = jax.jacfwd(f)(at)
        J = d[0].reshape(3 * K, -1)
        if pose:
            R = tip(qp)[1]
            spins = [_world_spin(d[1][k].reshape(3, 3, -1), R[k]) for k in range(K)]
            J = jnp.concatenate([x for k in range(K) for x in (J[3 * k : 3 * k + 3], spins[k])])
    else:
        ps, Rs = chain(arm, qp)
        axis = None if goal is None or method != "heuristic" else heuristic_axes(ps, goal)
        weight = jnp.ones((), qp.dtype) if pose else None
        J = as_matrix(columns(arm, ps, Rs, axis, weight))
    return J[:, arm._flat_index()] if flat else J
