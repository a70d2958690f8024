"""What ``jaxik bench`` scores and compares against, written without jaxik's kinematics:
an independent float64 NumPy FK, the standard HHH arm's goals and URDF, and the peer
libraries (ikpy, roboticstoolbox-python; the optional ``bench`` extra) solving one target
at a time."""

import resource
import time

import numpy as np

URDF_HHH = """<?xml version="1.0"?>
<robot name="jaxik_hhh">
  <link name="base"/><link name="link1"/><link name="link2"/><link name="link3"/>
  <link name="tip"/>
{joints}
  <joint name="tip_joint" type="fixed">
    <parent link="link3"/><child link="tip"/><origin xyz="0 {l3} 0" rpy="0 0 0"/>
  </joint>
</robot>
"""
JOINT = """  <joint name="j{i}" type="revolute">
    <parent link="{parent}"/><child link="link{i}"/>
    <origin xyz="0 {offset} 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="{lo}" upper="{hi}" effort="1" velocity="1"/>
  </joint>"""


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _rodrigues(w: np.ndarray) -> np.ndarray:
    """exp([w]×) for rotation vectors w (B, 3), by the unit-axis form."""
    th = np.linalg.norm(w, axis=-1)
    k = w / np.where(th > 1e-300, th, 1.0)[:, None]
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    s, c = np.sin(th)[:, None, None], np.cos(th)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def numpy_fk(types, axes, links, q) -> np.ndarray:
    """End effectors for padded poses q (B, n, 3) of arms given as (B, n[, 3]) arrays."""
    types, axes, links, q = (np.asarray(x, np.float64) for x in (types, axes, links, q))
    B, n = q.shape[:2]
    R = np.broadcast_to(np.eye(3), (B, 3, 3)).copy()
    p = np.zeros((B, 3))
    for i in range(n):
        t = types[:, i, None]
        rot = np.where(t == 0, q[:, i, :1] * axes[:, i], np.where(t == 2, q[:, i], 0.0))
        trans = np.where(t == 1, q[:, i, :1] * axes[:, i], 0.0)
        R = R @ _rodrigues(rot)
        p = p + np.einsum("bij,bj->bi", R, links[:, i] + trans)
    return p


def hhh_goals(seed: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Goals of the standard HHH arm (links 1 along +y, hinges about z, ±150°): FK of
    uniform in-limit poses. Returns (goals (count, 3), poses (count, 3))."""
    lim = 5 * np.pi / 6
    q = np.random.default_rng(seed).uniform(-lim, lim, (count, 3))
    a = np.cumsum(q, axis=1)
    return np.stack([-np.sin(a).sum(1), np.cos(a).sum(1), np.zeros(count)], axis=1), q


def write_urdf(path: str) -> None:
    """The standard HHH arm as a URDF (what the peers read)."""
    import jaxik as jk

    arm = jk.Arm.from_code("HHH")
    lo, hi = np.asarray(arm.lower[:, 0]), np.asarray(arm.upper[:, 0])
    ys = np.asarray(arm.links[:, 1])
    parents = ["base", "link1", "link2"]
    offsets = [0.0, ys[0], ys[1]]
    joints = "\n".join(
        JOINT.format(i=i + 1, parent=parents[i], offset=offsets[i], lo=lo[i], hi=hi[i])
        for i in range(3)
    )
    with open(path, "w") as f:
        f.write(URDF_HHH.format(joints=joints, l3=ys[2]))


def peer(name: str, urdf: str, goals: np.ndarray) -> dict:
    """One target at a time from the default start (0.4 rad per hinge), after a warm-up."""
    start = np.full(3, 0.4)
    if name == "ikpy":
        import warnings

        from ikpy.chain import Chain

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            chain = Chain.from_urdf_file(
                urdf, base_elements=["base"], active_links_mask=[False, True, True, True, False]
            )
        init = np.concatenate([[0.0], start, [0.0]])

        def solve(g):
            return chain.inverse_kinematics(target_position=g, initial_position=init)[1:4]

        settings = "inverse_kinematics defaults (scipy least_squares)"
        version = __import__("ikpy").__version__
    else:
        import roboticstoolbox as rtb
        from spatialmath import SE3

        robot = rtb.Robot.URDF(urdf)
        mask = np.array([1, 1, 1, 0, 0, 0], float)

        def solve(g):
            return robot.ik_LM(SE3.Trans(*g), q0=start, tol=1e-12, mask=mask, joint_limits=True)[0]

        settings = "ik_LM (C++) tol=1e-12, position mask, joint_limits=True"
        version = __import__("roboticstoolbox").__version__
    solve(goals[0])
    c0, t0 = cpu_seconds(), time.perf_counter()
    qs = np.stack([solve(g) for g in goals])
    wall = time.perf_counter() - t0
    cpu = cpu_seconds() - c0
    ones = np.ones((len(goals), 3))
    links = np.broadcast_to(np.array([0.0, 1.0, 0.0]), (len(goals), 3, 3))
    axes = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (len(goals), 3, 3))
    q_pad = np.zeros((len(goals), 3, 3))
    q_pad[:, :, 0] = qs
    err = np.linalg.norm(numpy_fk(0 * ones, axes, links, q_pad) - goals, axis=1)
    lim = 5 * np.pi / 6 + 1e-9
    return dict(
        peer=name,
        version=version,
        settings=settings,
        goals=len(goals),
        solves_per_s=len(goals) / wall,
        cpu_per_wall=cpu / wall,
        success_1e6=float(np.mean(err <= 1e-6)),
        success_1e4=float(np.mean(err <= 1e-4)),
        median_error=float(np.median(err)),
        within_limits=float(np.mean(np.all(np.abs(qs) <= lim, axis=1))),
    )
