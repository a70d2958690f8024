"""Swing–twist ball limits (`_limits`, `_so3.swing_twist`): the decomposition against
one computed from the rotation matrix in NumPy, the projection against a brute-force
nearest point, membership in float32 and float64, sampling, the reparameterisation,
interpolation, the implicit derivative at an active cone and twist bound (against
central differences of the solve), and the arm's errors."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import jaxik as jk
from helpers import key, numpy_effector, numpy_rotation, numpy_swing_twist
from jaxik import _limits

pytestmark = pytest.mark.xdist_group("swing_twist")

REST = np.array([0.0, 1.0, 0.0])  # `from_code` links lie along local +y
project_all = jax.jit(jax.vmap(jk.project, in_axes=(None, 0)))
inside_all = jax.jit(jax.vmap(jk.within_limits, in_axes=(None, 0)))


def _circle(x):
    return np.abs((x + np.pi) % (2 * np.pi) - np.pi)


def test_decomposition_matches_the_matrix_one():
    arm = jk.Arm.from_code("B", swing_limit=1.0)
    rng = np.random.default_rng(0)
    w = rng.normal(size=(300, 1, 3)) * rng.uniform(0.1, 3.1, size=(300, 1, 1))
    s, tau = jax.vmap(_limits.swing_twist, in_axes=(None, 0))(arm, jnp.asarray(w))
    s, tau = np.asarray(s)[:, 0], np.asarray(tau)[:, 0]
    for i in range(len(w)):
        R = numpy_rotation(w[i, 0])
        d, sigma, twist = numpy_swing_twist(R, REST)
        assert abs(np.linalg.norm(s[i]) - sigma) < 1e-9
        assert abs(s[i] @ REST) < 1e-12  # the swing is perpendicular to the axis
        assert _circle(tau[i] - twist) < 1e-8
        # and exp(s)·exp(τa) is the rotation
        np.testing.assert_allclose(
            numpy_rotation(s[i]) @ numpy_rotation(tau[i] * REST), R, atol=1e-12
        )


@pytest.mark.parametrize(
    "swing, twist", [(1.0, (-0.6, 0.9)), (2.4, (2.5, math.pi)), (0.3, None), (None, (-0.2, 0.2))]
)
def test_projection_is_the_brute_force_nearest_point(swing, twist):
    """Outside points project to the nearest point of the set in swing–twist coordinates
    (squared geodesic distance of the link's direction plus squared twist distance round
    the circle), found by brute force over a grid of the set built from matrices."""
    arm = jk.Arm.from_code("B", swing_limit=swing, twist_limits=twist)
    smax = math.pi if swing is None else swing
    lo, hi = (-math.pi, math.pi) if twist is None else twist
    rng = np.random.default_rng(1)
    w = rng.normal(size=(40, 1, 3)) * 2.0
    p = np.asarray(project_all(arm, jnp.asarray(w)))
    # the grid: directions on the cap (σ′, φ′), twists in the range
    b, c = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])
    sig_g, phi_g = np.meshgrid(np.linspace(0, smax, 241), np.linspace(0, 2 * np.pi, 720))
    dirs = (
        np.cos(sig_g)[..., None] * REST
        + np.sin(sig_g)[..., None] * (np.cos(phi_g)[..., None] * b + np.sin(phi_g)[..., None] * c)
    ).reshape(-1, 3)
    twists = np.linspace(lo, hi, 2001)
    moved = 0
    for i in range(len(w)):
        d, sigma, tau = numpy_swing_twist(numpy_rotation(w[i, 0]), REST)
        d_p, sigma_p, tau_p = numpy_swing_twist(numpy_rotation(p[i, 0]), REST)
        assert sigma_p <= smax + 1e-9
        if twist is not None:
            assert _circle(tau_p - 0.5 * (lo + hi)) <= 0.5 * (hi - lo) + 1e-9
        off = twist is not None and _circle(tau - (lo + hi) / 2) > (hi - lo) / 2
        outside = sigma > smax or off
        if not outside:
            np.testing.assert_array_equal(p[i], w[i])  # inside: kept exactly
            continue
        moved += 1
        cost_dir = np.arccos(np.clip(dirs @ d, -1, 1)) ** 2
        cost_tw = _circle(twists - tau) ** 2
        best = cost_dir.min() + cost_tw.min()
        mine = np.arccos(np.clip(d_p @ d, -1, 1)) ** 2 + _circle(tau_p - tau) ** 2
        assert mine <= best + 1e-9, (i, mine, best)
        # and the grid's nearest point is the projection, to the grid's spacing
        assert np.arccos(np.clip(dirs[cost_dir.argmin()] @ d_p, -1, 1)) < 0.02
        assert _circle(twists[cost_tw.argmin()] - tau_p) < 0.01
    assert moved >= 10


@settings(max_examples=25, deadline=None)
@given(
    st.floats(0.05, math.pi),
    st.floats(-math.pi, math.pi - 0.02),
    st.floats(0.01, 2 * math.pi),
    st.integers(0, 2**20),
    st.sampled_from([np.float32, np.float64]),
)
def test_projection_lands_inside_in_its_own_dtype_and_stays(swing, lo, width, seed, dtype):
    hi = min(lo + width, math.pi)
    arm = jk.Arm.from_code("BBB", swing_limit=swing, twist_limits=(lo, hi), dtype=dtype)
    q = jnp.asarray(np.random.default_rng(seed).normal(size=(64, 3, 3)) * 2.5, dtype)
    p = project_all(arm, q)
    assert p.dtype == dtype and bool(jnp.all(jnp.isfinite(p)))
    # swing near π (with a cone wider than ~174°) leaves the twist to rounding; elsewhere
    # the projection is inside exactly, and projecting again changes it by rounding only —
    # the twist's rounding, which grows as 1/cos(σ/2) (as the projection's hair does)
    s, _ = jax.vmap(_limits.swing_twist, in_axes=(None, 0))(arm, p)
    sigma = np.linalg.norm(np.asarray(s, np.float64), axis=-1).max(axis=1)
    clear = sigma < 3.04
    assert np.asarray(inside_all(arm, p))[clear].all()
    again = np.asarray(project_all(arm, p))
    atol = 30 * np.finfo(dtype).eps / np.maximum(np.cos(sigma / 2), 0.05)
    gap = np.abs(again - np.asarray(p)).max(axis=(1, 2))
    assert (gap[clear] <= atol[clear]).all(), (gap[clear].max(), atol[clear].min())


def test_sampled_poses_are_uniform_on_the_cap_and_the_range():
    arm = jk.Arm.from_code("BHB", swing_limit=1.0, twist_limits=(-0.5, 0.8))
    goals, poses = jk.reachable_goals(key(80), arm, 4000)
    assert bool(jnp.all(inside_all(arm, poses)))
    for joint in (0, 2):
        stats = [numpy_swing_twist(numpy_rotation(x), REST) for x in np.asarray(poses[:, joint])]
        cos_sigma = np.cos([x[1] for x in stats])
        twist = np.asarray([x[2] for x in stats])
        # uniform on the cap ⇔ cos σ uniform on [cos σmax, 1]; 10 bins of 400 expected
        counts = np.histogram(cos_sigma, bins=10, range=(math.cos(1.0), 1.0))[0]
        assert counts.min() > 320 and counts.max() < 480, counts
        counts = np.histogram(twist, bins=10, range=(-0.5, 0.8))[0]
        assert counts.min() > 320 and counts.max() < 480, counts


def test_reparameterisation_is_a_smooth_bijection_onto_the_set():
    arm = jk.Arm.from_code("BHB", swing_limit=1.2, twist_limits=(-0.5, 0.8))
    rng = np.random.default_rng(2)
    u = jnp.asarray(rng.normal(size=(200, 3, 3)) * 3.0)
    q = jax.vmap(_limits.from_unconstrained, in_axes=(None, 0))(arm, u)
    assert bool(jnp.all(inside_all(arm, q)))
    back = jax.vmap(_limits.to_unconstrained, in_axes=(None, 0))(arm, q)
    q2 = jax.vmap(_limits.from_unconstrained, in_axes=(None, 0))(arm, back)
    # the same end effector by an independent FK (u itself is clipped near the edge)
    np.testing.assert_allclose(numpy_effector(arm, q2), numpy_effector(arm, q), atol=1e-6)
    fk = jax.vmap(jax.jacfwd(lambda x: jk.end_effector(arm, _limits.from_unconstrained(arm, x))))
    assert bool(jnp.all(jnp.isfinite(fk(u))))


def test_interpolation_stays_inside_and_a_free_twist_goes_the_short_way():
    arm = jk.Arm.from_code("BB", swing_limit=1.0, twist_limits=(-1.0, 1.0))
    a = jnp.asarray([[0.5, 0.0, 0.0], [0.0, 0.9, 0.3]])
    b = jnp.asarray([[-0.4, 0.6, 0.5], [0.6, -0.8, -0.2]])
    a, b = jk.project(arm, a), jk.project(arm, b)
    path = jk.interpolate(arm, a, b, frames=50)
    assert bool(jnp.all(jax.vmap(jk.within_limits, in_axes=(None, 0))(arm, path)))
    np.testing.assert_array_equal(path[0], a)
    np.testing.assert_array_equal(path[-1], b)
    # twist free, keys at τ = ±3: the path crosses π, never passes τ = 0
    free = jk.Arm.from_code("B", swing_limit=1.0)
    keys = [jnp.asarray([[0.0, t, 0.0]]) for t in (3.0, -3.0)]
    path = jk.interpolate(free, *keys, frames=21, timing="linear")
    twists = [numpy_swing_twist(numpy_rotation(x), REST)[2] for x in np.asarray(path[:, 0])]
    assert min(abs(t) for t in twists) > 2.9


def test_implicit_derivative_along_an_active_cone_is_the_closed_form():
    """One ball joint and a goal outside its cone: the effector stops on the rim, on the
    great circle towards the goal, E* = cos σmax a + sin σmax û (û the goal's direction
    ⟂ a). d E*/d(goal, σmax) through the solve equals that formula's derivative — the
    cone's curvature enters through the bound's multiplier."""
    arm = jk.Arm.from_code("B", swing_limit=0.6)

    def closed_form(x):
        g = x[:3] / jnp.linalg.norm(x[:3])
        a = jnp.asarray(REST)
        u = g - (g @ a) * a
        return jnp.cos(x[3]) * a + jnp.sin(x[3]) * u / jnp.linalg.norm(u)

    def effector(x):
        a = eqx.tree_at(lambda a: a.swing_limit, arm, arm.swing_limit.at[0].set(x[3]))
        return jk.end_effector(a, jk.solve(a, x[:3], solver="ccd").q)

    for x in ([1.5, 0.3, 0.8, 0.6], [-0.4, -1.0, 0.5, 0.6], [0.2, 0.1, -2.0, 0.6]):
        x = jnp.asarray(x)
        np.testing.assert_allclose(effector(x), closed_form(x), atol=1e-12)
        np.testing.assert_allclose(jax.jacfwd(effector)(x), jax.jacfwd(closed_form)(x), atol=1e-9)


def test_implicit_derivative_at_an_active_twist_bound_keeps_the_goal_and_the_bound():
    """A goal reached with the twist on its upper bound (checked): the derivative
    with respect to the goal moves the effector by dG and keeps the twist; the one
    with respect to the bound moves the twist with it and keeps the effector — both
    seen by a NumPy FK and a NumPy decomposition at q* ± h·dq."""
    arm = jk.Arm.from_code("BH", twist_limits=(-0.3, 0.4), hinge_limits=(0.6, 1.2))
    w = _limits.from_swing_twist(
        arm, jnp.asarray([[0.5, 0.0, 0.3], [0.0] * 3]), jnp.asarray([1.2, 0.0])
    )
    goal = jnp.asarray(numpy_effector(arm, jnp.asarray([w[0], [0.7, 0.0, 0.0]])))
    start = jnp.asarray([[0.3, 0.2, 0.3], [0.9, 0.0, 0.0]])  # one that ends on the bound
    q = arm.to_padded(jk.solve(arm, goal, start, solver="ccd", tol=1e-12).q)
    assert np.asarray(_limits.ball_bounds(arm, q)[1])[0].tolist() == [False, False, True]

    def solution(x):
        a = eqx.tree_at(lambda a: a.twist_upper, arm, arm.twist_upper.at[0].set(x[3]))
        return a.to_padded(jk.solve(a, x[:3], q, solver="ccd", tol=1e-12).q)

    dq = np.asarray(jax.jacfwd(solution)(jnp.concatenate([goal, jnp.asarray([0.4])])))
    h, qn = 1e-6, np.asarray(q)

    def twist(x):
        return numpy_swing_twist(numpy_rotation(x[0]), REST)[2]

    for k, (d_effector, d_twist) in enumerate(
        [(np.eye(3)[0], 0.0), (np.eye(3)[1], 0.0), (np.eye(3)[2], 0.0), (np.zeros(3), 1.0)]
    ):
        plus, minus = qn + h * dq[..., k], qn - h * dq[..., k]
        diff = (numpy_effector(arm, plus) - numpy_effector(arm, minus)) / (2 * h)
        np.testing.assert_allclose(diff, d_effector, atol=1e-6)
        assert abs((twist(plus) - twist(minus)) / (2 * h) - d_twist) < 1e-6


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(swing_limit=1.0, ball_limit=1.0), "not both"),
        (dict(swing_limit=4.0), r"\(0, π\]"),
        (dict(swing_limit=0.0), r"\(0, π\]"),
        (dict(twist_limits=(0.5, 0.5)), "lower < upper"),
        (dict(twist_limits=(-4.0, 0.0)), r"\[−π, π\]"),
        (dict(twist_limits=(0.0,)), "pair"),
    ],
)
def test_bad_swing_twist_limits_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        jk.Arm.from_code("BHB", **kwargs)


def test_swing_twist_limits_are_for_ball_joints_with_a_link():
    import dataclasses

    base = jk.Arm.from_code("HB", swing_limit=1.0)
    np.testing.assert_array_equal(np.isfinite(base.swing_limit), [False, True])
    assert np.isinf(base.ball_limit).all()  # the |ω| limit is off
    with pytest.raises(ValueError, match="for ball joints"):
        dataclasses.replace(base, swing_limit=jnp.asarray([1.0, 1.0]))
    with pytest.raises(ValueError, match="must not be zero"):
        dataclasses.replace(base, links=base.links.at[1].set(0.0))
    assert base.swing_twist_joints == (1,)
    with pytest.raises(ValueError, match=r"swing_twist_joints is \(\), but joint 1"):
        dataclasses.replace(base, swing_twist_joints=())
    with pytest.raises(ValueError, match=r"joint indices in \[0, 2\), got \(2,\)"):
        dataclasses.replace(base, swing_twist_joints=(2,))


def test_arms_without_swing_twist_limits_trace_none():
    """`swing_twist_joints` is static: a batch without such limits runs the plain
    projection (the speed of the common case); a batch with one member that has them
    runs the swing–twist code for all."""
    plain, cone = jk.Arm.from_code("BBB"), jk.Arm.from_code("BBB", swing_limit=1.0)
    assert not plain.has_swing_twist and cone.has_swing_twist
    assert cone.swing_twist_joints == (0, 1, 2) and plain.swing_twist_joints == ()
    one = jk.Arm.from_code("HB", swing_limit=1.0)
    assert jk.stack_arms([plain, cone]).has_swing_twist
    assert jk.stack_arms([one, jk.Arm.from_code("HB")]).swing_twist_joints == (1,)
    assert not jk.stack_arms([plain, plain]).has_swing_twist
    jaxpr = str(jax.make_jaxpr(jk.project)(plain, plain.default_pose()))
    assert "atan2" not in jaxpr
    assert "atan2" in str(jax.make_jaxpr(jk.project)(cone, cone.default_pose()))


def test_one_joints_projection_is_its_row_of_the_whole_poses():
    """`project_joint` (CCD's and FABRIK's per-move projection, on a one-joint view)
    gives joint j's row of `project` exactly, on a skeleton with every kind of limit."""
    from jaxik._kinematics import tree

    sk = jk.humanoid(limits=True)
    view = tree(sk)
    q = jnp.asarray(np.random.default_rng(5).normal(size=(sk.n_joints, 3)) * 2.0)
    whole = jax.jit(_limits.project)(view, q)
    rows = jax.jit(
        lambda v, q: jnp.stack([_limits.project_joint(v, j, q[j]) for j in range(len(q))])
    )
    np.testing.assert_array_equal(np.asarray(rows(view, q)), np.asarray(whole))
    assert not np.allclose(np.asarray(whole), np.asarray(q))  # the limits moved joints


