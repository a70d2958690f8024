"""The Gram matrix JJᵀ of a Jacobian (3×3 for a position goal, 6×6 for a pose goal),
lanes-last, and its eigen-decomposition:
the small symmetric solves every differential step is made of (DLS and LM solve with it,
the pseudo-inverse and SDLS take J's singular triplets from it), elementwise over the
batch instead of one LAPACK call per lane.

J's singular values are σₖ = √wₖ for the eigenvalues wₖ of JJᵀ, its left singular vectors
the eigenvectors uₖ, its right ones vₖ = Jᵀuₖ/σₖ. Squaring J squares its condition
number: a σₖ below about √eps·σ_max is not resolved (`resolved`).
"""

import functools

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._lapack import blocked
from ._columns import Columns, parts, sparse_gram

# cyclic Jacobi converges quadratically: at rounding in float64 after 4 sweeps on 3×3,
# after 7 on 6×6 (tests/test_gram.py checks both against LAPACK)
_SWEEPS = {3: 4, 6: 7}
#: Above this size (a skeleton's several effectors: 3k or 6k rows) JJᵀ is one array
#: (k, k, …), not a nested list of entries, factored column by column (`spd_solve`) or
#: by LAPACK per lane (`eigh`): an unrolled 15×15 Cholesky or 30×30 Jacobi sweep is
#: thousands of scalar ops, slow to compile, and a list of 225 entries as many slices
#: (docs/skeleton.md).
UNROLLED = 6
#: Up to this size an array JJᵀ's Cholesky runs lanes-last, a column at a time
#: (`_cholesky_by_columns`); above it LAPACK's per lane, which was the faster at 30
#: rows and the slower at 9 to 27 (docs/performance.md).
BY_COLUMNS = 27


def gram(C: "Float[Array, 'n 3 k ...'] | Columns"):
    """JJᵀ for J given by its columns C (n, 3 slots, k, …, or `Columns`), as a nested
    k×k list (``A[r][s]`` a lane array), or above `UNROLLED` rows one (k, k, …) array
    (indexed the same way): a tree's by its non-zero blocks (`sparse_gram`). The
    entries are reductions, read by many ops (`_so3`'s rule)."""
    values, moves = parts(C)
    k = C.shape[2]
    if k > UNROLLED and moves is not None:
        return sparse_gram(values, moves)
    C = C.dense if isinstance(C, Columns) else C  # a small tree's few zeros: kept dense
    cols = C.reshape((-1,) + C.shape[2:])  # (m, k, …)
    if k > UNROLLED:  # one contraction
        return jnp.einsum("mr...,ms...->rs...", cols, cols)
    A: list[list] = [[None] * k for _ in range(k)]
    for r in range(k):
        for s in range(r, k):
            A[r][s] = A[s][r] = jnp.sum(cols[:, r] * cols[:, s], axis=0)
    return A


def _sweep(k: int, A: list, U: list) -> tuple[list, list]:
    """One cyclic sweep of Jacobi rotations over every pair (p, q)."""
    A = [row[:] for row in A]
    U = [row[:] for row in U]
    for p in range(k):
        for q in range(p + 1, k):
            apq = A[p][q]
            zero = apq == 0
            theta = (A[q][q] - A[p][p]) / jnp.where(zero, 1.0, 2 * apq)
            t = jnp.sign(theta) / (jnp.abs(theta) + jnp.sqrt(theta * theta + 1))
            t = jnp.where(zero, 0.0, jnp.where(theta == 0, 1.0, t))
            c = 1 / jnp.sqrt(t * t + 1)
            s = t * c
            A[p][p], A[q][q] = A[p][p] - t * apq, A[q][q] + t * apq
            A[p][q] = A[q][p] = jnp.zeros_like(apq)
            for r in range(k):
                if r in (p, q):
                    continue
                arp, arq = A[r][p], A[r][q]
                A[r][p] = A[p][r] = c * arp - s * arq
                A[r][q] = A[q][r] = s * arp + c * arq
            for i in range(k):
                up, uq = U[i][p], U[i][q]
                U[i][p], U[i][q] = c * up - s * uq, s * up + c * uq
    return A, U


