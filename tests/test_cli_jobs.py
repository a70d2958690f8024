"""The motion and benchmark jobs end to end on tiny settings, and their CLI errors
(apart from the sweep's group, so that xdist spreads them over the workers)."""

import json
import os
import signal
import subprocess
import sys
import threading

import numpy as np
import pytest

from helpers import assert_cli_error, wait_for
from jaxik._cli import main


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["animate", "--frames", "1"], "frames must be ≥ 2"),
        (["animate", "--code", "BHH", "--start", "0.1,0.2"], "start pose"),
        (["animate", "--end", "0,0,0,3,0"], "outside the joint limits"),
        (["animate", "--start-goal", "1,1,1"], "both --start-goal and --end-goal"),
        (["animate", "--start", "nan"], "finite numbers"),
        (["track", "--paths", "spiral"], "unknown path"),
        (["track", "--max-steps", "0"], "must be ≥ 1"),
        (["bench", "--solvers", "newton"], "unknown solver"),
        (["bench", "--dtypes", "float16"], "--dtypes"),
        (["view", "--port", "70000"], "port must be 0…65535"),
        (["view", "--host", "10.255.255.7", "--port", "0"], "cannot serve on host"),
        (["view", "--code", "HXH", "--port", "0"], "unknown joint letter"),
        (["view", "--damping", "-1", "--port", "0"], "λ (damping) must be a positive"),
        (["view", "--urdf", "arm.urdf", "--port", "0"], "takes --tip LINK (a chain)"),
        (["view", "--urdf", "x", "--tip", "t", "--code", "HH"], "not --code and --urdf"),
        (["view", "--bvh", "x.bvh", "--urdf", "y"], "not --urdf and --bvh"),
        (["view", "--tip", "t"], "--tip, --effectors and --base describe a --urdf FILE"),
        (["view", "--urdf", "x", "--tip", "t", "--effectors", "a=b"], "takes --tip LINK"),
        (["view", "--urdf", "x", "--effectors", "hand"], "--effectors takes name=link pairs"),
        (["view", "--urdf", "missing.urdf", "--tip", "t", "--port", "0"], "missing.urdf"),
        (["view", "--bvh", "missing.bvh", "--port", "0"], "missing.bvh"),
        (["view", "--code", "HHH", "--pose", "--solver", "ccd"], "ccd solves position targets"),
    ],
)
def test_job_errors_are_one_line_with_nonzero_exit(args, fragment):
    assert_cli_error(*args, fragment=fragment)


def test_sigterm_leaves_no_half_written_folder(tmp_path):
    """A job killed with SIGTERM cleans up as on Ctrl-C: no results, no temporary folder."""
    out = tmp_path / "sweep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxik", "sweep", "--no-progress", "--out", str(out)],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_for(lambda: any(tmp_path.glob(".jaxik-tmp-*")), timeout=120, every=0.1)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert "terminated; no results folder was written" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGTERM (Linux: its ``SigCgt`` mask);
    True once it has ended, so that a wait on it ends too."""
    try:
        with open(f"/proc/{pid}/status") as f:
            caught = next(line for line in f if line.startswith("SigCgt:"))
    except (FileNotFoundError, ProcessLookupError, StopIteration):
        return True
    return bool(int(caught.split()[1], 16) >> (signal.SIGTERM - 1) & 1)


def _interrupt(folder, signum, delay):
    """Start the quick sweep and, ``delay`` seconds after its first line has put the
    command's handlers in place (`_early.hold`), send ``signum``; (rc, stderr).
    Before that line the interpreter itself is starting, and a signal there is Python's
    (a KeyboardInterrupt traceback from a frozen module), not the command's."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxik", "sweep", "--no-progress", "--out", str(folder / "r")],
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_for(lambda: _catches_sigterm(proc.pid), timeout=60, every=0.005)
        try:
            proc.wait(timeout=delay)
        except subprocess.TimeoutExpired:
            proc.send_signal(signum)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    return proc.returncode, err


def test_every_interrupt_exits_with_its_code(tmp_path):
    """Repeated trials, SIGINT and SIGTERM alternately, at delays from the first import
    after the command's first line to the compiled solves: each exits 130 / 143 with its
    one-line message (a shutdown while XLA is busy once crashed with SIGSEGV in about a
    third of such trials)."""
    from concurrent.futures import ThreadPoolExecutor

    trials = [(signal.SIGINT if i % 2 == 0 else signal.SIGTERM, 0.1 + 0.6 * i) for i in range(16)]
    folders = [tmp_path / str(i) for i in range(len(trials))]
    for f in folders:
        f.mkdir()
    with ThreadPoolExecutor(2) as pool:
        outcomes = list(
            pool.map(
                lambda a: _interrupt(*a),
                [(f, s, d) for f, (s, d) in zip(folders, trials, strict=True)],
            )
        )
    for (signum, delay), folder, (rc, err) in zip(trials, folders, outcomes, strict=True):
        expected = 130 if signum == signal.SIGINT else 143
        word = "interrupted" if signum == signal.SIGINT else "terminated"
        assert rc == expected, (signum, delay, rc, err[-2000:])
        assert err.strip().splitlines() == [f"jaxik: {word}; no results folder was written"], (
            delay,
            err,
        )
        assert list(folder.iterdir()) == [], delay


