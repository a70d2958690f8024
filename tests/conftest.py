"""Tests run in float64 (x64 on); float32 is tested with explicit float32 arms and in a
subprocess with x64 off (tests/test_dtypes.py)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
# The suite's time is XLA compilation, not execution: the tests compile with LLVM's
# cheaper passes (about 10-20% less CI time, measured on the slowest files). Behaviour
# and float results do not depend on it; the benchmarks and the CLI jobs run with XLA's
# defaults. A user's own XLA_FLAGS win.
os.environ.setdefault(
    "XLA_FLAGS", "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
