"""The shared catalogue: arm codes, arms and random in-limit poses."""

import signal
import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import numpy as np

import jaxik as jk
from jaxik._jobs.peers import numpy_tree  # noqa: F401  (the bench scores skeletons by it too)

CODES = jk.all_codes(3)
SEED = 20261213


def key(*ints: int):
    k = jax.random.key(SEED)
    for i in ints:
        k = jax.random.fold_in(k, i)
    return k


def poses(arm: jk.Arm, count: int, seed: int = 0):
    """count random padded in-limit poses."""
    keys = jax.random.split(key(seed, len(arm.code or "")), count)
    return jax.vmap(jk.random_pose, in_axes=(0, None))(keys, arm)


def flat_poses(arm: jk.Arm, count: int, seed: int = 0):
    return jax.vmap(arm.to_flat)(poses(arm, count, seed))


def central_difference(f, x, h=1e-6):
    x = np.asarray(x, dtype=np.float64)
    cols = []
    for i in range(x.size):
        d = np.zeros_like(x)
        d.flat[i] = h
        cols.append(
            (np.asarray(f(jnp.asarray(x + d))) - np.asarray(f(jnp.asarray(x - d)))) / (2 * h)
        )
    return np.stack(cols, axis=-1)


def assert_cli_error(*args: str, fragment: str, process: bool = False) -> None:
    """``jaxik ARGS`` fails with one line naming ``fragment``, no traceback: through
    `jaxik._cli.main` in this process (its float64 setting restored after), or with
    ``process`` as ``python -m jaxik ARGS`` in a new one (the whole entry path)."""
    if process:
        proc = subprocess.run(
            [sys.executable, "-m", "jaxik", *args], capture_output=True, text=True, timeout=300
        )
        code, err = proc.returncode, proc.stderr
    else:
        import contextlib
        import io

        import jax

        from jaxik._cli import main

        x64, buffer = jax.config.read("jax_enable_x64"), io.StringIO()
        handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            with contextlib.redirect_stderr(buffer), contextlib.redirect_stdout(io.StringIO()):
                try:
                    code = main(list(args))
                except SystemExit as exc:  # argparse's own errors
                    code = exc.code if isinstance(exc.code, int) else 1
        finally:
            jax.config.update("jax_enable_x64", x64)
        err = buffer.getvalue()
        left = {s: signal.getsignal(s) for s in handlers}
        assert left == handlers, (args, handlers, left)  # main() restores the handlers
    assert code != 0
    assert fragment in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def wait_for(predicate, timeout: float = 30.0, every: float = 0.05) -> bool:
    """Poll ``predicate`` until it is true or ``timeout`` seconds have passed."""
    import time

    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(every)
    return bool(predicate())


def numpy_rotation(w) -> np.ndarray:
    """exp([ω]×) by Rodrigues' formula in NumPy float64."""
    w = np.asarray(w, np.float64)
    th = np.linalg.norm(w)
    if th < 1e-300:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def numpy_swing_twist(R: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, float, float]:
    """A rotation matrix's swing–twist coordinates about the unit axis a, from the
    matrix alone: the axis's image d = R a (the swing moves a onto d along their great
    circle, angle σ), and the twist τ, the angle of the rest S⁻¹R (a rotation about a)."""
    d = R @ a
    sigma = float(np.arccos(np.clip(a @ d, -1.0, 1.0)))
    n = np.cross(a, d)
    S = numpy_rotation(sigma * n / np.linalg.norm(n)) if np.linalg.norm(n) > 1e-12 else np.eye(3)
    T = S.T @ R
    b = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    b /= np.linalg.norm(b)
    c = np.cross(a, b)
    return d, sigma, float(np.arctan2(c @ (T @ b), b @ (T @ b)))