def test_animate_writes_gif_and_arrays(tmp_path):
    from PIL import Image

    out = tmp_path / "anim"
    assert main(["animate", "--code", "BHH", "--frames", "4", "--out", str(out)]) == 0
    with Image.open(out / "animation.gif") as im:
        assert im.n_frames == 4
    data = np.load(out / "motion.npz")
    assert data["joint/q"].shape == (4, 3, 3) and data["task/error"].shape == (4,)
    summary = json.loads((out / "animation.json").read_text())["summary"]
    assert summary["task"]["final_error"] <= 1e-6
    assert summary["joint"]["start_q"] == summary["task"]["start_q"]
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".jaxik-tmp")]


def test_the_jobs_keep_compiled_programs_in_the_users_cache_unless_told_not_to(tmp_path):
    """`jaxik animate` in a fresh process writes JAX's compilation cache under
    $XDG_CACHE_HOME/jaxik/xla and records it in its provenance; --no-cache (or
    JAXIK_NO_CACHE) writes none and records None."""
    env = {k: v for k, v in os.environ.items() if k != "JAXIK_NO_CACHE"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    folder = tmp_path / "cache" / "jaxik" / "xla"
    argv = [sys.executable, "-m", "jaxik", "animate", "--frames", "3", "--mode", "joint"]
    off = subprocess.run([*argv, "--no-cache", "--out", str(tmp_path / "a")], env=env)
    assert off.returncode == 0 and not folder.exists()
    assert (
        json.loads((tmp_path / "a" / "animation.json").read_text())["provenance"][
            "compilation_cache"
        ]
        is None
    )
    # (the cache keeps programs that took ≥ 0.1 s to compile: joint mode's one takes
    # 0.08–0.1 s here, so the run that must write one solves its keys too)
    task = [*argv[:-1], "task"]
    on = subprocess.run([*task, "--out", str(tmp_path / "b")], env=env)
    assert on.returncode == 0 and len(os.listdir(folder)) > 0
    provenance = json.loads((tmp_path / "b" / "animation.json").read_text())["provenance"]
    assert provenance["compilation_cache"] == str(folder)


def test_track_writes_rows_figures_and_gif(tmp_path):
    out = tmp_path / "track"
    argv = ["track", "--codes", "HHH,BHH", "--paths", "eight,outside", "--solvers", "jt,dls"]
    argv += ["--max-steps", "1,4", "--frames", "12", "--no-progress", "--out", str(out)]
    assert main(argv) == 0
    results = json.loads((out / "tracking.json").read_text())
    rows = results["rows"]
    assert len(rows) == 2 * 2 * 2 * 2
    assert results["provenance"]["config"]["max_steps"] == [1, 4]
    err = {(r["code"], r["path"], r["solver"], r["max_steps"]): r for r in rows}
    for code in ("HHH", "BHH"):
        # the report's Jᵀ gap, and the outside path's forced distance
        assert (
            err[(code, "eight", "jt", 1)]["mean_error"]
            > err[(code, "eight", "dls", 1)]["mean_error"]
        )
        assert err[(code, "outside", "dls", 4)]["max_error"] > 0.3
    data = np.load(out / "tracking.npz")
    assert data["dls/error"].shape == (8, 12)
    for name in ("tracking.png", "tracking_steps.png", "tracking.gif"):
        assert (out / name).stat().st_size > 1000
    assert results["gif"] == "tracking.gif"


def test_track_says_when_it_writes_no_gif():
    from jaxik._jobs.tracking import TrackConfig, _gif_note

    config = TrackConfig(codes=("BHH",), paths=("eight",), max_steps=(1,))
    note = _gif_note(config, [("BHH", "eight", 1)])
    assert note.startswith("no tracking.gif") and "HHH on the eight path at k=1" in note


def test_bench_smoke_writes_json_with_ratios_and_provenance(tmp_path):
    out = tmp_path / "bench"
    argv = ["bench", "--solvers", "lm,optimistix", "--sizes", "1,5", "--dtypes", "float32"]
    argv += ["--problems", "HHH", "--peers", "none", "--inline-dispatch", "--out", str(out)]
    assert main(argv) == 0
    results = json.loads((out / "bench.json").read_text())
    rows = {(r["solver"], r["batch"]): r for r in results["rows"]}
    assert set(rows) == {(s, b) for s in ("lm", "optimistix") for b in (1, 5)}
    # batch 1 also times `jk.solve` one goal at a time (jaxik's solvers only)
    lat = rows["lm", 1]
    assert 0 < lat["latency_median_us"] <= lat["latency_p90_us"] < 1e6
    assert (
        "latency_median_us" not in rows["lm", 5]
        and "latency_median_us" not in rows["optimistix", 1]
    )
    assert results["provenance"]["child_async_dispatch"] == {"float32": False}
    for r in rows.values():
        assert r["dtype"] == "float32" and r["success_1e6"] == 1.0  # 5 reachable HHH goals
    # the ratio against optimistix is taken at the largest batch both ran, in this run
    ratio = results["speedups_vs_optimistix_hhh"]["lm"]
    assert ratio["optimistix"]["batch"] == 5
    expect = rows["lm", 5]["solves_per_s"] / rows["optimistix", 5]["solves_per_s"]
    assert ratio["ratio"] == pytest.approx(expect)
    assert results["provenance"]["child_devices"]["float32"]  # the child's device list
    machine = results["against_machine"]["HHH/float32"]
    assert machine["flops_per_step"] > 100 and 0 < machine["fraction_of_matmul"] < 1
    assert (out / "throughput.png").stat().st_size > 1000
    assert (out / "hhh.urdf").read_text().count('type="revolute"') == 3


def test_bench_runs_the_humanoid_with_mink_beside_it(tmp_path):
    # the limited humanoid's 5 effectors' positions, scored by the NumPy tree FK (its
    # full poses: the test below and tests/test_skeleton.py); the arm-only baseline says
    # why it has no row; mink (the bench extra) runs the same goals, or says it is not
    # installed
    out = tmp_path / "bench"
    argv = ["bench", "--solvers", "lm,optimistix", "--sizes", "4", "--dtypes", "float32"]
    argv += ["--problems", "humanoid-position", "--peers", "mink"]
    assert main(argv + ["--out", str(out)]) == 0
    results = json.loads((out / "bench.json").read_text())
    rows = {(r["problem"], r["solver"]): r for r in results["rows"]}
    lm = rows["humanoid-position", "lm"]
    assert lm["batch"] == 4 and lm["success_1e4"] == 1.0 and lm["mean_steps"] > 1
    assert "arms only" in rows["humanoid-position", "optimistix"]["skipped"]
    assert results["against_machine"]["humanoid-position/float32"]["flops_per_step"] > 1e4
    (mink,) = results["peers"]
    assert mink["peer"] == "mink"
    if "skipped" in mink:
        assert "not installed" in mink["skipped"]
    else:
        assert mink["problem"] == "humanoid-position"
        assert mink["success_1e6"] >= 0.9 and mink["goals"] == 1000
        assert results["speedup_vs_mink_humanoid-position"]["ratio"] > 0


def test_the_bench_scores_a_humanoid_pose_by_its_worst_position_or_angle():
    import jax

    import jaxik as jk
    from jaxik._jobs.peers import numpy_tree, tree_errors

    sk = jk.humanoid()
    q = np.asarray(jk.random_pose(jax.random.key(3), sk))  # padded
    pos, rot = numpy_tree(sk, q)
    goals = np.zeros((1, len(pos), 4, 4))
    goals[0, :, :3, :3], goals[0, :, :3, 3], goals[0, :, 3, 3] = rot, pos, 1.0
    assert tree_errors(sk, q[None], goals)[0] < 1e-12
    c, s = np.cos(0.3), np.sin(0.3)
    turned = goals.copy()  # effector 2's goal turned by 0.3 rad about its own z axis
    turned[0, 2, :3, :3] = rot[2] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert tree_errors(sk, q[None], turned)[0] == pytest.approx(0.3, abs=1e-12)
    moved = goals.copy()  # effector 4's goal 2 mm along x: the position error counts
    moved[0, 4, 0, 3] += 0.002
    assert tree_errors(sk, q[None], moved)[0] == pytest.approx(0.002, abs=1e-12)
    moved[0, 4, 1, 3] += 0.002  # and 2 mm along y: the distance, √2 · 2 mm
    assert tree_errors(sk, q[None], moved)[0] == pytest.approx(0.002 * np.sqrt(2), abs=1e-12)
    assert tree_errors(sk, q[None], goals[..., :3, 3])[0] < 1e-12  # position goals


TINY_BVH = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT l_leg
  {
    OFFSET 0.1 -0.4 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
  JOINT r_leg
  {
    OFFSET -0.1 -0.4 0
    CHANNELS 1 Xrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.04
0 0.9 0 0 0 0 5 0 0 -10
"""


def test_view_serves_a_bvh_skeleton_with_a_target_per_end_site_until_interrupted(tmp_path):
    import urllib.request

    path = tmp_path / "tiny.bvh"
    path.write_text(TINY_BVH)
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxik", "view", "--bvh", str(path), "--port", "0", "--no-cache"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    lines: list[str] = []  # stdout, read aside: viser prints its banner first
    threading.Thread(
        target=lambda: lines.extend(iter(proc.stdout.readline, "")), daemon=True
    ).start()

    def ready():  # the line printed once the first frame has compiled
        return next((x for x in lines if x.startswith("jaxik viewer: ")), None)

    try:
        assert wait_for(lambda: ready() or proc.poll() is not None, timeout=300), lines
        line = ready()
        assert line is not None and line.startswith("jaxik viewer: http://127.0.0.1:"), lines
        assert "skeleton, effectors l_leg_end, r_leg_end, solver lm" in line
        url = line.split()[2]
        with urllib.request.urlopen(url, timeout=30) as page:
            assert page.status == 200
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130 and "interrupted; viewer stopped" in err
    assert "Traceback" not in err
