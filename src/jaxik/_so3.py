"""SO(3) and 3-vector algebra on rotation vectors and unit quaternions, lanes-last.

Every function takes vectors of shape (3, *lanes) and matrices (3, 3, *lanes): with
``lanes = ()`` they are the usual (3,) and (3, 3); with trailing batch axes the same
code runs on a whole batch at once, and XLA fuses it into loops over the last axis
(the layout jaxik's driver uses, see `_solve`).

**Adds or a reduction: the one rule.** XLA fuses a chain of adds into every op that reads
it — recomputing it in each — and keeps a reduction (`jnp.sum` over an axis) a fusion of
its own, computed once. So a small sum read once (a dot product, a matrix entry: every
function here) is written as adds of components, which fuse into their one reader; a sum
read by many ops (‖e‖² in a damping, the Gram matrix's entries, a weighted sum of
eigenvectors) is a reduction. The measurements behind both halves are in
docs/performance.md ("Where the speed comes from").

Ball joints are parameterised by a rotation vector ω (R = exp([ω]×)); hinges reuse the
same map with ω = θ·a. Every function that divides by the angle θ = |ω| switches to a
Taylor series below a dtype-dependent threshold, using the "double where" trick (the
unused branch is evaluated at a safe input) so that values *and* gradients stay finite
at θ = 0 (after jaxlie's `_so3.py`). Quaternions are (w, x, y, z).
"""

import math

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


def small_angle_threshold(dtype) -> float:
    """Below this θ² the Taylor series is exact to machine precision (one per dtype)."""
    return 1e-10 if jnp.finfo(dtype).bits == 64 else 1e-5


# -- 3-vector and 3×3 algebra, components first --------------------------------------
def dot(a: Float[Array, "3 ..."], b: Float[Array, "3 ..."]) -> Float[Array, "..."]:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Float[Array, "3 ..."], b: Float[Array, "3 ..."]) -> Float[Array, "3 ..."]:
    return jnp.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


def mv(A: Float[Array, "3 3 ..."], v: Float[Array, "3 ..."]) -> Float[Array, "3 ..."]:
    """A v."""
    return A[:, 0] * v[0] + A[:, 1] * v[1] + A[:, 2] * v[2]


def mtv(A: Float[Array, "3 3 ..."], v: Float[Array, "3 ..."]) -> Float[Array, "3 ..."]:
    """Aᵀ v."""
    return A[0] * v[0] + A[1] * v[1] + A[2] * v[2]


def mm(A: Float[Array, "3 3 ..."], B: Float[Array, "3 3 ..."]) -> Float[Array, "3 3 ..."]:
    """A B."""
    return jnp.stack([mtv(B, A[i]) for i in range(3)])


def eye(dtype, lanes: tuple[int, ...] = ()) -> Float[Array, "3 3 ..."]:
    return jnp.broadcast_to(
        jnp.eye(3, dtype=dtype).reshape((3, 3) + (1,) * len(lanes)), (3, 3) + lanes
    )


def hat(w: Float[Array, "3 ..."]) -> Float[Array, "3 3 ..."]:
    """The skew matrix [w]× with [w]× v = w × v."""
    x, y, z = w[0], w[1], w[2]
    o = jnp.zeros_like(x)
    return jnp.stack([jnp.stack([o, -z, y]), jnp.stack([z, o, -x]), jnp.stack([-y, x, o])])


def _theta_sq_and_safe(w: Float[Array, "3 ..."]):
    theta_sq = dot(w, w)
    small = theta_sq < small_angle_threshold(w.dtype)
    safe_sq = jnp.where(small, jnp.ones_like(theta_sq), theta_sq)
    return theta_sq, small, safe_sq, jnp.sqrt(safe_sq)


def exp(w: Float[Array, "3 ..."]) -> Float[Array, "3 3 ..."]:
    """Rodrigues' formula R = I + (sin θ/θ)[ω]× + ((1 − cos θ)/θ²)[ω]×²."""
    theta_sq, small, safe_sq, theta = _theta_sq_and_safe(w)
    a = jnp.where(small, 1.0 - theta_sq / 6.0, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta_sq / 24.0, (1.0 - jnp.cos(theta)) / safe_sq)
    return _rodrigues(w, a, b)


