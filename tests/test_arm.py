import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import jaxik as jk
from helpers import CODES, numpy_within_limits


def test_all_27_codes_and_their_dof():
    assert len(CODES) == 27 and len(set(CODES)) == 27
    for code in CODES:
        arm = jk.Arm.from_code(code)
        assert arm.code == code
        assert arm.n_dof == sum({"H": 1, "P": 1, "B": 3}[c] for c in code)
    assert jk.Arm.from_code("bhh").code == "BHH"


def test_default_limits_are_documented_values():
    arm = jk.Arm.from_code("HPB")
    np.testing.assert_allclose(arm.lower[0, 0], -5 * math.pi / 6)
    np.testing.assert_allclose(arm.upper[1, 0], 0.5)
    np.testing.assert_allclose(arm.ball_limit[2], 2 * math.pi / 3)
    off = jk.Arm.from_code("HPB", limits=False)
    assert np.isinf(off.lower[:, 0]).all() and np.isinf(off.ball_limit).all()
    # unused slots are pinned at zero
    np.testing.assert_array_equal(arm.lower[0, 1:], 0.0)
    np.testing.assert_array_equal(arm.upper[1, 1:], 0.0)


def test_flat_padded_round_trip():
    arm = jk.Arm.from_code("BPH")
    q = jnp.arange(1.0, 6.0) / 10
    qp = arm.to_padded(q)
    assert qp.shape == (3, 3)
    np.testing.assert_array_equal(qp[0], q[:3])
    np.testing.assert_array_equal(qp[1], [q[3], 0, 0])
    np.testing.assert_array_equal(arm.to_flat(qp), q)


def test_default_pose_is_the_middle_of_each_joint_range():
    """Worked by hand: a hinge in [−0.5, 1.5] starts at 0.5, a slide in [0.1, 0.9] at
    0.5, an unbounded hinge at 0, a ball at ω = 0 — or, with twist limits [−0.2, 0.6],
    turned 0.2 rad about its link (+y)."""
    for code in CODES:
        arm = jk.Arm.from_code(code, hinge_limits=(-0.5, 1.5), prismatic_limits=(0.1, 0.9))
        want = [[0.5 if c in "HP" else 0.0, 0.0, 0.0] for c in code]
        np.testing.assert_allclose(np.asarray(arm.default_pose()), want, atol=1e-7)
        assert numpy_within_limits(arm, arm.default_pose())
    free = jk.Arm.from_code("HBH", hinge_limits=None, swing_limit=1.0, twist_limits=(-0.2, 0.6))
    want = [[0.0, 0.0, 0.0], [0.0, 0.2, 0.0], [0.0, 0.0, 0.0]]
    np.testing.assert_allclose(np.asarray(free.default_pose()), want, atol=1e-7)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(code="HXZ"), "unknown joint letter"),
        (dict(code=""), "non-empty"),
        (dict(code="HHH", hinge_limits=(1.0, -1.0)), "lower limit"),
        (dict(code="HHH", lengths=[1.0, float("nan"), 1.0]), "finite"),
        (dict(code="HHH", lengths=[1.0, 1.0]), "shape"),
        (dict(code="PPP", prismatic_limits=(float("nan"), 1.0)), "NaN"),
        (dict(code="HHH", hinge_limits=(-1.0, float("inf"))), "both sides"),
        (dict(code="BBB", ball_limit=4.0), "θmax ≤ π"),
        (dict(code="BBB", ball_limit=-1.0), "> 0"),
        (dict(code="HHH", axes=[[0, 0, 0]] * 3), "non-zero"),
    ],
)
def test_bad_construction_raises_value_error(kwargs, match):
    code = kwargs.pop("code")
    with pytest.raises(ValueError, match=match):
        jk.Arm.from_code(code, **kwargs)


def test_wrong_q_shape_raises_and_never_broadcasts():
    arm = jk.Arm.from_code("BHH")
    for bad in (jnp.zeros(4), jnp.zeros(6), jnp.zeros((5, 1)), jnp.zeros((3, 2)), jnp.zeros(())):
        with pytest.raises(ValueError, match="shape"):
            jk.forward(arm, bad)
        with pytest.raises(ValueError, match="shape"):
            jk.jacobian(arm, bad)


def test_non_finite_q_raises():
    arm = jk.Arm.from_code("HHH")
    with pytest.raises(ValueError, match="finite"):
        jk.forward(arm, jnp.asarray([0.1, jnp.nan, 0.2]))
    with pytest.raises(ValueError, match="finite"):
        jk.end_effector(arm, jnp.asarray([0.1, jnp.inf, 0.2]))


def test_stack_arms_rules():
    arms = jk.stack_arms([jk.Arm.from_code(c) for c in ("HHH", "BPB")])
    assert arms.code is None and arms.joint_types.shape == (2, 3)
    with pytest.raises(ValueError, match="one joint count"):
        jk.stack_arms([jk.Arm.from_code("HH"), jk.Arm.from_code("HHH")])
    with pytest.raises(ValueError, match="at least one"):
        jk.stack_arms([])
    one = jax.tree_util.tree_map(lambda x: x[0], arms)
    with pytest.raises(ValueError, match="padded"):
        one.to_padded(jnp.zeros(3))
    with pytest.raises(ValueError, match="stacked"):
        _ = one.n_dof


