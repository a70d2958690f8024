"""The results-folder rule: jaxik never deletes a file it did not write, a symlinked
--out stays a link, bad paths are refused before any work, and an interrupted swap
keeps the old results. No JAX compilation here."""

import json
import os
import signal
import subprocess
import sys

import pytest

from helpers import assert_cli_error
from jaxik._jobs.results import MARKER, check_out, results_folder


def _write(folder, job="sweep", overwrite=False, name="a.json", text="new"):
    with results_folder(str(folder), job, overwrite) as tmp:
        with open(os.path.join(tmp, name), "w") as f:
            f.write(text)


def test_refuses_a_folder_with_files_jaxik_did_not_write(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "important.txt").write_text("precious")
    for overwrite in (False, True):
        with pytest.raises(ValueError, match="jaxik did not write"):
            _write(tmp_path, overwrite=overwrite)
    assert (tmp_path / "important.txt").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["important.txt", "sub"]


def test_overwrite_replaces_only_an_earlier_results_folder_of_the_same_job(tmp_path):
    out = tmp_path / "r"
    _write(out, text="first")
    record = json.loads((out / MARKER).read_text())
    assert record == {"job": "sweep", "files": ["a.json"]}
    with pytest.raises(ValueError, match="--overwrite"):
        _write(out, text="second")
    assert (out / "a.json").read_text() == "first"
    with pytest.raises(ValueError, match="'jaxik sweep', not of 'jaxik track'"):
        _write(out, job="track", overwrite=True)
    _write(out, overwrite=True, text="second")
    assert (out / "a.json").read_text() == "second"
    # a file the user added inside a results folder is never deleted
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="notes.txt"):
        _write(out, overwrite=True, text="third")
    assert (out / "notes.txt").read_text() == "mine" and (out / "a.json").read_text() == "second"
    assert [p.name for p in tmp_path.iterdir()] == ["r"]  # no temporary folder left


def test_an_empty_folder_is_used(tmp_path):
    _write(tmp_path)
    assert (tmp_path / "a.json").read_text() == "new"


def test_a_symlinked_out_stays_a_link(tmp_path):
    target = tmp_path / "target"
    target.mkdir()
    link = tmp_path / "link"
    link.symlink_to(target)
    _write(link)
    _write(link, overwrite=True, text="again")
    assert link.is_symlink() and os.path.realpath(link) == str(target)
    assert (target / "a.json").read_text() == "again"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "target"]


@pytest.mark.parametrize(
    "out, fragment",
    [("", "empty path"), (".", "current folder"), ("..", "current folder")],
)
def test_bad_paths_are_refused(tmp_path, monkeypatch, out, fragment):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=fragment):
        check_out(out, "sweep")


