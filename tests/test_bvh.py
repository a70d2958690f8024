"""BVH in and out: a hierarchy with every channel order, a hinge, a fixed joint, End
Sites and constant position channels, against a NumPy BVH FK written here (Euler
products of the channels, down the hierarchy); a written clip read back; messy and
broken files."""

import numpy as np
import pytest

import jaxik as jk

# (name, parent, offset, channels, end site): the test's own description of the file
XYZ = "Xposition Yposition Zposition"
NODES = [
    ("Hips", None, (0.1, 0.9, -0.2), f"{XYZ} Zrotation Xrotation Yrotation", None),
    ("Spine", "Hips", (0, 0.2, 0.01), "Xrotation Yrotation Zrotation", None),
    ("Neck", "Spine", (0, 0.3, 0), "", None),
    ("Head", "Neck", (0.01, 0.1, 0), "Yrotation Zrotation Xrotation", (0, 0.15, 0.02)),
    ("LArm", "Spine", (0.2, 0.25, 0), f"{XYZ} Zrotation Yrotation Xrotation", None),
    ("LElbow", "LArm", (0.3, 0, 0), "Yrotation", (0.25, 0, 0.01)),
    ("LLeg", "Hips", (0.1, -0.05, 0), "Zrotation Xrotation Yrotation", (0, -0.8, 0.05)),
]  # fmt: skip
ENDS = {"Head_end": 0, "LElbow_end": 1, "LLeg_end": 2}


def _text(frames: np.ndarray, sep: str = "\n", tail: str = "") -> str:
    out = ["HIERARCHY"]

    def emit(i, depth):
        name, parent, offset, chans, end = NODES[i]
        pad = "\t" * depth
        out.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        out.append(pad + "{")
        out.append(f"{pad}\tOFFSET {' '.join(map(str, offset))}")
        out.append(f"{pad}\tCHANNELS {len(chans.split())} {chans}".rstrip())
        for c, node in enumerate(NODES):
            if node[1] == name:
                emit(c, depth + 1)
        if end is not None:
            site = f"{pad}\t\tOFFSET {' '.join(map(str, end))}"
            out.extend([f"{pad}\tEnd Site", f"{pad}\t{{", site, f"{pad}\t}}"])
        out.append(pad + "}")

    emit(0, 0)
    out += ["MOTION", f"Frames: {len(frames)}", "Frame Time: 0.0333333"]
    out += [" ".join(f"{v:.10f}" for v in row) for row in frames]
    return sep.join(out) + sep + tail


def _frames(rng, count: int) -> np.ndarray:
    width = sum(len(n[3].split()) for n in NODES)
    data = rng.uniform(-175, 175, size=(count, width))
    data[:, :3] = rng.normal(size=(count, 3))
    data[:, 12:15] = [0.2, 0.25, 0.0]  # LArm's position channels: constant, as its OFFSET
    return data


def _axis(c: str, deg: float) -> np.ndarray:
    a = np.radians(deg)
    cs, s = np.cos(a), np.sin(a)
    return {
        "X": np.array([[1, 0, 0], [0, cs, -s], [0, s, cs]]),
        "Y": np.array([[cs, 0, s], [0, 1, 0], [-s, 0, cs]]),
        "Z": np.array([[cs, -s, 0], [s, cs, 0], [0, 0, 1]]),
    }[c]


def _numpy_bvh_fk(row: np.ndarray):
    """The End Sites' world positions and the root's, one frame, by BVH's own rule."""
    world, col, ends = {}, 0, []
    for name, parent, offset, chans, end in NODES:
        T = np.eye(4) if parent is None else world[parent].copy()
        local = np.eye(4)
        local[:3, 3] = offset
        for c in chans.split():
            value = row[col]
            col += 1
            if c.endswith("position"):
                local[:3, 3]["XYZ".index(c[0])] = value
            else:
                R = np.eye(4)
                R[:3, :3] = _axis(c[0], value)
                local = local @ R
        world[name] = T @ local
        if end is not None:
            ends.append(world[name][:3, :3] @ np.asarray(end) + world[name][:3, 3])
    return np.stack(ends), world["Hips"][:3, 3]


