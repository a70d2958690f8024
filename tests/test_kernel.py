"""`_kernel.one_kernel`: a one-lane loop emitted by XLA:CPU as one kernel — the same
values as the plain loop, under jit and vmap; programs its emitter cannot write (a
LAPACK call, a dot, a sort, a callback, a scatter of several updates) left as they
were, as is every program with ``JAXIK_NO_ONE_KERNEL`` set."""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import numpy_effector
from jaxik._kernel import emittable, one_kernel


def _loop(x):
    """Newton's iteration for √2 from each entry of x, with a cond and a one-update
    scatter inside; over 1 kB a step, so that XLA's own pass does not hoist it."""

    def body(c):
        k, y, hist = c
        y = jax.lax.cond(y[0] > 0, lambda y: 0.5 * (y + 2.0 / y), lambda y: -y, y)
        return k + 1, y, hist.at[jnp.minimum(k, 7)].set(y[0])

    return jax.lax.while_loop(lambda c: c[0] < 6, body, (0, x, jnp.zeros(8, x.dtype)))


def _jaxpr(fn, *args):
    return jax.make_jaxpr(fn)(*args).jaxpr


def test_what_the_one_kernel_emitter_can_write():
    x, a = jnp.ones(3), jnp.eye(3) * 2.0
    assert emittable(_jaxpr(_loop, x))
    assert not emittable(_jaxpr(lambda a: jnp.linalg.cholesky(a), a))  # LAPACK
    assert not emittable(_jaxpr(lambda x: jnp.sort(x), x))
    assert not emittable(_jaxpr(lambda a: a @ a, a))  # XLA:CPU hands dots to YNNPACK
    assert not emittable(_jaxpr(lambda x: jnp.zeros(4).at[jnp.array([0, 2])].add(x[:2]), x))
    assert emittable(_jaxpr(lambda x: jnp.zeros(4).at[jnp.array([2])].add(x[:1]), x))

    def printed(x):
        jax.debug.print("{}", x)
        return x

    assert not emittable(_jaxpr(printed, x))
    summed = jax.make_jaxpr(lambda x: jax.lax.psum(x, "i"), axis_env=[("i", 2)])(x)
    assert not emittable(summed.jaxpr)  # a collective
    # inside a loop's body too
    assert not emittable(_jaxpr(lambda x: jax.lax.fori_loop(0, 2, lambda i, y: jnp.sort(y), x), x))


X = jnp.linspace(0.5, 3.0, 200)  # 1.6 kB


def test_one_kernel_gives_the_plain_values_under_jit_and_vmap():
    x = X
    plain = jax.jit(_loop)
    want = plain(x)
    assert "xla_cpu_small_call" not in plain.lower(x).compile().as_text()
    fused = jax.jit(lambda x: one_kernel(_loop, x))
    got = fused(x)
    for w, g in zip(want, got, strict=True):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-15)
    assert np.abs(np.asarray(got[1]) - np.sqrt(2.0)).max() < 1e-12
    text = fused.lower(x).compile().as_text()
    if jax.default_backend() == "cpu":  # the call that XLA:CPU emits as one kernel
        assert re.search(r'call\(.*xla_cpu_small_call="true"', text)
    xs = jnp.stack([x, 2 * x, x + 1])  # batched: the plain loop (its scatter has 3 updates)
    batched = jax.jit(jax.vmap(lambda x: one_kernel(_loop, x)))(xs)
    np.testing.assert_allclose(np.asarray(batched[1]), np.asarray(jax.vmap(_loop)(xs)[1]))


def test_one_kernel_leaves_a_program_it_cannot_emit_as_it_was(monkeypatch):
    a = jnp.eye(3) * 4.0 + 0.5

    def factor(a):
        return jax.lax.fori_loop(0, 2, lambda i, m: jnp.linalg.cholesky(m) @ jnp.eye(3) + m, a)

    fused = jax.jit(lambda a: one_kernel(factor, a))
    np.testing.assert_allclose(np.asarray(fused(a)), np.asarray(jax.jit(factor)(a)))
    assert "xla_cpu_small_call" not in fused.lower(a).compile().as_text()
    # nor any program with the environment's switch set
    monkeypatch.setenv("JAXIK_NO_ONE_KERNEL", "1")
    plain = jax.jit(lambda x: one_kernel(_loop, x))
    assert "xla_cpu_small_call" not in plain.lower(X).compile().as_text()
    np.testing.assert_allclose(np.asarray(plain(X)[1]), np.asarray(jax.jit(_loop)(X)[1]))


@pytest.mark.parametrize("solver", ["lm", "ccd"])
def test_one_goal_solves_with_the_one_kernel_loop_agree_with_a_batch(solver):
    # jk.solve runs one lane (one kernel on CPU); solve_batch of 3 goals the plain
    # loops: the same converged poses, scored by the NumPy FK of tests/helpers
    arm = jk.Arm.from_code("BHH")
    goals, _ = jk.reachable_goals(jax.random.key(23), arm, 3)
    batch = jk.solve_batch(arm, goals, solver=solver)
    for i, g in enumerate(goals):
        one = jk.solve(arm, g, solver=solver)
        assert bool(one.converged) and bool(batch.converged[i])
        q = np.asarray(arm.to_padded(one.q))
        assert np.linalg.norm(numpy_effector(arm, q) - np.asarray(g)) <= jk.DEFAULT_TOL
        np.testing.assert_allclose(q, np.asarray(batch.q[i]), atol=1e-6)
    lanes = jax.jit(jax.vmap(lambda g: jk.solve(arm, g, solver=solver).q))(goals)
    flat = jax.vmap(arm.to_flat)(batch.q)
    np.testing.assert_allclose(np.asarray(lanes), np.asarray(flat), atol=1e-6)
