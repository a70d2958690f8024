"""Skeletons: the tree kernel against a NumPy FK, its Jacobian against autodiff and
finite differences, solves of several effectors (reachable, conflicting, free, pose),
limits by an independent check, and a chain as a tree."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import central_difference, humanoid, key, numpy_all_within, numpy_tree

HUMANOID = humanoid()


def _poses(skeleton, count, seed):
    keys = jax.random.split(key(seed, 77), count)
    return jax.vmap(jk.random_pose, in_axes=(0, None))(keys, skeleton)


def test_humanoid_is_what_the_issue_asks_for():
    sk = HUMANOID
    assert sk.n_joints >= 20 and len(sk.effector_names) == 5
    assert sk.code.count("H") == 4 and sk.code.count("B") == 16
    assert sk.n_dof == 4 + 3 * 16 and sk.n_joints == 20


def test_effectors_match_a_numpy_tree_fk():
    for q in _poses(HUMANOID, 8, 0):
        pos, rot = numpy_tree(HUMANOID, q)
        np.testing.assert_allclose(jk.effector_positions(HUMANOID, q), pos, atol=1e-12)
        poses = np.asarray(jk.effector_poses(HUMANOID, q))
        np.testing.assert_allclose(poses[:, :3, :3], rot, atol=1e-12)
        np.testing.assert_allclose(poses[:, :3, 3], pos, atol=1e-12)
        np.testing.assert_array_equal(poses[:, 3], np.tile([0, 0, 0, 1.0], (5, 1)))


def test_flat_and_padded_q_agree():
    q = _poses(HUMANOID, 1, 1)[0]
    flat = HUMANOID.to_flat(q)
    assert flat.shape == (HUMANOID.n_dof,)
    np.testing.assert_array_equal(
        jk.effector_positions(HUMANOID, flat), jk.effector_positions(HUMANOID, q)
    )


def test_the_public_kinematics_compile_once_per_topology(monkeypatch):
    # run op by op, a humanoid's FK and Jacobian are thousands of dispatches a call;
    # compiled, the kernel is traced at most once for any pose and any proportions
    from jaxik import _jacobian, _kinematics

    traced = []
    for module in (_kinematics, _jacobian):
        kernel = module.chain
        monkeypatch.setattr(module, "chain", lambda *a, k=kernel: traced.append(1) or k(*a))
    taller = eqx.tree_at(
        lambda s: (s.offsets, s.points), HUMANOID, (HUMANOID.offsets * 1.2, HUMANOID.points * 1.2)
    )
    q0, q1 = (HUMANOID.to_flat(q) for q in _poses(HUMANOID, 2, 40))
    for sk, q in ((HUMANOID, q0), (taller, q1), (HUMANOID, q1)):
        jk.effector_positions(sk, q)
        jk.forward(sk, q)
        jk.jacobian(sk, q, "analytic")
    assert len(traced) <= 3  # each traced once, or found compiled
    np.testing.assert_allclose(  # a taller body: every effector's position scales
        jk.effector_positions(taller, q0), 1.2 * jk.effector_positions(HUMANOID, q0), atol=1e-12
    )


def test_random_and_default_poses_compile_once_per_topology(monkeypatch):
    # op by op, a humanoid's random pose was seconds of first dispatches; compiled, the
    # mapping of the draws (and the default pose) is traced at most once for any key and
    # any proportions, and the pose depends on the limits alone (the independent check)
    from jaxik import _arm, _sample

    assert HUMANOID.has_swing_twist  # so the mapping calls _swing_twist_pose once a trace
    traced, middles = [], []
    kernel, axis = _sample._swing_twist_pose, _arm.rest_axis
    monkeypatch.setattr(_sample, "_swing_twist_pose", lambda *a: traced.append(1) or kernel(*a))
    monkeypatch.setattr(_arm, "rest_axis", lambda *a: middles.append(1) or axis(*a))
    taller = eqx.tree_at(lambda s: s.offsets, HUMANOID, HUMANOID.offsets * 1.2)
    seed = int(np.random.default_rng().integers(2**20))
    draws = [(HUMANOID, seed), (taller, seed), (HUMANOID, seed + 1)]
    q = [np.asarray(jk.random_pose(jax.random.key(s), sk)) for sk, s in draws]
    assert len(traced) <= 1
    np.testing.assert_allclose(q[0], q[1], atol=1e-12)  # the cones scale with the links
    assert np.abs(q[0] - q[2]).max() > 1e-3
    assert numpy_all_within(HUMANOID, np.stack(q))
    rest = [np.asarray(sk.default_pose()) for sk, _ in draws]
    assert len(middles) <= 1
    np.testing.assert_allclose(rest[0], rest[1], atol=1e-12)
    assert numpy_all_within(HUMANOID, np.stack(rest))


def test_a_chain_built_as_a_skeleton_is_the_arm():
    arm = jk.Arm.from_code("BHP", lengths=[0.5, 0.7, 0.9], limits=False)
    joints = [
        dict(name="j0", parent=None, type="B", offset=(0, 0, 0)),
        dict(name="j1", parent="j0", type="H", offset=(0, 0.5, 0), axis=(0, 0, 1)),
        dict(name="j2", parent="j1", type="P", offset=(0, 0.7, 0), axis=(0, 1, 0)),
    ]
    sk = jk.Skeleton.build(joints, {"tip": ("j2", (0, 0.9, 0))})
    for q in jax.vmap(arm.to_flat)(_poses(arm, 6, 2)):
        np.testing.assert_allclose(
            jk.effector_positions(sk, q)[0], jk.end_effector(arm, q), atol=1e-13
        )
        np.testing.assert_allclose(
            jk.jacobian(sk, q, "analytic"), jk.jacobian(arm, q, "analytic"), atol=1e-13
        )


@pytest.mark.parametrize("pose", [False, True])
def test_tree_jacobian_matches_autodiff_and_finite_differences(pose):
    q = HUMANOID.to_flat(_poses(HUMANOID, 1, 3)[0])
    J = np.asarray(jk.jacobian(HUMANOID, q, "autodiff", pose=pose))
    assert J.shape == ((30 if pose else 15), HUMANOID.n_dof)
    tangent = jk.jacobian(HUMANOID, q, "tangent", pose=pose)
    np.testing.assert_allclose(tangent, jk.jacobian(HUMANOID, q, "analytic", pose=pose), atol=1e-12)
    if not pose:
        fd = central_difference(lambda x: jk.effector_positions(HUMANOID, x).reshape(-1), q)
        np.testing.assert_allclose(J, fd, atol=1e-7)


def test_columns_of_joints_not_above_an_effector_are_exactly_zero():
    q = _poses(HUMANOID, 1, 4)[0]
    J = np.asarray(jk.jacobian(HUMANOID, q, "analytic")).reshape(5, 3, HUMANOID.n_joints, 3)
    limb = {"hand": ("clavicle", "shoulder", "elbow", "wrist"), "foot": ("hip", "knee", "ankle")}
    for k, eff in enumerate(HUMANOID.effector_names):
        for i, joint in enumerate(HUMANOID.joint_names):
            above = joint == "pelvis"  # written out from the body's plan, not its topology
            if eff == "head":
                above |= joint in ("spine", "abdomen", "chest", "neck", "head")
            else:
                side, part = eff.split("_")
                above |= joint.startswith(side + "_") and joint[2:] in limb[part]
                above |= part == "hand" and joint in ("spine", "abdomen", "chest")
            if not above:
                assert not J[k, :, i].any(), (eff, joint)
            elif HUMANOID.code[i] == "B":  # a ball above an effector moves it
                assert np.abs(J[k, :, i]).max() > 1e-3, (eff, joint)


@pytest.mark.xdist_group("humanoid-batch")  # one worker: the lock test reuses its program
def test_solve_batch_reaches_fk_goals_of_every_effector_within_limits():
    qs = _poses(HUMANOID, 64, 5)
    goals = jax.vmap(lambda q: jk.effector_positions(HUMANOID, q))(qs)
    sol = jk.solve_batch(HUMANOID, goals)
    assert float(jnp.mean(sol.converged)) >= 0.98
    assert numpy_all_within(HUMANOID, sol.q)
    for q, g, ok in zip(sol.q, goals, sol.converged, strict=True):  # scored independently
        if ok:
            np.testing.assert_allclose(numpy_tree(HUMANOID, q)[0], g, atol=1.5e-6)


@pytest.mark.xdist_group("humanoid-batch")
def test_locked_joints_stay_where_they_were_locked():
    # goals from poses that have the locked joints' values: reachable with them held
    held = ["spine", "l_elbow", "r_shoulder"]
    at = _poses(HUMANOID, 1, 30)[0]
    locked = HUMANOID.lock(held, at)
    qs = _poses(locked, 64, 31)
    goals = jax.vmap(lambda q: jk.effector_positions(locked, q))(qs)
    sol = jk.solve_batch(locked, goals)  # the limits are data: the same program
    assert float(jnp.mean(sol.converged)) >= 0.95
    idx = [HUMANOID.joint_names.index(j) for j in held]
    want = np.asarray(HUMANOID.to_padded(at))[idx]
    np.testing.assert_array_equal(np.asarray(sol.q)[:, idx], np.broadcast_to(want, (64, 3, 3)))
    assert numpy_all_within(HUMANOID, sol.q)  # and the skeleton's own limits hold
    for q, g, ok in zip(sol.q, goals, sol.converged, strict=True):
        if ok:
            np.testing.assert_allclose(numpy_tree(HUMANOID, q)[0], g, atol=1.5e-6)
    mask = np.zeros(HUMANOID.n_joints, bool)
    mask[idx] = True
    same = HUMANOID.lock(mask, at)
    np.testing.assert_array_equal(np.asarray(same.lower), np.asarray(locked.lower))
    with pytest.raises(ValueError, match="no joint 'tail' to lock"):
        HUMANOID.lock(["tail"])
    with pytest.raises(ValueError, match="one entry per joint"):
        HUMANOID.lock(np.ones(3, bool))


def test_pose_goals_for_every_effector():
    qs = _poses(HUMANOID, 16, 6)
    goals = jax.vmap(lambda q: jk.effector_poses(HUMANOID, q))(qs)
    sol = jk.solve_batch(HUMANOID, goals)
    assert float(jnp.mean(sol.converged)) >= 0.9
    for q, g, ok in zip(sol.q, np.asarray(goals), sol.converged, strict=True):
        if ok:
            pos, rot = numpy_tree(HUMANOID, q)
            np.testing.assert_allclose(pos, g[:, :3, 3], atol=2e-6)
            np.testing.assert_allclose(rot, g[:, :3, :3], atol=2e-6)


def _rigid(weights):
    """One free ball joint at the origin carrying three effectors: the pose of a rigid
    body, whose weighted least-squares fit to any goals is Kabsch's (an SVD)."""
    joints = [dict(name="body", parent=None, type="B", offset=(0, 0, 0))]
    points = {"a": (1.0, 0, 0), "b": (0, 0.5, 0), "c": (0.2, 0.1, 0.8)}
    sk = jk.Skeleton.build(joints, {k: ("body", p) for k, p in points.items()})
    return sk.replace(weights=jnp.asarray(weights, sk.dtype)), np.array(list(points.values()))