def numpy_within_limits(arm: jk.Arm, q, slack: float = 1e-9) -> bool:
    """Whether a padded pose (n, 3) keeps one arm's limits, judged here in NumPy float64
    from the arm's arrays alone (no jaxik code): slot boxes, a ball's |ω| ≤ θmax, and a
    swing–twist ball's cone about its link and twist range (`numpy_swing_twist`)."""
    q = np.asarray(q, np.float64)
    types = np.asarray(arm.joint_types)
    lo, hi = np.asarray(arm.lower, np.float64), np.asarray(arm.upper, np.float64)
    if not ((q >= lo - slack) & (q <= hi + slack)).all():
        return False
    for i, t in enumerate(types):
        if t != 2:
            continue
        if np.linalg.norm(q[i]) > float(arm.ball_limit[i]) + slack:
            return False
        swing, tlo, thi = (float(x[i]) for x in (arm.swing_limit, arm.twist_lower, arm.twist_upper))
        if np.isfinite(swing) or np.isfinite(tlo):
            link = np.asarray(arm.links[i], np.float64)
            _, sigma, tau = numpy_swing_twist(numpy_rotation(q[i]), link / np.linalg.norm(link))
            if sigma > swing + slack:
                return False
            if np.isfinite(tlo):
                mid, half = 0.5 * (tlo + thi), 0.5 * (thi - tlo)
                off = (tau - mid + np.pi) % (2 * np.pi) - np.pi
                if abs(off) > half + slack:
                    return False
    return True


_LIMIT_FIELDS = (
    "joint_types", "lower", "upper", "ball_limit", "swing_limit", "twist_lower", "twist_upper",
    "links",
)  # fmt: skip


def numpy_all_within(arms, qs, slack: float | None = None) -> bool:
    """`numpy_within_limits` for every pose of a batch (B, n, 3): one arm shared, or a
    stacked batch (one arm a pose). ``slack`` defaults to the poses' rounding."""
    qs = np.asarray(qs)
    if slack is None:
        slack = 1e-9 if qs.dtype == np.float64 else 1e-5
    fields = {f: np.asarray(getattr(arms, f)) for f in _LIMIT_FIELDS}
    stacked = fields["joint_types"].ndim == 2
    for b, q in enumerate(qs):
        one = types.SimpleNamespace(**{f: (v[b] if stacked else v) for f, v in fields.items()})
        if not numpy_within_limits(one, q, slack):
            return False
    return True


def numpy_frames(arm: jk.Arm, q) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions p_0 … p_n and rotations R_0 … R_n by an FK written here in NumPy
    float64, independent of jaxik's kernel: per joint a 4×4 homogeneous transform (hinge:
    Rodrigues about the unit axis; prismatic: a slide along it; ball: Rodrigues of ω),
    then the link offset, from the arm's base position. ``arm`` one Arm or a stacked
    batch; ``q`` padded, (n, 3) or (batch, n, 3); the results (…, n+1, 3) and
    (…, n+1, 3, 3)."""
    q = np.asarray(q, np.float64)
    single = q.ndim == 2
    q = q[None] if single else q
    types = np.broadcast_to(np.asarray(arm.joint_types), q.shape[:2])
    axes = np.broadcast_to(np.asarray(arm.axes, np.float64), q.shape)
    links = np.broadcast_to(np.asarray(arm.links, np.float64), q.shape)
    base = np.broadcast_to(np.asarray(arm.base, np.float64), (q.shape[0], 3))

    rot = numpy_rotation
    n = q.shape[1]
    points = np.zeros((q.shape[0], n + 1, 3))
    rotations = np.zeros((q.shape[0], n + 1, 3, 3))
    for b in range(q.shape[0]):
        T = np.eye(4)
        T[:3, 3] = base[b]
        points[b, 0] = base[b]
        rotations[b, 0] = T[:3, :3]
        for i in range(n):
            J = np.eye(4)
            t = types[b, i]
            if t == jk.HINGE:
                J[:3, :3] = rot(q[b, i, 0] * axes[b, i])
            elif t == jk.PRISMATIC:
                J[:3, 3] = q[b, i, 0] * axes[b, i]
            else:
                J[:3, :3] = rot(q[b, i])
            L = np.eye(4)
            L[:3, 3] = links[b, i]
            # p_i = p_{i-1} + R_i (link_i + d a_i): joint motion, then the rotated link
            T = T @ J @ L
            points[b, i + 1] = T[:3, 3]
            rotations[b, i + 1] = T[:3, :3]
    return (points[0], rotations[0]) if single else (points, rotations)


def numpy_tip_pose(arm: jk.Arm, q) -> np.ndarray:
    """One arm's tip pose (4, 4) by `numpy_frames`: the last frame turned by ``arm.tip``."""
    points, rotations = numpy_frames(arm, q)
    T = np.eye(4)
    T[:3, :3] = rotations[-1] @ np.asarray(arm.tip, np.float64)
    T[:3, 3] = points[-1]
    return T


