"""FABRIK's own promises, beyond the contract every solver passes (`test_solve.py`): on a
chain of free ball joints a step is Aristidou & Lasenby's iteration on the joint
positions (written here in NumPy), read back into a pose whose FK gives those positions;
base slides along one line put the first pivot where it reaches the goal; a ball, or a
hinge whose link lies on its axis, turns the next hinge's plane onto its target. Poses
are checked with the NumPy FK of `helpers`, not jaxik's."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxik as jk
from helpers import (
    fork,
    key,
    numpy_all_within,
    numpy_effector,
    numpy_frames,
    numpy_tree,
    slide_branch,
)
from jaxik._kinematics import lanes

pytestmark = pytest.mark.xdist_group("fabrik")


def one_step(arms, goals, q0):
    """One FABRIK step from q0, lanes-last as the driver calls it (no best-iterate)."""
    solver, arm = jk.ForwardAndBackwardReaching(), lanes(arms)
    g, y = jnp.asarray(goals).T, jnp.moveaxis(jnp.asarray(q0), 0, -1)
    _, y_new, _ = solver.step(arm, g, y, solver.init(arm, g, y))
    return np.asarray(jnp.moveaxis(y_new, -1, 0))


def classic_fabrik(points, goal):
    """One iteration on joint positions (Aristidou & Lasenby 2011, Algorithm 1): a goal
    beyond the summed lengths stretches the chain towards it; else one backward and one
    forward pass."""
    p = [np.asarray(x) for x in points]
    lengths = [np.linalg.norm(p[i + 1] - p[i]) for i in range(len(p) - 1)]
    back = [goal] * len(p)
    if np.linalg.norm(goal - p[0]) <= sum(lengths):
        for i in reversed(range(1, len(p) - 1)):
            u = p[i] - back[i + 1]
            back[i] = back[i + 1] + lengths[i] * u / np.linalg.norm(u)
    out = [p[0]]
    for i in range(len(p) - 1):
        u = back[i + 1] - out[i]
        out.append(out[i] + lengths[i] * u / np.linalg.norm(u))
    return np.stack(out)


def test_a_step_on_a_free_ball_chain_is_the_classic_iteration():
    """BBB and BBBB without limits, random link lengths, wild starts, reachable and far
    goals: the positions of the new pose (NumPy FK) are the classic pass's."""
    rng = np.random.default_rng(7)
    for code in ("BBB", "BBBB"):
        arms = jk.stack_arms(
            [
                jk.Arm.from_code(
                    code, lengths=rng.uniform(0.5, 1.5, len(code)).tolist(), limits=False
                )
                for _ in range(40)
            ]
        )
        q0 = jax.vmap(jk.random_pose)(jax.random.split(key(60, len(code)), 40), arms)
        q0 = np.asarray(q0) * 1.7  # away from the rest pose, beyond any old limit
        goals = rng.normal(size=(40, 3))
        goals[:30] *= 0.8 * len(code) / np.linalg.norm(goals[:30], axis=1, keepdims=True)
        goals[30:] *= 2.0 * len(code) / np.linalg.norm(goals[30:], axis=1, keepdims=True)
        q1 = one_step(arms, goals, q0)
        before, _ = numpy_frames(arms, q0)
        after, _ = numpy_frames(arms, q1)
        for b in range(40):
            np.testing.assert_allclose(after[b], classic_fabrik(before[b], goals[b]), atol=1e-9)


@pytest.mark.parametrize(
    ("code", "axes"),
    [("PPB", None), ("PPH", None), ("PPB", [[0, 1, 0], [0, -1, 0], [0, 1, 0]]), ("PPP", None)],
)
def test_base_slides_along_one_line_reach_any_reachable_goal_in_one_step(code, axes):
    """The first pivot is placed on the slides' line at its segment's length from the
    goal (both slides within their ranges), so with free rotational joints one step
    reaches every reachable goal from any start."""
    arm = jk.Arm.from_code(code, axes=axes, ball_limit=None, hinge_limits=None)
    goals, _ = jk.reachable_goals(key(61), arm, 60)
    arms = jk.stack_arms([arm] * 60)
    q0 = jax.vmap(jk.random_pose)(jax.random.split(key(62), 60), arms)
    q1 = one_step(arms, np.asarray(goals), q0)
    assert numpy_all_within(arms, q1)
    err = np.linalg.norm(numpy_effector(arms, q1) - np.asarray(goals), axis=1)
    assert err.max() < 1e-9, err.max()


def spatial_zyy():
    """A spatial 3-revolute arm: axes z, y, y and unit links along z (the base hinge's
    link lies on its axis, so it cannot move its pivot, only turn the next plane)."""
    base = jk.Arm.from_code("HHH", axes=[[0, 0, 1], [0, 1, 0], [0, 1, 0]], hinge_limits=None)
    return dataclasses.replace(base, links=jnp.asarray([[0.0, 0.0, 1.0]] * 3))