def test_projection_is_inside_a_ball_limit_in_float32_near_the_sphere():
    """Points within a few ulps of a ball limit |ω| = θmax (where two computations of
    the norm can round differently) project to an exact float64 norm ≤ θmax."""
    arm = jk.Arm.from_code("BBH", dtype=jnp.float32)
    lim = np.float64(np.asarray(arm.ball_limit)[0])
    rng = np.random.default_rng(7)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    eps = np.finfo(np.float32).eps
    radii = lim * (1 + eps * rng.integers(-8, 9, size=2000))
    q = np.zeros((2000, 3, 3), np.float32)
    q[:, 0] = (d * radii[:, None]).astype(np.float32)
    q[:, 1] = q[:, 0][::-1]
    p = np.asarray(jax.vmap(jk.project, in_axes=(None, 0))(arm, jnp.asarray(q)), np.float64)
    assert np.linalg.norm(p[:, :2], axis=-1).max() <= lim
    assert bool(
        jnp.all(jax.vmap(jk.within_limits, in_axes=(None, 0))(arm, jnp.asarray(p, jnp.float32)))
    )


def test_concat_arms_joins_batches_with_and_without_swing_twist_limits():
    plain = jk.stack_arms([jk.Arm.from_code(c) for c in ("HHH", "BPB")])
    cone = jk.Arm.from_code("BHB", swing_limit=1.0)
    both = jk.concat_arms([plain, cone])
    assert both.joint_types.shape == (3, 3) and both.has_swing_twist
    np.testing.assert_array_equal(both.swing_limit[2], cone.swing_limit)
    assert not jk.concat_arms([plain, plain]).has_swing_twist
    with pytest.raises(ValueError, match="one joint count"):
        jk.concat_arms([plain, jk.Arm.from_code("HH")])
    with pytest.raises(ValueError, match="at least one"):
        jk.concat_arms([])


# -- edits: a static fact cannot disagree with the arrays ---------------------------
_EDITED = jk.Arm.from_code("BHB")
_INF = jnp.full(3, jnp.inf)


def _swing_twist_edit(swing, twist):
    return dict(
        swing_limit=jnp.asarray([swing, jnp.inf, swing]),
        twist_lower=jnp.asarray([-twist, -jnp.inf, -twist]),
        twist_upper=jnp.asarray([twist, jnp.inf, twist]),
        ball_limit=_INF,
    )


@pytest.mark.parametrize(
    "edit, fragment",
    [
        (_swing_twist_edit(0.4, 0.3), "swing_twist_joints is (), but joint 0"),
        (dict(joint_types=jnp.asarray([0, 0, 2], jnp.int32)), "does not match joint_types"),
        (dict(joint_types=jnp.asarray([7, 0, 2], jnp.int32)), "joint_types must be 0"),
        (dict(lower=_EDITED.lower.at[1, 0].set(jnp.nan)), "must not be NaN"),
        (dict(lower=_EDITED.lower.at[1, 0].set(3.0)), "joint 1 (H): lower limit 3.0 >"),
    ],
)
def test_an_arm_edited_through_tree_at_is_refused_by_every_entry_point(edit, fragment):
    names = tuple(edit)
    arm = eqx.tree_at(lambda a: tuple(getattr(a, n) for n in names), _EDITED, tuple(edit.values()))
    q = jnp.zeros(_EDITED.n_dof)
    pattern = fragment.replace("(", r"\(").replace(")", r"\)")
    for call in (
        lambda: jk.solve(arm, jnp.array([1.0, 1.0, 0.5])),
        lambda: jk.solve_batch(arm, jnp.ones((2, 3))),
        lambda: jk.follow(arm, jnp.ones((2, 3))),
        lambda: jk.project(arm, q),
        lambda: jk.within_limits(arm, q),
        lambda: jk.forward(arm, q),
        lambda: jk.jacobian(arm, q),
    ):
        with pytest.raises(ValueError, match=pattern):
            call()


def test_replace_derives_the_static_facts_again():
    st_arm = _EDITED.replace(**_swing_twist_edit(0.4, 0.3))
    assert st_arm.has_swing_twist and st_arm.code == "BHB"
    hinges = jk.Arm.from_code("HHH")
    slid = hinges.replace(joint_types=jnp.asarray([0, 1, 0], jnp.int32))
    assert slid.code == "HPH" and slid.n_dof == 3
    with pytest.raises(TypeError, match="unknown field"):
        hinges.replace(lenghts=1.0)
    with pytest.raises(ValueError, match="lower limit"):
        hinges.replace(lower=hinges.lower.at[0, 0].set(9.0))


@settings(max_examples=12, deadline=None)
@given(
    swing=st.floats(0.1, 3.0),
    twist=st.floats(0.05, 3.0),
    hinge=st.floats(0.05, 2.5),
    seed=st.integers(0, 2**31 - 1),
)
def test_limits_edited_through_replace_hold_for_every_returned_pose(swing, twist, hinge, seed):
    """Limits set with `Arm.replace` hold for solve's and project's answers, judged by
    the NumPy check in helpers (not jaxik's `within_limits`); the goals come from
    unlimited poses, so many lie outside the new limits' reach."""
    arm = _EDITED.replace(
        **_swing_twist_edit(swing, twist),
        lower=_EDITED.lower.at[1, 0].set(-hinge),
        upper=_EDITED.upper.at[1, 0].set(hinge),
    )
    rng = np.random.default_rng(seed)
    q_wild = rng.uniform(-3.0, 3.0, (4, arm.n_dof))
    for q in q_wild:
        assert numpy_within_limits(arm, arm.to_padded(jk.project(arm, q)))
    goals = np.stack(
        [np.asarray(jk.end_effector(jk.Arm.from_code("BHB", limits=False), q)) for q in q_wild]
    )
    sol = jk.solve_batch(arm, goals, max_steps=20, max_restarts=1)
    for q in np.asarray(sol.q):
        assert numpy_within_limits(arm, q)
