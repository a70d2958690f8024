"""Random problems: poses uniform within the limits, reachable goals, random arms.

Where a limit is switched off, hinge angles are drawn from [−π, π], prismatic
extensions from [−0.5, 0.5] and ball rotations from |ω| ≤ π. A ball joint with
swing–twist limits gets its link's direction uniform on the cone's cap and its twist
uniform on its range.
"""

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int, PRNGKeyArray

from ._arm import BALL, HINGE, AbstractModel, Arm, checked, concat_arms, stack_arms
from ._dispatch import compiled
from ._kinematics import Lanes, end_effector
from ._limits import (
    from_swing_twist,
    project,
    rest_axis,
    slot_dot,
    slot_norm,
    swing_twist_limited,
)


def pose_from_draws(
    arm: "AbstractModel | Lanes",
    u: Float[Array, "n 3 ..."],
    d: Float[Array, "n 3 ..."],
    r: Float[Array, "n ..."],
) -> Float[Array, "n 3 ..."]:
    """The kernel of `random_pose`: uniform draws ``u`` ∈ [0, 1) mapped onto each slot's
    box, a normal draw ``d`` (the direction) and a uniform ``r`` (the radius, cube-root
    for a uniform density in the ball) onto each ball joint's |ω| ≤ θmax. One pose or
    lanes-last (draws of shape (n, 3, 1) serve every lane)."""
    hinge = (arm.joint_types == HINGE)[:, None]
    off = jnp.where(hinge, jnp.pi, 0.5).astype(u.dtype)
    lo = jnp.where(jnp.isfinite(arm.lower), arm.lower, -off)
    hi = jnp.where(jnp.isfinite(arm.upper), arm.upper, off)
    box = lo + u * (hi - lo)
    direction = d / slot_norm(d)[:, None]
    radius = jnp.minimum(arm.ball_limit, jnp.pi) * r ** (1.0 / 3.0)
    angle = direction * radius[:, None]
    if arm.has_swing_twist:
        angle = jnp.where(swing_twist_limited(arm)[:, None], _swing_twist_pose(arm, u, d), angle)
    ball = angle
    return jnp.where((arm.joint_types == BALL)[:, None], ball, box)


def _swing_twist_pose(arm: "AbstractModel | Lanes", u, d):
    """A rotation with swing–twist limits, from the draws: the link's direction uniform
    on the cone's cap (cos σ uniform on [cos σmax, 1], the swing axis the normal draw's
    part ⟂ a, which is uniform round a) and the twist uniform on its range."""
    a = rest_axis(arm)
    smax = jnp.where(jnp.isfinite(arm.swing_limit), arm.swing_limit, jnp.pi)
    cos_sigma = 1.0 - u[:, 0] * (1.0 - jnp.cos(smax))
    sigma = jnp.arccos(jnp.clip(cos_sigma, -1.0, 1.0))
    perp = d - slot_dot(d, a)[:, None] * a
    perp = perp / jnp.maximum(slot_norm(perp), jnp.finfo(d.dtype).tiny)[:, None]
    lo = jnp.where(jnp.isfinite(arm.twist_lower), arm.twist_lower, -jnp.pi)
    hi = jnp.where(jnp.isfinite(arm.twist_upper), arm.twist_upper, jnp.pi)
    tau = lo + u[:, 2] * (hi - lo)
    return project(arm, from_swing_twist(arm, sigma[:, None] * perp, tau))


def draws(key: PRNGKeyArray, n: int, dtype, lanes: tuple[int, ...] = ()):
    """The random numbers `pose_from_draws` maps (fixed by ``key``)."""
    k_box, k_dir, k_rad = jax.random.split(key, 3)
    return (
        jax.random.uniform(k_box, (n, 3) + lanes, dtype),
        jax.random.normal(k_dir, (n, 3) + lanes, dtype),
        jax.random.uniform(k_rad, (n,) + lanes, dtype),
    )


