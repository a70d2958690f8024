"""The lanes-last 3×3 Gram matrix and its Jacobi eigen-decomposition, against NumPy's
LAPACK (float64): eigenvalues, orthonormal eigenvectors, and J's singular values."""

import jax.numpy as jnp
import numpy as np

from jaxik._solver._gram import eigh, gram, resolved


def test_eigh_matches_lapack_on_gram_matrices_of_random_jacobians():
    rng = np.random.default_rng(11)
    n, lanes = 3, 500
    C = rng.normal(size=(n, 3, 3, lanes))
    C[:, 2, :, :100] = 0.0  # rank-deficient lanes (unused slots)
    C[:, :, 2, 100:200] *= 1e-6  # a nearly flat Jacobian
    w, U = eigh(gram(jnp.asarray(C)))
    w = np.stack([np.asarray(x) for x in w])  # (3, lanes)
    U = np.array([[np.asarray(U[i][k]) for k in range(3)] for i in range(3)])  # (3, 3, lanes)
    J = C.reshape(n * 3, 3, lanes)  # rows: the joint slots; J = J_rows.T
    for b in range(lanes):
        Jb = J[:, :, b].T  # (3, m)
        ref = np.linalg.eigvalsh(Jb @ Jb.T)
        np.testing.assert_allclose(np.sort(w[:, b]), ref, rtol=0, atol=1e-12 * ref.max())
        np.testing.assert_allclose(U[:, :, b].T @ U[:, :, b], np.eye(3), atol=1e-12)
        A = Jb @ Jb.T
        np.testing.assert_allclose(A @ U[:, :, b], U[:, :, b] * w[:, b], atol=1e-11 * ref.max())
        s = np.linalg.svd(Jb, compute_uv=False)
        keep = np.asarray([np.asarray(k)[b] for k in resolved([jnp.asarray(x) for x in w], 0.01)])
        assert keep.sum() == (s > 0.01 * s[0]).sum()