def _rodrigues(
    w: Float[Array, "3 ..."], a: Float[Array, "..."], b: Float[Array, "..."]
) -> Float[Array, "3 3 ..."]:
    """I + a[ω]× + b[ω]×², its nine entries written out ([ω]×² = ωωᵀ − θ²I, the
    diagonal as 1 − b(θ² − ω_k²) from the other two squares): no 3×3 product, fewer
    traced ops and a shorter compile (docs/performance.md)."""
    x, y, z = w[0], w[1], w[2]
    xx, yy, zz = x * x, y * y, z * z
    bxy, bxz, byz = b * (x * y), b * (x * z), b * (y * z)
    ax, ay, az = a * x, a * y, a * z
    return jnp.stack(
        [
            jnp.stack([1.0 - b * (yy + zz), bxy - az, bxz + ay]),
            jnp.stack([bxy + az, 1.0 - b * (xx + zz), byz - ax]),
            jnp.stack([bxz - ay, byz + ax, 1.0 - b * (xx + yy)]),
        ]
    )


def left_jacobian(w: Float[Array, "3 ..."]) -> Float[Array, "3 3 ..."]:
    """J_l(ω) = I + ((1 − cos θ)/θ²)[ω]× + ((θ − sin θ)/θ³)[ω]×².

    It maps a change of the rotation vector to the world-frame (left) angular
    velocity: d/dt exp(ω) = [J_l(ω) ω̇]× exp(ω).
    """
    theta_sq, small, safe_sq, theta = _theta_sq_and_safe(w)
    b = jnp.where(small, 0.5 - theta_sq / 24.0, (1.0 - jnp.cos(theta)) / safe_sq)
    c = jnp.where(
        small,
        1.0 / 6.0 - theta_sq / 120.0,
        (theta - jnp.sin(theta)) / (safe_sq * theta),
    )
    return _rodrigues(w, b, c)


def left_jacobian_inverse_times(
    w: Float[Array, "3 ..."], v: Float[Array, "3 ..."]
) -> Float[Array, "3 ..."]:
    """J_l(ω)⁻¹ v = v − ½ ω×v + c ω×(ω×v), c = (1 − (θ/2)·cot(θ/2))/θ² (its series
    near 0): the change of ω that rotates exp(ω) by the small world rotation v."""
    theta_sq, _, safe_sq, theta = _theta_sq_and_safe(w)
    small = theta_sq < (1e-5 if jnp.finfo(w.dtype).bits == 64 else 1e-2)  # series exact here
    half = 0.5 * theta
    c = jnp.where(
        small,
        1.0 / 12.0 + theta_sq / 720.0 + theta_sq * theta_sq / 30240.0,
        (1.0 - half * jnp.cos(half) / jnp.sin(half)) / safe_sq,
    )
    wv = cross(w, v)
    return v - 0.5 * wv + c * cross(w, wv)


def wrap_rotvec(w: Float[Array, "3 ..."]) -> Float[Array, "3 ..."]:
    """The same rotation with angle ≤ π: ω·(1 − 2π/θ) where θ = |ω| > π."""
    theta_sq, small, _, theta = _theta_sq_and_safe(w)
    return jnp.where(theta_sq > jnp.pi**2, w * (1.0 - 2.0 * jnp.pi / theta), w)


def quat_from_rotvec(w: Float[Array, "3 ..."]) -> Float[Array, "4 ..."]:
    theta_sq, small, _, theta = _theta_sq_and_safe(w)
    half = 0.5 * theta
    real = jnp.where(small, 1.0 - theta_sq / 8.0, jnp.cos(half))
    s = jnp.where(small, 0.5 - theta_sq / 48.0, jnp.sin(half) / theta)
    return jnp.concatenate([real[None], s * w])


def rotvec_from_quat(q: Float[Array, "4 ..."]) -> Float[Array, "3 ..."]:
    """The rotation vector of angle in [0, π]; stable near 0 and near π (atan2)."""
    q = jnp.where(q[0] < 0, -q, q)  # pick the cover with angle ≤ π
    w, v = q[0], q[1:]
    n_sq = dot(v, v)
    small = n_sq < small_angle_threshold(q.dtype)
    safe_n = jnp.sqrt(jnp.where(small, jnp.ones_like(n_sq), n_sq))
    safe_w = jnp.where(small, w, jnp.ones_like(w))
    scale = jnp.where(
        small,
        2.0 / safe_w - (2.0 / 3.0) * n_sq / safe_w**3,
        2.0 * jnp.arctan2(safe_n, w) / safe_n,
    )
    return scale * v


