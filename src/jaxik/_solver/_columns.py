"""A Jacobian given by its columns (n joints, s slots, k rows, …lanes) with the static
sparsity of a tree: joint i moves only the rows of the effectors below it
(`_kinematics.ancestors`), so the products a step is made of — JJᵀ (`sparse_gram`),
Jᵀv and Jz — add only the blocks that can be non-zero, decided from the topology when
the step is traced. A chain (every joint moves its one effector) has no sparsity: there
every product is the dense one, the same operations as an arm always ran.

The blocks are added, not reduced or contracted: on XLA's CPU backend a contraction
over these short axes with the lanes last is handed to a dot library after moving the
lanes to the front, and a reduction over a 3-long axis is several times slower than a
loop fusion of the same adds (docs/performance.md)."""

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .._kinematics import Lanes, ancestors


class Columns(eqx.Module):
    """J's columns ``values`` (n, s, k, …) and, per joint, the effectors whose rows it
    moves (``moves``, static; None: every row). Indexing reads ``values``."""

    values: Float[Array, "n s k ..."]
    moves: tuple[tuple[int, ...], ...] | None = eqx.field(static=True, default=None)

    @property
    def shape(self) -> tuple[int, ...]:
        return self.values.shape

    def __getitem__(self, index):
        return self.values[index]

    def zero_where(self, mask: Bool[Array, "n s ..."]) -> "Columns":
        """These columns with joint i's slot s zeroed where ``mask[i, s]``."""
        return Columns(jnp.where(mask[:, :, None], 0.0, self.values), self.moves)


def sparsity(arm: Lanes) -> tuple[tuple[int, ...], ...] | None:
    """Per joint, the effectors below it (the rows it can move), or None where every
    joint moves every effector (a chain)."""
    K = len(arm.effector_joints)
    above = [ancestors(arm.parents, j) for j in arm.effector_joints]
    moves = tuple(tuple(k for k in range(K) if i in above[k]) for i in range(len(arm.parents)))
    return None if all(len(m) == K for m in moves) else moves


def parts(C) -> tuple[Float[Array, "n s k ..."], tuple | None]:
    """(values, moves) of `Columns`, or of a plain array of columns (dense)."""
    return (C.values, C.moves) if isinstance(C, Columns) else (C, None)


def _block(values, i: int, k: int, r: int):
    """Joint i's columns for effector k's r rows: (s, r, …)."""
    return values[i, :, k * r : (k + 1) * r]


def _shape(values, moves: tuple) -> tuple[int, int]:
    """The effectors K (every one hangs from a joint, which moves it) and the rows r of
    each (3, or 6 for a pose goal): values has K·r rows."""
    K = 1 + max(k for m in moves for k in m)
    return K, values.shape[2] // K


def sparse_gram(values: Float[Array, "n s k ..."], moves: tuple) -> Float[Array, "k k ..."]:
    """JJᵀ as one (k, k, …) array, each r×r block of effectors (a, b) the sum over the
    joints that move both, slot by slot."""
    K, r = _shape(values, moves)
    zero = jnp.zeros((r, r) + values.shape[3:], values.dtype)
    blocks: list[list] = [[zero] * K for _ in range(K)]
    for a in range(K):
        for b in range(a, K):
            total = None
            for i, m in enumerate(moves):
                if a not in m or b not in m:
                    continue
                ca, cb = _block(values, i, a, r), _block(values, i, b, r)
                for s in range(values.shape[1]):
                    term = ca[s][:, None] * cb[s][None]
                    total = term if total is None else total + term
            if total is not None:
                blocks[a][b] = total
                blocks[b][a] = jnp.swapaxes(total, 0, 1)
    return jnp.concatenate([jnp.concatenate(row, axis=1) for row in blocks], axis=0)


def sparse_transpose_times(
    values: Float[Array, "n s k ..."], moves: tuple, v: Float[Array, "k ..."]
) -> Float[Array, "n s ..."]:
    """Jᵀv: joint i's slots from the rows it moves only."""
    _, r = _shape(values, moves)
    out = []
    for i, m in enumerate(moves):
        total = jnp.zeros(values.shape[1:2] + v.shape[1:], values.dtype)
        for k in m:
            for row in range(k * r, (k + 1) * r):
                total = total + values[i, :, row] * v[row]
        out.append(total)
    return jnp.stack(out)


def times(C, z: Float[Array, "n s ..."]) -> Float[Array, "k ..."]:
    """Jz for a joint step z in the columns' slot layout: (k, …)."""
    values, moves = parts(C)
    if moves is None:
        return jnp.sum(values * z[:, :, None], axis=(0, 1))
    K, r = _shape(values, moves)
    rows = []
    for k in range(K):
        total = jnp.zeros((r,) + z.shape[2:], values.dtype)
        for i, m in enumerate(moves):
            if k in m:
                for s in range(values.shape[1]):
                    total = total + _block(values, i, k, r)[s] * z[i, s]
        rows.append(total)
    return jnp.concatenate(rows)
