"""URDF chains: the parser's joint kinds and errors, and forward kinematics against
Pinocchio (an independent implementation reading the same file)."""

import numpy as np
import pinocchio as pin
import pytest

import jaxik as jk
from helpers import URDF_SAMPLE as SAMPLE


def _pinocchio_pose(urdf: str, names, q, tip: str, base: str | None = None) -> np.ndarray:
    """The 4×4 pose of ``tip`` (relative to ``base``) for the joints ``names`` at q,
    every other joint at 0 — computed by Pinocchio."""
    model = pin.buildModelFromXML(urdf)
    data = model.createData()
    x = pin.neutral(model)
    for name, value in zip(names, q, strict=True):
        jid = model.getJointId(name)
        joint = model.joints[jid]
        if joint.nq == 2:  # a continuous joint: (cos, sin)
            x[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            x[joint.idx_q] = value
    pin.forwardKinematics(model, data, x)
    pin.updateFramePlacements(model, data)
    pose = data.oMf[model.getFrameId(tip)]
    if base is not None:
        pose = data.oMf[model.getFrameId(base)].inverse() * pose
    return np.asarray(pose.homogeneous)


def _random_in_limits(arm: jk.Arm, rng, count: int) -> np.ndarray:
    lo, hi = np.asarray(arm.lower[:, 0]), np.asarray(arm.upper[:, 0])
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    return rng.uniform(lo, hi, size=(count, arm.n_joints))


def _urdf_text(path: str) -> str:
    with open(path, encoding="utf-8") as f:
        return f.read()


@pytest.mark.parametrize(
    "path, tip, prefix",
    [
        (jk.PANDA_URDF, "panda_hand", "panda_joint"),
        (jk.IIWA14_URDF, "lbr_iiwa_link_7", "lbr_iiwa_joint_"),
    ],
)
def test_shipped_arm_poses_match_pinocchio(path, tip, prefix):
    arm = jk.Arm.from_urdf(path, tip=tip)
    names = jk.urdf_joints(path, tip=tip)
    assert arm.code == "HHHHHHH"
    assert names == [f"{prefix}{i}" for i in range(1, 8)]
    rng = np.random.default_rng(7)
    text = _urdf_text(path)
    for q in _random_in_limits(arm, rng, 25):
        ours = np.asarray(jk.end_pose(arm, q))
        theirs = _pinocchio_pose(text, names, q, tip)
        np.testing.assert_allclose(ours, theirs, atol=1e-9, rtol=0)
        np.testing.assert_allclose(np.asarray(jk.end_effector(arm, q)), theirs[:3, 3], atol=1e-9)


def test_panda_chain_from_an_inner_base_matches_pinocchio():
    arm = jk.Arm.from_urdf(jk.PANDA_URDF, tip="panda_link8", base="panda_link2")
    names = jk.urdf_joints(jk.PANDA_URDF, tip="panda_link8", base="panda_link2")
    assert names == [f"panda_joint{i}" for i in range(3, 8)]
    rng = np.random.default_rng(8)
    text = _urdf_text(jk.PANDA_URDF)
    for q in _random_in_limits(arm, rng, 10):
        theirs = _pinocchio_pose(text, names, q, "panda_link8", base="panda_link2")
        np.testing.assert_allclose(np.asarray(jk.end_pose(arm, q)), theirs, atol=1e-9)


def test_every_joint_kind_matches_pinocchio():
    arm = jk.Arm.from_urdf(SAMPLE, tip="tool")
    assert arm.code == "HPHH"
    assert jk.urdf_joints(SAMPLE, tip="tool") == ["j1", "j2", "j3", "j4"]
    np.testing.assert_allclose(np.asarray(arm.lower[:, 0]), [-2.5, -0.1, -np.inf, -1.0])
    np.testing.assert_allclose(np.asarray(arm.upper[:, 0]), [2.5, 0.25, np.inf, 2.0])
    rng = np.random.default_rng(9)
    for q in _random_in_limits(arm, rng, 25):
        theirs = _pinocchio_pose(SAMPLE, ["j1", "j2", "j3", "j4"], q, "tool")
        np.testing.assert_allclose(np.asarray(jk.end_pose(arm, q)), theirs, atol=1e-12)


def test_a_hand_worked_chain():
    # base at (0, 0, 1); a hinge about z, then 1 m along x to a slide along x, then a
    # fixed quarter turn about z to the tip: at θ = 90°, d = 0.5 the tip is at
    # (0, 1.5, 1) and faces +x rotated twice by a quarter turn (a half turn about z)
    urdf = """<robot name="hand">
      <link name="l0"/><link name="l1"/><link name="l2"/><link name="tip"/>
      <joint name="h" type="continuous"><parent link="l0"/><child link="l1"/>
        <origin xyz="0 0 1"/><axis xyz="0 0 1"/></joint>
      <joint name="s" type="prismatic"><parent link="l1"/><child link="l2"/>
        <origin xyz="1 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="1"/></joint>
      <joint name="f" type="fixed"><parent link="l2"/><child link="tip"/>
        <origin rpy="0 0 1.5707963267948966"/></joint>
    </robot>"""
    arm = jk.Arm.from_urdf(urdf, tip="tip", dtype=np.float32)
    assert arm.dtype == np.float32
    pose = np.asarray(jk.end_pose(arm, np.array([np.pi / 2, 0.5], np.float32)))
    np.testing.assert_allclose(pose[:3, 3], [0.0, 1.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(pose[:3, :3], np.diag([-1.0, -1.0, 1.0]), atol=1e-6)


def test_the_panda_default_pose_is_inside_its_limits_and_bent():
    arm = jk.Arm.from_urdf(jk.PANDA_URDF, tip="panda_hand")
    q = np.asarray(arm.default_pose()[:, 0])
    lo, hi = np.asarray(arm.lower[:, 0]), np.asarray(arm.upper[:, 0])
    assert np.all((q > lo) & (q < hi)), (q, lo, hi)  # strictly inside: the elbow is bent
    assert q[3] < -1.0  # joint 4's range is [−3.07, −0.07]: its middle, not 0.4


def _replace(old: str, new: str) -> str:
    assert old in SAMPLE
    return SAMPLE.replace(old, new)


@pytest.mark.parametrize(
    ("source", "tip", "base", "message"),
    [
        (SAMPLE, "nowhere", None, "tip link 'nowhere' is not in the URDF"),
        (SAMPLE, "tool", "nowhere", "base link 'nowhere' is not in the URDF"),
        (SAMPLE, "c", "finger", "link 'finger' is not on the path"),
        (SAMPLE, "finger", None, "mimics another joint"),
        (SAMPLE, "base", None, "no revolute, continuous, prismatic or spherical joint"),
        (_replace('name="j3" type="continuous"', 'name="j3" type="floating"'), "tool", None,
         "floating joints are not supported"),
        (_replace('name="j3" type="continuous"', 'name="j3" type="planar"'), "tool", None,
         "planar joints are not supported"),
        (_replace('name="j3" type="continuous"', 'name="j3" type="screw"'), "tool", None,
         "unknown joint type 'screw'"),
        (_replace('<parent link="flange"/>', '<parent link="ghost"/>'), "tool", None,
         "its parent link 'ghost' is not a link"),
        (_replace('<child link="finger"/>', '<child link="d"/>'), "tool", None,
         "link 'd' is the child of joints"),
        (_replace('<limit lower="-1.0" upper="2.0"', '<limit upper="2.0"'), "tool", None,
         "needs <limit lower=...>"),
        (_replace('lower="-1.0" upper="2.0"', 'lower="2.5" upper="2.0"'), "tool", None,
         "lower limit 2.5 > upper limit 2.0"),
        (_replace('<axis xyz="1 0 0"/>', '<axis xyz="0 0 0"/>'), "tool", None,
         "its axis must be non-zero"),
        (_replace('xyz="0.2 0.1 0"', 'xyz="0.2 0.1"'), "tool", None,
         "xyz needs 3 finite numbers"),
        (_replace('xyz="0.2 0.1 0"', 'xyz="0.2 one 0"'), "tool", None, "is not numbers"),
        (SAMPLE.replace('<link name="c"/>', '<link name="c"/><link name="c"/>'), "tool", None,
         "names link(s) ['c'] more than once"),
        ("<robot><link", "tool", None, "not valid XML"),
        ("<model/>", "tool", None, "root element is <robot>"),
        ("/no/such/file.urdf", "tool", None, "no URDF file at '/no/such/file.urdf'"),
    ],
)  # fmt: skip
def test_urdf_errors_name_the_problem(source, tip, base, message):
    with pytest.raises(ValueError, match=None) as err:
        jk.Arm.from_urdf(source, tip=tip, base=base)
    assert message in str(err.value)


def test_a_source_of_the_wrong_type_is_a_type_error():
    with pytest.raises(TypeError, match="a file path, XML text or bytes, got float"):
        jk.Arm.from_urdf(3.0, tip="tool")


def test_a_urdf_file_path_and_bad_dtype(tmp_path):
    path = tmp_path / "sample.urdf"
    path.write_text(SAMPLE)
    assert jk.Arm.from_urdf(path, tip="tool").code == "HPHH"
    with pytest.raises(ValueError, match="dtype must be float32 or float64"):
        jk.Arm.from_urdf(path, tip="tool", dtype=np.int32)


def test_the_benchmarks_urdf_fk_and_scoring_are_pinocchios():
    """`jaxik bench` scores URDF problems with its own NumPy FK (the file's transforms
    composed joint by joint): it must agree with Pinocchio, and its errors with a hand
    perturbation of the goal."""
    from jaxik._jobs.peers import UrdfChain

    chain = UrdfChain(jk.PANDA_URDF, "panda_hand")
    poses, q = chain.goals(seed=3, count=20)
    text = _urdf_text(jk.PANDA_URDF)
    names = [f"panda_joint{i}" for i in range(1, 8)]
    for T, x in zip(poses, q, strict=True):
        np.testing.assert_allclose(T, _pinocchio_pose(text, names, x, "panda_hand"), atol=1e-12)
    assert np.all(chain.within(q))
    moved = poses.copy()
    moved[:, :3, 3] += [3e-6, 0.0, 4e-6]  # 5e-6 m away
    c, s = np.cos(2e-6), np.sin(2e-6)
    moved[:, :3, :3] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ moved[:, :3, :3]
    pos, ang = chain.errors(q, moved)
    np.testing.assert_allclose(pos, 5e-6, rtol=1e-6)
    np.testing.assert_allclose(ang, 2e-6, rtol=1e-4)
    pos_only, zero = chain.errors(q, moved[:, :3, 3])
    np.testing.assert_allclose(pos_only, 5e-6, rtol=1e-6)
    assert np.all(zero == 0)


def test_the_benchmarks_pruned_chain_keeps_the_tip_pose(tmp_path):
    from jaxik._jobs.peers import UrdfChain

    chain = UrdfChain(jk.PANDA_URDF, "panda_hand")
    path = tmp_path / "chain.urdf"
    chain.write_chain(str(path))
    pruned = jk.Arm.from_urdf(path, tip="panda_hand")
    text = path.read_text()
    assert "finger" not in text and text.count("<joint") == 9  # 7 moving, 2 fixed
    q = chain.goals(seed=4, count=1)[1][0]
    np.testing.assert_allclose(np.asarray(jk.end_pose(pruned, q)), chain.fk(q[None])[0], atol=1e-12)


@pytest.mark.parametrize("encoding", ["utf-8", "utf-16", "iso-8859-1"])
def test_a_file_in_its_declared_encoding_with_stray_bytes_reads_as_the_text(tmp_path, encoding):
    """A URDF file is handed to the XML parser as bytes, which follows its declaration
    (as pybullet's reader does); a trailing NUL byte and CRLF line ends are read too."""
    text = SAMPLE.replace('<robot name="sample">', '<robot name="sample"><!-- Müller -->')
    declared = f'<?xml version="1.0" encoding="{encoding}"?>\n' + text.replace("\n", "\r\n")
    data = declared.encode(encoding) + (b"\x00" if encoding != "utf-16" else b"")
    path = tmp_path / f"arm-{encoding}.urdf"
    path.write_bytes(data)
    want = jk.Arm.from_urdf(SAMPLE, tip="tool")
    for source in (str(path), data):
        got = jk.Arm.from_urdf(source, tip="tool")
        assert got.code == want.code
        for name in ("axes", "links", "lower", "upper", "base", "tip"):
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name))


def test_an_axis_of_huge_entries_is_its_direction_and_undecodable_bytes_are_one_line():
    huge = SAMPLE.replace('<axis xyz="1 0 0"/>', '<axis xyz="1e308 1e308 0"/>')
    arm = jk.Arm.from_urdf(huge, tip="tool")
    plain = jk.Arm.from_urdf(
        SAMPLE.replace('<axis xyz="1 0 0"/>', '<axis xyz="1 1 0"/>'), tip="tool"
    )
    np.testing.assert_allclose(arm.axes, plain.axes, atol=1e-15)
    bad = b'<?xml version="1.0" encoding="utf-8"?>\n<robot name="\xff\xfe"/>'
    with pytest.raises(ValueError, match="not valid XML|cannot be decoded"):
        jk.Arm.from_urdf(bad, tip="tool")


# -- trees: Skeleton.from_urdf ---------------------------------------------------------

TREE = """<robot name="torso">
  <link name="world"/><link name="pelvis"/><link name="spine"/><link name="chest"/>
  <link name="l_upper"/><link name="l_fore"/><link name="l_hand"/><link name="l_finger"/>
  <link name="r_upper"/><link name="r_fore"/><link name="r_hand"/>
  <link name="thigh"/><link name="foot"/><link name="antenna"/>
  <joint name="mount" type="fixed"><parent link="world"/><child link="pelvis"/>
    <origin xyz="0.1 0 0.9" rpy="0.1 -0.2 0.3"/></joint>
  <joint name="waist" type="revolute"><parent link="pelvis"/><child link="spine"/>
    <origin xyz="0 0 0.1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <joint name="back" type="JOINT_KIND"><parent link="spine"/><child link="chest"/>
    <origin xyz="0 0.02 0.3" rpy="0.4 0 -0.3"/><axis xyz="0 1 0"/>
    <limit lower="-0.5" upper="1.2" effort="1" velocity="1"/></joint>
  <joint name="l_shoulder" type="revolute"><parent link="chest"/><child link="l_upper"/>
    <origin xyz="0 0.2 0.1" rpy="1.2 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
  <joint name="l_elbow" type="revolute"><parent link="l_upper"/><child link="l_fore"/>
    <origin xyz="0 0 -0.3" rpy="0 0.5 0"/><axis xyz="0 1 1"/>
    <limit lower="0" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="l_wrist" type="fixed"><parent link="l_fore"/><child link="l_hand"/>
    <origin xyz="0.01 0 -0.25" rpy="0.3 0.2 0.1"/></joint>
  <joint name="l_grip" type="prismatic"><parent link="l_hand"/><child link="l_finger"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" effort="1" velocity="1"/><mimic joint="l_elbow"/></joint>
  <joint name="r_shoulder" type="continuous"><parent link="chest"/><child link="r_upper"/>
    <origin xyz="0 -0.2 0.1" rpy="-1.2 0 0.2"/><axis xyz="0 0 1"/></joint>
  <joint name="r_elbow" type="prismatic"><parent link="r_upper"/><child link="r_fore"/>
    <origin xyz="0 0 -0.3"/><axis xyz="0 0 -1"/>
    <limit lower="-0.1" upper="0.1" effort="1" velocity="1"/></joint>
  <joint name="r_wrist" type="fixed"><parent link="r_fore"/><child link="r_hand"/>
    <origin xyz="0 0 -0.2" rpy="0 0 1.5"/></joint>
  <joint name="hip" type="revolute"><parent link="pelvis"/><child link="thigh"/>
    <origin xyz="0 0.1 -0.1" rpy="0 0.2 0"/><axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
  <joint name="knee" type="revolute"><parent link="thigh"/><child link="foot"/>
    <origin xyz="0 0 -0.45"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="2" effort="1" velocity="1"/></joint>
  <joint name="aerial" type="revolute"><parent link="chest"/><child link="antenna"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"""

TREE_EFFECTORS = {
    "l_hand": ("l_hand", (0.0, 0.03, -0.05)),
    "r_hand": "r_hand",
    "foot": ("foot", (0.1, 0.0, 0.0)),
}


def _rotvec(w) -> np.ndarray:
    t = np.linalg.norm(w)
    if t < 1e-15:
        return np.eye(3)
    k = np.asarray(w) / t
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def _numpy_urdf_tree(urdf: str, values: dict, links) -> dict:
    """Each of ``links``' 4×4 world pose: the URDF's transforms composed joint by joint
    (Trans(xyz)·Rot(rpy)·M(q)), written here without jaxik's parser. A spherical joint
    turns its child by the rotation vector ``values[name]`` given in world axes at rest,
    i.e. Cᵀω in its own frame, C the product of the origin rotations above it."""
    import xml.etree.ElementTree as ET

    from jaxik._urdf import rpy_matrix

    root = ET.fromstring(urdf)
    joint_of = {j.find("child").get("link"): j for j in root.findall("joint")}

    def num(el, attr, default):
        return (
            np.array([float(v) for v in el.get(attr).split()])
            if (el is not None and el.get(attr))
            else np.array(default, float)
        )

    def pose(link):  # (T, C): the link's pose and the origin rotations above it
        if link not in joint_of:
            return np.eye(4), np.eye(3)
        j = joint_of[link]
        T, C = pose(j.find("parent").get("link"))
        o = j.find("origin")
        A = np.eye(4)
        A[:3, :3], A[:3, 3] = rpy_matrix(num(o, "rpy", (0, 0, 0))), num(o, "xyz", (0, 0, 0))
        C = C @ A[:3, :3]
        M = np.eye(4)
        kind, q = j.get("type"), values.get(j.get("name"), 0.0)
        axis = num(j.find("axis"), "xyz", (1, 0, 0))
        axis = axis / np.linalg.norm(axis)
        if kind in ("revolute", "continuous"):
            M[:3, :3] = _rotvec(axis * q)
        elif kind == "prismatic":
            M[:3, 3] = axis * q
        elif kind == "spherical":
            M[:3, :3] = _rotvec(C.T @ np.asarray(q))
        return T @ A @ M, C

    return {link: pose(link)[0] for link in links}


def _effector_reference(urdf, skeleton, q):
    q = np.asarray(skeleton.to_flat(q)) if np.ndim(q) == 2 else q
    values, i = {}, 0
    for name, t in zip(skeleton.joint_names, np.asarray(skeleton.joint_types), strict=True):
        d = 3 if t == 2 else 1
        values[name] = q[i : i + d] if d == 3 else q[i]
        i += d
    links = [w if isinstance(w, str) else w[0] for w in TREE_EFFECTORS.values()]
    poses = _numpy_urdf_tree(urdf, values, links)
    out = []
    for w in TREE_EFFECTORS.values():
        link, point = (w, (0, 0, 0)) if isinstance(w, str) else w
        T = poses[link].copy()
        T[:3, 3] = T[:3, :3] @ np.asarray(point) + T[:3, 3]
        out.append(T)
    return np.stack(out)


def test_a_revolute_tree_matches_pinocchio_and_leaves_out_what_moves_no_effector():
    urdf = TREE.replace("JOINT_KIND", "revolute")
    sk = jk.Skeleton.from_urdf(urdf, effectors=TREE_EFFECTORS, dtype=np.float64)
    # depth first in file order; the mimic finger and the antenna move no effector
    assert sk.joint_names == (
        "waist", "back", "l_shoulder", "l_elbow", "r_shoulder", "r_elbow", "hip", "knee"
    )  # fmt: skip
    assert sk.code == "HHHHHPHH" and sk.effector_names == ("l_hand", "r_hand", "foot")
    names = list(sk.joint_names)
    rng = np.random.default_rng(21)
    lo, hi = np.asarray(sk.lower[:, 0]), np.asarray(sk.upper[:, 0])
    lo, hi = np.where(np.isfinite(lo), lo, -np.pi), np.where(np.isfinite(hi), hi, np.pi)
    for q in rng.uniform(lo, hi, size=(12, len(names))):
        ours = np.asarray(jk.effector_poses(sk, q))
        for k, w in enumerate(TREE_EFFECTORS.values()):
            link, point = (w, (0, 0, 0)) if isinstance(w, str) else w
            T = _pinocchio_pose(urdf, names, q, link)
            T[:3, 3] += T[:3, :3] @ np.asarray(point)
            np.testing.assert_allclose(ours[k], T, atol=1e-12)
        np.testing.assert_allclose(ours, _effector_reference(urdf, sk, q), atol=1e-12)


def test_a_spherical_joint_is_a_ball_and_the_tree_solves():
    urdf = TREE.replace("JOINT_KIND", "spherical")
    sk = jk.Skeleton.from_urdf(urdf, effectors=TREE_EFFECTORS, dtype=np.float64)
    assert sk.code == "HBHHHPHH" and sk.n_dof == 10
    rng = np.random.default_rng(22)
    for _ in range(8):
        q = np.asarray(sk.to_flat(sk.default_pose())) + rng.normal(0, 0.3, sk.n_dof)
        q = np.asarray(jk.project(sk, q))
        np.testing.assert_allclose(
            np.asarray(jk.effector_poses(sk, q)), _effector_reference(urdf, sk, q), atol=1e-12
        )
    # goals from poses within the limits, solved from the default pose
    qs = np.stack([np.asarray(jk.project(sk, q)) for q in rng.normal(0, 0.6, (32, sk.n_dof))])
    goals = np.stack([_effector_reference(urdf, sk, q)[:, :3, 3] for q in qs])
    sol = jk.solve_batch(sk, goals, solver="lm", tol=1e-9, max_steps=200)
    got = np.stack([_effector_reference(urdf, sk, q)[:, :3, 3] for q in np.asarray(sol.q)])
    err = np.linalg.norm(got - goals, axis=-1).max(axis=-1)
    assert np.mean(err < 1e-6) >= 0.9, err


def test_a_free_root_moves_the_whole_tree():
    urdf = TREE.replace("JOINT_KIND", "spherical")
    pinned = jk.Skeleton.from_urdf(urdf, effectors=TREE_EFFECTORS, dtype=np.float64)
    free = jk.Skeleton.from_urdf(urdf, effectors=TREE_EFFECTORS, root="free", dtype=np.float64)
    assert free.joint_names[:4] == ("root_x", "root_y", "root_z", "root_rotation")
    assert free.n_dof == pinned.n_dof + 6
    rng = np.random.default_rng(23)
    t, w, q = rng.normal(size=3), rng.normal(size=3), rng.normal(0, 0.3, pinned.n_dof)
    G = np.eye(4)
    G[:3, :3], G[:3, 3] = _rotvec(w), t
    want = G @ np.asarray(jk.effector_poses(pinned, q))
    got = np.asarray(jk.effector_poses(free, np.concatenate([t, w, q])))
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize(
    ("effectors", "base", "root", "error", "message"),
    [
        ({"h": "nowhere"}, None, "pinned", ValueError, "link 'nowhere' is not in the URDF"),
        ({"h": "pelvis"}, None, "pinned", ValueError, "no revolute, continuous, prismatic or"),
        ({"h": "foot"}, "chest", "pinned", ValueError, "link 'chest' is not on the path"),
        ({"h": ("foot", (1, 2))}, None, "pinned", ValueError, "its point must be 3 finite"),
        ({"h": "l_finger"}, None, "pinned", ValueError, "mimics another joint"),
        ({"h": "foot"}, None, "floating", ValueError, "root must be 'pinned' or 'free'"),
        ({}, None, "pinned", TypeError, "effectors must be a non-empty dict"),
    ],
)  # fmt: skip
def test_urdf_tree_errors_name_the_problem(effectors, base, root, error, message):
    urdf = TREE.replace("JOINT_KIND", "revolute")
    with pytest.raises(error, match=None) as err:
        jk.Skeleton.from_urdf(urdf, effectors=effectors, base=base, root=root)
    assert message in str(err.value)


def test_a_tree_file_with_stray_bytes_reads_as_its_text(tmp_path):
    text = TREE.replace("JOINT_KIND", "revolute")
    path = tmp_path / "torso.urdf"
    path.write_bytes(text.replace("\n", "\r\n").encode() + b"\x00")
    a = jk.Skeleton.from_urdf(path, effectors=TREE_EFFECTORS)
    b = jk.Skeleton.from_urdf(text, effectors=TREE_EFFECTORS)
    for name in ("axes", "offsets", "points", "tips", "lower", "upper"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