def _mix(x: Array) -> Array:
    """lowbias32 (C. Wellons' hash prospector): a bijection of uint32 whose every output
    bit flips with probability ~1/2 for any flipped input bit."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def counter_draws(
    seed: int, r: Int[Array, ""], copy: Int[Array, " W"], salt: Float[Array, "m W"], n: int, dtype
):
    """`draws` for the driver's restart poses, lanes last (W): the same distributions,
    from a counter-based hash of (seed, round ``r``, the lane's ``copy``, the bits of its
    ``salt`` — the driver passes the lane's goal, so that each lane gets draws of its
    own that depend on nothing else — and the entry). Not `jax.random`: its threefry
    rounds and the normal's inverse erf cost ~1 s of every compile (docs/performance.md),
    this ~10 integer ops an entry in one fusion. The uniforms are 24-bit (float32) or
    32-bit (float64) grids in [0, 1); the normals are Box–Muller's."""
    word = _mix(jnp.uint32((seed ^ (seed >> 32)) & 0xFFFFFFFF) ^ jnp.uint32(0x9E3779B9))
    prefix = _mix(_mix(word ^ jnp.asarray(r).astype(jnp.uint32)) ^ copy.astype(jnp.uint32))
    words = jax.lax.bitcast_convert_type(salt, jnp.uint32)  # float64: (m, W, 2)
    words = jnp.moveaxis(words, -1, 0) if words.ndim > salt.ndim else words
    for w in words.reshape((-1,) + salt.shape[-1:]):
        prefix = _mix(prefix ^ w)
    entry = jnp.arange(n * 8, dtype=jnp.uint32).reshape(n, 8, 1)
    bits = _mix(prefix ^ (entry * jnp.uint32(0x85EBCA6B)))  # (n, 8, W)
    if jnp.dtype(dtype) == jnp.float32:
        u = (bits >> 8).astype(dtype) * (1.0 / (1 << 24))
    else:
        u = bits.astype(dtype) * (1.0 / (1 << 32))
    # Box–Muller on two pairs of uniforms: four normals, of which three are used
    radius = jnp.sqrt(-2.0 * jnp.log1p(-u[:, 3:5]))
    angle = (2 * jnp.pi) * u[:, 5:7]
    d = jnp.concatenate([radius * jnp.cos(angle), radius[:, :1] * jnp.sin(angle[:, :1])], 1)
    return u[:, :3], d, u[:, 7]


#: `draws` compiled once per (joints, dtype), whatever the model: `jax.random`'s part of
#: a compile is most of it (`counter_draws`), and many arms share a joint count
_draws = jax.jit(draws, static_argnums=(1, 2, 3))
#: `pose_from_draws` compiled once per model structure (`_dispatch.compiled`)
_pose_from_draws = compiled(pose_from_draws)


def random_pose(key: PRNGKeyArray, arm: AbstractModel) -> Float[Array, "n 3"]:
    """A padded pose drawn uniformly from the limit box (ball: uniform in |ω| ≤ θmax) of
    an arm or a skeleton."""
    checked(arm)
    return _pose_from_draws(arm, *_draws(key, arm.n_joints, arm.dtype))


def reachable_goals(
    key: PRNGKeyArray, arm: Arm, count: int
) -> tuple[Float[Array, "count 3"], Float[Array, "count n 3"]]:
    """``count`` goals E(q) of random in-limit poses q (returned too, padded)."""
    if count < 1:
        raise ValueError(f"count must be ≥ 1, got {count}")
    keys = jax.random.split(key, count)
    poses = jax.vmap(random_pose, in_axes=(0, None))(keys, arm)
    goals = jax.vmap(end_effector, in_axes=(None, 0))(arm, poses)
    return goals, poses


def mixed_batch(
    key: PRNGKeyArray,
    codes: Sequence[str],
    per_code: int,
    *,
    random_lengths: bool = False,
    dtype=None,
) -> tuple[Arm, Float[Array, "batch 3"], list[str]]:
    """A stacked arm batch with ``per_code`` reachable goals for each code.

    Returns (arms, goals, code of each row). With ``random_lengths`` each row gets link
    lengths drawn from [0.5, 1.5].
    """
    rows: list[Arm] = []
    labels: list[str] = []
    goals = []
    rng = np.random.default_rng(np.asarray(jax.random.key_data(key)).ravel()[-1])
    for c_idx, code in enumerate(codes):
        base = Arm.from_code(code, dtype=dtype)
        if random_lengths:
            lens = rng.uniform(0.5, 1.5, size=(per_code, len(code)))
            arms_c = [
                Arm.from_code(code, lengths=lens[j].tolist(), dtype=dtype) for j in range(per_code)
            ]
            stacked = stack_arms(arms_c)
        else:
            stacked = stack_arms([base])
            stacked = jax.tree_util.tree_map(
                lambda x: jnp.broadcast_to(x, (per_code,) + x.shape[1:]), stacked
            )
        k = jax.random.fold_in(key, c_idx)
        keys = jax.random.split(k, per_code)
        poses = jax.vmap(random_pose)(keys, stacked)
        goals.append(jax.vmap(end_effector)(stacked, poses))
        rows.append(stacked)
        labels.extend([code] * per_code)
    arms = concat_arms(rows)
    return arms, jnp.concatenate(goals), labels
