"""Tests run in float64 (x64 on); float32 is tested with explicit float32 arms and in a
subprocess with x64 off (tests/test_dtypes.py)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