def test_a_path_under_a_file_is_refused(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(ValueError, match="which is a file"):
        check_out(str(tmp_path / "afile" / "x"), "sweep")


def test_an_error_in_the_job_leaves_the_old_results(tmp_path):
    out = tmp_path / "r"
    _write(out, text="first")
    with pytest.raises(RuntimeError), results_folder(str(out), "sweep", True) as tmp:
        open(os.path.join(tmp, "a.json"), "w").write("half")
        raise RuntimeError("the job failed")
    assert (out / "a.json").read_text() == "first"
    assert [p.name for p in tmp_path.iterdir()] == ["r"]


def test_a_signal_during_the_swap_waits_until_both_renames(tmp_path, monkeypatch):
    """SIGINT sent between the two renames is held back until the new folder is in
    place: the old results are never the only copy missing."""
    out = tmp_path / "r"
    _write(out, text="first")
    real_replace = os.replace
    seen = []

    def replace(src, dst):
        if not seen:
            os.kill(os.getpid(), signal.SIGINT)  # arrives between the renames
        seen.append(dst)
        real_replace(src, dst)

    monkeypatch.setattr(os, "replace", replace)
    with pytest.raises(KeyboardInterrupt):
        _write(out, overwrite=True, text="second")
    assert len(seen) == 2
    assert (out / "a.json").read_text() == "second"


def test_a_signal_while_the_folder_is_made_leaves_nothing(tmp_path, monkeypatch):
    """SIGINT or SIGTERM that arrives while the lock or the temporary folder is being
    made (here: just after each is created) is held until both are named, then the
    interrupt removes them: nothing is left beside --out."""
    from jaxik._jobs import results

    for name in ("_lock", "_prepare_out"):
        for signum in (signal.SIGINT, signal.SIGTERM):
            real = getattr(results, name)

            def made_then_signalled(*args, real=real, signum=signum):
                made = real(*args)
                os.kill(os.getpid(), signum)  # after the file exists, before it is named
                return made

            folder = tmp_path / f"{name}-{signum}"
            folder.mkdir()
            monkeypatch.setattr(results, name, made_then_signalled)
            previous = signal.signal(signal.SIGTERM, signal.default_int_handler)
            try:
                with pytest.raises(KeyboardInterrupt):
                    _write(folder / "r")
            finally:
                signal.signal(signal.SIGTERM, previous)
                monkeypatch.undo()
            assert list(folder.iterdir()) == [], (name, signum)


def test_the_cli_refuses_before_any_work(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "important.txt").write_text("precious")
    assert_cli_error(
        "sweep", "--targets", "2", "--unreachable", "1", "--solvers", "dls", "--codes", "HHH",
        "--out", str(tmp_path), fragment="jaxik did not write",
    )  # fmt: skip
    assert (tmp_path / "important.txt").read_text() == "precious"
    assert_cli_error("animate", "--out", "", fragment="empty path")
    assert_cli_error("track", "--out", str(tmp_path / "important.txt" / "x"), fragment="a file")


def test_a_process_other_than_the_first_writes_nothing(tmp_path, monkeypatch):
    """In a run of several processes (`jax.distributed`) only process 0 writes ``out``;
    the others check it alike (same errors) and their files go to a removed folder."""
    import jax

    monkeypatch.setattr(jax, "process_index", lambda: 1)
    out = tmp_path / "res"
    with results_folder(str(out), "sweep") as tmp:
        assert not tmp.startswith(str(tmp_path))
        with open(os.path.join(tmp, "results.json"), "w") as f:
            f.write("{}")
    assert not os.path.exists(tmp) and os.listdir(tmp_path) == []
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("x")
    with pytest.raises(ValueError, match="files jaxik did not write"):
        with results_folder(str(tmp_path / "mine"), "sweep"):
            pass


def test_a_folder_made_at_out_during_the_run_is_left_alone(tmp_path):
    """The user makes --out and saves a file there while the job runs: at the swap the
    folder is not the one checked at the start, so nothing there is moved or deleted;
    the results stay in the temporary folder, and the error says where."""
    out = tmp_path / "r2"
    with pytest.raises(ValueError, match="was made while this run went on") as info:
        with results_folder(str(out), "sweep") as tmp:
            open(os.path.join(tmp, "results.json"), "w").write("{}")
            out.mkdir()
            (out / "thesis.tex").write_text("precious")
    assert (out / "thesis.tex").read_text() == "precious"
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]
    assert os.path.isfile(os.path.join(tmp, "results.json")) and tmp in str(info.value)


def test_a_results_folder_changed_during_an_overwrite_is_left_alone(tmp_path):
    out = tmp_path / "r"
    _write(out, text="first")
    with pytest.raises(ValueError, match="changed while this run went on"):
        with results_folder(str(out), "sweep", True) as tmp:
            open(os.path.join(tmp, "a.json"), "w").write("second")
            (out / "notes.txt").write_text("mine")
    assert (out / "notes.txt").read_text() == "mine" and (out / "a.json").read_text() == "first"


def test_two_jobs_on_one_out_the_second_is_refused_naming_the_first(tmp_path):
    """A second run on the same --out while the first runs is refused at its start with
    the first one's job and process; the first's results land whole."""
    out = tmp_path / "both"
    code = (
        "import sys, time, os\n"
        "from jaxik._jobs.results import results_folder\n"
        "with results_folder(sys.argv[1], 'sweep') as tmp:\n"
        "    open(os.path.join(tmp, 'results.json'), 'w').write('first')\n"
        "    print('in', flush=True)\n"
        "    time.sleep(float(sys.argv[2]))\n"
    )
    first = subprocess.Popen(
        [sys.executable, "-c", code, str(out), "4"], stdout=subprocess.PIPE, text=True
    )
    try:
        assert first.stdout.readline().strip() == "in"
        with pytest.raises(
            ValueError, match=rf"being written by 'jaxik sweep' \(process {first.pid}\)"
        ):
            _write(out, text="second")
        with pytest.raises(ValueError, match="being written by"):
            _write(out, job="animate", text="second")
    finally:
        assert first.wait(timeout=60) == 0
    assert (out / "results.json").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["both"]  # lock and tmp gone


def test_a_lock_left_by_a_dead_process_is_taken(tmp_path):
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    )
    out = tmp_path / "r"
    (tmp_path / ".r.jaxik-lock").write_text(json.dumps({"pid": int(dead.stdout), "job": "sweep"}))
    _write(out)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_a_forged_record_does_not_make_a_users_file_deletable(tmp_path):
    out = tmp_path / "copied"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    (out / "results.json").write_text("{}")
    (out / MARKER).write_text(json.dumps({"job": "sweep", "files": ["thesis.tex", "results.json"]}))
    with pytest.raises(ValueError, match="thesis.tex"):
        _write(out, overwrite=True)
    assert (out / "thesis.tex").read_text() == "precious"


def test_a_symlink_loop_is_refused_at_the_start(tmp_path):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    with pytest.raises(ValueError, match="cannot be read"):
        check_out(str(loop), "sweep")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    with pytest.raises(ValueError, match="symlink to nothing"):
        check_out(str(dangling), "sweep")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "loop"]
