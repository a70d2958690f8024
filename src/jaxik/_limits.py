"""Joint limits: projection, a membership test, and a smooth bijective reparameterisation.

A ball joint has one of two kinds of limit (or none): a bound |ω| ≤ θmax on its rotation
angle, or **swing–twist** limits about its rest axis a (the following link's direction):
exp([ω]×) = exp([s]×)·exp(τ[a]×) (`_so3.swing_twist`) with the swing angle |s| ≤ σmax (a
cone of half-angle σmax about a, which the link's direction stays in) and the twist
τ ∈ [τlo, τhi].

jaxik's own iterative solvers *project* after every step: clip the hinge/prismatic box,
scale a ball's rotation vector back to |ω| ≤ θmax, and for swing–twist limits take the
nearest point in swing–twist coordinates — the link's direction moved along its great
circle through a onto the cone (the nearest direction of the cone on the sphere) and the
twist to its nearer bound round the circle, the two independently. optimistix has no
bound constraints for least squares, so its solvers run on unconstrained variables u with

- q = lo + (hi − lo)·sigmoid(u) on a finite box (identity where the box is off),
- ω = θmax·tanh(|u|)·u/|u| on a ball joint with an angle limit, and
- for swing–twist limits, u split into its part u_s ⟂ a and u_τ = u·a: the swing
  s = σmax·tanh(|u_s|)·u_s/|u_s| and the twist τ = τmid + τhalf·tanh(u_τ) (the range's
  middle and half-width; 0 and π where the twist is free),

all smooth bijections onto the open limit set; a final projection removes rounding.
"""

from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from . import _so3
from ._joints import BALL

if TYPE_CHECKING:  # annotations only: the arm module uses `project`
    from ._arm import AbstractModel
    from ._kinematics import Lanes


def _ball_mask(arm) -> Bool[Array, "n 1 ..."]:
    return (arm.joint_types == BALL)[:, None]


def _safe_norm(x: Float[Array, "... 3"]) -> tuple[Array, Array, Array]:
    sq = jnp.sum(x * x, axis=-1, keepdims=True)
    tiny = sq < jnp.finfo(x.dtype).tiny * 1e4
    n = jnp.sqrt(jnp.where(tiny, jnp.ones_like(sq), sq))
    return sq, tiny, n


def slot_dot(x: Float[Array, "n 3 ..."], y: Float[Array, "n 3 ..."]) -> Float[Array, "n ..."]:
    """x_i · y_i per joint, as adds of the three slots."""
    return x[:, 0] * y[:, 0] + x[:, 1] * y[:, 1] + x[:, 2] * y[:, 2]


def slot_norm(q: Float[Array, "n 3 ..."]) -> Float[Array, "n ..."]:
    """|q_i| per joint (a ball joint's rotation angle), as adds of the three slots."""
    return jnp.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2])


def swing_twist_limited(arm: "AbstractModel | Lanes") -> Bool[Array, "n ..."]:
    """Per joint: a ball joint with a swing or a twist limit."""
    return (arm.joint_types == BALL) & (
        jnp.isfinite(arm.swing_limit) | jnp.isfinite(arm.twist_lower)
    )


def rest_axis(arm: "AbstractModel | Lanes") -> Float[Array, "n 3 ..."]:
    """Each joint's swing–twist axis a: its following link's direction (any unit vector
    where the link is zero; a limited ball joint must have a link, see `Arm`)."""
    length = slot_norm(arm.links)
    unit = arm.links / jnp.where(length > 0, length, 1.0)[:, None]
    return jnp.where((length > 0)[:, None], unit, jnp.zeros_like(unit).at[:, 1].set(1.0))


def swing_twist(arm: "AbstractModel | Lanes", q: Float[Array, "n 3 ..."]):
    """Per joint, the swing vector s (n, 3, …) and twist τ (n, …) of q's rotation
    vectors about `rest_axis` (meaningful for ball joints)."""
    s, tau = _so3.swing_twist(jnp.moveaxis(q, 1, 0), jnp.moveaxis(rest_axis(arm), 1, 0))
    return jnp.moveaxis(s, 0, 1), tau


def from_swing_twist(arm: "AbstractModel | Lanes", s, tau):
    a = jnp.moveaxis(rest_axis(arm), 1, 0)
    return jnp.moveaxis(_so3.from_swing_twist(jnp.moveaxis(s, 1, 0), tau, a), 0, 1)


