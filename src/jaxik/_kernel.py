"""A traced loop of one lane emitted by XLA:CPU as one kernel.

XLA:CPU runs a program as a sequence of thunks, one per fusion, copy or loop; a
solver's step on one lane is ~100 fusions of a few scalars each, and running them one
by one costs more than their arithmetic (docs/performance.md). A call whose frontend
attributes say ``xla_cpu_small_call`` (and ``inlineable="false"``, so that it is not
inlined first) XLA:CPU emits as one function instead — what its own
`SmallWhileLoopHoisting` pass makes of loops that move under 1 kB. `one_kernel` asks
for that per program, on CPU, for a function whose program that emitter can write, and
leaves the program as it was elsewhere: other platforms (`lax.platform_dependent`),
`vmap` (a batched lane's scatters have several updates), programs with what the emitter
lacks (`emittable`), or with ``JAXIK_NO_ONE_KERNEL=1`` in the environment.
"""

import os
from collections.abc import Callable

import jax
import numpy as np
from jax.experimental.xla_metadata import set_xla_metadata
from jax.extend.core import ClosedJaxpr, Jaxpr, jaxpr_as_fun, subjaxprs

#: primitives whose XLA:CPU code is not the elemental emitter's: custom calls (LAPACK's
#: factorisations and solves, FFI calls), library fusions (a dot goes to YNNPACK), sorts
_FOREIGN = {
    "dot_general", "ragged_dot_general", "conv_general_dilated", "fft", "ffi_call",
    "cholesky", "cholesky_update", "eig", "eigh", "geqp3", "geqrf", "hessenberg",
    "householder_product", "lu", "lu_pivots_to_permutation", "ormqr", "qr", "schur",
    "svd", "symmetric_product", "triangular_solve", "tridiagonal", "tridiagonal_solve",
    "sort", "top_k", "approx_top_k", "infeed", "outfeed",
}  # fmt: skip
#: collectives, by the prefixes of their names (psum, psum_start, all_gather_done, …)
_COLLECTIVES = ("psum", "pmax", "pmin", "ppermute", "pbroadcast", "psend", "precv",
                "preduced", "all_gather", "all_to_all", "ragged_all_to_all",
                "reduce_scatter", "unreduced")  # fmt: skip
_SCATTERS = ("scatter", "scatter-add", "scatter-mul", "scatter-min", "scatter-max")


def emittable(jaxpr: Jaxpr) -> bool:
    """Whether XLA:CPU's one-kernel emitter can write this program: no primitive of
    `_FOREIGN`, collective, callback or side effect anywhere in it, and every scatter
    one update (XLA rewrites those as dynamic updates; the emitter has no scatter)."""
    for eqn in jaxpr.eqns:
        name = eqn.primitive.name
        if name in _FOREIGN or name.startswith(_COLLECTIVES) or "callback" in name:
            return False
        if eqn.effects:  # a print, an ordered host call
            return False
        if name in _SCATTERS:
            indices = getattr(eqn.invars[1].aval, "shape", ())  # (…, index vector)
            if int(np.prod(indices[:-1])) > 1:
                return False
    return all(emittable(sub) for sub in subjaxprs(jaxpr))


def one_kernel(fn: Callable, *args):
    """``fn(*args)`` inside a trace (args: pytrees of arrays), as one XLA:CPU kernel
    where it can be (module docstring); the same program otherwise. ``fn`` is traced
    once; the result differs from the plain program's by rounding (another code
    generator: other contractions and orders of operations)."""
    closed, shape = jax.make_jaxpr(jax.jit(fn), return_shape=True)(*args)
    # what fn closes over (the caller's tracers among it) passed in, not captured: a
    # custom_vmap function may not close over batched values
    jaxpr = closed.jaxpr
    run = jaxpr_as_fun(
        ClosedJaxpr(jaxpr.replace(constvars=[], invars=jaxpr.constvars + jaxpr.invars), [])
    )
    flat = list(closed.consts) + jax.tree_util.tree_leaves(args)
    tree = jax.tree_util.tree_structure(shape)
    if os.environ.get("JAXIK_NO_ONE_KERNEL") or not emittable(closed.jaxpr):
        return jax.tree_util.tree_unflatten(tree, run(*flat))

    @jax.custom_batching.custom_vmap
    def tagged(*xs):
        with set_xla_metadata(xla_cpu_small_call="true", inlineable="false"):
            return run(*xs)

    @tagged.def_vmap
    def _batched(axis_size, in_batched, *xs):
        axes = [0 if b else None for b in in_batched]
        out = jax.vmap(run, in_axes=axes, axis_size=axis_size)(*xs)
        return out, [True] * len(out)

    out = jax.lax.platform_dependent(*flat, cpu=tagged, default=run)
    return jax.tree_util.tree_unflatten(tree, out)