def numpy_effector(arm: jk.Arm, q) -> np.ndarray:
    """End effectors by the NumPy FK of `numpy_frames` (independent of jaxik's kernel)."""
    return numpy_frames(arm, q)[0][..., -1, :]


# a chain with every joint kind the parser takes: revolute, continuous, prismatic and
# fixed joints, origins with rpy, a non-unit axis, a fixed joint before the first moving
# joint and two after the last, and an off-path branch with a mimic joint
URDF_SAMPLE = """<robot name="sample">
  <link name="world"/> <link name="base"/> <link name="a"/> <link name="b"/>
  <link name="c"/> <link name="d"/> <link name="flange"/> <link name="tool"/>
  <link name="finger"/>
  <joint name="mount" type="fixed">
    <parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.3 -0.2 0.5"/>
  </joint>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="a"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 2"/>
    <limit lower="-2.5" upper="2.5" effort="1" velocity="1"/>
  </joint>
  <joint name="j2" type="prismatic">
    <parent link="a"/><child link="b"/>
    <origin xyz="0.05 0 0.3" rpy="1.2 0.1 -0.4"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-0.1" upper="0.25" effort="1" velocity="1"/>
  </joint>
  <joint name="j3" type="continuous">
    <parent link="b"/><child link="c"/>
    <origin xyz="0.2 0.1 0" rpy="-0.7 0.4 2.0"/><axis xyz="1 0 0"/>
  </joint>
  <joint name="j4" type="revolute">
    <parent link="c"/><child link="d"/>
    <origin xyz="0 0.25 0.05" rpy="0 1.5707963267948966 0"/><axis xyz="0 1 0"/>
    <limit lower="-1.0" upper="2.0" effort="1" velocity="1"/>
  </joint>
  <joint name="flange_joint" type="fixed">
    <parent link="d"/><child link="flange"/><origin xyz="0 0 0.1" rpy="0 0 0.785"/>
  </joint>
  <joint name="tool_joint" type="fixed">
    <parent link="flange"/><child link="tool"/><origin xyz="0.03 0 0.12" rpy="0.2 0.3 0"/>
  </joint>
  <joint name="finger_joint" type="prismatic">
    <parent link="d"/><child link="finger"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/><mimic joint="j4"/>
  </joint>
</robot>"""


def humanoid(dtype=None) -> "jk.Skeleton":
    """The shipped humanoid (`jaxik.humanoid`): 20 joints, 52 DoF, 5 effectors, every kind
    of limit."""
    return jk.humanoid(dtype)


def fork(root_limit=None, root="pinned"):
    """A ball root with two branches (a hinge, then a ball with a swing limit), an
    effector at each end: a tree whose root moves both (pinned, or on a free base)."""
    joints = [
        dict(name="root", parent=None, type="B", offset=(0, 0, 0), ball_limit=root_limit),
        dict(name="l", parent="root", type="H", offset=(0.4, 0.1, 0), axis=(0, 0, 1),
             limits=(-2.0, 2.0)),
        dict(name="l_ball", parent="l", type="B", offset=(0.3, 0, 0), swing_limit=1.2),
        dict(name="r", parent="root", type="H", offset=(-0.4, 0.1, 0), axis=(0, 1, 0),
             limits=(-2.0, 2.0)),
        dict(name="r_ball", parent="r", type="B", offset=(-0.3, 0, 0), swing_limit=1.2),
    ]  # fmt: skip
    ends = {"left": ("l_ball", (0.25, 0, 0)), "right": ("r_ball", (-0.25, 0, 0.05))}
    return jk.Skeleton.build(joints, ends, root=root)


def slide_branch():
    """A ball root with a slide on one branch and a hinge on the other: a tree whose
    slide is not a free root's (FABRIK refuses it)."""
    joints = [
        dict(name="root", parent=None, type="B"),
        dict(name="a", parent="root", type="P", offset=(0.3, 0, 0), axis=(1, 0, 0)),
        dict(name="b", parent="root", type="H", offset=(-0.3, 0, 0), axis=(0, 0, 1)),
    ]
    return jk.Skeleton.build(joints, {"l": ("a", (0.2, 0, 0)), "r": ("b", (-0.2, 0, 0))})