def _hair(dtype) -> float:
    """How far inside a swing–twist bound the projection puts a point (radians), so
    that the decomposition of the recomposed rotation, rounded, is still inside."""
    return 8 * float(jnp.finfo(dtype).eps)


def _swing_twist_bounds(arm: "AbstractModel | Lanes", dtype):
    """σmax (π where off), whether the twist is limited, and the twist range's middle
    and half-width (0 and π where off)."""
    smax = jnp.where(jnp.isfinite(arm.swing_limit), arm.swing_limit, jnp.pi).astype(dtype)
    twisted = jnp.isfinite(arm.twist_lower)
    lo = jnp.where(twisted, arm.twist_lower, -jnp.pi)  # no inf arithmetic: its tangent is NaN
    hi = jnp.where(twisted, arm.twist_upper, jnp.pi)
    mid = jnp.where(twisted, 0.5 * (lo + hi), 0.0).astype(dtype)
    half = (0.5 * (hi - lo)).astype(dtype)
    return smax, twisted, mid, half


def ball_bounds(arm: "AbstractModel", q: Float[Array, "n 3"]):
    """Per joint, the three ball bounds as g(q) ≤ 0 — |ω| − θmax, σ − σmax and
    |τ − τmid| − τhalf — and which of them hold with equality at q (to rounding and
    the projection's hair): the constraints the implicit derivative keeps active."""
    eps = jnp.finfo(q.dtype).eps
    ball = arm.joint_types == BALL
    _, _, r = _safe_norm(q)
    r = r[:, 0]
    lim = jnp.where(jnp.isfinite(arm.ball_limit), arm.ball_limit, 1.0)
    radial = ball & jnp.isfinite(arm.ball_limit) & (r >= lim * (1 - 16 * eps))
    if not arm.has_swing_twist:  # the angle limit only (and no swing–twist code traced)
        zero = jnp.zeros_like(r)
        no = jnp.zeros_like(radial)
        return jnp.stack([r - lim, zero, zero], axis=1), jnp.stack([radial, no, no], axis=1)
    s, tau = swing_twist(arm, q)
    _, _, sigma = _safe_norm(s)
    sigma = sigma[:, 0]
    smax, twisted, _, half = _swing_twist_bounds(arm, q.dtype)
    d = jnp.abs(twist_from_middle(arm, tau))
    g = jnp.stack([r - lim, sigma - smax, d - half], axis=1)
    cos_half = jnp.maximum(jnp.cos(0.5 * jnp.minimum(sigma, smax)), 0.05)
    st = swing_twist_limited(arm)
    active = jnp.stack(
        [
            radial,
            st & jnp.isfinite(arm.swing_limit) & (sigma >= smax - 4 * _hair(q.dtype)),
            st & twisted & (d >= half - 4 * _hair(q.dtype) / cos_half),
        ],
        axis=1,
    )
    return g, active


def wrap_angle(x):
    """x wrapped to [−π, π)."""
    return x - 2 * jnp.pi * jnp.floor((x + jnp.pi) / (2 * jnp.pi))


def twist_from_middle(arm: "AbstractModel | Lanes", tau):
    """The twist's offset from its range's middle, wrapped to [−π, π): a comparison
    round the circle, with no seam at ±π (where τ's sign is decided by rounding)."""
    _, _, mid, _ = _swing_twist_bounds(arm, tau.dtype)
    return wrap_angle(tau - mid)


def twist_in_range(arm: "AbstractModel | Lanes", tau):
    """τ's representative nearest its range's middle (τ itself where the twist is free)."""
    _, _, mid, _ = _swing_twist_bounds(arm, tau.dtype)
    return mid + twist_from_middle(arm, tau)


def _twist_hair(sigma, smax, half, hair):
    """How far inside a twist bound the projection puts a point: the twist is
    ill-conditioned as the swing nears π (it is undefined at π), its rounding grows as
    1/cos(σ/2), and so does the hair."""
    cos_half = jnp.cos(0.5 * jnp.minimum(sigma, smax))
    return jnp.minimum(hair / jnp.maximum(cos_half, 0.05), half / 2)


class _Rows(NamedTuple):
    """Some joints' fields, those the swing–twist functions read."""

    joint_types: Array
    links: Array
    swing_limit: Array
    twist_lower: Array
    twist_upper: Array


