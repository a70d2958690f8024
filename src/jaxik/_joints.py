"""The joint types, as the integers `Arm.joint_types` holds (types are data), and how a
kernel function reads a joint's type: as data (`jnp.where` between the types' formulas),
or as a Python int where the arm's code fixes it, so that a coded arm — a hinge chain,
every URDF chain — traces only its own joints' formulas (`joint_type`, `pick`)."""

import jax.numpy as jnp

HINGE, PRISMATIC, BALL = 0, 1, 2
#: Each type's letter in an arm code, in type order: ``CODE[t]`` is type t's.
CODE = "HPB"
LETTERS = {c: t for t, c in enumerate(CODE)}
#: The entries of a joint's type in the flat joint vector q (a ball's rotation vector: 3).
DOF = {HINGE: 1, PRISMATIC: 1, BALL: 3}


def static_types(code: str | None) -> tuple[int, ...] | None:
    """The joint types a code fixes (static), or None for a stacked batch (no code)."""
    return None if code is None else tuple(LETTERS[c] for c in code)


def may_have_balls(code: str | None) -> bool:
    """Whether an arm with this code (None: a stacked batch, any types) may have a ball."""
    return code is None or "B" in code


def joint_type(arm, i: int):
    """Joint i's type: a Python int when ``arm.code`` fixes it, else the array entry
    (one per lane for a lanes-last batch)."""
    types = static_types(arm.code)
    return arm.joint_types[i] if types is None else types[i]


def pick(cond, a, b):
    """``jnp.where(cond, a, b)``, or ``a`` or ``b`` itself when cond is a Python bool (a
    comparison of a static `joint_type`): the other branch is then never computed (XLA
    removes what nothing reads). ``None`` stands for zero (a term that is absent)."""
    if isinstance(cond, bool):
        return a if cond else b
    return jnp.where(cond, 0.0 if a is None else a, 0.0 if b is None else b)
