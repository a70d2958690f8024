"""What every results folder shares: provenance, and writing the folder atomically."""

import contextlib
import dataclasses
import datetime
import json
import os
import platform
import shutil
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


def _marker(folder: str) -> dict | None:
    """The record of the jaxik results folder ``folder``, or None if it is not one."""
    try:
        with open(os.path.join(folder, MARKER)) as f:
            record = json.load(f)
    except (OSError, ValueError):
        return None
    ok = isinstance(record, dict) and isinstance(record.get("files"), list)
    return record if ok and isinstance(record.get("job"), str) else None


def _listing(folder: str) -> set[str]:
    """Every file and folder below ``folder``, as paths relative to it."""
    found = set()
    for root, dirs, files in os.walk(folder):
        rel = os.path.relpath(root, folder)
        for name in dirs + files:
            found.add(os.path.normpath(os.path.join(rel, name)))
    return found


def check_out(out: str, job: str, overwrite: bool = False) -> str:
    """The folder that ``--out`` names, checked before any work: a path that does not
    exist yet, an empty folder, or (with ``overwrite``) a previous jaxik results folder
    of the same ``job`` that holds only the files jaxik wrote there. A symlink is
    followed (the link itself is kept). Raises ValueError naming the problem."""
    if not isinstance(out, str) or not out.strip():
        raise ValueError("--out must name a folder, got an empty path")
    path = os.path.realpath(out)
    here = os.path.realpath(os.getcwd())
    if path == here or here.startswith(path.rstrip(os.sep) + os.sep):
        raise ValueError(f"--out {out!r} is the current folder or one above it: name a new folder")
    above = os.path.dirname(path)
    while above and not os.path.exists(above):
        above = os.path.dirname(above)
    if above and not os.path.isdir(above):
        raise ValueError(f"--out {out!r} is under {above!r}, which is a file")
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
            extra = _listing(path) - {MARKER, *map(os.path.normpath, record["files"])}
            if extra:
                raise ValueError(
                    f"--out {out!r} holds files jaxik did not write ({sorted(extra)[0]!r}"
                    f"{', …' if len(extra) > 1 else ''}): move them first"
                )
    parent = os.path.dirname(path)
    if os.path.isdir(parent) and not os.access(parent, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write to --out {out!r}: {parent!r} is not writable")
    return path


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


def _finish_out(tmp: str, path: str, job: str) -> None:
    """Write the record, then put ``tmp`` in place of ``path``. SIGINT and SIGTERM that
    arrive during the swap are held until it is done (the old folder moved aside, the
    new one in place, the old one removed): an interrupt never falls between the
    renames."""
    files = sorted(_listing(tmp))
    with open(os.path.join(tmp, MARKER), "w") as f:
        json.dump({"job": job, "files": files}, f, indent=1)
    with held():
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
            shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def results_folder(out: str, job: str, overwrite: bool = False) -> Iterator[str]:
    """Write into a temporary folder that replaces ``out`` only when the block
    finishes: an error or an interrupt leaves nothing half-written, and the folder
    rule of `check_out` holds (jaxik never deletes a file it did not write). In a run of
    several processes only process 0 writes ``out``; the others check it alike and
    write into a temporary folder that is removed."""
    path = check_out(out, job, overwrite)
    if jax.process_index() != 0:
        with tempfile.TemporaryDirectory(prefix=".jaxik-process-") as tmp:
            yield tmp
        return
    tmp = _prepare_out(path, out)
    try:
        yield tmp
    except BaseException:
        with held():  # a second interrupt does not leave the folder half-removed
            shutil.rmtree(tmp, ignore_errors=True)
        raise
    try:
        _finish_out(tmp, path, job)
    except OSError as exc:
        raise ValueError(
            f"could not move the results into --out {out!r} ({exc.strerror}); they are in {tmp!r}"
        ) from None
