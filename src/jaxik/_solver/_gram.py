"""The 3×3 Gram matrix JJᵀ of a position Jacobian, lanes-last, and its eigen-decomposition:
the small symmetric solves every differential step is made of (DLS and LM solve with it,
the pseudo-inverse and SDLS take J's singular triplets from it), elementwise over the
batch instead of one LAPACK call per lane.

J's singular values are σₖ = √wₖ for the eigenvalues wₖ of JJᵀ, its left singular vectors
the eigenvectors uₖ, its right ones vₖ = Jᵀuₖ/σₖ. Squaring J squares its condition
number: a σₖ below about √eps·σ_max is not resolved (`resolved`).
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

_SWEEPS = 4  # cyclic Jacobi on 3×3 converges quadratically: at rounding in float64 after 4


def gram(C: Float[Array, "n 3 3 ..."]) -> list[list[Float[Array, "..."]]]:
    """JJᵀ for J given by its columns C (n, 3 slots, 3, …), as a nested 3×3 list.
    The entries are reductions: XLA keeps a reduction a fusion of its own, while a chain
    of adds is fused into (and recomputed in) each of its uses — measured 3.5× slower per
    step once the damping depends on e (LM)."""
    cols = C.reshape((-1,) + C.shape[2:])  # (m, 3, …)

    def entry(r, s):
        return jnp.sum(cols[:, r] * cols[:, s], axis=0)

    a, b, c, d, f, g = entry(0, 0), entry(0, 1), entry(0, 2), entry(1, 1), entry(1, 2), entry(2, 2)
    return [[a, b, c], [b, d, f], [c, f, g]]


def eigh(A: list[list[Float[Array, "..."]]]):
    """Eigenvalues w (3 entries) and eigenvectors U (U[i][k]: component i of vector k) of
    a symmetric 3×3 A, by cyclic Jacobi rotations, elementwise over the trailing axes."""
    A = [row[:] for row in A]
    U = [[jnp.ones_like(A[0][0]) if i == k else jnp.zeros_like(A[0][0]) for k in range(3)]
         for i in range(3)]  # fmt: skip
    for _ in range(_SWEEPS):
        for p, q in ((0, 1), (0, 2), (1, 2)):
            apq = A[p][q]
            zero = apq == 0
            theta = (A[q][q] - A[p][p]) / jnp.where(zero, 1.0, 2 * apq)
            t = jnp.sign(theta) / (jnp.abs(theta) + jnp.sqrt(theta * theta + 1))
            t = jnp.where(zero, 0.0, jnp.where(theta == 0, 1.0, t))
            c = 1 / jnp.sqrt(t * t + 1)
            s = t * c
            r = 3 - p - q  # the third index
            arp, arq = A[r][p], A[r][q]
            A[p][p], A[q][q] = A[p][p] - t * apq, A[q][q] + t * apq
            A[p][q] = A[q][p] = jnp.zeros_like(apq)
            A[r][p] = A[p][r] = c * arp - s * arq
            A[r][q] = A[q][r] = s * arp + c * arq
            for i in range(3):
                up, uq = U[i][p], U[i][q]
                U[i][p], U[i][q] = c * up - s * uq, s * up + c * uq
    return [A[k][k] for k in range(3)], U


def combine(
    U: list[list[Float[Array, "..."]]], coef: list[Float[Array, "..."]]
) -> Float[Array, "3 ..."]:
    """Σₖ coefₖ uₖ, the eigenvectors weighted, summed as a reduction over k: XLA keeps a
    reduction a fusion of its own, so the Jacobi rotations are computed once, where a
    sum of adds would be inlined into (and the rotations recomputed in) every use of the
    result — measured 3.8× slower per pseudo-inverse step."""
    terms = [jnp.stack([coef[k] * U[i][k] for i in range(3)]) for k in range(3)]
    return jnp.sum(jnp.stack(terms), axis=0)


def resolved(w: list[Float[Array, "..."]], rcond: float) -> list[Float[Array, "..."]]:
    """Which singular values σₖ = √wₖ count: σₖ > rcond·σ_max, and above what JJᵀ's
    rounding resolves (wₖ > 16·eps·w_max)."""
    w_max = jnp.maximum(jnp.maximum(w[0], w[1]), w[2])
    cut = jnp.maximum(rcond * rcond, 16 * jnp.finfo(w_max.dtype).eps) * w_max
    return [(wk > cut) & (wk > 0) for wk in w]
