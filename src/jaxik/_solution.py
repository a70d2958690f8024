"""What a solve returns: a pytree of arrays, so it vmaps and jits like any other value."""

import enum

import equinox as eqx
from jaxtyping import Array, Bool, Float, Int


class Result(enum.IntEnum):
    """Why a solve stopped (``Solution.result``)."""

    CONVERGED = 0  #: final error ≤ tol, checked by jaxik itself
    MAX_STEPS = 1  #: the step budget ran out first
    STALLED = 2  #: the iterate stopped moving (or optimistix's stall test fired) above tol
    NONFINITE = 3  #: a step produced NaN/Inf; the last finite iterate is returned


class Solution(eqx.Module):
    """The result of `jaxik.solve`.

    - ``q``: the best joint vector seen (flat for a single arm given a flat or no ``q0``,
      padded (n, 3) for a stacked arm batch); always within the joint limits.
    - ``error``: ‖G − E(q)‖ at that q; the smallest entry of ``history[:steps + 1]``.
    - ``steps``: solver steps taken.
    - ``result``: a `Result` code; ``converged`` is ``result == CONVERGED``.
    - ``history``: the error after each step, length ``max_steps + 1`` (entry 0 is the
      start pose), padded with the final error after the stop.
    """

    q: Float[Array, "..."]
    error: Float[Array, ""]
    steps: Int[Array, ""]
    result: Int[Array, ""]
    converged: Bool[Array, ""]
    history: Float[Array, " max_steps+1"]
    restarts: Int[Array, ""]