def test_skeleton_and_clip_match_a_numpy_bvh_fk():
    rng = np.random.default_rng(11)
    data = _frames(rng, 12)
    sk, clip = jk.Skeleton.from_bvh(_text(data, sep="\r\n", tail="\x00\x00"))
    assert sk.joint_names == ("Hips", "Spine", "Head", "LArm", "LElbow", "LLeg")  # Neck: fixed
    assert sk.code == "BBBBHB" and tuple(sk.effector_names) == tuple(ENDS)
    assert clip.q.shape == (12, sk.n_dof) and clip.frames == 12
    np.testing.assert_allclose(clip.frame_time, 0.0333333)
    root0 = np.asarray(sk.offsets[0])
    for row, q, root in zip(data, clip.q, clip.root, strict=True):
        ends, hips = _numpy_bvh_fk(row)
        np.testing.assert_allclose(root, hips, atol=1e-12)
        got = np.asarray(jk.effector_positions(sk, q)) - root0 + root
        np.testing.assert_allclose(got, ends, atol=1e-9)


def test_a_free_root_carries_the_clips_root_track_in_q():
    rng = np.random.default_rng(13)
    data = _frames(rng, 6)
    sk, clip = jk.Skeleton.from_bvh(_text(data), root="free")
    assert sk.joint_names[:4] == ("root_x", "root_y", "root_z", "Hips") and sk.code[:4] == "PPPB"
    np.testing.assert_array_equal(clip.q[:, :3], clip.root)
    for row, q in zip(data, clip.q, strict=True):
        ends, _ = _numpy_bvh_fk(row)
        np.testing.assert_allclose(np.asarray(jk.effector_positions(sk, q)), ends, atol=1e-9)


def test_a_written_clip_reads_back_to_the_same_motion(tmp_path):
    rng = np.random.default_rng(12)
    sk, clip = jk.Skeleton.from_bvh(_text(_frames(rng, 5)))
    path = tmp_path / "out.bvh"
    jk.write_bvh(path, sk, clip.q, root=clip.root, frame_time=clip.frame_time)
    sk2, clip2 = jk.Skeleton.from_bvh(path)
    assert sk2.joint_names == sk.joint_names and sk2.effector_names == sk.effector_names
    np.testing.assert_allclose(clip2.root, clip.root, atol=1e-8)
    for q, q2 in zip(clip.q, clip2.q, strict=True):
        np.testing.assert_allclose(
            jk.effector_positions(sk2, q2), jk.effector_positions(sk, q), atol=1e-7
        )


def test_effectors_at_named_joints():
    sk, _ = jk.Skeleton.from_bvh(_text(_frames(np.random.default_rng(0), 1)), effectors=["LArm"])
    assert sk.effector_names[-1] == "LArm"
    np.testing.assert_array_equal(sk.points[-1], np.zeros(3))


def _last_frame(text: str, change) -> str:
    lines = text.rstrip("\n").split("\n")
    lines[-1] = " ".join(change(lines[-1].split()))
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        (lambda t: t.replace("MOTION", "MOTON"), "no MOTION"),
        (lambda t: t.replace("Frames: 2", "Frames: 3"), "'Frames: 3' but 2 frame"),
        (lambda t: t.replace("HIERARCHY", "HIERARCH"), "starts with HIERARCHY"),
        (lambda t: _last_frame(t, lambda row: ["x"] + row[1:]), "is not a number"),
        (lambda t: t.replace("Yrotation\n", "Yrot\n", 1), "unknown channel"),
        (lambda t: t.replace("}\nMOTION", "MOTION"), "unclosed"),
    ],
)  # fmt: skip
def test_broken_files_are_one_clear_error(edit, fragment):
    text = edit(_text(_frames(np.random.default_rng(1), 2)))
    with pytest.raises(ValueError, match=fragment):
        jk.Skeleton.from_bvh(text)


def test_moving_bone_lengths_are_refused():
    data = _frames(np.random.default_rng(2), 3)
    data[1, 12] = 0.5
    with pytest.raises(ValueError, match="LArm.*change over the clip"):
        jk.Skeleton.from_bvh(_text(data))


def test_a_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="cannot read the BVH file"):
        jk.Skeleton.from_bvh(str(tmp_path / "none.bvh"))


def test_the_shipped_clip_is_tracked_frame_by_frame():
    """`follow` on a skeleton: each frame of the shipped clip warm-started from the last,
    every effector scored against the clip's own FK."""
    sk, clip = jk.Skeleton.from_bvh(jk.HUMANOID_BVH)
    assert sk.n_joints == 20 and len(sk.effector_names) == 5 and clip.frames == 40
    goals = np.stack([np.asarray(jk.effector_positions(sk, q)) for q in clip.q])
    motion = jk.follow(sk, goals, clip.q[0], max_steps=20)
    assert motion.goals.shape == motion.effector.shape == (40, 5, 3)
    np.testing.assert_array_equal(motion.goals, goals)
    assert float(np.max(motion.error)) <= 1e-6
    for q, g in zip(motion.q, goals, strict=True):
        np.testing.assert_allclose(jk.effector_positions(sk, q), g, atol=2e-6)