def _kabsch(P, G, w):
    H = (P * w[:, None]).T @ G
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.T @ U.T))
    return Vt.T @ np.diag([1, 1, d]) @ U.T


@pytest.mark.parametrize("solver", ["lm", "dls", "sdls", "optx-lm"])
def test_conflicting_effectors_end_at_the_weighted_least_squares_optimum(solver):
    # the error never halves at a residual this big, so the attempts are given patience
    # (and lm, whose damping ∝ ‖e‖² stays large there, steps to take it)
    budget = dict(patience=100, max_steps=100 if solver == "lm" else None)
    rng = np.random.default_rng(8)
    for weights in [(1.0, 1.0, 1.0), (4.0, 0.5, 1.0), (0.2, 3.0, 1.0)]:
        sk, P = _rigid(weights)
        G = rng.normal(size=(3, 3))  # no rotation puts all three there
        sol = jk.solve(sk, G, solver=solver, **budget)
        R = _kabsch(P, G, np.asarray(weights))
        np.testing.assert_allclose(jk.effector_positions(sk, sol.q), P @ R.T, atol=1e-6)
        assert not bool(sol.converged)  # the optimum leaves a residual
        best = np.sqrt(np.sum(np.asarray(weights) * np.sum((G - P @ R.T) ** 2, axis=1)))
        np.testing.assert_allclose(float(sol.error), best, rtol=1e-6)
        # each effector's own, unweighted distance, by a NumPy FK of the returned pose
        got = numpy_tree(sk, sk.to_padded(sol.q))[0]
        own = np.linalg.norm(got - G, axis=1)
        np.testing.assert_allclose(np.asarray(sol.effector_errors), own, rtol=1e-9)


