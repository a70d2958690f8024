import math

import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings, strategies as st

import jaxik as jk

PI = math.pi


def test_hand_worked_poses():
    cases = [
        ("HHH", [PI / 2, 0, 0], [-3, 0, 0]),
        ("HHH", [0, PI / 2, 0], [-2, 1, 0]),
        ("HHH", [0, 0, -PI / 2], [1, 2, 0]),
        ("PHH", [0.3, 0, 0], [0, 3.3, 0]),
        ("PPP", [0.1, 0.2, 0.3], [0, 3.6, 0]),
        ("HPH", [PI / 2, 0.5, 0], [-3.5, 0, 0]),
        ("BHH", [PI / 2, 0, 0, 0, 0], [0, 0, 3]),  # rotate +y onto +z about x
        ("BHH", [0, 0, PI / 2, 0, 0], [-3, 0, 0]),  # same as HHH's first hinge
        ("HBH", [0, 0, PI / 2, 0, 0], [0, 3, 0]),  # twist about the link: no move
        ("HHB", [0, 0, -PI / 2, 0, 0], [0, 2, -1]),  # last link tipped toward −z
        ("HHB", [0, 0, 0, 0, -PI / 2], [1, 2, 0]),  # ω about z: a hinge again
        ("HBH", [0, PI / 2, 0, 0, 0], [0, 1, 2]),  # ω about x: links 2–3 onto +z
    ]
    for code, q, expected in cases:
        arm = jk.Arm.from_code(code)
        np.testing.assert_allclose(jk.end_effector(arm, jnp.asarray(q)), expected, atol=1e-12)


def test_forward_positions_and_shapes():
    arm = jk.Arm.from_code("HHH", lengths=[1.0, 2.0, 0.5])
    P = jk.forward(arm, jnp.asarray([PI / 2, -PI / 2, 0.0]))
    assert P.shape == (4, 3)
    np.testing.assert_allclose(P, [[0, 0, 0], [-1, 0, 0], [-1, 2, 0], [-1, 2.5, 0]], atol=1e-12)
    np.testing.assert_allclose(P[-1], jk.end_effector(arm, jnp.asarray([PI / 2, -PI / 2, 0.0])))


codes = st.text(alphabet="HPB", min_size=1, max_size=8)


@st.composite
def arm_and_pose(draw, with_prismatic=False):
    code = draw(codes)
    if with_prismatic:  # put a P at a drawn position: every example has one
        i = draw(st.integers(0, len(code) - 1))
        code = code[:i] + "P" + code[i + 1 :]
    n = len(code)
    lengths = draw(st.lists(st.floats(0.2, 2.0), min_size=n, max_size=n))
    seed = draw(st.integers(0, 2**31 - 1))
    arm = jk.Arm.from_code(code, lengths=lengths)
    return arm, jk.random_pose(jax.random.key(seed), arm)


@settings(max_examples=40, deadline=None)
@given(arm_and_pose())
def test_rotations_are_orthonormal(ap):
    arm, q = ap
    fr = jk.frames(arm, q)
    R = np.asarray(fr.rotations)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    assert np.isfinite(np.asarray(fr.positions)).all()


@settings(max_examples=40, deadline=None)
@given(arm_and_pose(with_prismatic=True), st.floats(-0.4, 0.4))
def test_prismatic_extension_adds_exactly_its_length(ap, delta):
    arm, q = ap
    code = arm.code
    assert "P" in code
    for i in [i for i, c in enumerate(code) if c == "P"]:
        q2 = q.at[i, 0].add(delta)
        P1, P2 = jk.forward(arm, q), jk.forward(arm, q2)
        R = jk.frames(arm, q).rotations[i + 1]
        shift = np.asarray(R @ arm.axes[i]) * delta
        np.testing.assert_allclose(P2[: i + 1], P1[: i + 1], atol=1e-12)  # before: unmoved
        np.testing.assert_allclose(
            P2[i + 1 :] - P1[i + 1 :], np.broadcast_to(shift, P1[i + 1 :].shape), atol=1e-12
        )
        np.testing.assert_allclose(np.linalg.norm(P2[-1] - P1[-1]), abs(delta), atol=1e-12)


