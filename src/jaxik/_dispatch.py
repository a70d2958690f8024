"""Compiled calls on a model with little Python around them. A concrete model's leaves
are flattened once per model object and kept; the call is `jax.jit` on that tuple with
the model's treedef static, which dispatches in C++ (equinox's `filter_jit` partitions
the model into arrays and static fields in Python on every call: docs/performance.md)."""

import weakref
from collections.abc import Callable

import jax

#: id(model) → (weak reference, treedef, leaves): each concrete model as flattened once
_KEPT: dict[int, tuple] = {}


def weak_key(obj, table: dict, key) -> "weakref.ref":
    """A weak reference to ``obj`` that removes ``table[key]`` when ``obj`` is freed, if
    that entry is still the one that holds this reference (a tuple of fields): a table
    keyed by ids then holds nothing of a dead object."""

    def forget(ref, table=table, key=key):
        entry = table.get(key)
        if entry is not None and any(field is ref for field in entry):
            del table[key]

    return weakref.ref(obj, forget)


def kept_leaves(model) -> tuple[jax.tree_util.PyTreeDef, tuple, bool]:
    """(treedef, leaves, concrete) of ``model``: a concrete model's kept per object (it
    is immutable), a traced one's flattened anew."""
    hit = _KEPT.get(id(model))
    if hit is not None and hit[0]() is model:
        return hit[1], hit[2], True
    flat, treedef = jax.tree_util.tree_flatten(model)
    leaves = tuple(flat)
    concrete = not any(isinstance(x, jax.core.Tracer) for x in leaves)
    if concrete:
        if len(_KEPT) > 4096:
            _KEPT.clear()
        _KEPT[id(model)] = (weak_key(model, _KEPT, id(model)), treedef, leaves)
    return treedef, leaves, concrete


def compiled(fn: Callable) -> Callable:
    """``fn(model, *arrays, **static)`` compiled once per model structure and static
    keywords (hashable), and called on the model's kept leaves."""

    def keyed(treedef, static: tuple, leaves: tuple, arrays: tuple):
        return fn(jax.tree_util.tree_unflatten(treedef, leaves), *arrays, **dict(static))

    jitted = jax.jit(keyed, static_argnums=(0, 1))

    def call(model, *arrays, **static):
        treedef, leaves, _ = kept_leaves(model)
        return jitted(treedef, tuple(sorted(static.items())), leaves, arrays)

    call.__doc__, call.__name__ = fn.__doc__, fn.__name__
    return call
