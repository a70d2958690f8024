"""Tests run in float64 (x64 on); float32 is tested with explicit float32 arms and in a
subprocess with x64 off (tests/test_dtypes.py)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
# The suite's time is XLA compilation, not execution: the tests compile with LLVM's
# cheaper passes (fresh-clone CI here: 21.3 → 15.8 CPU-minutes). The suite passes
# with and without them; outside the tests (the benchmarks, the CLI jobs a user runs)
# XLA's defaults apply. A user's own XLA_FLAGS win.
os.environ.setdefault(
    "XLA_FLAGS", "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
)

# No persistent compilation cache (one was shared by the workers for a round): a worker
# crashed in it once (SIGSEGV in `executable.serialize()`, jax 0.10.2); the same test
# later crashed inside XLA's compiler without it, so the cache was not the cause — but
# it saved little, and it is one moving part fewer.

import signal  # noqa: E402

# A run started in the background of a non-interactive shell (`pytest &` in a script)
# inherits SIGINT ignored, and so would every jaxik the tests start; the interrupt tests
# need it delivered, as it is in a terminal.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
