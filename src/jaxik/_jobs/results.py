"""What every results folder shares: provenance, and writing the folder atomically."""

import contextlib
import dataclasses
import datetime
import json
import os
import platform
import shutil
import sys
import tempfile
from collections.abc import Iterator

import jax
import numpy as np

from .interrupts import held


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def provenance(config) -> dict:
    """Config (a dataclass or dict), versions, device, machine, x64 flag and date."""
    import equinox
    import optimistix

    import jaxik

    dev = jax.devices()[0]
    is_instance = dataclasses.is_dataclass(config) and not isinstance(config, type)
    cfg = dataclasses.asdict(config) if is_instance else dict(config)
    return {
        "config": cfg,
        "versions": {
            "jaxik": jaxik.__version__,
            "jax": jax.__version__,
            "jaxlib": jax.lib.__version__ if hasattr(jax.lib, "__version__") else None,
            "equinox": equinox.__version__,
            "optimistix": optimistix.__version__,
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
        "device": {
            "platform": dev.platform,
            "kind": dev.device_kind,
            "count": jax.device_count(),
            "processes": jax.process_count(),
        },
        "machine": {"cpu": _cpu_model(), "cores": os.cpu_count()},
        "x64": bool(jax.config.read("jax_enable_x64")),
        # JAX's persistent compilation cache (None: off): compile times are loads if on
        "compilation_cache": getattr(jax.config, "jax_compilation_cache_dir", None) or None,
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }


def check_dtype(dtype: str) -> None:
    """The run's dtype must match jax_enable_x64 (the CLI sets it before importing)."""
    if dtype not in ("float32", "float64"):
        raise ValueError(f"--dtype must be float32 or float64, got {dtype!r}")
    if (dtype == "float64") != bool(jax.config.read("jax_enable_x64")):
        raise ValueError(
            f"dtype {dtype} needs jax_enable_x64={dtype == 'float64'} "
            "(the CLI sets it; set it before calling)"
        )


MARKER = ".jaxik-results.json"  # a results folder's own record: job and files written
#: The kinds of file (by suffix) each job writes, and so all that ``--overwrite`` may
#: delete: a file the record lists but of another kind is the user's (a copied folder
#: can carry a record that lists anything).
KINDS = {
    "sweep": (".csv", ".json", ".npz", ".png", ".pdf"),
    "track": (".json", ".npz", ".png", ".gif", ".mp4"),
    "animate": (".json", ".npz", ".gif", ".mp4"),
    "bench": (".json", ".png", ".urdf"),
    "retarget": (".bvh", ".csv", ".json", ".npz", ".gif", ".mp4"),
}


def _marker(folder: str) -> dict | None:
    """The record of the jaxik results folder ``folder``, or None if it is not one."""
    try:
        with open(os.path.join(folder, MARKER)) as f:
            record = json.load(f)
    except (OSError, ValueError):
        return None
    ok = isinstance(record, dict) and isinstance(record.get("files"), list)
    ok = ok and all(isinstance(name, str) for name in record["files"])
    return record if ok and isinstance(record.get("job"), str) else None


def _listing(folder: str) -> set[str]:
    """Every file and folder below ``folder``, as paths relative to it."""
    found = set()
    for root, dirs, files in os.walk(folder):
        rel = os.path.relpath(root, folder)
        for name in dirs + files:
            found.add(os.path.normpath(os.path.join(rel, name)))
    return found


def _ours(folder: str, job: str, record: dict) -> set[str]:
    """The files of ``folder`` that this job wrote: listed in its record, plain files of
    the job's kinds at the top level (the jobs write no subfolders)."""
    kinds = KINDS.get(job, ())
    names = {os.path.normpath(n) for n in record["files"]}
    return {
        n
        for n in names
        if os.sep not in n
        and n.endswith(kinds)
        and os.path.isfile(os.path.join(folder, n))
        and not os.path.islink(os.path.join(folder, n))
    }


def snapshot(path: str):
    """What stands at ``path``: None, or the folder's identity and every entry's name,
    size and modification time — compared again at the swap (`_finish_out`)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return None
    entries = set()
    for rel in _listing(path) if os.path.isdir(path) else ():
        try:
            e = os.lstat(os.path.join(path, rel))
        except OSError:
            continue
        entries.add((rel, e.st_size, e.st_mtime_ns))
    return (st.st_dev, st.st_ino, frozenset(entries))


def check_out(out: str, job: str, overwrite: bool = False) -> str:
    """The folder that ``--out`` names, checked before any work: a path that does not
    exist yet, an empty folder, or (with ``overwrite``) a previous jaxik results folder
    of the same ``job`` that holds only the files that job writes. A symlink is followed
    (the link itself is kept); a broken or looping one, or a parent that cannot be
    written, is refused. Raises ValueError naming the problem."""
    if not isinstance(out, str) or not out.strip():
        raise ValueError("--out must name a folder, got an empty path")
    try:
        os.stat(out)
    except (FileNotFoundError, NotADirectoryError):  # new, or under a file (below)
        if os.path.islink(out):
            raise ValueError(f"--out {out!r} is a symlink to nothing: name a folder") from None
    except OSError as exc:
        raise ValueError(f"--out {out!r} cannot be read: {exc.strerror}") from None
    path = os.path.realpath(out)
    here = os.path.realpath(os.getcwd())
    if path == here or here.startswith(path.rstrip(os.sep) + os.sep):
        raise ValueError(f"--out {out!r} is the current folder or one above it: name a new folder")
    above = os.path.dirname(path)
    while above and not os.path.exists(above):
        above = os.path.dirname(above)
    if above and not os.path.isdir(above):
        raise ValueError(f"--out {out!r} is under {above!r}, which is a file")
    if above and not os.access(above, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write to --out {out!r}: {above!r} is not writable")
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise ValueError(f"--out {out!r} exists and is not a folder")
        if os.listdir(path):
            record = _marker(path)
            if record is None:
                raise ValueError(
                    f"--out {out!r} is a folder with files jaxik did not write: "
                    "choose a new or empty folder (jaxik never deletes them)"
                )
            if record["job"] != job:
                raise ValueError(
                    f"--out {out!r} holds the results of 'jaxik {record['job']}', "
                    f"not of 'jaxik {job}': choose another folder"
                )
            if not overwrite:
                raise ValueError(
                    f"--out {out!r} holds earlier 'jaxik {job}' results: pass --overwrite "
                    "to replace them, or choose another folder"
                )
            extra = _listing(path) - {MARKER, *_ours(path, job, record)}
            if extra:
                raise ValueError(
                    f"--out {out!r} holds files jaxik did not write ({sorted(extra)[0]!r}"
                    f"{', …' if len(extra) > 1 else ''}): move them first"
                )
            if not os.access(path, os.W_OK | os.X_OK):
                raise ValueError(f"--out {out!r} is read-only: jaxik cannot replace its files")
    return path


def _lock_path(path: str) -> str:
    return os.path.join(os.path.dirname(path), f".{os.path.basename(path)}.jaxik-lock")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock(path: str, out: str, job: str) -> str:
    """Claim ``path`` for this run: a lock file beside it, made atomically; another
    running job's lock is a one-line refusal naming that job, a dead one's is taken."""
    lock = _lock_path(path)
    try:
        os.makedirs(os.path.dirname(path), exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot write to --out {out!r}: {exc.strerror}") from None
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                with open(lock) as f:
                    held_by = json.load(f)
                pid, other = int(held_by["pid"]), str(held_by["job"])
            except (OSError, ValueError, KeyError, TypeError):
                pid, other = -1, "?"
            if pid > 0 and pid != os.getpid() and _alive(pid):
                raise ValueError(
                    f"--out {out!r} is being written by 'jaxik {other}' (process {pid}): "
                    "wait for it to finish or choose another folder"
                ) from None
            with contextlib.suppress(FileNotFoundError):
                os.remove(lock)  # a lock left by a process that is gone
            continue
        except OSError as exc:
            raise ValueError(f"cannot write to --out {out!r}: {exc.strerror}") from None
        with os.fdopen(fd, "w") as f:
            json.dump({"pid": os.getpid(), "job": job}, f)
        return lock
    raise ValueError(f"--out {out!r}: could not take its lock {lock!r}")


def _prepare_out(path: str, out: str) -> str:
    """A fresh temporary folder beside ``path``; raises ValueError when not writable."""
    parent = os.path.dirname(path)
    try:
        os.makedirs(parent, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=".jaxik-tmp-", dir=parent)
    except OSError as exc:
        raise ValueError(f"cannot write to --out {out!r}: {exc.strerror}") from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a results folder is not
    return tmp


def _finish_out(tmp: str, path: str, out: str, job: str, before) -> None:
    """Write the record, then put ``tmp`` in place of ``path``, if what stands there is
    still what `check_out` saw (``before``); otherwise touch nothing and say where the
    results are. SIGINT and SIGTERM that arrive during the swap are held until it is
    done: an interrupt never falls between the renames. Of the old folder only the
    files this job wrote are deleted."""
    files = sorted(_listing(tmp))
    with open(os.path.join(tmp, MARKER), "w") as f:
        json.dump({"job": job, "files": files}, f, indent=1)
    with held():
        if snapshot(path) != before:
            what = "was made" if before is None else "changed"
            raise ValueError(
                f"--out {out!r} {what} while this run went on: nothing there was moved or "
                f"deleted; the results are in {tmp!r}"
            )
        old = None
        if os.path.isdir(path):
            old = tmp + "-old"
            os.replace(path, old)
        try:
            os.replace(tmp, path)
        except OSError:
            if old is not None:
                os.replace(old, path)  # put the old results back
            raise
        if old is not None:
            _remove_ours(old, job)


def _remove_ours(old: str, job: str) -> None:
    """Delete the old results (their record's files of this job's kinds, the record, the
    folder); anything else — a file that came in the swap's instant — is kept, and a
    warning says where."""
    record = _marker(old) or {"files": []}
    for name in sorted(_ours(old, job, record)) + [MARKER]:
        with contextlib.suppress(FileNotFoundError):
            os.remove(os.path.join(old, name))
    try:
        os.rmdir(old)
    except OSError:
        print(f"jaxik: warning: kept {old!r}: it holds files jaxik did not write", file=sys.stderr)


@contextlib.contextmanager
def results_folder(out: str, job: str, overwrite: bool = False) -> Iterator[str]:
    """Write into a temporary folder that replaces ``out`` only when the block
    finishes: an error or an interrupt leaves nothing half-written, and the folder
    rule of `check_out` holds (jaxik never deletes a file it did not write), checked
    again at the swap. One run at a time writes a folder (a lock beside it). In a run of
    several processes only process 0 writes ``out``; the others check it alike and
    write into a temporary folder that is removed."""
    path = check_out(out, job, overwrite)
    if jax.process_index() != 0:
        with tempfile.TemporaryDirectory(prefix=".jaxik-process-") as scratch:
            yield scratch
        return
    lock: str | None = None
    tmp: str | None = None
    try:
        try:
            # SIGINT and SIGTERM wait until the lock and the folder exist and are named
            # here: one that came while either was being made (once, in CI: the folder
            # was made but not yet named) would leave it behind
            with held():
                lock = _lock(path, out, job)
                before = snapshot(path)
                tmp = _prepare_out(path, out)
            yield tmp
        except BaseException:
            if tmp is not None:
                with held():  # a second interrupt does not leave the folder half-removed
                    shutil.rmtree(tmp, ignore_errors=True)
            raise
        try:
            _finish_out(tmp, path, out, job, before)
        except OSError as exc:
            raise ValueError(
                f"could not move the results into --out {out!r} ({exc.strerror}); they are "
                f"in {tmp!r}"
            ) from None
    finally:
        if lock is not None:
            with held(), contextlib.suppress(OSError):
                os.remove(lock)