def eigh(A):
    """Eigenvalues w (k entries) and eigenvectors U (U[i][j]: component i of vector j)
    of a symmetric k×k A, by cyclic Jacobi rotations, elementwise over the trailing
    axes. The 3×3 sweeps are unrolled (fused into one kernel); larger ones run as a
    loop of sweeps, whose body compiles once (unrolled, a 6×6 took minutes to
    compile)."""
    k = len(A)
    if not isinstance(A, list):  # above `UNROLLED`: LAPACK's, per lane
        w, V = _lanes_first(lambda a: jnp.linalg.eigh(a), 5 * k**3, A)  # V[..., i, j]
        return [w[..., j] for j in range(k)], [[V[..., i, j] for j in range(k)] for i in range(k)]
    U = [[jnp.ones_like(A[0][0]) if i == j else jnp.zeros_like(A[0][0]) for j in range(k)]
         for i in range(k)]  # fmt: skip
    sweeps = _SWEEPS.get(k, 8)
    if k == 3:
        for _ in range(sweeps):
            A, U = _sweep(k, A, U)
    else:
        A, U = jax.lax.fori_loop(0, sweeps, lambda _, c: _sweep(k, *c), (A, U))
    return [A[j][j] for j in range(k)], U


def add_diagonal(A, d: Float[Array, "..."]):
    """A + d·I, in A's form (a nested list, or an array above `UNROLLED`)."""
    k = len(A)
    if not isinstance(A, list):
        return A + jnp.eye(k, dtype=A.dtype).reshape((k, k) + (1,) * (A.ndim - 2)) * d
    return [[A[r][s] + d if r == s else A[r][s] for s in range(k)] for r in range(k)]


