"""The solvers by name: one list, with what each entry point needs to know of them.

Every place that names solvers — `solve`'s ``solver=``, the CLI's ``--solver(s)``, the
sweep, tracking, the bench, the viewer and their error messages — reads `REGISTRY`. A
name says where the method comes from: ``optx-…`` are optimistix's own solvers, run
through jaxik's driver (`Optimistix`). Whether a solver takes pose goals or splits over
devices is the solver object's own (``pose_goals``, ``shardable``), not a list here.
"""

import dataclasses
import functools
import importlib
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from ._vocabulary import DEFAULT_SOLVER

if TYPE_CHECKING:
    from ._solver import AbstractSolver

__all__ = ["DEFAULT_SOLVER", "LIVE_SOLVERS", "REGISTRY", "SOLVERS", "get_solver", "look"]
_OPTX_TOL = 1e-9  # optimistix's rtol/atol: a stall test, kept well below DEFAULT_TOL


def _jaxik(name: str, **kwargs) -> Callable[[], "AbstractSolver"]:
    """A factory of jaxik's solver class ``name`` (imported when first built, so that
    this list, which the CLI and the plots read, imports no JAX)."""
    return lambda: getattr(importlib.import_module("jaxik._solver"), name)(**kwargs)


def _optx(name: str, svd: bool = False) -> Callable[[], "AbstractSolver"]:
    """A factory of optimistix's solver ``name`` through jaxik's driver."""

    def make():
        import lineax as lx
        import optimistix as optx

        from ._solver import Optimistix

        extra: dict[str, Any] = dict(linear_solver=lx.SVD()) if svd else {}
        return Optimistix(getattr(optx, name)(rtol=_OPTX_TOL, atol=_OPTX_TOL, **extra))

    return make


@dataclasses.dataclass(frozen=True)
class Entry:
    """One named solver: how to build it with jaxik's defaults, and how it looks.

    ``live``: it runs a frame at a time (the viewer, `follow`'s tracking job) — every
    solver of jaxik's own; optimistix's keep their state inside optimistix. ``color``,
    ``dashes`` (a matplotlib line style) and ``marker`` are the same in every figure:
    jaxik's own solid, optimistix's dashed, and a marker each, so that no two are alike
    in colour or in greyscale."""

    make: Callable[[], "AbstractSolver"]
    color: str
    marker: str
    dashes: str = "-"
    live: bool = True


REGISTRY: dict[str, Entry] = {
    "lm": Entry(_jaxik("LevenbergMarquardt"), "tab:blue", "o"),
    "jt": Entry(_jaxik("JacobianTranspose"), "tab:orange", "v"),
    "jt-buss": Entry(_jaxik("JacobianTranspose", alpha="buss"), "tab:green", "^"),
    "pinv": Entry(_jaxik("PseudoInverse"), "tab:red", "s"),
    "dls": Entry(_jaxik("DampedLeastSquares"), "tab:purple", "D"),
    "sdls": Entry(_jaxik("SelectivelyDampedLeastSquares"), "tab:brown", "P"),
    "ccd": Entry(_jaxik("CyclicCoordinateDescent"), "tab:pink", "X"),
    "fabrik": Entry(_jaxik("ForwardAndBackwardReaching"), "tab:olive", "*"),
    "optx-lm": Entry(_optx("LevenbergMarquardt"), "tab:cyan", "o", "--", live=False),
    # Gauss–Newton and Dogleg solve J δ = −r; planar or degenerate arms make J rank
    # deficient (and padded slots add zero columns), so a minimum-norm SVD solve.
    "optx-gn": Entry(_optx("GaussNewton", svd=True), "tab:gray", "s", "--", live=False),
    "optx-dogleg": Entry(_optx("Dogleg", svd=True), "black", "^", "--", live=False),
    "optx-bfgs": Entry(_optx("BFGS"), "tab:blue", "D", "-.", live=False),
}

#: The solvers by their short names (the CLI's), each a factory of the solver object
#: with jaxik's defaults.
SOLVERS: dict[str, Callable[[], "AbstractSolver"]] = {n: e.make for n, e in REGISTRY.items()}
#: The solvers that run a frame at a time: the viewer's and the tracking job's.
LIVE_SOLVERS: tuple[str, ...] = tuple(n for n, e in REGISTRY.items() if e.live)


def get_solver(solver: "str | AbstractSolver") -> "AbstractSolver":
    """A solver object from itself or its short name (see `SOLVERS`)."""
    from ._solver import AbstractSolver

    if isinstance(solver, AbstractSolver):
        return solver
    if not isinstance(solver, str):
        raise TypeError(
            f"solver must be a short name or a jaxik solver object, got {type(solver).__name__}"
        )
    if solver in REGISTRY:
        return _named(solver)
    raise ValueError(f"unknown solver {solver!r}; choose one of {sorted(REGISTRY)}")


@functools.cache
def _named(name: str) -> "AbstractSolver":  # solvers are immutable: one object a name
    return REGISTRY[name].make()


def pose_solvers() -> tuple[str, ...]:
    """The names of the solvers that take pose goals (4×4)."""
    return tuple(n for n in REGISTRY if get_solver(n).pose_goals)


def look(name: str) -> dict:
    """A solver's line in a figure: matplotlib's ``color``, ``linestyle`` and ``marker``
    (one every tenth of the line, ``markevery``); an unknown name (a user's solver, the
    optimistix baseline) gets black dotted with a dot."""
    entry = REGISTRY.get(name)
    if entry is None:
        return dict(color="black", linestyle=":", marker=".", markevery=0.1, markersize=5)
    return dict(
        color=entry.color, linestyle=entry.dashes, marker=entry.marker, markevery=0.1,
        markersize=5,
    )  # fmt: skip
