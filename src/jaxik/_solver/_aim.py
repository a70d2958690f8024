"""One joint's closed-form move that brings a point of the arm towards a target — CCD's
per-joint step (the point: the end effector; the target: the goal), kept apart from the
order of the sweep so that any method made of such moves uses the same one. Lanes-last;
where the model's code fixes the joint's type only that type's move is traced, else all
three are, selected by type (`_joints.pick`).
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

from .. import _so3
from .._joints import BALL, HINGE, PRISMATIC, joint_type, pick
from .._lapack import blocked
from .._limits import project_joint


def norm(v):
    return jnp.sqrt(_so3.dot(v, v))


def _rotate(k, angle, v):
    """v rotated by ``angle`` about the unit axis k (Rodrigues)."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return v * c + _so3.cross(k, v) * s + k * (_so3.dot(k, v) * (1 - c))


def _hinge_angle(theta, phi, lo, hi):
    """The best hinge value within [lo, hi] (either end may be infinite) when the target
    lies ``phi`` (|φ| ≤ π) further round: the distance falls monotonically along the
    shorter arc towards θ + φ, so it is a turn of θ + φ inside the range if there is
    one, else the end nearer to it in angle."""
    two_pi = 2 * jnp.pi
    best = theta + phi
    low, high = jnp.isfinite(lo), jnp.isfinite(hi)
    # the turn of θ + φ nearest above lo (or below hi when only hi is finite)
    turn = jnp.where(
        low,
        lo + jnp.mod(best - lo, two_pi),
        hi - jnp.mod(jnp.where(high, hi, 0.0) - best, two_pi),
    )
    turn = jnp.where(low | high, turn, best)  # no limit: the shorter arc itself
    inside = (turn >= lo) & (turn <= hi)

    def gap(x):  # the angle between θ + φ and x, in [0, π]
        return jnp.abs(jnp.mod(best - x + jnp.pi, two_pi) - jnp.pi)

    end = jnp.where(gap(lo) <= gap(hi), lo, hi)
    return jnp.where(inside, turn, end)


def _arc(v, w):
    """The shortest-arc rotation vector taking the direction of v to that of w (zero
    when either vanishes; a half-turn about an axis normal to v when they are opposite)."""
    vw = _so3.cross(v, w)
    s, c = norm(vw), _so3.dot(v, w)
    tiny = jnp.finfo(v.dtype).tiny ** 0.5
    angle = jnp.arctan2(s, c)
    pick = jnp.abs(v[0]) <= jnp.abs(v[1])  # opposite: the coordinate axis least along v
    normal = _so3.cross(v, jnp.stack([pick, ~pick, jnp.zeros_like(pick)]).astype(v.dtype))
    opposite = (s <= 1e-6 * jnp.abs(c)) & (c < 0)
    axis = jnp.where(opposite, normal, vw)
    size = norm(axis)
    ok = (size > tiny) & (norm(v) > tiny) & (norm(w) > tiny)
    return jnp.where(ok, axis / jnp.where(ok, size, 1.0) * angle, 0.0)


def _kabsch(vs: list, ws: list, cs: list):
    """The rotation R (3, 3, …) that maximises Σ c·wᵀRv — the weighted best turn of the
    points v onto the targets w about a common centre (Kabsch's, by an SVD per lane; a
    reflection turned into a rotation). Where the points leave a turn undetermined
    (all on one line through the centre), the SVD's choice."""
    terms = [c * v[:, None] * w[None, :] for v, w, c in zip(vs, ws, cs, strict=True)]
    M = jnp.sum(jnp.stack(terms), axis=0)
    lanes = M.shape[2:]
    Ml = jnp.moveaxis(jnp.moveaxis(M, 0, -1), 0, -1).reshape(-1, 3, 3)  # M[b, i, j]
    U, _, Vt = blocked(jnp.linalg.svd, 10 * 27, Ml)  # jaxlib's cost estimate, 3×3
    U, Vt = U.reshape(lanes + (3, 3)), Vt.reshape(lanes + (3, 3))
    d = jnp.sign(_det(jnp.swapaxes(Vt, -1, -2) @ jnp.swapaxes(U, -1, -2)))
    D = jnp.ones(lanes + (3,), M.dtype).at[..., 2].set(jnp.where(d == 0, 1.0, d))
    R = jnp.swapaxes(Vt, -1, -2) @ (D[..., None] * jnp.swapaxes(U, -1, -2))
    return jnp.moveaxis(jnp.moveaxis(R, -1, 0), -1, 0)