def test_only_the_swing_twist_joints_are_decomposed_and_the_result_is_the_same():
    """A skeleton's projection and limit normals decompose only its
    `swing_twist_joints` (the humanoid's shoulders and hips): on poses well outside
    every limit, they match what decomposing every joint gives, and the joints left
    out have no swing–twist limit (a joint there could not be projected onto one)."""
    import dataclasses

    from jaxik._kinematics import lanes

    sk = jk.humanoid(limits=True)
    names = [sk.joint_names[i] for i in sk.swing_twist_joints]
    assert names == ["l_shoulder", "l_hip", "r_shoulder", "r_hip"]
    limited = np.isfinite(np.asarray(sk.swing_limit)) | np.isfinite(np.asarray(sk.twist_lower))
    np.testing.assert_array_equal(np.flatnonzero(limited), sk.swing_twist_joints)
    every = dataclasses.replace(sk, swing_twist_joints=tuple(range(sk.n_joints)))
    q = jnp.asarray(np.random.default_rng(7).normal(size=(sk.n_joints, 3, 64)) * 2.0)

    def normals(v, q):  # every surface's normals on every joint (0 where it has none)
        out = _limits.bound_normals(v, q)
        return jnp.stack([u if i is None else jnp.zeros_like(q).at[i].set(u) for i, u in out])

    for fn in (_limits.project, normals):
        mine, full = (np.asarray(jax.jit(fn)(lanes(m), q)) for m in (sk, every))
        np.testing.assert_allclose(mine, full, rtol=0, atol=1e-12)
    moved = np.abs(np.asarray(_limits.project(lanes(sk), q)) - np.asarray(q)).max(axis=(1, 2))
    assert (moved[list(sk.swing_twist_joints)] > 0.1).all()  # the cones and twists did work


