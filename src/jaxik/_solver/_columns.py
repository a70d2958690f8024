"""A Jacobian given by its columns (n joints, s slots, k rows, …lanes) with the static
sparsity of a tree: joint i moves only the rows of the effectors below it
(`_kinematics.ancestors`), so the products a step is made of — JJᵀ (`sparse_gram`),
Jᵀv and Jz — add only the blocks that can be non-zero, decided from the topology when
the step is traced. Only those blocks are built and kept (`Columns`, packed): the
humanoid's 5 effectors × 20 joints have 30 of their 100. A chain (every joint moves its
one effector) has no sparsity: there every product is the dense one, the same
operations as an arm always ran.

The blocks are added, not reduced or contracted: on XLA's CPU backend a contraction
over these short axes with the lanes last is handed to a dot library after moving the
lanes to the front, and a reduction over a 3-long axis is several times slower than a
loop fusion of the same adds (docs/performance.md)."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .._kinematics import Lanes, ancestors


class Columns(eqx.Module):
    """J's columns. For a chain (``moves`` None) ``values`` is the dense (n, s, k, …)
    array. For a tree it holds only the blocks that can be non-zero (`blocks`): (b, s, r,
    …), block b joint i's s slots for effector k's r rows (3, or 6 for a pose goal); the
    zeros of the other effectors' rows are never built (`dense` builds them, for a
    custom rule or an indexing). ``shape`` is the dense one either way."""

    values: Float[Array, "n s k ..."] | Float[Array, "b s r ..."]
    #: per joint, the effectors whose rows it moves (static; None: every row)
    moves: tuple[tuple[int, ...], ...] | None = eqx.field(static=True, default=None)

    @classmethod
    def pack(cls, dense: Float[Array, "n s k ..."], moves) -> "Columns":
        """Columns from the dense array (its blocks taken, for a tree)."""
        if moves is None:
            return cls(dense, None)
        K = effectors(moves)
        r = dense.shape[2] // K
        return cls(jnp.stack([dense[i, :, k * r : (k + 1) * r] for i, k in blocks(moves)]), moves)

    @property
    def shape(self) -> tuple[int, ...]:
        if self.moves is None:
            return self.values.shape
        v = self.values
        return (len(self.moves), v.shape[1], effectors(self.moves) * v.shape[2]) + v.shape[3:]

    @property
    def dense(self) -> Float[Array, "n s k ..."]:
        """The (n, s, k, …) columns, zero where a joint does not move an effector."""
        if self.moves is None:
            return self.values
        v, K = self.values, effectors(self.moves)
        zero = jnp.zeros(v.shape[1:], v.dtype)
        index = block_index(self.moves)
        rows = [
            jnp.concatenate([v[index[i, k]] if (i, k) in index else zero for k in range(K)], 1)
            for i in range(len(self.moves))
        ]
        return jnp.stack(rows)

    def __getitem__(self, index):
        return self.dense[index]

    def zero_where(self, mask: Bool[Array, "n s ..."]) -> "Columns":
        """These columns with joint i's slot s zeroed where ``mask[i, s]``."""
        if self.moves is not None:  # each block's joint's mask (a static gather)
            mask = mask[block_joints(self.moves)]
        return Columns(jnp.where(mask[:, :, None], 0.0, self.values), self.moves)


def sparsity(arm: Lanes) -> tuple[tuple[int, ...], ...] | None:
    """Per joint, the effectors below it (the rows it can move), or None where every
    joint moves every effector (a chain)."""
    K = len(arm.effector_joints)
    above = [ancestors(arm.parents, j) for j in arm.effector_joints]
    moves = tuple(tuple(k for k in range(K) if i in above[k]) for i in range(len(arm.parents)))
    return None if all(len(m) == K for m in moves) else moves


def blocks(moves: tuple) -> tuple[tuple[int, int], ...]:
    """The (joint, effector) pairs whose block of J can be non-zero, joint by joint:
    the order of a tree's packed `Columns`."""
    return tuple((i, k) for i, m in enumerate(moves) for k in m)


def block_index(moves: tuple) -> dict[tuple[int, int], int]:
    """Each (joint, effector) pair's packed block."""
    return {ik: b for b, ik in enumerate(blocks(moves))}


def block_joints(moves: tuple) -> np.ndarray:
    """Each packed block's joint."""
    return np.asarray([i for i, _ in blocks(moves)], np.int32)


def effectors(moves: tuple) -> int:
    """The effectors K (every one hangs from a joint, which moves it)."""
    return 1 + max(k for m in moves for k in m)


def parts(C) -> tuple[Array, tuple | None]:
    """(values, moves) of `Columns` (a tree's packed), or of a plain array (dense)."""
    return (C.values, C.moves) if isinstance(C, Columns) else (C, None)


def sparse_gram(values: Float[Array, "b s r ..."], moves: tuple) -> Float[Array, "k k ..."]:
    """JJᵀ of packed columns as one (k, k, …) array, each r×r block of effectors (a, b)
    the sum over the joints that move both, slot by slot."""
    K, r = effectors(moves), values.shape[2]
    index = block_index(moves)
    zero = jnp.zeros((r, r) + values.shape[3:], values.dtype)
    grid: list[list] = [[zero] * K for _ in range(K)]
    for a in range(K):
        for b in range(a, K):
            total = None
            for i, m in enumerate(moves):
                if a not in m or b not in m:
                    continue
                ca, cb = values[index[i, a]], values[index[i, b]]
                for s in range(values.shape[1]):
                    term = ca[s][:, None] * cb[s][None]
                    total = term if total is None else total + term
            if total is not None:
                grid[a][b] = total
                grid[b][a] = jnp.swapaxes(total, 0, 1)
    return jnp.concatenate([jnp.concatenate(row, axis=1) for row in grid], axis=0)


def sparse_transpose_times(
    values: Float[Array, "b s r ..."], moves: tuple, v: Float[Array, "k ..."]
) -> Float[Array, "n s ..."]:
    """Jᵀv of packed columns: joint i's slots from the rows it moves only."""
    r = values.shape[2]
    index = block_index(moves)
    out = []
    for i, m in enumerate(moves):
        total = jnp.zeros(values.shape[1:2] + v.shape[1:], values.dtype)
        for k in m:
            for row in range(r):
                total = total + values[index[i, k], :, row] * v[k * r + row]
        out.append(total)
    return jnp.stack(out)


def times(C, z: Float[Array, "n s ..."]) -> Float[Array, "k ..."]:
    """Jz for a joint step z in the columns' slot layout: (k, …)."""
    values, moves = parts(C)
    if moves is None:
        return jnp.sum(values * z[:, :, None], axis=(0, 1))
    K, r = effectors(moves), values.shape[2]
    index = block_index(moves)
    rows = []
    for k in range(K):
        total = jnp.zeros((r,) + z.shape[2:], values.dtype)
        for i, m in enumerate(moves):
            if k in m:
                for s in range(values.shape[1]):
                    total = total + values[index[i, k], s] * z[i, s]
        rows.append(total)
    return jnp.concatenate(rows)
