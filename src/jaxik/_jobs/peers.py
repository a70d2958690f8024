"""What ``jaxik bench`` scores and compares against, written without jaxik's kinematics:
an independent float64 NumPy FK (jaxik's arms, a skeleton's tree, and a URDF's chain
composed joint by joint as the file gives it), the standard HHH arm's goals and URDF,
the Panda's and the humanoid's goals, and the peer libraries (ikpy,
roboticstoolbox-python, mink; the optional ``bench`` extra) solving one target at a
time."""

import math
import resource
import time
import xml.etree.ElementTree as ET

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


def rotation_angle(rel: np.ndarray) -> np.ndarray:
    """The angle of each (…, 3, 3) relative rotation, from its skew part and trace by
    atan2: accurate near zero, where arccos of the trace alone turns a goal's float32
    rounding (~1e-8 in the cosine) into ~1e-4 rad."""
    skew = rel - np.swapaxes(rel, -1, -2)
    sin = np.linalg.norm(np.stack([skew[..., 2, 1], skew[..., 0, 2], skew[..., 1, 0]], -1), axis=-1)
    cos = (np.trace(rel, axis1=-2, axis2=-1) - 1) / 2
    return np.arctan2(sin / 2, cos)


def numpy_tree(skeleton, q) -> tuple[np.ndarray, np.ndarray]:
    """A skeleton's effector positions (k, 3) and frames (k, 3, 3) by an FK written here
    in NumPy float64 from its arrays (4×4 transforms down the parent links: the pivot
    offset, then the joint's motion), independent of jaxik's kernel. ``q`` padded."""
    q = np.asarray(q, np.float64)
    types = np.asarray(skeleton.joint_types)
    axes = np.asarray(skeleton.axes, np.float64)
    offsets = np.asarray(skeleton.offsets, np.float64)
    world: list[np.ndarray] = []
    for i, parent in enumerate(skeleton.parents):
        T = np.eye(4) if parent < 0 else world[parent].copy()
        pivot = np.eye(4)
        pivot[:3, 3] = offsets[i]
        J = np.eye(4)
        if types[i] == 0:  # hinge
            J[:3, :3] = _rodrigues((q[i, 0] * axes[i])[None])[0]
        elif types[i] == 1:  # slide
            J[:3, 3] = q[i, 0] * axes[i]
        else:  # ball
            J[:3, :3] = _rodrigues(q[i][None])[0]
        world.append(T @ pivot @ J)
    points = np.asarray(skeleton.points, np.float64)
    tips = np.asarray(skeleton.tips, np.float64)
    pos = np.stack([world[j][:3, :3] @ points[k] + world[j][:3, 3]
                    for k, j in enumerate(skeleton.effector_joints)])  # fmt: skip
    rot = np.stack([world[j][:3, :3] @ tips[k] for k, j in enumerate(skeleton.effector_joints)])
    return pos, rot


def humanoid_goals(seed: int, count: int, pose: bool) -> np.ndarray:
    """Goals of the limited humanoid (`jaxik.humanoid`): its 5 effectors' positions
    (count, 5, 3) or poses (count, 5, 4, 4) by `numpy_tree` at random in-limit poses
    (`jaxik.random_pose`, keys from ``seed``)."""
    import jax

    import jaxik as jk

    sk = jk.humanoid()
    keys = jax.random.split(jax.random.key(seed), count)
    qs = np.asarray(jax.vmap(jk.random_pose, in_axes=(0, None))(keys, sk), np.float64)
    frames = [numpy_tree(sk, q) for q in qs]  # random_pose: padded
    if not pose:
        return np.stack([f[0] for f in frames])
    out = np.zeros((count, len(sk.effector_names), 4, 4))
    out[..., :3, :3] = np.stack([f[1] for f in frames])
    out[..., :3, 3] = np.stack([f[0] for f in frames])
    out[..., 3, 3] = 1.0
    return out