def spd_solve(A, b: Float[Array, "k ..."]):
    """x = A⁻¹b for a symmetric positive-definite k×k A (Cholesky, elementwise over the
    trailing axes: unrolled up to `UNROLLED`, a column at a time up to `BY_COLUMNS`,
    LAPACK's per lane above); x = 0 where a pivot is not positive."""
    k = len(A)
    if not isinstance(A, list) and k <= BY_COLUMNS:
        return _cholesky_by_columns(A, b)
    ok = jnp.ones(b.shape[1:], bool)
    if not isinstance(A, list):  # one LAPACK factorisation per lane
        sol = _lanes_first(_cholesky_solve, max(k**3 // 3, k * k), A, b)
        good = jnp.all(jnp.isfinite(sol), axis=-1)
        return jnp.moveaxis(jnp.where(good[..., None], sol, 0.0), -1, 0)
    # each pivot's reciprocal once (r[j] = 1/L[j][j]), then products: the only
    # expensive ops are the k square roots' reciprocals, fewer fusion boundaries than a
    # division per entry (`_so3`'s rule: an expensive op read by many is not recomputed)
    L: list[list] = [[None] * k for _ in range(k)]
    r: list = [None] * k
    for j in range(k):
        d = A[j][j] - sum((L[j][p] * L[j][p] for p in range(j)), jnp.zeros_like(A[j][j]))
        ok = ok & (d > 0)
        r[j] = jax.lax.rsqrt(jnp.where(d > 0, d, 1.0))
        for i in range(j + 1, k):
            off = A[i][j] - sum((L[i][p] * L[j][p] for p in range(j)), jnp.zeros_like(A[i][j]))
            L[i][j] = off * r[j]
    y: list = []
    for i in range(k):  # L y = b
        y.append((b[i] - sum((L[i][p] * y[p] for p in range(i)), jnp.zeros_like(b[i]))) * r[i])
    x: list = [None] * k
    for i in reversed(range(k)):  # Lᵀ x = y
        rest = sum((L[p][i] * x[p] for p in range(i + 1, k)), jnp.zeros_like(b[i]))
        x[i] = (y[i] - rest) * r[i]
    return jnp.where(ok, jnp.stack(x), 0.0)


def _cholesky_by_columns(A: Float[Array, "k k ..."], b: Float[Array, "k ..."]):
    """`spd_solve` of an array A, lanes-last: L's column j is
    (A[j:, j] − Σ_{p<j} L[j:, p]·L[j, p]) / L[j, j], one op over the column's rows (not
    one per entry, nor LAPACK's call per lane with the lanes moved first), then
    L y = b and Lᵀ x = y. x = 0 in a lane where a pivot is not positive or x is not
    finite, as from LAPACK."""
    k = A.shape[0]
    cols: list = []  # cols[j]: L[j:, j]
    positive: list = []
    for j in range(k):
        v = A[j:, j]
        for p in range(j):
            v = v - cols[p][j - p :] * cols[p][j - p]
        good = v[0] > 0
        root = jnp.sqrt(jnp.where(good, v[0], 1.0))
        positive.append(good)
        cols.append(v / root)
    y, rest = [], b  # rest: b less what the unknowns found so far account for
    for i in range(k):
        y.append(rest[0] / cols[i][0])
        if i + 1 < k:
            rest = rest[1:] - cols[i][1:] * y[i]
    x: list = [None] * k
    for i in reversed(range(k)):
        t = y[i]
        for p in range(i + 1, k):
            t = t - cols[i][p - i] * x[p]
        x[i] = t / cols[i][0]
    sol = jnp.stack(x)
    ok = jnp.all(jnp.stack(positive), axis=0) & jnp.all(jnp.isfinite(sol), axis=0)
    return jnp.where(ok, sol, 0.0)


def _cholesky_solve(a: Float[Array, "b k k"], r: Float[Array, "b k"]) -> Float[Array, "b k"]:
    """A⁻¹r per matrix, by LAPACK's Cholesky factorisation and triangular solves (A is
    symmetric by construction: not symmetrised again, a pass over every matrix saved)."""
    factor = jax.lax.linalg.cholesky(a, symmetrize_input=False)
    return jax.scipy.linalg.cho_solve((factor, True), r[..., None])[..., 0]


def _lanes_first(fn, cost: int, A, *rest):
    """``fn`` on the lanes-last (k, k, …) ``A`` (and (k, …) ``rest``) as a batch of
    matrices, lanes first and flat, in `blocked` calls; the results keep lanes first
    ((…, k) and (…, k, k))."""
    k, lanes = A.shape[0], A.shape[2:]
    flat = jnp.moveaxis(A.reshape(k, k, -1), -1, 0)
    others = [jnp.moveaxis(x.reshape(k, -1), -1, 0) for x in rest]
    out = blocked(fn, cost, flat, *others)
    return jax.tree_util.tree_map(lambda x: x.reshape(lanes + x.shape[1:]), out)


def damped_solve(
    A: list[list[Float[Array, "..."]]], e: Float[Array, "k ..."], lam2: Float[Array, "..."]
) -> Float[Array, "k ..."]:
    """x = (A + λ²I)⁻¹ e for a Gram matrix A = JJᵀ (`gram`): symmetric positive
    definite for λ² > 0, solved by `spd_solve` (a lane whose pivot is not positive gets
    x = 0, no step). Not by the adjugate: near a fold its determinant is a sum of terms
    each far larger than it, and in float32 it cancelled to ≤ 0 (no step) where the
    factorisation's pivots are still well resolved."""
    return spd_solve(add_diagonal(A, lam2), e)


def combine(
    U: list[list[Float[Array, "..."]]], coef: list[Float[Array, "..."]]
) -> Float[Array, "3 ..."]:
    """Σₖ coefₖ uₖ, the eigenvectors weighted, summed as a reduction over k, so that the
    Jacobi rotations are computed once, not in every use of the result (`_so3`'s rule)."""
    k = len(U)
    terms = [jnp.stack([coef[j] * U[i][j] for i in range(k)]) for j in range(k)]
    return jnp.sum(jnp.stack(terms), axis=0)


def resolved(w: list[Float[Array, "..."]], rcond: float) -> list[Float[Array, "..."]]:
    """Which singular values σₖ = √wₖ count: σₖ > rcond·σ_max, and above what JJᵀ's
    rounding resolves (wₖ > 16·eps·w_max)."""
    w_max = functools.reduce(jnp.maximum, w)
    cut = jnp.maximum(rcond * rcond, 16 * jnp.finfo(w_max.dtype).eps) * w_max
    return [(wk > cut) & (wk > 0) for wk in w]