@pytest.mark.parametrize("name", ["BHH", "BPH", "zyy"])
def test_the_joint_before_a_hinge_turns_its_plane_onto_the_goal(name):
    """After one step the goal lies in the plane of the parallel hinges that end the
    chain (their world axis n at the first of them, p_h: n·(G − p_h) = 0 for links
    normal to the axis), by the NumPy frames of the new pose."""
    if name == "zyy":
        arm, h = spatial_zyy(), 1
    else:
        arm, h = jk.Arm.from_code(name, ball_limit=None, hinge_limits=None), 2 if "P" in name else 1
    goals, _ = jk.reachable_goals(key(63), arm, 60)
    arms = jk.stack_arms([arm] * 60)
    q0 = jax.vmap(jk.random_pose)(jax.random.split(key(64), 60), arms)
    q1 = one_step(arms, np.asarray(goals), q0)
    g = np.asarray(goals)

    def off_plane(q):
        points, rotations = numpy_frames(arms, q)
        normal = np.einsum("bij,j->bi", rotations[:, h], np.asarray(arm.axes[h]))
        return np.abs(np.einsum("bi,bi->b", normal, g - points[:, h]))

    assert np.median(off_plane(np.asarray(q0))) > 0.1  # the starts were off the plane
    assert off_plane(q1).max() < 1e-9, off_plane(q1).max()


def test_a_chain_away_from_the_origin_reaches_the_same_goals_shifted():
    """FABRIK's forward pass starts at the arm's base (`Arm.base`), not at the origin:
    an arm moved by an offset reaches the goals moved by it (a URDF chain's first joint
    is rarely at the origin)."""
    arm = jk.Arm.from_code("HBH")
    offset = jnp.asarray([0.3, -0.2, 0.5])
    moved = dataclasses.replace(arm, base=offset)
    goals, _ = jk.reachable_goals(key(61), arm, 12)
    here = jk.solve_batch(arm, goals, solver="fabrik")
    there = jk.solve_batch(moved, goals + offset, solver="fabrik")
    assert bool(jnp.all(there.converged)) and bool(jnp.all(here.converged))
    reached = numpy_effector(moved, there.q)
    np.testing.assert_allclose(reached, np.asarray(goals + offset), atol=1e-6)


def test_fabrik_solves_most_of_a_trees_goals_within_its_limits():
    # sub-bases: the root's two branches pull their joints to the centroid of where each
    # puts them (goals from FK of random poses, scored by the NumPy FK; limits by the
    # NumPy check)

    body = fork(root_limit=1.5)
    poses = jax.vmap(jk.random_pose, in_axes=(0, None))(jax.random.split(key(4, 5), 48), body)
    goals = np.stack([numpy_tree(body, q)[0] for q in poses])
    sol = jk.solve_batch(body, goals, solver="fabrik")
    assert numpy_all_within(body, sol.q)
    qs = np.asarray(sol.q)
    met = [np.abs(numpy_tree(body, q)[0] - g).max() <= 1e-6 for q, g in zip(qs, goals, strict=True)]
    assert np.mean(met) >= 0.8
    np.testing.assert_array_equal(met, np.asarray(sol.converged))


def test_fabrik_refuses_a_tree_with_slides_but_its_free_root():
    with pytest.raises(ValueError, match="trees of hinges and balls, pinned or on a free root"):
        jk.solve(slide_branch(), np.zeros((2, 3)), solver="fabrik")


def test_fabrik_moves_a_free_root_to_a_body_far_away():
    # the free root's slides and ball take the whole body's best rigid move onto the
    # goals each step: bodies up to 2 m away, turned any way, posed within their limits
    # (goals by the NumPy FK, which scores them too; limits by the NumPy check)
    body = fork(root_limit=1.5, root="free")
    rng = np.random.default_rng(7)
    keys = jax.random.split(key(9), 32)
    poses = np.array(jax.vmap(jk.random_pose, in_axes=(0, None))(keys, body))
    poses[:, :3, 0] = rng.uniform(-2, 2, (32, 3))
    poses[:, 3] = rng.normal(size=(32, 3))
    goals = np.stack([numpy_tree(body, q)[0] for q in poses])
    sol = jk.solve_batch(body, goals, solver="fabrik")
    assert numpy_all_within(body, sol.q)
    qs = np.asarray(sol.q)
    pairs = zip(qs, goals, strict=True)
    worst = np.array([np.abs(numpy_tree(body, q)[0] - g).max() for q, g in pairs])
    assert np.all(worst <= 1e-6), worst.max()
    assert np.mean(np.asarray(sol.steps)) < 100  # the old centroid rule: none in 100 steps
