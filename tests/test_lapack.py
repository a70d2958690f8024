"""No LAPACK call in a step is big enough for jaxlib 0.10 to split it over the thread
pool (the split that deadlocked two CPU devices in one process): every call's batch ×
jaxlib's flop estimate stays below its threshold, read off the lowered program, for the
skeleton's Cholesky (above `_gram.BY_COLUMNS` rows) and eigen-solves and CCD's 3×3 SVDs
at a full chunk of lanes."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxik._solver import _aim, _gram

_CALL = re.compile(r"custom_call @(lapack_\w+)\(.*\} : \(([^)]*)\) ->")
_TENSOR = re.compile(r"tensor<([0-9x]+)x[a-z]+\d+>")


def _cost(target: str, shapes: list[list[int]]) -> int:
    """jaxlib 0.10's flop estimate for one matrix (jaxlib/cpu/lapack_kernels.cc; a
    triangular solve's is its right-hand side's rows² × columns, for a left solve)."""
    kind = target[len("lapack_") + 1 : -len("_ffi")]
    m, n = shapes[1 if kind == "trsm" else 0][-2:]
    return {
        "potrf": n**3 // 3,
        "trsm": m * n * m,
        "syevd": 5 * n**3,
        "gesdd": 10 * m * n * min(m, n),
        "getrf": m * n * min(m, n),
    }[kind]


def _calls(fn, *args) -> list[tuple[str, int, int]]:
    """(target, batch, cost a matrix) for every LAPACK call in ``fn``'s program."""
    text = jax.jit(fn).lower(*args).as_text()
    found = []
    for line in text.splitlines():
        match = _CALL.search(line)
        if match:
            shapes = [[int(d) for d in t.split("x")] for t in _TENSOR.findall(match.group(2))]
            batch = int(np.prod(shapes[0][:-2]))
            found.append((match.group(1), batch, _cost(match.group(1), shapes)))
    return found


@pytest.mark.parametrize("k", [15, 30])
def test_skeleton_solves_call_lapack_in_unsplit_blocks(k):
    lanes = 4096
    A = jnp.ones((k, k, lanes), jnp.float32)
    b = jnp.ones((k, lanes), jnp.float32)
    calls = _calls(_gram.spd_solve, A, b) + _calls(lambda A: _gram.eigh(A)[0][0], A)
    cholesky = {"lapack_spotrf_ffi", "lapack_strsm_ffi"}
    if k <= _gram.BY_COLUMNS:  # solved a column at a time over the lanes, no LAPACK
        assert {c[0] for c in calls} == {"lapack_ssyevd_ffi"}
    else:
        assert {c[0] for c in calls} >= cholesky | {"lapack_ssyevd_ffi"}
    for target, batch, cost in calls:
        assert batch * cost < 200_000, (target, batch, cost)
    # …and all lanes still solved: blocks, not a truncated batch
    rng = np.random.default_rng(k)
    C = rng.normal(size=(8, 3, k, 300))
    A = _gram.add_diagonal(_gram.gram(jnp.asarray(C)), 0.5)
    e = rng.normal(size=(k, 300))
    x = np.asarray(_gram.spd_solve(A, jnp.asarray(e)))
    for lane in (0, 177, 299):
        J = C[..., lane].reshape(24, k).T
        ref = np.linalg.solve(J @ J.T + 0.5 * np.eye(k), e[:, lane])
        np.testing.assert_allclose(x[:, lane], ref, rtol=1e-9)


def test_ccds_kabsch_calls_lapack_in_unsplit_blocks():
    lanes = 16384
    v = [jnp.ones((3, lanes)), jnp.ones((3, lanes)).at[1].set(2.0)]
    calls = _calls(lambda v0, v1: _aim._kabsch([v0, v1], [v1, v0], [1.0, 1.0]), *v)
    assert [c[0] for c in calls if c[0].endswith("gesdd_ffi")]
    for target, batch, cost in calls:
        assert batch * cost < 200_000, (target, batch, cost)
