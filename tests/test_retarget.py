"""`jaxik retarget`: a clip onto its own skeleton reproduces its effector motion, onto a
scaled copy the scaled motion; the written BVH is read back and scored by a NumPy FK."""

import csv
import json
import os

import numpy as np
import pytest

import jaxik as jk
from helpers import numpy_tree
from jaxik._cli import main
from jaxik._jobs.retarget import RetargetConfig, run_retarget

pytestmark = pytest.mark.xdist_group("retarget")  # one worker: one compiled follow


def _relative_effectors(skeleton, clip) -> np.ndarray:
    """Each frame's effectors relative to the root's pivot, by the NumPy tree FK (T, k, 3)."""
    root = np.asarray(skeleton.offsets[0], np.float64)
    return np.stack([numpy_tree(skeleton, skeleton.to_padded(q))[0] - root for q in clip.q])


def _written(out) -> tuple:
    back, clip = jk.Skeleton.from_bvh(os.path.join(out, "retarget.bvh"))
    with open(os.path.join(out, "effector_errors.csv")) as f:
        rows = list(csv.reader(f))
    with open(os.path.join(out, "retarget.json")) as f:
        summary = json.load(f)["summary"]
    return back, clip, rows, summary


def test_a_clip_retargeted_onto_itself_reproduces_its_effectors(tmp_path):
    out = str(tmp_path / "self")
    results = run_retarget(RetargetConfig(clip=jk.HUMANOID_BVH), out)
    source, clip = jk.Skeleton.from_bvh(jk.HUMANOID_BVH)
    back, again, rows, summary = _written(out)
    assert summary["scale"] == 1.0 and summary["frames"] == clip.frames == again.frames
    assert rows[0] == ["frame", *source.effector_names] and len(rows) == clip.frames + 1
    want = _relative_effectors(source, clip)
    got = _relative_effectors(back, again)
    np.testing.assert_allclose(got, want, atol=1e-6)  # the bar, by a NumPy FK
    np.testing.assert_allclose(again.root, clip.root, atol=1e-9)  # the root's track kept
    assert max(float(x) for row in rows[1:] for x in row[1:]) <= 1e-6
    assert {os.path.basename(p) for p in results["files"]} >= {
        "retarget.bvh", "effector_errors.csv", "motion.npz", "retarget.json", "retarget.gif"
    }  # fmt: skip


def test_a_scaled_copy_gets_the_scaled_motion(tmp_path):
    source, clip = jk.Skeleton.from_bvh(jk.HUMANOID_BVH)
    big = source.replace(offsets=1.5 * source.offsets, points=1.5 * source.points)
    onto = tmp_path / "big.bvh"
    jk.write_bvh(onto, big, clip.q[:1])
    out = str(tmp_path / "big")
    run_retarget(RetargetConfig(clip=jk.HUMANOID_BVH, onto=str(onto)), out)
    back, again, _, summary = _written(out)
    np.testing.assert_allclose(summary["scale"], 1.5, rtol=1e-12)
    want = 1.5 * _relative_effectors(source, clip)
    np.testing.assert_allclose(_relative_effectors(back, again), want, atol=1e-6)


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--onto", "body.txt"], "--onto takes a .bvh or .urdf file"),
        (["--onto", "robot.urdf"], "a URDF target needs --effectors"),
        (["--effectors", "l_hand=l2"], "--effectors names a URDF target's links"),
        (["--solver", "newton"], "unknown --solver 'newton'"),
    ],
)
def test_bad_retarget_arguments_are_one_line(tmp_path, capsys, extra, message):
    out = str(tmp_path / "never")
    assert main(["retarget", jk.HUMANOID_BVH, "--out", out, *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1
    assert not os.path.exists(out)


def test_skeletons_without_a_shared_effector_are_refused(tmp_path):
    urdf = tmp_path / "stick.urdf"
    urdf.write_text(
        """<robot name="stick"><link name="a"/><link name="b"/>
        <joint name="j" type="continuous"><parent link="a"/><child link="b"/>
        <axis xyz="0 0 1"/></joint></robot>"""
    )
    config = RetargetConfig(clip=jk.HUMANOID_BVH, onto=str(urdf), effectors=("tip=b",))
    with pytest.raises(ValueError, match="share no effector name"):
        run_retarget(config, str(tmp_path / "out"))
