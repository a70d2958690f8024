"""What every results folder shares: provenance, and writing the folder atomically."""

import contextlib
import dataclasses
import datetime
import os
import platform
import shutil
import tempfile
from collections.abc import Iterator

import jax
import numpy as np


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
        "device": {"platform": dev.platform, "kind": dev.device_kind, "count": jax.device_count()},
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


def _prepare_out(out: str) -> str:
    """A fresh temporary folder beside ``out``; raises ValueError when not writable."""
    parent = os.path.dirname(os.path.abspath(out)) or "."
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out!r} exists and is not a folder")
    try:
        os.makedirs(parent, exist_ok=True)
        tmp = tempfile.mkdtemp(prefix=".jaxik-tmp-", dir=parent)
    except OSError as exc:
        raise ValueError(f"cannot write to --out {out!r}: {exc.strerror}") from None
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes it private; a results folder is not
    return tmp


def _finish_out(tmp: str, out: str) -> None:
    if os.path.isdir(out):
        old = tmp + "-old"
        os.replace(out, old)
        os.replace(tmp, out)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, out)


@contextlib.contextmanager
def results_folder(out: str) -> Iterator[str]:
    """Write into a temporary folder that replaces ``out`` only when the block
    finishes: an error or an interrupt leaves nothing half-written."""
    tmp = _prepare_out(out)
    try:
        yield tmp
        _finish_out(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
