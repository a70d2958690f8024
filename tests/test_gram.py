"""The lanes-last 3×3 Gram matrix and its Jacobi eigen-decomposition, against NumPy's
LAPACK (float64): eigenvalues, orthonormal eigenvectors, and J's singular values; the
pseudo-inverse and SDLS directions built on them, against the same formulas written
from NumPy's SVD."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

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


def _random_columns(seed, lanes=300):
    rng = np.random.default_rng(seed)
    C = rng.normal(size=(3, 3, 3, lanes))
    C[:, 2, :, :60] = 0.0  # rank-deficient lanes (unused slots)
    C[:, :, 2, 60:120] *= 1e-6  # a nearly flat Jacobian: one singular value dropped
    e = rng.normal(size=(3, lanes))
    return C, e


def test_pseudo_inverse_direction_is_numpys_pinv():
    """PseudoInverse.direction (JJᵀ's Jacobi eigenpairs, combined as a reduction) against
    NumPy's SVD-based pinv with the same relative cut, lane by lane."""
    from jaxik import PseudoInverse

    C, e = _random_columns(12)
    dq = np.asarray(PseudoInverse(rcond=0.01).direction(jnp.asarray(C), jnp.asarray(e), None))
    for b in range(C.shape[-1]):
        J = C[..., b].reshape(9, 3).T  # column (joint, slot) = C[joint, slot, :]
        ref = np.linalg.pinv(J, rcond=0.01) @ e[:, b]
        np.testing.assert_allclose(dq[..., b].reshape(9), ref, atol=1e-9 * (1 + abs(ref).max()))


def test_sdls_direction_is_buss_and_kims_from_the_svd():
    """SDLS's direction against Buss & Kim's formula written from NumPy's SVD: per
    singular triplet φᵢ = (uᵢᵀe/σᵢ) vᵢ clipped to γᵢ = min(1, 1/Mᵢ)·γ_max, Mᵢ =
    σᵢ⁻¹ Σⱼ |vⱼᵢ| ‖Jⱼ‖, summed (the final γ_max clamp is the step cap, not here)."""
    from jaxik import SelectivelyDampedLeastSquares

    C, e = _random_columns(13)
    sdls = SelectivelyDampedLeastSquares()
    dq = np.asarray(sdls.direction(jnp.asarray(C), jnp.asarray(e), None))
    for b in range(C.shape[-1]):
        J = C[..., b].reshape(9, 3).T
        U, S, Vt = np.linalg.svd(J, full_matrices=False)
        norms = np.linalg.norm(J, axis=0)
        ref = np.zeros(9)
        for i in range(3):
            if not (S[i] > sdls.rcond * S[0] and S[i] ** 2 > 16 * np.finfo(float).eps * S[0] ** 2):
                continue
            phi = (U[:, i] @ e[:, b] / S[i]) * Vt[i]
            M = np.sum(np.abs(Vt[i]) * norms) / S[i]
            gamma = min(1.0, 1.0 / M) * sdls.max_step
            ref += phi * min(1.0, gamma / np.abs(phi).max())
        np.testing.assert_allclose(dq[..., b].reshape(9), ref, atol=1e-9 * (1 + abs(ref).max()))


def test_a_float32_gram_matrix_at_a_fold_still_gives_a_step():
    """JJᵀ of a 3×3 J with singular values (1, d, d), d ∈ [1e-3, 5e-3] (the z-y-y arm's
    elbow folded at its limit), in float32: `damped_solve` against NumPy's float64 solve
    of the same float32 matrix. Its pivots are resolved (error ≲ eps/d² ≤ 0.06 of the
    step); the adjugate it replaced cancelled its determinant (~d⁴, from terms ~d²) to
    ≤ 0 on most of these lanes and returned no step."""
    from jaxik._solver._gram import damped_solve

    rng = np.random.default_rng(16)
    lanes = 400
    d = rng.uniform(1e-3, 5e-3, lanes)
    C = np.empty((3, 1, 3, lanes))
    for b in range(lanes):
        U, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        V, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        C[:, 0, :, b] = (U @ np.diag([1.0, d[b], d[b]]) @ V.T).T  # column j = J[:, j]
    C32 = jnp.asarray(C, jnp.float32)
    e = rng.normal(size=(3, lanes)) * 1e-4
    lam2 = np.float32(0.1) * np.sum(e * e, axis=0)  # LM's damping at that error
    e32, lam32 = jnp.asarray(e, jnp.float32), jnp.asarray(lam2, jnp.float32)
    x = np.asarray(damped_solve(gram(C32), e32, lam32))
    G = np.einsum("jskb,jslb->klb", np.asarray(C32, np.float64), np.asarray(C32, np.float64))
    for b in range(lanes):
        ref = np.linalg.solve(G[:, :, b] + lam2[b] * np.eye(3), e[:, b])
        assert np.linalg.norm(x[:, b] - ref) <= 0.1 * np.linalg.norm(ref), (b, d[b])


def test_six_by_six_eigh_and_cholesky_match_lapack():
    """A pose goal's 6×6 Gram matrix (7 joints, 21 slots): the Jacobi eigenpairs (a loop
    of sweeps) and the unrolled Cholesky solve, against NumPy."""
    from jaxik._solver._gram import spd_solve

    rng = np.random.default_rng(14)
    lanes = 200
    C = rng.normal(size=(7, 3, 6, lanes))
    C[:, 1:] = 0.0  # hinges: one slot each
    C[:5, :, :, :50] = 0.0  # two joints: rank 2 of 6
    C[:, :, 3:, 50:100] *= 1e-5  # orientation rows nearly flat
    A = gram(jnp.asarray(C))
    w, U = eigh(A)
    w = np.stack([np.asarray(x) for x in w])
    U = np.array([[np.asarray(U[i][k]) for k in range(6)] for i in range(6)])
    lam2 = 0.3
    damped = [[A[r][s] + lam2 if r == s else A[r][s] for s in range(6)] for r in range(6)]
    e = rng.normal(size=(6, lanes))
    x = np.asarray(spd_solve(damped, jnp.asarray(e)))
    for b in range(lanes):
        J = C[..., b].reshape(21, 6).T
        G = J @ J.T
        ref = np.linalg.eigvalsh(G)
        np.testing.assert_allclose(np.sort(w[:, b]), ref, rtol=0, atol=1e-12 * ref.max())
        np.testing.assert_allclose(U[:, :, b].T @ U[:, :, b], np.eye(6), atol=1e-12)
        np.testing.assert_allclose(G @ U[:, :, b], U[:, :, b] * w[:, b], atol=1e-11 * ref.max())
        ref_x = np.linalg.solve(G + lam2 * np.eye(6), e[:, b])
        np.testing.assert_allclose(x[:, b], ref_x, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("k", [15, 30])
def test_a_skeletons_large_systems_are_arrays_and_agree_with_numpy(k):
    """A skeleton's 15 rows (5 position effectors; `spd_solve` a column at a time over
    the lanes) and 30 (5 pose effectors; LAPACK's per lane): `gram` as one array,
    `eigh` by LAPACK and `spd_solve`, per lane, against NumPy; a singular lane and a
    lane with a NaN entry get x = 0."""
    from jaxik._solver._gram import BY_COLUMNS, UNROLLED, add_diagonal, spd_solve

    rng = np.random.default_rng(15)
    lanes = 40
    assert k > UNROLLED and (k <= BY_COLUMNS) == (k == 15)
    C = rng.normal(size=(20, 3, k, lanes))
    A = gram(jnp.asarray(C))
    w, U = eigh(A)
    assert not isinstance(A, list) and A.shape == (k, k, lanes)
    damped = add_diagonal(A, 0.2)
    e = rng.normal(size=(k, lanes))
    x = np.asarray(spd_solve(damped, jnp.asarray(e)))
    for b in range(lanes):
        J = C[..., b].reshape(60, k).T
        G = J @ J.T
        np.testing.assert_allclose(np.asarray(A[3][7])[b], G[3, 7], rtol=1e-12)
        np.testing.assert_allclose(
            np.sort([float(v[b]) for v in w]), np.linalg.eigvalsh(G), rtol=1e-10
        )
        Ub = np.array([[float(U[i][j][b]) for j in range(k)] for i in range(k)])
        np.testing.assert_allclose(G @ Ub, Ub * np.array([float(v[b]) for v in w]), atol=1e-9)
        np.testing.assert_allclose(
            x[:, b], np.linalg.solve(G + 0.2 * np.eye(k), e[:, b]), rtol=1e-9
        )
    singular = jnp.zeros((k, k, 3)).at[:, :, 1].set(jnp.eye(k))
    singular = singular.at[:, :, 2].set(jnp.eye(k)).at[k - 1, k - 2, 2].set(jnp.nan)
    x = np.asarray(spd_solve(singular, jnp.ones((k, 3))))
    np.testing.assert_array_equal(x[:, 0], np.zeros(k))  # no pivot: no step
    np.testing.assert_allclose(x[:, 1], np.ones(k))
    np.testing.assert_array_equal(x[:, 2], np.zeros(k))  # a NaN: no step


def test_a_trees_products_add_only_its_non_zero_blocks_and_match_the_dense_ones():
    """`_columns`: the humanoid's sparsity from its topology (a joint moves the rows of
    the effectors below it), and JJᵀ, Jᵀv and Jz computed block by block from it,
    against NumPy's dense products of the same columns with the other blocks zero — and
    a value planted in a block no joint moves changes none of them."""
    import jaxik as jk
    from jaxik._kinematics import tree
    from jaxik._solver._base import transpose_times
    from jaxik._solver._columns import Columns, sparsity, times

    view = tree(jk.humanoid())
    moves = sparsity(view)
    assert moves is not None
    names = jk.humanoid().joint_names
    ends = [names[j] for j in view.effector_joints]  # the joint each effector hangs from
    assert ends == ["head", "l_wrist", "r_wrist", "l_ankle", "r_ankle"]
    expect = {"pelvis": (0, 1, 2, 3, 4), "chest": (0, 1, 2), "neck": (0,), "l_elbow": (1,),
              "r_shoulder": (2,), "l_knee": (3,), "r_hip": (4,)}  # fmt: skip
    for joint, effectors in expect.items():  # by hand, from the humanoid's drawing
        assert moves[names.index(joint)] == effectors
    rng = np.random.default_rng(16)
    n, K, lanes = len(moves), 5, 7
    for r in (3, 6):  # position rows, pose rows
        dense = rng.normal(size=(n, 3, K * r, lanes))
        for i, m in enumerate(moves):
            for k in range(K):
                if k not in m:
                    dense[i, :, k * r : (k + 1) * r] = 0.0
        planted = dense.copy()
        planted[names.index("l_knee"), :, 0:r] = 5.0  # the head's rows: no knee moves them
        C = Columns.pack(jnp.asarray(planted), moves)  # only the blocks a joint moves kept
        assert C.values.shape == (30, 3, r, lanes) and C.shape == dense.shape
        np.testing.assert_array_equal(np.asarray(C.dense), dense)
        v = rng.normal(size=(K * r, lanes))
        z = rng.normal(size=(n, 3, lanes))
        A = np.asarray(gram(C))
        Jtv = np.asarray(transpose_times(C, jnp.asarray(v)))
        Jz = np.asarray(times(C, jnp.asarray(z)))
        for b in range(lanes):
            J = dense[..., b].reshape(n * 3, K * r).T
            np.testing.assert_allclose(A[..., b], J @ J.T, rtol=1e-12, atol=1e-12)
            close = dict(rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(Jtv[..., b].reshape(-1), J.T @ v[:, b], **close)
            np.testing.assert_allclose(Jz[:, b], J @ z[..., b].reshape(-1), **close)
    chain = tree(jk.Arm.from_code("BHB"))
    assert sparsity(chain) is None  # a chain: every joint moves its one effector


def test_a_trees_packed_columns_are_the_dense_columns_non_zero_blocks():
    """`_jacobian.columns` given a tree's sparsity builds its non-zero blocks alone, in
    `_columns.blocks` order: the same values as the dense columns' blocks (position and
    weighted pose rows), at a random in-limit pose of the humanoid."""
    import jaxik as jk
    from jaxik._jacobian import columns
    from jaxik._kinematics import chain, tree
    from jaxik._solver._columns import blocks, sparsity

    sk = jk.humanoid()
    view = tree(sk)
    moves = sparsity(view)
    q = jk.random_pose(jax.random.key(3), sk)
    ps, Rs = jax.jit(chain)(view, q)
    for weight in (None, jnp.asarray(0.7)):
        dense = np.asarray(columns(view, ps, Rs, None, weight))
        packed = np.asarray(columns(view, ps, Rs, None, weight, None, moves))
        r = dense.shape[2] // 5
        assert packed.shape == (len(blocks(moves)), 3, r)
        for b, (i, k) in enumerate(blocks(moves)):
            np.testing.assert_array_equal(packed[b], dense[i, :, k * r : (k + 1) * r])
        assert np.abs(dense).sum() == pytest.approx(np.abs(packed).sum(), rel=1e-12)