@pytest.mark.parametrize("manifold", [True, False])
def test_a_ball_on_its_cone_or_twist_bound_steps_along_it(manifold):
    """`tangent_at_rim` with swing–twist limits: where a ball sits on its cone, on a
    twist bound or on both, and the step pushes it outward there, a step from the new
    columns leaves that coordinate unchanged to first order — seen by central
    differences of the NumPy decomposition (`numpy_swing_twist`) of the rotation the
    step makes: exp(εR_{i-1}ᵀδ)·R for the manifold retraction, exp(ω + εδ) for the
    additive one — and the columns of a joint pushed against nothing are unchanged."""
    from jaxik._kinematics import chain, lanes
    from jaxik._solver._base import tangent_at_rim

    smax, (lo, hi) = 1.0, (-0.6, 0.9)
    arm = jk.Arm.from_code("BHB", swing_limit=smax, twist_limits=(lo, hi))
    B, rng = 96, np.random.default_rng(5)
    kind = rng.integers(0, 4, size=(B, 2))  # inside, on the cone, on a twist bound, both
    s = rng.normal(size=(B, 2, 3))
    s[..., 1] = 0.0  # ⟂ the rest axis +y
    s /= np.linalg.norm(s, axis=2, keepdims=True)
    sigma = np.where((kind == 1) | (kind == 3), smax, rng.uniform(0.1, 0.8 * smax, (B, 2)))
    bound = np.where(rng.random((B, 2)) < 0.5, lo, hi)
    tau = np.where(kind >= 2, bound, rng.uniform(lo + 0.1, hi - 0.1, (B, 2)))
    one = jk.Arm.from_code("B", swing_limit=smax, twist_limits=(lo, hi))
    compose = jax.vmap(lambda s, t: _limits.from_swing_twist(one, s[None], t[None])[0])
    q = np.zeros((B, 3, 3))
    for j, col in ((0, 0), (2, 1)):
        w = compose(jnp.asarray(s[:, col] * sigma[:, col, None]), jnp.asarray(tau[:, col]))
        q[:, j] = np.asarray(w)
    q = np.asarray(project_all(arm, jnp.asarray(q)))  # a hair inside, as a solver's iterate
    y = jnp.asarray(np.moveaxis(q, 0, -1))
    L = lanes(arm)
    _, Rs = chain(L, y)
    C = jnp.asarray(rng.normal(size=(3, 3, 3, B)))
    dq = jnp.asarray(rng.normal(size=(3, 3, B)))
    C2 = np.asarray(tangent_at_rim(L, y, Rs if manifold else None, dq, C))
    step = np.einsum("nskb,kb->nsb", C2, rng.normal(size=(3, B)))
    eps = 1e-6

    def rate(j, b, v):  # d(σ, τ)/dε of the rotation a step v makes
        R = np.asarray(Rs[j])[:, :, b]

        def coords(e):
            if manifold:
                M = numpy_rotation(e * (R.T @ v)) @ numpy_rotation(q[b, j])
            else:
                M = numpy_rotation(q[b, j] + e * v)
            _, sg, tw = numpy_swing_twist(M, REST)
            return np.array([sg, tw])

        return (coords(eps) - coords(-eps)) / (2 * eps)

    seen = np.zeros((2, 2), int)  # (pushed, not pushed) × (cone, twist) checks
    for j, col in ((0, 0), (2, 1)):
        for b in range(B):
            on = [kind[b, col] in (1, 3), kind[b, col] in (2, 3)]
            out = rate(j, b, np.asarray(dq)[j, :, b]) * [1.0, np.sign(tau[b, col] - 0.15)]
            pushed = [on[c] and out[c] > 0 for c in range(2)]
            moved = rate(j, b, step[j, :, b])
            for c in range(2):
                if pushed[c]:
                    assert abs(moved[c]) < 1e-7, (j, b, c, moved)
                    seen[0, c] += 1
                elif on[c]:
                    seen[1, c] += abs(moved[c]) > 1e-3  # the check can fail
            if not any(pushed):
                np.testing.assert_array_equal(C2[j][..., b], np.asarray(C[j])[..., b])
    assert (seen > 5).all(), seen
    np.testing.assert_array_equal(C2[1], np.asarray(C[1]))  # the hinge
