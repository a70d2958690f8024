"""The joint limits' public face: `project`, `within_limits` and the unconstrained
reparameterisation for one checked arm, q flat (n_dof,) or padded (n, 3) in and the same
layout out. The maths is the kernel's (`_limits`), which the solvers call lanes-last;
here each is compiled once per model structure (run op by op, a humanoid's projection
is hundreds of dispatched ops)."""

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from . import _limits
from ._arm import Arm
from ._dispatch import compiled
from ._kinematics import pose_input


@compiled
def _mapped(arm: Arm, q: Float[Array, "n 3"], fn, flat: bool) -> Float[Array, "..."]:
    """``fn`` (a `_limits` map of padded poses) of q, returned flat if q was."""
    out = fn(arm, q)
    return arm.to_flat(out) if flat else out


def _flat(arm: Arm, q) -> bool:
    return jnp.shape(q) != (arm.n_joints, 3)


def project(arm: Arm, q: Float[Array, "..."]) -> Float[Array, "..."]:
    """The nearest point of the limit set to q (per joint: box clip; ball: radial scale,
    or the nearest point in swing–twist coordinates), in q's layout."""
    return _mapped(arm, pose_input(arm, q), fn=_limits.project, flat=_flat(arm, q))


_within = compiled(_limits.within_limits)


def within_limits(arm: Arm, q: Float[Array, "..."], slack: float = 0.0) -> Bool[Array, ""]:
    """True when q (flat or padded) lies in the limit set, to ``slack``."""
    qp = pose_input(arm, q)
    host = isinstance(qp, np.ndarray) and not isinstance(slack, jax.core.Tracer)
    return _within(arm, qp, (np if host else jnp).asarray(slack, qp.dtype))


def to_unconstrained(arm: Arm, q: Float[Array, "..."]) -> Float[Array, "..."]:
    """u with `from_unconstrained`(u) = q, after pulling q strictly inside the limits;
    in q's layout."""
    return _mapped(arm, pose_input(arm, q), fn=_limits.to_unconstrained, flat=_flat(arm, q))


def from_unconstrained(arm: Arm, u: Float[Array, "..."]) -> Float[Array, "..."]:
    """u ↦ q inside the limits (a smooth bijection onto the open limit set), in u's
    layout (a flat u has one entry per degree of freedom, as q)."""
    return _mapped(arm, pose_input(arm, u), fn=_limits.from_unconstrained, flat=_flat(arm, u))
