"""Tests run in float64 (x64 on); float32 is tested with explicit float32 arms and in a
subprocess with x64 off (tests/test_dtypes.py)."""

import os

os.environ.setdefault("MPLBACKEND", "Agg")
# The CLI jobs' persistent compilation cache stays off in the tests (they run `main` in
# this process, and `jaxik` processes): tests/test_cli_jobs.py turns it on where it is the
# thing tested, in a folder of its own.
os.environ["JAXIK_NO_CACHE"] = "1"
# The suite's time is XLA compilation, not execution: the tests compile with LLVM's
# cheaper passes (fresh-clone CI here: 21.3 → 15.8 CPU-minutes) and XLA:CPU's older
# loop emitters instead of its fusion emitters (compile of the test catalogue: lm
# 6.4 → 3.5 s, optx-gn 20–25 → 14 s; a fresh-clone pytest 32 → 17–18 min; the programs
# run 20–50% slower, which the tests do not feel), with no FMA (x86 ISA at most AVX):
# the loop emitters contract a·b + c into an FMA in some loops and not in others, so
# two programs of the same maths (one device and two, a coded arm and the general
# step) rounded differently and the tests of their bit-for-bit agreement failed. The
# LLVM module is not split for parallel code generation: both cores are busy with the
# two workers, and the split itself costs (optx-dogleg's contract program: 2–4 of ~44
# CPU-seconds). The suite passes with and without these flags; outside the tests (the
# benchmarks, the CLI jobs a user runs) XLA's defaults apply. A user's own XLA_FLAGS win.
os.environ.setdefault(
    "XLA_FLAGS",
    "--xla_backend_optimization_level=0 --xla_llvm_disable_expensive_passes=true"
    " --xla_cpu_use_fusion_emitters=false --xla_cpu_max_isa=AVX"
    " --xla_cpu_parallel_codegen_split_count=1",
)

# No persistent compilation cache (one was shared by the workers for a round): a worker
# crashed in it once (SIGSEGV in `executable.serialize()`) — most likely the exhausted
# memory maps below, not the cache — but it saved little, and it is one moving part fewer.

import gc  # noqa: E402
import signal  # noqa: E402

# Tracing a solver's program allocates millions of short-lived objects, and Python's
# cyclic collector ran every 700 allocations through them: with a larger first
# generation, tracing optx-dogleg's contract program took 6.7–7.1 s instead of 8.4–10.3.
gc.set_threshold(100_000, 50, 100)

import pytest  # noqa: E402

# A run started in the background of a non-interactive shell (`pytest &` in a script)
# inherits SIGINT ignored, and so would every jaxik the tests start; the interrupt tests
# need it delivered, as it is in a terminal.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)


# Memory maps. Every compiled program keeps its machine code in memory maps of its own
# (XLA:CPU's JIT: three maps per object, ~900 for one solver's batch program), and a
# worker that compiles hundreds of programs reaches the kernel's vm.max_map_count
# (65,530 here): an mmap then fails inside XLA's compiler, which aborts or segfaults
# (measured: one program compiled with the maps filled to 65,000 → "LLVM ERROR: Unable
# to allocate section memory"; a worker was at 40,554 maps 9 minutes into the suite).
# This is what killed a worker in 3 of 7 full runs. After a test, a worker over half the
# limit drops jax's caches (and so the executables and their maps); tests within one
# test still share their compilations.
def _map_budget() -> int:
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read()) // 2
    except (OSError, ValueError):
        return 0  # not Linux: nothing to count


_MAP_BUDGET = _map_budget()


def _maps() -> int:
    with open("/proc/self/maps") as f:
        return sum(1 for _ in f)


@pytest.hookimpl(trylast=True)
def pytest_runtest_teardown(item, nextitem):
    if _MAP_BUDGET and _maps() > _MAP_BUDGET:
        jax.clear_caches()
        gc.collect()


# A worker killed by a signal (as above, before the caches were dropped; see
# docs/development.md). The loadgroup scheduler already requeues the test that was
# running on another worker; its crash report then counts as a rerun, not a failure,
# once per test: the rerun decides, and a second crash of the same test fails the run.
# The terminal summary names every crash.
_CRASHED: list[str] = []


@pytest.hookimpl(optionalhook=True)
def pytest_handlecrashitem(crashitem, report, sched):
    if crashitem not in _CRASHED:
        _CRASHED.append(crashitem)
        report.outcome = "rerun"


def pytest_report_teststatus(report):
    if report.outcome == "rerun":
        return "rerun", "R", "RERUN"
    return None


def pytest_terminal_summary(terminalreporter):
    for nodeid in _CRASHED:
        terminalreporter.write_line(
            f"WORKER CRASH: a worker died running {nodeid}; the test was run again (see above)",
            red=True,
        )