def _limited_rows(arm: "AbstractModel | Lanes", n: int):
    """The joints that may have swing–twist limits (``swing_twist_joints``, static), as
    an index and their fields; (None, arm) where that is every joint. The projection
    and the rim's normals decompose these joints' rotations only."""
    rows = arm.swing_twist_joints
    if rows is None or len(rows) == n:
        return None, arm
    idx = np.asarray(rows)
    return idx, _Rows(*(getattr(arm, f)[idx] for f in _Rows._fields))


def _project_swing_twist(arm: "AbstractModel | Lanes", q: Float[Array, "n 3 ..."]):
    idx, rows = _limited_rows(arm, q.shape[0])
    if idx is None:
        return _project_rows(arm, q)
    return q.at[idx].set(_project_rows(rows, q[idx]))


def _project_rows(arm, q: Float[Array, "m 3 ..."]) -> Float[Array, "m 3 ..."]:
    s, tau = swing_twist(arm, q)
    smax, twisted, mid, half = _swing_twist_bounds(arm, q.dtype)
    hair = _hair(q.dtype)
    sigma = slot_norm(s)
    swung = jnp.isfinite(arm.swing_limit) & (sigma > smax - hair / 2)
    scale = (smax - hair) / jnp.where(swung, sigma, 1.0)
    s_new = jnp.where(swung[:, None], s * scale[:, None], s)
    h = _twist_hair(sigma, smax, half, hair)
    d = twist_from_middle(arm, tau)
    outside = twisted & (jnp.abs(d) > half - h / 2)
    tau_new = jnp.where(outside, mid + jnp.sign(d) * (half - h), tau)  # the nearer bound
    moved = swing_twist_limited(arm) & (swung | outside)
    return jnp.where(moved[:, None], from_swing_twist(arm, s_new, tau_new), q)


def project(arm: "AbstractModel | Lanes", q: Float[Array, "n 3 ..."]) -> Float[Array, "n 3 ..."]:
    """The nearest point of the limit set (per joint: box clip; ball: radial scale, or
    the nearest point in swing–twist coordinates; see the module docstring).
    A kernel function: one pose (n, 3) or lanes-last poses (n, 3, *lanes)."""
    q = jnp.clip(q, arm.lower, arm.upper)
    if not arm.has_balls:  # static (`Arm.has_balls`): boxes only, nothing else to trace
        return q
    sq = q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2]
    tiny = sq < jnp.finfo(q.dtype).tiny * 1e4
    n = jnp.sqrt(jnp.where(tiny, jnp.ones_like(sq), sq))
    lim = arm.ball_limit
    # a hair inside, so that the rounded norm of the result never exceeds the limit, in
    # this computation or another one (XLA may contract the squares differently): a
    # point within 4 eps of the sphere is moved onto the inner sphere too
    inside = 1.0 - 4 * jnp.finfo(q.dtype).eps
    keep = tiny | (n <= lim * inside) | ~jnp.isfinite(lim)
    safe_lim = jnp.where(jnp.isfinite(lim), lim, 1.0)  # no inf/n: its gradient is NaN
    scale = jnp.where(keep, 1.0, inside * safe_lim / n)
    q = jnp.where(_ball_mask(arm), q * scale[:, None], q)
    # swing–twist limits cost a decomposition per joint: not traced at all for an arm
    # or batch without them (`Arm.has_swing_twist` is static)
    return _project_swing_twist(arm, q) if arm.has_swing_twist else q


def bound_normals(arm: "Lanes", q: Float[Array, "n 3 ..."]) -> list[tuple[Any, Array]]:
    """Per ball joint, the outward normal of each limit surface that q (a projected
    pose) lies on, zero where it lies on none: the gradient of the bound's coordinate
    with respect to a rotation δ in the parent's frame, exp([δ]×)·exp([ω]×) (it changes
    by n·δ to first order), signed to point out of the set. Three, in this order:

    - |ω| = θmax: ω̂ (J_l(ω)ᵀω̂ = ω̂);
    - the swing σ = |s| at σmax: ŝ, the swing's own axis;
    - the twist at a bound: ±(a + tan(σ/2)/σ · s × a), toward that bound.

    Each as (rows, normals): the joints it is for (a static index; None: every joint)
    and their normals (rows, 3, …): the swing and twist normals are for the
    `swing_twist_joints` only. Without swing–twist limits (static:
    `Arm.has_swing_twist`) only the first."""
    eps = jnp.finfo(q.dtype).eps
    sq = slot_dot(q, q)
    lim = arm.ball_limit
    rim = (arm.joint_types == BALL) & (lim < jnp.pi) & (sq >= (lim * (1 - 16 * eps)) ** 2)
    radial = q * jnp.where(rim, jax.lax.rsqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)[:, None]
    if not arm.has_swing_twist:
        return [(None, radial)]
    idx, rows = _limited_rows(arm, q.shape[0])
    at = q if idx is None else q[idx]
    return [(None, radial), *((idx, u) for u in _swing_twist_normals(rows, at))]


