"""SO(3) helpers on rotation vectors and unit quaternions, NaN-free at zero rotation.

Ball joints are parameterised by a rotation vector ω (R = exp([ω]×)); hinges reuse the
same map with ω = θ·a. Every function that divides by the angle θ = |ω| switches to a
Taylor series below a dtype-dependent threshold, using the "double where" trick (the
unused branch is evaluated at a safe input) so that values *and* gradients stay finite
at θ = 0 (after jaxlie's `_so3.py`). Quaternions are (w, x, y, z).
"""

import jax.numpy as jnp
from jaxtyping import Array, Float


def _small_angle_threshold(dtype) -> float:
    # Below this θ² the Taylor series is exact to machine precision.
    return 1e-10 if jnp.finfo(dtype).bits == 64 else 1e-5


def hat(w: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """The skew matrix [w]× with [w]× v = w × v."""
    x, y, z = w[0], w[1], w[2]
    o = jnp.zeros_like(x)
    return jnp.stack([jnp.stack([o, -z, y]), jnp.stack([z, o, -x]), jnp.stack([-y, x, o])])


def _theta_sq_and_safe(w: Float[Array, "3"]):
    theta_sq = jnp.sum(w * w)
    small = theta_sq < _small_angle_threshold(w.dtype)
    safe_sq = jnp.where(small, jnp.ones_like(theta_sq), theta_sq)
    return theta_sq, small, safe_sq, jnp.sqrt(safe_sq)


def exp(w: Float[Array, "3"]) -> Float[Array, "3 3"]:
    """Rodrigues' formula R = I + (sin θ/θ)[ω]× + ((1 − cos θ)/θ²)[ω]×²."""
    theta_sq, small, safe_sq, theta = _theta_sq_and_safe(w)
    a = jnp.where(small, 1.0 - theta_sq / 6.0, jnp.sin(theta) / theta)
    b = jnp.where(small, 0.5 - theta_sq / 24.0, (1.0 - jnp.cos(theta)) / safe_sq)
    K = hat(w)
    return jnp.eye(3, dtype=w.dtype) + a * K + b * (K @ K)


def left_jacobian(w: Float[Array, "3"]) -> Float[Array, "3 3"]:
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
    K = hat(w)
    return jnp.eye(3, dtype=w.dtype) + b * K + c * (K @ K)


def quat_from_rotvec(w: Float[Array, "3"]) -> Float[Array, "4"]:
    theta_sq, small, _, theta = _theta_sq_and_safe(w)
    half = 0.5 * theta
    real = jnp.where(small, 1.0 - theta_sq / 8.0, jnp.cos(half))
    s = jnp.where(small, 0.5 - theta_sq / 48.0, jnp.sin(half) / theta)
    return jnp.concatenate([real[None], s * w])


def rotvec_from_quat(q: Float[Array, "4"]) -> Float[Array, "3"]:
    """The rotation vector of angle in [0, π]; stable near 0 and near π (atan2)."""
    q = jnp.where(q[0] < 0, -q, q)  # pick the cover with angle ≤ π
    w, v = q[0], q[1:]
    n_sq = jnp.sum(v * v)
    small = n_sq < _small_angle_threshold(q.dtype)
    safe_n = jnp.sqrt(jnp.where(small, jnp.ones_like(n_sq), n_sq))
    safe_w = jnp.where(small, w, jnp.ones_like(w))
    scale = jnp.where(
        small,
        2.0 / safe_w - (2.0 / 3.0) * n_sq / safe_w**3,
        2.0 * jnp.arctan2(safe_n, w) / safe_n,
    )
    return scale * v


def quat_mul(p: Float[Array, "4"], q: Float[Array, "4"]) -> Float[Array, "4"]:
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


def compose_rotvec(left: Float[Array, "3"], right: Float[Array, "3"]) -> Float[Array, "3"]:
    """log(exp(left) · exp(right)), the rotation vector of the product."""
    return rotvec_from_quat(quat_mul(quat_from_rotvec(left), quat_from_rotvec(right)))


def log(R: Float[Array, "3 3"]) -> Float[Array, "3"]:
    """The rotation vector of a rotation matrix (via a quaternion, Shepperd's method)."""
    tr = jnp.trace(R)
    cands = jnp.stack(
        [
            jnp.stack([1 + tr, R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]),
            jnp.stack(
                [
                    R[2, 1] - R[1, 2],
                    1 + 2 * R[0, 0] - tr,
                    R[0, 1] + R[1, 0],
                    R[0, 2] + R[2, 0],
                ]
            ),
            jnp.stack(
                [
                    R[0, 2] - R[2, 0],
                    R[0, 1] + R[1, 0],
                    1 + 2 * R[1, 1] - tr,
                    R[1, 2] + R[2, 1],
                ]
            ),
            jnp.stack(
                [
                    R[1, 0] - R[0, 1],
                    R[0, 2] + R[2, 0],
                    R[1, 2] + R[2, 1],
                    1 + 2 * R[2, 2] - tr,
                ]
            ),
        ]
    )
    k = jnp.argmax(jnp.stack([tr, R[0, 0], R[1, 1], R[2, 2]]))
    q = cands[k]
    return rotvec_from_quat(q / jnp.linalg.norm(q))