def tree_errors(skeleton, q: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """Each solved pose's largest effector error by `numpy_tree`: the distance (m) for
    goals (B, k, 3), the larger of distance and angle (rad) for poses (B, k, 4, 4) — an
    arm's measures (`UrdfChain.errors`), per effector."""
    out = []
    for x, g in zip(np.asarray(q, np.float64), np.asarray(goals, np.float64), strict=True):
        pos, rot = numpy_tree(skeleton, x)
        if g.ndim == 2:
            out.append(np.linalg.norm(pos - g, axis=-1).max())
            continue
        rel = np.swapaxes(rot, -1, -2) @ g[:, :3, :3]
        out.append(max(np.linalg.norm(pos - g[:, :3, 3], axis=-1).max(), rotation_angle(rel).max()))
    return np.asarray(out)


def mink_peer(goals: np.ndarray) -> dict:
    """mink (MuJoCo's differential IK, a QP a step) on the humanoid's position goals, one
    target at a time as it is used: the humanoid written as MJCF (`Skeleton.to_mjcf`,
    without the limits MJCF cannot say), one position `FrameTask` per effector site,
    `ConfigurationLimit`, daqp, dt 1, iterated from jaxik's start pose (the limited
    humanoid's `default_pose`, as every peer starts where jaxik does) until every
    effector is within 1e-6 m (each effector's distance) by MuJoCo's FK or 200
    iterations."""
    import mink
    import mujoco

    import jaxik as jk
    from jaxik._mjcf import qpos_from_q

    sk = jk.humanoid(limits=False)
    model = mujoco.MjModel.from_xml_string(sk.to_mjcf())
    start = qpos_from_q(sk, model, np.asarray(jk.humanoid().default_pose(), np.float64))
    config = mink.Configuration(model)
    tasks = [
        mink.FrameTask(name, "site", position_cost=1.0, orientation_cost=0.0)
        for name in sk.effector_names
    ]
    limits = [mink.ConfigurationLimit(model)]
    sites = [model.site(name).id for name in sk.effector_names]

    def solve(target) -> tuple[float, int]:
        config.update(start)
        for task, p in zip(tasks, target, strict=True):
            task.set_target(mink.SE3.from_translation(p))

        def error() -> float:  # each effector's distance, as `tree_errors` scores jaxik's
            return float(np.linalg.norm(config.data.site_xpos[sites] - target, axis=1).max())

        taken = 0
        while error() > 1e-6 and taken < 200:
            vel = mink.solve_ik(config, tasks, 1.0, "daqp", limits=limits)
            config.integrate_inplace(vel, 1.0)
            taken += 1
        return error(), taken

    solve(goals[0])
    c0, t0 = cpu_seconds(), time.perf_counter()
    errs, iters = zip(*(solve(g) for g in goals), strict=True)
    wall = time.perf_counter() - t0
    err = np.asarray(errs)
    return dict(
        peer="mink",
        version=__import__("importlib.metadata").metadata.version("mink"),
        settings="solve_ik daqp, position FrameTask per effector, ConfigurationLimit, "
        "dt 1, ≤ 200 iterations from jaxik's start pose (no ball or swing–twist limits)",
        goals=len(goals),
        solves_per_s=len(goals) / wall,
        cpu_per_wall=(cpu_seconds() - c0) / wall,
        success_1e6=float(np.mean(err <= 1e-6)),
        success_1e4=float(np.mean(err <= 1e-4)),
        median_error=float(np.median(err)),
        mean_iterations=float(np.mean(iters)),
    )


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF's roll–pitch–yaw as a product of the three elementary rotations."""

    def axis(k, a):
        c, s = math.cos(a), math.sin(a)
        i, j = [(1, 2), (2, 0), (0, 1)][k]
        R = np.eye(3)
        R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
        return R

    return axis(2, y) @ axis(1, p) @ axis(0, r)


class UrdfChain:
    """A URDF's joints from the root to ``tip``, as the file gives them (origin, axis,
    type, limits): the benchmark's FK and goal sampler for URDF problems, written apart
    from jaxik's loader (which folds the origins into the axes; see `jaxik._urdf`)."""

    def __init__(self, path: str, tip: str):
        def attr(el, name: str, default: str) -> str:
            value = None if el is None else el.get(name)
            return default if value is None else value

        def floats(el, name: str, default: str) -> list[float]:
            return [float(v) for v in attr(el, name, default).split()]

        self.tree = ET.parse(path)
        root = self.tree.getroot()
        by_child = {attr(j.find("child"), "link", ""): j for j in root.iter("joint")}
        path_joints = []
        link = tip
        while link in by_child:
            j = by_child[link]
            path_joints.append(j)
            link = attr(j.find("parent"), "link", "")
        self.path = list(reversed(path_joints))
        self.base = link
        self.tip = tip
        self.links = {tip} | {attr(j.find("parent"), "link", "") for j in self.path}
        self.joints = []
        for j in self.path:
            origin, kind, lim = j.find("origin"), j.get("type"), j.find("limit")
            axis = np.array(floats(j.find("axis"), "xyz", "1 0 0"))
            lo, hi = (-math.pi, math.pi)
            if kind in ("revolute", "prismatic"):
                lo, hi = float(attr(lim, "lower", "0")), float(attr(lim, "upper", "0"))
            T = np.eye(4)
            T[:3, :3] = _rpy(*floats(origin, "rpy", "0 0 0"))
            T[:3, 3] = floats(origin, "xyz", "0 0 0")
            unit = axis if kind == "fixed" else axis / np.linalg.norm(axis)
            self.joints.append((kind, T, unit, lo, hi))
        moving = [j for j in self.joints if j[0] != "fixed"]
        self.lower = np.array([j[3] for j in moving])
        self.upper = np.array([j[4] for j in moving])

    def fk(self, q: np.ndarray) -> np.ndarray:
        """The tip's poses (B, 4, 4) for joint vectors q (B, n) (float64)."""
        q = np.asarray(q, np.float64)
        T = np.broadcast_to(np.eye(4), (len(q), 4, 4)).copy()
        i = 0
        for kind, origin, axis, _, _ in self.joints:
            T = T @ origin
            if kind == "fixed":
                continue
            M = np.broadcast_to(np.eye(4), (len(q), 4, 4)).copy()
            if kind == "prismatic":
                M[:, :3, 3] = q[:, i, None] * axis
            else:
                M[:, :3, :3] = _rodrigues(q[:, i, None] * axis)
            T = T @ M
            i += 1
        return T

    def goals(self, seed: int, count: int) -> tuple[np.ndarray, np.ndarray]:
        """Tip poses (count, 4, 4) of uniform in-limit joint vectors, and those vectors."""
        q = np.random.default_rng(seed).uniform(self.lower, self.upper, (count, len(self.lower)))
        return self.fk(q), q

    def errors(self, q: np.ndarray, goals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Position error (m) and orientation error (rad) of joint vectors q against tip
        goals (4, 4) — or positions (3,), then the orientation error is 0."""
        T = self.fk(q)
        goals = np.asarray(goals, np.float64)
        if goals.ndim == 2:
            return np.linalg.norm(T[:, :3, 3] - goals, axis=1), np.zeros(len(goals))
        pos = np.linalg.norm(T[:, :3, 3] - goals[:, :3, 3], axis=1)
        rel = goals[:, :3, :3] @ np.swapaxes(T[:, :3, :3], 1, 2)
        return pos, rotation_angle(rel)

    def within(self, q: np.ndarray, slack: float = 0.0) -> np.ndarray:
        """Whether each joint vector (B, n) is within the limits, to 1e-9 and a relative
        ``slack`` of each bound."""
        lo = self.lower - 1e-9 - slack * np.abs(self.lower)
        hi = self.upper + 1e-9 + slack * np.abs(self.upper)
        return np.all((q >= lo) & (q <= hi), axis=1)

    def write_chain(self, path: str) -> None:
        """The same URDF with only the chain's links and joints (other branches — a
        hand's fingers — removed): ikpy follows a link's first child, not a named tip."""
        keep = self.links
        robot = ET.Element("robot", name=self.tree.getroot().get("name", "robot"))
        for el in self.tree.getroot():
            if el.tag == "link" and el.get("name") in keep:
                robot.append(ET.Element("link", name=el.get("name", "")))
            elif el.tag == "joint" and el in self.path:
                robot.append(el)
        ET.ElementTree(robot).write(path)


def peer_solve(name: str, chain: UrdfChain, urdf: str, goals: np.ndarray, q0):
    """A peer on a URDF chain, one target at a time from ``q0``, after a warm-up:
    position goals (B, 3) or tip poses (B, 4, 4). Returns the joint vectors (B, n), each
    query's seconds (B,), the CPU seconds of the queries (loading the file and the
    warm-up not counted) and the peer's name, version and settings."""
    pose = goals.ndim == 3
    n = len(chain.lower)
    if name == "ikpy":
        import warnings

        from ikpy.chain import Chain

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = Chain.from_urdf_file(urdf, base_elements=[chain.base])
            c.active_links_mask = [link.joint_type != "fixed" for link in c.links]
        active = np.flatnonzero(c.active_links_mask)
        init = np.zeros(len(c.links))
        init[active] = q0

        def solve(g):
            if pose:
                x = c.inverse_kinematics(
                    target_position=g[:3, 3], target_orientation=g[:3, :3],
                    orientation_mode="all", initial_position=init,
                )  # fmt: skip
            else:
                x = c.inverse_kinematics(target_position=g, initial_position=init)
            return x[active]

        settings = "inverse_kinematics defaults (scipy least_squares)" + (
            ", orientation_mode='all'" if pose else ""
        )
        version = __import__("ikpy").__version__
    else:
        import roboticstoolbox as rtb
        from spatialmath import SE3

        with __import__("warnings").catch_warnings():
            __import__("warnings").simplefilter("ignore")
            robot = rtb.Robot.URDF(urdf)
        mask = np.ones(6) if pose else np.array([1, 1, 1, 0, 0, 0], float)

        def solve(g):
            T = SE3(g, check=False) if pose else SE3.Trans(*g)
            return robot.ik_LM(T, q0=q0, tol=1e-12, mask=mask, joint_limits=True)[0]

        settings = (
            f"ik_LM (C++) tol=1e-12, {'full pose' if pose else 'position'} mask, "
            "joint_limits=True, default restarts (slimit=100)"
        )
        version = __import__("roboticstoolbox").__version__
    solve(goals[0])
    qs, times, c0 = [], [], cpu_seconds()
    for g in goals:
        t0 = time.perf_counter()
        qs.append(np.asarray(solve(g), np.float64)[:n])
        times.append(time.perf_counter() - t0)
    about = dict(peer=name, version=version, settings=settings)
    return np.stack(qs), np.asarray(times), cpu_seconds() - c0, about


def urdf_peer(name: str, chain: UrdfChain, urdf: str, goals: np.ndarray, q0) -> dict:
    """A peer on a URDF problem (the HHH arm's URDF too), one target at a time from
    ``q0`` (jaxik's start pose), after a warm-up (`peer_solve`), scored by the
    independent URDF FK (`UrdfChain`)."""
    qs, times, cpu, about = peer_solve(name, chain, urdf, goals, q0)
    wall = float(np.sum(times))
    pos, ang = chain.errors(qs, goals)
    err = np.maximum(pos, ang)
    return about | dict(
        goals=len(goals),
        solves_per_s=len(goals) / wall,
        cpu_per_wall=cpu / wall,
        success_1e6=float(np.mean(err <= 1e-6)),
        success_1e4=float(np.mean(err <= 1e-4)),
        median_error=float(np.median(err)),
        within_limits=float(np.mean(chain.within(qs))),
    )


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
