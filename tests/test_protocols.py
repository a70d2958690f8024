"""``jaxik bench --protocol``: the published protocols' success rule and metrics, a
tiny run of each scored by the benchmark's URDF FK, and the CLI's errors."""

import dataclasses

import numpy as np
import pytest

from helpers import assert_cli_error
from jaxik._jobs.peers import UrdfChain
from jaxik._jobs.protocols import PANDA, PROTOCOLS, measure, score


class _Errors:
    """A chain whose errors and limit check are given (the rule, apart from any FK)."""

    def __init__(self, pos, ang, inside):
        self.pos, self.ang, self.inside = (np.asarray(x) for x in (pos, ang, inside))

    def errors(self, q, goals):
        return self.pos, self.ang

    def within(self, q, slack=0.0):
        return self.inside


def test_the_success_rule_thresholds_budget_and_percentiles_by_hand():
    trac = PROTOCOLS["trac-ik"]
    # 5 queries: met; position at the threshold (strict <: a miss); angle over; outside
    # the limits; met but 6 ms (over the 5 ms budget)
    pos = [2e-6, 1e-5, 1e-6, 0.0, 3e-6]
    ang = [1e-6, 0.0, 2e-5, 0.0, 4e-6]
    inside = [True, True, True, False, True]
    times = [1e-3, 1e-3, 1e-3, 1e-3, 6e-3]
    out = score(trac, _Errors(pos, ang, inside), np.zeros((5, 7)), np.zeros((5, 4, 4)), times)
    assert out["success"] == pytest.approx(1 / 5)
    assert out["success_ignoring_time"] == pytest.approx(2 / 5)
    assert out["over_budget"] == 1
    assert out["mean_query_ms"] == pytest.approx(2.0)
    assert out["median_query_ms"] == pytest.approx(1.0)
    # percentiles over the successes only: the one success's errors
    assert out["p99_position_error_mm"] == pytest.approx(2e-3)
    assert out["p99_angle_error_rad"] == pytest.approx(1e-6)
    assert out["max_position_error_mm"] == pytest.approx(1e-2)
    # pyroki: 5 mm / 0.05 rad, no budget; the 98th percentile of 3 successes (linear)
    pyroki = PROTOCOLS["pyroki"]
    chain = _Errors([1e-3, 2e-3, 4e-3, 6e-3], [0.01, 0.0, 0.02, 0.0], [True] * 4)
    out = score(pyroki, chain, np.zeros((4, 7)), np.zeros((4, 4, 4)))
    assert out["success"] == pytest.approx(3 / 4) and "over_budget" not in out
    assert out["p98_position_error_mm"] == pytest.approx(np.percentile([1, 2, 4], 98))
    assert out["p98_angle_error_rad"] == pytest.approx(np.percentile([0.01, 0.0, 0.02], 98))
    none = score(trac, _Errors([1.0], [1.0], [True]), np.zeros((1, 7)), np.zeros((1, 4, 4)), [0])
    assert none["success"] == 0 and none["p99_position_error_mm"] is None


def test_the_start_pose_is_the_middle_of_the_urdf_limits():
    """TRAC-IK's seed: jaxik's default start pose, against the benchmark's own reading
    of the file's limits."""
    import jaxik as jk

    _, path, tip = PANDA
    chain = UrdfChain(path, tip)
    arm = jk.Arm.from_urdf(path, tip=tip)
    q0 = np.asarray(arm.to_flat(arm.default_pose()), np.float64)
    np.testing.assert_allclose(q0, (chain.lower + chain.upper) / 2, atol=1e-6)


def test_a_float32_answer_on_its_rounded_bound_is_within_the_limits():
    _, path, tip = PANDA
    chain = UrdfChain(path, tip)
    at_bound = np.stack([chain.lower, chain.upper]).astype(np.float32)  # rounded either way
    assert not np.all(at_bound.astype(np.float64) == np.stack([chain.lower, chain.upper]))
    eps = 4 * np.finfo(np.float32).eps
    assert chain.within(at_bound.astype(np.float64), eps).all()
    outside = at_bound.astype(np.float64) + np.array([[0.0] * 7, [1e-4] + [0.0] * 6])
    assert chain.within(outside, eps).tolist() == [True, False]


@pytest.mark.parametrize("name", ["pyroki", "trac-ik"])
def test_a_tiny_protocol_run_meets_its_goals_by_the_urdf_fk(name):
    # the Panda alone, 3 goals; float64 (the tests' setting); success by `UrdfChain`
    protocol = dataclasses.replace(PROTOCOLS[name], arms=(PANDA,))
    (row,) = measure(protocol, (3,), ("lm",), 5, "float64")
    assert row["arm"] == "panda" and row["goals"] == 3 and row["mean_steps"] >= 1
    assert row["success_ignoring_time"] == 1.0
    assert row["max_position_error_mm"] < 1e-3 and row["max_angle_error_rad"] < 1e-6
    if name == "trac-ik":
        assert 0 < row["median_query_ms"] <= row["p99_query_ms"]
    else:
        assert row["batch"] == 3 and 0 < row["best_call_ms"] <= row["median_call_ms"]


def test_the_protocol_table_prints_every_row(monkeypatch, capsys, tmp_path):
    # the CLI's table from a run's results (the run itself: the test above)
    from jaxik._cli import main
    from jaxik._jobs import bench

    trac = PROTOCOLS["trac-ik"]
    ok = _Errors([1e-6, 2e-6], [1e-7, 1e-7], [True, True])
    row = score(trac, ok, np.zeros((2, 7)), np.zeros((2, 4, 4)), [1e-3, 2e-3])
    rows = [dict(arm="panda", solver="lm", dtype="float32", solves_per_s=667.0) | row]
    peers = [dict(arm="panda", peer="rtb", solves_per_s=5000.0) | row]
    peers.append(dict(arm="iiwa14", peer="ikpy", skipped="not installed (ikpy)"))
    results = dict(protocol=trac.describe(), rows=rows, peers=peers)
    monkeypatch.setattr(bench, "run_bench", lambda config, out, overwrite: results)
    assert main(["bench", "--protocol", "trac-ik", "--out", str(tmp_path / "b")]) == 0
    out = capsys.readouterr().out
    assert "within 5 ms a query" in out and "from the middle of the limits" in out
    lines = [line.split() for line in out.splitlines()]
    assert ["panda", "lm", "float32", "2", "1.0000", "1.500", "667"] == lines[3][:7]
    assert lines[4][:2] == ["panda", "rtb"] and "skipped:" in lines[5]


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["--protocol", "pyroki", "--sizes", "5"], "drop --sizes"),
        (["--protocol", "trac-ik", "--problems", "HHH"], "drop --problems"),
        (["--protocol", "trac-ik", "--solvers", "ccd"], "full-pose solvers"),
        (["--protocol", "pyroki", "--peers", "mink"], "peers are ikpy and rtb"),
        (["--protocol", "nope"], "invalid choice"),
    ],
)
def test_protocol_cli_errors(args, fragment, tmp_path):
    assert_cli_error("bench", *args, "--out", str(tmp_path / "b"), fragment=fragment)
    assert not (tmp_path / "b").exists()