def test_a_dict_goal_leaves_the_effectors_it_does_not_name_free():
    q = _poses(HUMANOID, 1, 9)[0]
    target = np.asarray(jk.effector_positions(HUMANOID, q))
    sol = jk.solve(HUMANOID, {"l_hand": target[1], "head": target[0]})
    assert bool(sol.converged)
    got = numpy_tree(HUMANOID, HUMANOID.to_padded(sol.q))[0]
    np.testing.assert_allclose(got[[0, 1]], target[[0, 1]], atol=1.5e-6)
    own = np.linalg.norm(got[[0, 1]] - target[[0, 1]], axis=1)
    np.testing.assert_allclose(np.asarray(sol.effector_errors)[:2], own, rtol=1e-3, atol=1e-12)
    assert np.all(np.asarray(sol.effector_errors)[2:] == 0)  # free: no goal


def test_a_dict_mixes_position_and_pose_goals():
    q = _poses(HUMANOID, 1, 10)[0]
    poses = np.asarray(jk.effector_poses(HUMANOID, q))
    sol = jk.solve(HUMANOID, {"l_hand": poses[1], "r_foot": poses[4][:3, 3]})
    assert bool(sol.converged)
    pos, rot = numpy_tree(HUMANOID, HUMANOID.to_padded(sol.q))
    np.testing.assert_allclose(rot[1], poses[1][:3, :3], atol=2e-6)
    np.testing.assert_allclose(pos[[1, 4]], poses[[1, 4], :3, 3], atol=2e-6)


