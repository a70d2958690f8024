"""The joint limits' public face: `project`, `within_limits` and the unconstrained
reparameterisation for one checked arm, q flat (n_dof,) or padded (n, 3) in and the same
layout out. The maths is the kernel's (`_limits`), which the solvers call lanes-last."""

import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from . import _limits
from ._arm import Arm
from ._kinematics import pose_input


def _as_given(arm: Arm, q, padded: Float[Array, "n 3"]) -> Float[Array, "..."]:
    return padded if jnp.shape(q) == padded.shape else arm.to_flat(padded)


def project(arm: Arm, q: Float[Array, "..."]) -> Float[Array, "..."]:
    """The nearest point of the limit set to q (per joint: box clip; ball: radial scale,
    or the nearest point in swing–twist coordinates), in q's layout."""
    return _as_given(arm, q, _limits.project(arm, pose_input(arm, q)))


def within_limits(arm: Arm, q: Float[Array, "..."], slack: float = 0.0) -> Bool[Array, ""]:
    """True when q (flat or padded) lies in the limit set, to ``slack``."""
    return _limits.within_limits(arm, pose_input(arm, q), slack)


def to_unconstrained(arm: Arm, q: Float[Array, "..."]) -> Float[Array, "..."]:
    """u with `from_unconstrained`(u) = q, after pulling q strictly inside the limits;
    in q's layout."""
    return _as_given(arm, q, _limits.to_unconstrained(arm, pose_input(arm, q)))


def from_unconstrained(arm: Arm, u: Float[Array, "..."]) -> Float[Array, "..."]:
    """u ↦ q inside the limits (a smooth bijection onto the open limit set), in u's
    layout (a flat u has one entry per degree of freedom, as q)."""
    return _as_given(arm, u, _limits.from_unconstrained(arm, pose_input(arm, u)))