def quat_mul(p: Float[Array, "4 ..."], q: Float[Array, "4 ..."]) -> Float[Array, "4 ..."]:
    pw, px, py, pz = p[0], p[1], p[2], p[3]
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    return jnp.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def compose_rotvec(
    left: Float[Array, "3 ..."], right: Float[Array, "3 ..."]
) -> Float[Array, "3 ..."]:
    """log(exp(left) · exp(right)), the rotation vector of the product."""
    return rotvec_from_quat(quat_mul(quat_from_rotvec(left), quat_from_rotvec(right)))


def log(R: Float[Array, "3 3 ..."]) -> Float[Array, "3 ..."]:
    """The rotation vector of a rotation matrix (via a quaternion, Shepperd's method:
    of the four candidate quaternions the one with the largest pivot)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    cands = [
        jnp.stack([1 + tr, R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]),
        jnp.stack([R[2, 1] - R[1, 2], 1 + 2 * R[0, 0] - tr, R[0, 1] + R[1, 0], R[0, 2] + R[2, 0]]),
        jnp.stack([R[0, 2] - R[2, 0], R[0, 1] + R[1, 0], 1 + 2 * R[1, 1] - tr, R[1, 2] + R[2, 1]]),
        jnp.stack([R[1, 0] - R[0, 1], R[0, 2] + R[2, 0], R[1, 2] + R[2, 1], 1 + 2 * R[2, 2] - tr]),
    ]
    pivots = [tr, R[0, 0], R[1, 1], R[2, 2]]
    q, best = cands[0], pivots[0]
    for c, p in zip(cands[1:], pivots[1:], strict=True):
        take = p > best
        q, best = jnp.where(take, c, q), jnp.where(take, p, best)
    norm = jnp.sqrt(q[0] * q[0] + dot(q[1:], q[1:]))
    return rotvec_from_quat(q / norm)


# -- swing–twist ----------------------------------------------------------------------
def swing_twist(
    w: Float[Array, "3 ..."], axis: Float[Array, "3 ..."]
) -> tuple[Float[Array, "3 ..."], Float[Array, "..."]]:
    """The swing–twist decomposition of exp([ω]×) about the unit ``axis`` a:
    exp([ω]×) = exp([s]×)·exp(τ[a]×), the twist τ ∈ [−π, π] about a first, then the swing
    s ⟂ a, whose angle |s| ∈ [0, π] is the angle between a and R a (the swing moves the
    axis, the twist does not). At a swing of π the twist is undefined; it is 0 there.

    With q = (w, v) the quaternion (w ≥ 0) and p = v·a: the twist's quaternion is
    (w, p a)/m, m = √(w² + p²), and the swing's q ⊗ twist⁻¹ = (m, (w(v − p a) − p v×a)/m).
    """
    q = quat_from_rotvec(w)
    q = jnp.where(q[0] < 0, -q, q)
    c, v = q[0], q[1:]
    p = dot(v, axis)
    m_sq = c * c + p * p
    tiny = m_sq < jnp.finfo(w.dtype).eps ** 2
    m = jnp.sqrt(jnp.where(tiny, jnp.ones_like(m_sq), m_sq))
    tau = 2.0 * jnp.arctan2(jnp.where(tiny, 0.0, p), jnp.where(tiny, 1.0, c))
    u = (c * (v - p * axis) - p * cross(v, axis)) / m
    u = jnp.where(tiny, v, u)  # a half turn about v ⟂ a: the swing is the rotation itself
    swing = rotvec_from_quat(jnp.concatenate([jnp.where(tiny, 0.0, m)[None], u]))
    return swing, tau


def from_swing_twist(
    swing: Float[Array, "3 ..."], tau: Float[Array, "..."], axis: Float[Array, "3 ..."]
) -> Float[Array, "3 ..."]:
    """The rotation vector of exp([s]×)·exp(τ[a]×) (the inverse of `swing_twist`)."""
    half = 0.5 * tau
    twist = jnp.concatenate([jnp.cos(half)[None], jnp.sin(half) * axis])
    return rotvec_from_quat(quat_mul(quat_from_rotvec(swing), twist))


def wxyz_of_matrix(R: np.ndarray) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation matrix, in NumPy on the host
    (Shepperd's method): for the viewer and for MJCF."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    out = np.asarray(q)
    return out / np.linalg.norm(out)