def _det(R: Float[Array, "... 3 3"]) -> Float[Array, "..."]:
    """The determinant of each 3×3, by the triple product (no LAPACK call)."""
    return jnp.sum(R[..., 0, :] * jnp.cross(R[..., 1, :], R[..., 2, :]), axis=-1)


def aim(arm, j: int, rows: list, R, vs: list, ws: list, cs: list | None = None):
    """Joint j's best move bringing the points at ``vs`` (relative to the joint's
    centre) to the targets at ``ws``, within its limits, minimising Σ c‖w − v‖² (``cs``
    the points' weights, default 1): its new values and the points' new positions
    (relative to the centre). ``rows`` is the pose as a list of (3, *lanes) rows, ``R``
    the joint's parent rotation (its axis's frame).

    - a hinge rotates about its world axis R·a by the angle that aligns the points'
      projections on its plane best (the weighted sum of their cross and dot products:
      one point's own angle), within its limits (`_hinge_angle`);
    - a prismatic joint slides by the weighted mean of w − v along R·a, clipped;
    - a ball joint takes the shortest arc from v to w for one point, the weighted best
      rotation (`_kabsch`) for several, composed in the parent frame and projected onto
      its limit; a move the projection makes worse than none is not taken. Hinge and
      prismatic moves are never worse than none (the current value is feasible), so a
      move never takes the points further from their targets.
    """
    cs = [jnp.ones((), vs[0].dtype)] * len(vs) if cs is None else cs
    t, row = joint_type(arm, j), rows[j]
    # Python bools where the model's code fixes the type: only its own move is traced
    hinge, slide, ball = t == HINGE, t == PRISMATIC, t == BALL
    k = _so3.mv(R, arm.axes[j])
    lo, hi = arm.lower[j, 0], arm.upper[j, 0]
    theta = d = omega = turn = None
    if hinge is not False:
        across = along = 0.0
        for v, w, c in zip(vs, ws, cs, strict=True):
            vp, wp = v - k * _so3.dot(k, v), w - k * _so3.dot(k, w)
            across = across + c * _so3.dot(k, _so3.cross(vp, wp))
            along = along + c * _so3.dot(vp, wp)
        theta = _hinge_angle(row[0], jnp.arctan2(across, along), lo, hi)
    if slide is not False:
        total = sum(cs)
        shift = sum(c * _so3.dot(k, w - v) for v, w, c in zip(vs, ws, cs, strict=True))
        d = jnp.clip(row[0] + shift / jnp.where(total > 0, total, 1.0), lo, hi)
    if ball is not False:
        turn_world = _arc(vs[0], ws[0]) if len(vs) == 1 else _so3.log(_kabsch(vs, ws, cs))
        omega = _so3.compose_rotvec(_so3.mtv(R, turn_world), row)
        omega = project_joint(arm, j, omega)
        turn = _so3.mm(_so3.exp(omega), _so3.exp(-row))  # local: new · old⁻¹
    new = pick(
        hinge,
        None if theta is None else jnp.stack([theta, row[1], row[2]]),
        pick(slide, None if d is None else jnp.stack([d, row[1], row[2]]), omega),
    )
    moved, before, after = [], 0.0, 0.0
    for v, w, c in zip(vs, ws, cs, strict=True):
        v_hinge = None if theta is None else _rotate(k, theta - row[0], v)
        v_slide = None if d is None else v + k * (d - row[0])
        v_ball = None if turn is None else _so3.mv(R, _so3.mv(turn, _so3.mtv(R, v)))
        v_new = pick(hinge, v_hinge, pick(slide, v_slide, v_ball))
        moved.append(v_new)
        if ball is not False:
            before = before + c * _so3.dot(w - v, w - v)
            after = after + c * _so3.dot(w - v_new, w - v_new)
    worse = False if ball is False else ball & (after > before)
    kept = [pick(worse, v, m) for v, m in zip(vs, moved, strict=True)]
    return pick(worse, row, new), kept