def _swing_twist_normals(arm, q: Float[Array, "m 3 ..."]) -> list[Float[Array, "m 3 ..."]]:
    """`bound_normals`' swing and twist normals."""
    s, tau = swing_twist(arm, q)
    smax, twisted, _, half = _swing_twist_bounds(arm, q.dtype)
    hair = _hair(q.dtype)
    sigma = slot_norm(s)
    limited = swing_twist_limited(arm)
    # the projection leaves a bound's points a hair inside it (`_project_swing_twist`)
    swung = limited & jnp.isfinite(arm.swing_limit) & (sigma > smax - 2 * hair) & (sigma > 0)
    swing = s * jnp.where(swung, 1.0 / jnp.where(sigma > 0, sigma, 1.0), 0.0)[:, None]
    d = twist_from_middle(arm, tau)
    at = limited & twisted & (jnp.abs(d) > half - 2 * _twist_hair(sigma, smax, half, hair))
    a = rest_axis(arm)
    sa = jnp.moveaxis(_so3.cross(jnp.moveaxis(s, 1, 0), jnp.moveaxis(a, 1, 0)), 0, 1)
    bent = jnp.minimum(sigma, 3.0)  # tan(σ/2)/σ → 1/2 as σ → 0; a twist bound at σ ≈ π is moot
    ratio = jnp.where(bent > 1e-4, jnp.tan(0.5 * bent) / jnp.where(bent > 1e-4, bent, 1.0), 0.5)
    twist = (a + ratio[:, None] * sa) * jnp.where(at, jnp.sign(d), 0.0)[:, None]
    return [swing, twist]


def project_joint(arm: "Lanes", j: int, row: Float[Array, "3 ..."]) -> Float[Array, "3 ..."]:
    """Row j of `project` — a joint's projection reads only its own row and limits —
    traced on the model's one-joint view (`Lanes.joint`): a method that moves one joint
    at a time (CCD, FABRIK) pays for that joint's projection, not the whole pose's."""
    return project(arm.joint(j), row[None])[0]


def within_limits(
    arm: "AbstractModel", q: Float[Array, "n 3"], slack: float | Float[Array, ""] = 0.0
) -> Bool[Array, ""]:
    """True when q lies in the limit set (to ``slack``)."""
    box = jnp.all((q >= arm.lower - slack) & (q <= arm.upper + slack))
    ball = jnp.all(jnp.where(arm.joint_types == BALL, slot_norm(q) <= arm.ball_limit + slack, True))
    if not arm.has_swing_twist:
        return box & ball
    s, tau = swing_twist(arm, q)
    smax, twisted, _, half = _swing_twist_bounds(arm, q.dtype)
    inside = (slot_norm(s) <= smax + slack) & (
        ~twisted | (jnp.abs(twist_from_middle(arm, tau)) <= half + slack)
    )
    return box & ball & jnp.all(jnp.where(swing_twist_limited(arm), inside, True))


def _finite_box(arm: "AbstractModel"):
    return jnp.isfinite(arm.lower) & jnp.isfinite(arm.upper) & (arm.upper > arm.lower)


