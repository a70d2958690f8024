"""The driver's restart draws (`_sample.counter_draws`): their distributions, their
independence across lanes, copies and rounds, and what they depend on."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxik._sample import counter_draws

LANES = 4000


def draws(dtype, seed=0, r=1, copy=None, salt=None, n=2):
    rng = np.random.default_rng(5)
    salt = rng.normal(size=(3, LANES)) if salt is None else salt
    copy = np.ones(LANES, np.int32) if copy is None else copy
    out = counter_draws(seed, jnp.int32(r), jnp.asarray(copy), jnp.asarray(salt, dtype), n, dtype)
    return [np.asarray(x, np.float64) for x in out]


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_the_uniforms_are_uniform_and_the_normals_normal(dtype):
    u, d, r = draws(dtype)
    assert u.shape == (2, 3, LANES) and d.shape == (2, 3, LANES) and r.shape == (2, LANES)
    for x in (*u.reshape(6, LANES), *r):
        assert 0.0 <= x.min() and x.max() < 1.0
        counts = np.histogram(x, bins=10, range=(0.0, 1.0))[0]  # 400 expected a bin
        assert counts.min() > 320 and counts.max() < 480, counts
    for x in d.reshape(6, LANES):  # mean 0 ± 0.016, variance 1 ± 0.022 (one σ)
        assert abs(x.mean()) < 0.08 and abs(x.var() - 1.0) < 0.11
        counts = np.histogram(x, bins=[-np.inf, -1, 0, 1, np.inf])[0] / LANES
        np.testing.assert_allclose(counts, [0.1587, 0.3413, 0.3413, 0.1587], atol=0.03)
    z = d[:, 2] / np.linalg.norm(d, axis=1)  # a direction uniform on the sphere: z uniform
    counts = np.histogram(z.ravel(), bins=10, range=(-1.0, 1.0))[0]  # 800 expected
    assert counts.min() > 680 and counts.max() < 920, counts


def test_lanes_copies_rounds_and_seeds_draw_independently():
    def flat(**kw):
        u, d, r = draws(jnp.float32, **kw)
        return np.concatenate([u.reshape(-1, LANES), d.reshape(-1, LANES), r])

    base = flat()
    others = [
        flat(copy=np.full(LANES, 2, np.int32)),
        flat(r=2),
        flat(seed=1),
        flat(seed=1 << 32),
        flat(salt=np.random.default_rng(6).normal(size=(3, LANES))),
    ]
    for other in [base, *others]:  # entries of one lane, and one entry across lanes
        corr = np.corrcoef(other)
        assert np.abs(corr - np.eye(len(corr))).max() < 0.08
    for other in others:
        corr = np.corrcoef(base, other)[: len(base), len(base) :]
        assert np.abs(corr).max() < 0.08
    shifted = np.roll(base, 1, axis=1)  # neighbouring lanes
    assert np.abs(np.corrcoef(base, shifted)[: len(base), len(base) :]).max() < 0.08


@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_a_lanes_draws_depend_on_its_salt_alone_down_to_the_last_bit(dtype):
    salt = np.random.default_rng(7).normal(size=(3, 8)).astype(dtype)
    copy = np.arange(8, dtype=np.int32)

    def lanes(s, c):
        out = counter_draws(3, jnp.int32(2), jnp.asarray(c), jnp.asarray(s), 2, dtype)
        return np.concatenate([np.asarray(x).reshape(-1, len(c)) for x in out])

    whole = lanes(salt, copy)
    np.testing.assert_array_equal(lanes(salt[:, 5:6], copy[5:6])[:, 0], whole[:, 5])
    np.testing.assert_array_equal(lanes(salt, copy), whole)  # deterministic
    nudged = salt.copy()
    nudged[2, 5] = np.nextafter(nudged[2, 5], math.inf, dtype=dtype)  # the last bit only
    moved = lanes(nudged, copy)
    assert (moved[:, 5] != whole[:, 5]).all()
    np.testing.assert_array_equal(np.delete(moved, 5, 1), np.delete(whole, 5, 1))
