"""Tests run in float64 (x64 on); float32 is tested with explicit float32 arms and in a
subprocess with x64 off (tests/test_dtypes.py)."""

import os
import tempfile

os.environ.setdefault("MPLBACKEND", "Agg")
# The suite's time is XLA compilation, not execution: the tests compile with LLVM's
# cheaper passes (fresh-clone CI here: 21.3 → 15.8 CPU-minutes). The suite passes
# with and without them; outside the tests (the benchmarks, the CLI jobs a user runs)
# XLA's defaults apply. A user's own XLA_FLAGS win.
os.environ.setdefault(
    "XLA_FLAGS", "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
)

# One persistent XLA compilation cache per test run, shared by the xdist workers and the
# subprocesses the tests start (CLI jobs, the docs' scripts, the float32 child): a
# program that another process already compiled is read back instead of compiled again.
# (A run's own directory: nothing carries over between runs.)
_RUN = os.environ.get("PYTEST_XDIST_TESTRUNUID", str(os.getpid()))
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), f"jaxik-tests-{_RUN}")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
