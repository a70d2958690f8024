"""What a solve returns: a pytree of arrays, so it vmaps and jits like any other value."""

import enum

import equinox as eqx
from jaxtyping import Array, Bool, Float, Int


class Result(enum.IntEnum):
    """Why a solve stopped (``Solution.result``)."""

    CONVERGED = 0  #: final error ≤ tol, checked by jaxik itself
    MAX_STEPS = 1  #: the last attempt's step budget ran out above tol
    STALLED = 2  #: the last attempt stopped progressing above tol (see `_driver`)
    NONFINITE = 3  #: the last attempt's step produced NaN/Inf; the best finite q is kept


class Solution(eqx.Module):
    """The result of `jaxik.solve` (batched: every field gains a leading batch axis).
    The fields mean the same whatever the solver.

    - ``q``: the best joint vector seen (flat for a single arm given a flat or no ``q0``,
      padded (n, 3) otherwise); always within the joint limits.
    - ``error``: ‖r(q)‖ at that q — ‖G − E(q)‖ for a position goal; for a pose goal
      √(‖G − E(q)‖² + w²·θ²), θ the angle between the goal's and the tip's orientation
      and w the ``orientation_weight`` (see `_goal`).
    - ``effector_errors``: (k,) each effector's own error, unweighted — ‖r_k‖, the
      error above for that effector alone (a skeleton's ``error`` is √(Σ c_k‖r_k‖²)
      with its weights c_k); 0 for a free effector (no goal, or weight 0). An arm's is
      ``[error]``.
    - ``converged``: ``error ≤ tol``; ``result``: a `Result` code saying why the last
      attempt stopped (``CONVERGED`` exactly when ``converged``).
    - ``steps``: the solver steps spent, summed over every attempt and copy.
    - ``restarts``: the restart rounds taken (round r with min(copies, 2^r) − 1 random
      starts; min(copies, 2^(r−1)) − 1 after an attempt still halving its error).
    - ``history``: with ``history=True``, the error after each step of attempt 0
      (length ``max_steps + 1``, entry 0 the start pose, padded after its stop);
      else None.
    """

    q: Float[Array, "..."]
    error: Float[Array, ""]
    effector_errors: Float[Array, " k"]
    steps: Int[Array, ""]
    result: Int[Array, ""]
    converged: Bool[Array, ""]
    restarts: Int[Array, ""]
    history: Float[Array, " max_steps+1"] | None = None