def from_unconstrained(arm: "AbstractModel", u: Float[Array, "n 3"]) -> Float[Array, "n 3"]:
    """u ∈ ℝ^(n×3) ↦ q inside the limits (a smooth bijection onto the open set)."""
    box = _finite_box(arm)
    lo = jnp.where(box, arm.lower, 0.0)
    width = jnp.where(box, arm.upper - arm.lower, 1.0)
    q_box = jnp.where(box, lo + width * jax.nn.sigmoid(u), u)
    # Degenerate boxes (unused slots, lo == hi) pin the value.
    q = jnp.where(arm.lower == arm.upper, arm.lower, q_box)
    sq, tiny, r = _safe_norm(u)
    lim = arm.ball_limit[..., None]
    limited = _ball_mask(arm) & jnp.isfinite(lim)
    safe_lim = jnp.where(limited, lim, 1.0)
    # tanh(r)/r with its Taylor series at r → 0 ("double where": r is safe).
    small = sq < 1e-6
    ratio = jnp.where(small, 1.0 - sq / 3.0, jnp.tanh(r) / r)
    q_ball = safe_lim * ratio * u
    q_ball = jnp.where(tiny, safe_lim * u, q_ball)
    q = jnp.where(limited, q_ball, q)
    if arm.has_swing_twist:
        q = jnp.where(swing_twist_limited(arm)[:, None], _swing_twist_from_u(arm, u), q)
    return jnp.where(arm.lower == arm.upper, arm.lower, q)  # a locked slot, last


def _swing_twist_from_u(arm: "AbstractModel", u: Float[Array, "n 3"]) -> Float[Array, "n 3"]:
    a = rest_axis(arm)
    u_tau = slot_dot(u, a)
    u_s = u - u_tau[:, None] * a
    smax, _, mid, half = _swing_twist_bounds(arm, u.dtype)
    sq, tiny, r = _safe_norm(u_s)
    sq, r = sq[:, 0], r[:, 0]
    ratio = jnp.where(sq < 1e-6, 1.0 - sq / 3.0, jnp.tanh(r) / r)
    s = (smax * ratio)[:, None] * u_s
    tau = mid + half * jnp.tanh(u_tau)  # = lo + (hi − lo)·sigmoid(2 u_τ)
    return from_swing_twist(arm, s, tau)


def _swing_twist_to_u(arm: "AbstractModel", q: Float[Array, "n 3"]) -> Float[Array, "n 3"]:
    eps = jnp.sqrt(jnp.finfo(q.dtype).eps)
    s, tau = swing_twist(arm, q)
    smax, _, _, half = _swing_twist_bounds(arm, q.dtype)
    rho = jnp.clip(slot_norm(s) / smax, 0.0, 1.0 - eps)
    small = (rho * rho) < 1e-6
    safe_rho = jnp.where(small, 0.5, rho)
    ratio = jnp.where(small, 1.0 + rho * rho / 3.0, jnp.arctanh(safe_rho) / safe_rho)
    u_s = (ratio / smax)[:, None] * s
    u_tau = jnp.arctanh(jnp.clip(twist_from_middle(arm, tau) / half, -1.0 + eps, 1.0 - eps))
    return u_s + u_tau[:, None] * rest_axis(arm)


def to_unconstrained(arm: "AbstractModel", q: Float[Array, "n 3"]) -> Float[Array, "n 3"]:
    """The inverse of `from_unconstrained`, after pulling q strictly inside the limits."""
    eps = jnp.sqrt(jnp.finfo(q.dtype).eps)
    box = _finite_box(arm)
    lo = jnp.where(box, arm.lower, 0.0)
    width = jnp.where(box, arm.upper - arm.lower, 1.0)
    s = jnp.clip((q - lo) / width, eps, 1.0 - eps)
    u_box = jnp.where(box, jnp.log(s) - jnp.log1p(-s), q)
    u = jnp.where(arm.lower == arm.upper, 0.0, u_box)
    lim = arm.ball_limit[..., None]
    limited = _ball_mask(arm) & jnp.isfinite(lim)
    safe_lim = jnp.where(limited, lim, 1.0)
    sq, tiny, r = _safe_norm(q)
    rho = jnp.clip(r / safe_lim, 0.0, 1.0 - eps)
    small = (rho * rho) < 1e-6
    safe_rho = jnp.where(small, 0.5, rho)
    ratio = jnp.where(small, 1.0 + rho * rho / 3.0, jnp.arctanh(safe_rho) / safe_rho)
    u_ball = jnp.where(tiny, q / safe_lim, ratio * q / safe_lim)
    u = jnp.where(limited, u_ball, u)
    if not arm.has_swing_twist:
        return u
    return jnp.where(swing_twist_limited(arm)[:, None], _swing_twist_to_u(arm, q), u)