@settings(max_examples=10, deadline=None)
@given(
    st.lists(st.text(alphabet="HPB", min_size=4, max_size=4), min_size=4, max_size=4),
    st.integers(0, 1000),
)
def test_mixed_code_batch_equals_per_arm(code_list, seed):
    rng = np.random.default_rng(seed)
    arms = [jk.Arm.from_code(c, lengths=rng.uniform(0.5, 1.5, 4).tolist()) for c in code_list]
    poses = [jk.random_pose(jax.random.key(seed + i), a) for i, a in enumerate(arms)]
    batch = jk.stack_arms(arms)
    P = jax.jit(jax.vmap(jk.forward))(batch, jnp.stack(poses))
    J = jax.jit(jax.vmap(lambda a, q: jk.jacobian(a, q, "analytic")))(batch, jnp.stack(poses))
    for i, (a, q) in enumerate(zip(arms, poses, strict=True)):
        np.testing.assert_allclose(P[i], jk.forward(a, q), atol=1e-12)
        np.testing.assert_allclose(J[i], jk.jacobian(a, q, "analytic"), atol=1e-12)


def test_one_compilation_covers_all_27_codes():
    traces = []

    @jax.jit
    def fk_and_jac(arms, q):
        traces.append(1)
        ee = jax.vmap(jk.end_effector)(arms, q)
        Ja = jax.vmap(lambda a, x: jk.jacobian(a, x, "autodiff"))(arms, q)
        Jn = jax.vmap(lambda a, x: jk.jacobian(a, x, "analytic"))(arms, q)
        return ee, Ja, Jn

    arms, _, labels = jk.mixed_batch(jax.random.key(0), jk.all_codes(), 4, random_lengths=True)
    q = jax.vmap(jk.random_pose)(jax.random.split(jax.random.key(1), len(labels)), arms)
    ee, Ja, Jn = fk_and_jac(arms, q)
    arms2, _, _ = jk.mixed_batch(jax.random.key(5), jk.all_codes()[::-1], 4, random_lengths=True)
    fk_and_jac(arms2, q)
    assert len(traces) == 1
    assert ee.shape == (108, 3) and Ja.shape == (108, 3, 9)
    # spot-check one member against its own arm
    a0 = jk.Arm.from_code(labels[50], lengths=np.asarray(arms.links[50, :, 1]).tolist())
    np.testing.assert_allclose(ee[50], jk.end_effector(a0, q[50]), atol=1e-12)


def test_float32_arm_stays_float32():
    arm = jk.Arm.from_code("BPH", dtype=jnp.float32)
    q = jk.random_pose(jax.random.key(0), arm)
    assert q.dtype == jnp.float32
    assert jk.forward(arm, q).dtype == jnp.float32
    assert jk.jacobian(arm, q, "autodiff").dtype == jnp.float32
    assert jk.jacobian(arm, q, "analytic").dtype == jnp.float32
    arm64 = jk.Arm.from_code("BPH")
    np.testing.assert_allclose(
        jk.forward(arm, q), jk.forward(arm64, q.astype(jnp.float64)), atol=1e-5
    )


def test_each_new_arm_object_is_its_own_whatever_the_kept_leaves():
    # the public calls keep each model object's leaves (`_dispatch.kept_leaves`): arms
    # made and dropped in turn (ids reused) still answer with their own lengths, judged
    # by the NumPy FK
    from helpers import numpy_effector

    rng = np.random.default_rng()
    q = np.asarray([0.4, -0.9, 1.3])
    for _ in range(12):
        arm = jk.Arm.from_code("HHH", lengths=rng.uniform(0.2, 2.0, 3).tolist())
        np.testing.assert_allclose(
            jk.end_effector(arm, q), numpy_effector(arm, arm.to_padded(q)), atol=1e-12
        )
        del arm


def test_a_freed_model_leaves_nothing_kept():
    # the tables keyed by ids (`_dispatch._KEPT`, `_solve._PAIRS`, `_arm._CHECKED`) let
    # go of a model's leaves and checks when the model is freed, not at their size bound
    import gc

    from jaxik import _arm, _dispatch, _solve

    arm = jk.Arm.from_code("HHH", lengths=[0.7, 1.1, 0.9])
    goal = np.asarray(jk.end_effector(arm, np.asarray([0.4, -0.9, 1.3])))
    assert jk.solve(arm, goal).converged
    paired = lambda i: any(k[0] == i for k in _solve._PAIRS)  # noqa: E731
    i = id(arm)
    assert i in _dispatch._KEPT and paired(i) and i in _arm._CHECKED
    held = lambda i: i in _dispatch._KEPT or paired(i) or i in _arm._CHECKED  # noqa: E731
    del arm
    gc.collect()
    assert not held(i)
