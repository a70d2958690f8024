"""The sweep end to end on a tiny setting, its files, the plot step, and CLI errors."""

import csv
import json
import os

import numpy as np
import pytest

from helpers import URDF_SAMPLE, assert_cli_error, numpy_all_within
from jaxik._cli import main
from jaxik._jobs.plots import FIGURES, plot_results

TINY = [
    "--codes",
    "HHH,BPB",
    "--targets",
    "3",
    "--unreachable",
    "1",
    "--solvers",
    "dls,jt-buss",
    "--max-steps",
    "30",
    "--no-progress",
]


@pytest.fixture(scope="module")
def sweep_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep") / "res"
    assert main(["sweep", *TINY, "--out", str(out)]) == 0
    return out


pytestmark = pytest.mark.xdist_group("sweep")


def test_sweep_writes_parseable_results(sweep_dir):
    with open(sweep_dir / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert {(r["code"], r["solver"]) for r in rows} == {
        (c, s) for c in ("HHH", "BPB") for s in ("dls", "jt-buss")
    }
    for r in rows:
        assert float(r["success_1e-6"]) == 1.0  # both reach every reachable goal here
        assert int(r["n_reachable"]) == 3 and int(r["n_unreachable"]) == 1
        assert int(r["compilations"]) == 1  # one compiled call for both codes
        assert float(r["unreachable_median_error"]) > 0.5  # goals lie beyond reach
    results = json.loads((sweep_dir / "results.json").read_text())
    prov = results["provenance"]
    assert prov["config"]["seed"] == 0 and prov["config"]["dtype"] == "float64"
    assert {"jax", "optimistix", "equinox"} <= set(prov["versions"])
    assert prov["device"]["platform"] == "cpu" and "date" in prov
    assert len(results["jacobian_check"]) == 2
    assert all(r["max_abs_autodiff_vs_analytic"] < 1e-10 for r in results["jacobian_check"])
    hist = np.load(sweep_dir / "histories.npz")
    assert hist["dls/all"].shape == (3, 31)
    for name in FIGURES:
        assert (sweep_dir / f"{name}.png").stat().st_size > 1000
        assert (sweep_dir / f"{name}.pdf").exists()
    assert not [p for p in os.listdir(sweep_dir.parent) if p.startswith(".jaxik-tmp")]


def test_plot_remakes_figures_from_files(sweep_dir):
    for name in FIGURES:
        (sweep_dir / f"{name}.png").unlink()
    paths = plot_results(str(sweep_dir))
    assert all(os.path.getsize(p) > 1000 for p in paths)


@pytest.mark.parametrize("damage", ["empty", "no_column"])
def test_plot_on_malformed_results_is_one_line_and_keeps_old_figures(
    sweep_dir, tmp_path, capsys, damage
):
    import shutil

    folder = tmp_path / "copy"
    shutil.copytree(sweep_dir, folder)
    results = json.loads((folder / "results.json").read_text())
    if damage == "empty":
        results = {}
    else:
        for r in results["rows"]:
            del r["success_1e-6"]
    (folder / "results.json").write_text(json.dumps(results))
    before = {n: (folder / f"{n}.png").read_bytes() for n in FIGURES}
    assert main(["plot", str(folder)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "do not have a sweep's shape" in err[0], err
    assert {n: (folder / f"{n}.png").read_bytes() for n in FIGURES} == before
    assert not [p for p in os.listdir(folder) if p.startswith(".jaxik-plots")]


def test_plot_into_a_folder_it_cannot_write_is_one_line(sweep_dir, capsys, monkeypatch):
    """(A read-only folder, as root can write anywhere: the temporary folder refused.)"""
    import tempfile

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkdtemp", refuse)
    assert main(["plot", str(sweep_dir)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        f"jaxik: error: cannot write the figures into {str(sweep_dir)!r}: Permission denied"
    ]


def test_same_seed_same_results(sweep_dir, tmp_path):
    out = tmp_path / "again"
    assert main(["sweep", *TINY, "--out", str(out)]) == 0
    # timings, and the compile count (this process has the programs compiled already)
    timing = {"solves_per_s", "compile_s", "compilations"}

    def values(folder):
        with open(folder / "results.csv") as f:
            return [{k: v for k, v in r.items() if k not in timing} for r in csv.DictReader(f)]

    assert values(out) == values(sweep_dir)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["sweep", "--solvers", "newton"], "unknown solver"),
        (["sweep", "--codes", "HXH"], "unknown joint letter"),
        (["sweep", "--ball-limits", "cone"], "invalid choice"),
        (["sweep", "--targets", "0"], "must be ≥ 1"),
        (["sweep", "--targets", "many"], "expected an integer"),
        (["sweep", "--out", "/proc/jaxik-cannot-write/x"], "cannot write"),
        (["sweep", "--urdf", "/no/such.urdf"], "--urdf FILE and --tip LINK go together"),
        (["sweep", "--urdf", "/no/such.urdf", "--tip", "x"], "no URDF file at"),
        (["bench", "--urdf", "/no/such.urdf", "--tip", "x"], "no URDF file at"),
        (["bench", "--problems", "urdf-pose"], "need --urdf FILE --tip LINK"),
        (["plot", "/nonexistent-folder"], "not a sweep results folder"),
        (["sweep", "--processes", "2"], "go together"),
        (["sweep", "--coordinator", "x", "--processes", "2", "--process-id", "0"], "HOST:PORT"),
        (
            ["sweep", "--coordinator", "127.0.0.1:1", "--processes", "2", "--process-id", "2"],
            "--process-id must be in 0…1",
        ),
        (["frobnicate"], "invalid choice"),
    ],
)
def test_cli_errors_are_one_line_with_nonzero_exit(args, fragment):
    assert_cli_error(*args, fragment=fragment)


@pytest.mark.parametrize(
    "args, fragment",
    [(["frobnicate"], "invalid choice"), (["sweep", "--codes", "HXH"], "unknown joint letter")],
)
def test_the_entry_point_prints_the_same_one_line(args, fragment):
    """The rows above run `main` in this process; ``python -m jaxik`` ends the same way."""
    assert_cli_error(*args, fragment=fragment, process=True)


def test_failed_run_leaves_no_results_folder(tmp_path, monkeypatch):
    import jaxik._jobs.sweep as sweep

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(sweep, "seed_poses", boom)
    out = tmp_path / "res"
    assert main(["sweep", *TINY, "--solvers", "dls", "--out", str(out)]) == 130
    assert not out.exists()
    assert os.listdir(tmp_path) == []


def test_sweep_ball_limit_variant_uses_swing_twist_arms(tmp_path):
    import jax.numpy as jnp

    import jaxik as jk
    from jaxik._jobs.sweep import SweepConfig, make_problems

    config = SweepConfig(codes=("BPB",), targets=50, unreachable=0, ball_limits="swing-twist")
    arms, goals, _, _ = make_problems(config, jnp.float64)
    assert np.isfinite(np.asarray(arms.swing_limit)[:, [0, 2]]).all()
    assert np.isinf(np.asarray(arms.ball_limit)).all()
    # its goals are reachable inside the cone: dls reaches them all, within the limits
    sol = jk.solve_batch(arms, goals, solver="dls")
    assert bool(jnp.all(sol.converged)) and numpy_all_within(arms, sol.q)
    out = tmp_path / "st"
    args = [*TINY, "--solvers", "dls", "--ball-limits", "swing-twist", "--out", str(out)]
    assert main(["sweep", *args]) == 0
    results = json.loads((out / "results.json").read_text())
    assert results["provenance"]["config"]["ball_limits"] == "swing-twist"
    assert all(r["success_1e-6"] == 1.0 for r in results["rows"])


def test_sweep_of_a_urdf_chain(tmp_path):
    """`jaxik sweep --urdf FILE --tip LINK`: the chain is the one code, its goals and its
    Jacobian check are the URDF arm's, and its unreachable goals lie beyond its reach
    from its base (not from the origin: the sample chain's base is mounted away from it)."""
    import jax.numpy as jnp

    import jaxik as jk
    from jaxik._jobs.sweep import SweepConfig, make_problems

    urdf = tmp_path / "sample.urdf"
    urdf.write_text(URDF_SAMPLE)
    arm = jk.Arm.from_urdf(str(urdf), tip="tool")
    assert np.linalg.norm(np.asarray(arm.base)) > 0.3
    config = SweepConfig(codes=(arm.code,), targets=2, unreachable=20,
                         urdf=str(urdf), tip="tool")  # fmt: skip
    _, goals, _, reachable = make_problems(config, jnp.float64)
    far = np.linalg.norm(np.asarray(goals)[~reachable] - np.asarray(arm.base), axis=1)
    assert np.all(far >= 1.25 * arm.reach() - 1e-9)
    out = tmp_path / "sample"
    argv = ["--urdf", str(urdf), "--tip", "tool", "--targets", "3"]
    argv += ["--unreachable", "1", "--solvers", "dls", "--max-steps", "30", "--no-progress"]
    argv += ["--out", str(out)]
    assert main(["sweep", *argv]) == 0
    results = json.loads((out / "results.json").read_text())
    assert [r["code"] for r in results["rows"]] == ["HPHH"]
    assert results["provenance"]["config"]["urdf"] == str(urdf)
    assert results["rows"][0]["success_1e-6"] == 1.0
    check = results["jacobian_check"][0]
    assert check["code"] == "HPHH" and check["max_abs_autodiff_vs_analytic"] < 1e-10