def test_bad_skeleton_goals_are_clear_errors():
    with pytest.raises(ValueError, match="5 effector"):
        jk.solve(HUMANOID, np.zeros((4, 3)))
    with pytest.raises(ValueError, match="unknown effector.*nose"):
        jk.solve(HUMANOID, {"nose": [0, 1, 0]})
    with pytest.raises(ValueError, match="finite"):
        jk.solve(HUMANOID, np.full((5, 3), np.nan))
    with pytest.raises(ValueError, match="end_effector is for a model with one effector"):
        jk.end_effector(HUMANOID, HUMANOID.default_pose())


@pytest.mark.parametrize("solver", [jk.DampedLeastSquares(jacobian="heuristic")])
def test_chain_only_methods_refuse_a_skeleton(solver):
    with pytest.raises(ValueError, match="chain"):
        jk.solve(HUMANOID, np.zeros((5, 3)), solver=solver)


def test_skeleton_build_errors():
    with pytest.raises(ValueError, match="listed before it"):
        jk.Skeleton.build([dict(name="a", parent="b"), dict(name="b", parent=None)], {"e": "a"})
    with pytest.raises(ValueError, match="no joint 'z'"):
        jk.Skeleton.build([dict(name="a", parent=None)], {"e": "z"})
    with pytest.raises(ValueError, match="weights"):
        _rigid((0.0, 0.0, 0.0))


