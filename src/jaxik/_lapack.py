"""LAPACK calls on a batch of small matrices, in blocks that jaxlib runs inline.

jaxlib 0.10's CPU LAPACK kernels split a batch whose estimated work reaches `MIN_WORK`
flops into tasks on the thread pool the calling device runs on, and wait for them. With
several CPU devices in one process (``--xla_force_host_platform_device_count``) every
pool thread can end up waiting so, and the program deadlocks (seen here on two devices
and two cores; later jaxlib builds no longer split). `blocked` keeps each call's batch
below that work, so no call splits: a loop over blocks instead (docs/performance.md)."""

from collections.abc import Callable

import jax

#: jaxlib's ``kMinWorkPerTask`` (jaxlib/cpu/lapack_kernels.cc): a call whose batch ×
#: estimated flops a matrix reaches this is split over the thread pool.
MIN_WORK = 200_000


def block_size(cost: int) -> int:
    """The most matrices of ``cost`` estimated flops one call may take unsplit."""
    return max(1, (MIN_WORK - 1) // cost)


def blocked(fn: Callable, cost: int, *xs):
    """``fn(*xs)`` for a batched LAPACK ``fn`` over the leading (batch) axis of every
    ``xs``, run in blocks of at most `block_size` matrices (``jax.lax.map``); ``cost``
    is jaxlib's estimate for one matrix of the largest kernel ``fn`` calls."""
    size = block_size(cost)
    if xs[0].shape[0] <= size:
        return fn(*xs)
    return jax.lax.map(lambda x: fn(*x), xs, batch_size=size)