def test_the_implicit_derivative_moves_every_effector_with_its_goal():
    # a small branching tree (balls with swing limits, hinges; 11 DoF for 6 rows): the
    # humanoid's solve differentiated compiled for ~95 s, this one's in a few
    legs = _legs(1.0)
    q = _poses(legs, 1, 12)[0]
    G = jk.effector_positions(legs, q)
    dG = jnp.asarray(np.random.default_rng(13).normal(size=G.shape))
    # (a tight tol: the derivative's second-order term is the residual's size)
    sol, d_sol = jax.jvp(lambda g: jk.solve(legs, g, tol=1e-11), (G,), (dG,))
    assert bool(sol.converged)
    dE = jax.jvp(lambda x: jk.effector_positions(legs, x), (sol.q,), (d_sol.q,))[1]
    np.testing.assert_allclose(dE, dG, atol=1e-6)  # reachable, redundant: J·dq = dG


def _legs(scale: float, left: str = "l_foot"):
    legs = [
        dict(name="pelvis", parent=None, type="B", offset=(0, 1.0, 0), ball_limit=0.5),
        dict(name="l_hip", parent="pelvis", type="B", offset=(0.1, 0, 0), swing_limit=1.4),
        dict(name="l_knee", parent="l_hip", type="H", offset=(0, -0.45 * scale, 0),
             axis=(1, 0, 0), limits=(0.0, 2.4)),
        dict(name="r_hip", parent="pelvis", type="B", offset=(-0.1, 0, 0), swing_limit=1.4),
        dict(name="r_knee", parent="r_hip", type="H", offset=(0, -0.45 * scale, 0),
             axis=(1, 0, 0), limits=(0.0, 2.4)),
    ]  # fmt: skip
    feet = {left: ("l_knee", (0, -0.45 * scale, 0)), "r_foot": ("r_knee", (0, -0.4, 0))}
    return jk.Skeleton.build(legs, feet)


def test_skeletons_of_one_topology_and_many_proportions_solve_in_one_batch():
    bodies = [_legs(s) for s in np.linspace(0.6, 1.5, 8)]
    bodies = [
        b.replace(weights=[1.0, w]) for b, w in zip(bodies, np.linspace(1, 3, 8), strict=True)
    ]
    stacked = jk.stack_arms(bodies)
    assert stacked.code == "BBHBH" and stacked.offsets.shape == (8, 5, 3)
    qs = [_poses(b, 1, 50 + i)[0] for i, b in enumerate(bodies)]
    goals = np.stack([numpy_tree(b, b.to_padded(q))[0] for b, q in zip(bodies, qs, strict=True)])
    sol = jk.solve_batch(stacked, goals)
    assert bool(np.all(sol.converged))
    for b, q, g in zip(bodies, sol.q, goals, strict=True):  # each by its own NumPy FK
        np.testing.assert_allclose(numpy_tree(b, q)[0], g, atol=1.5e-6)
        assert numpy_all_within(b, q[None])
    with pytest.raises(ValueError, match="skeletons of one topology"):
        jk.stack_arms([_legs(1.0), _legs(1.0, left="left_foot")])  # an effector renamed
    with pytest.raises(ValueError, match="one joint count"):
        jk.stack_arms([_legs(1.0), HUMANOID])


def test_a_skeleton_solve_runs_under_jit_with_traced_goals_and_weights():
    legs = _legs(1.0)
    q = _poses(legs, 1, 60)[0]
    goal = numpy_tree(legs, legs.to_padded(q))[0]

    @jax.jit
    def solved(g, w):
        return jk.solve(legs.replace(weights=w), g).q

    got = solved(jnp.asarray(goal), jnp.asarray([1.0, 2.0]))
    np.testing.assert_allclose(numpy_tree(legs, legs.to_padded(got))[0], goal, atol=1.5e-6)
