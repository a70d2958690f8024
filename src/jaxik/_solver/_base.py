"""The solver contract: a step rule over a pytree state, driven by one loop (`_driver`).

A solver works on its own iterate ``y`` (jaxik's solvers: the padded joint vector q;
optimistix: unconstrained variables, see `_limits`) and maps it to and from q. It never
runs a loop: the driver counts steps, keeps the best iterate, applies the one stopping
rule (error ≤ tol, the step budget, stalled, non-finite) and restarts.

Everything is **lanes-last**: the arm is a `Lanes` view, the goal (3, B) — or a pose
goal packed as (13, B) (`_goal`; a solver takes those if its ``pose_goals`` says so) —
q (n, 3, B),
and every array leaf of ``y`` and of the state ends in the lane axis B. jaxik's own
solvers are written on that layout directly (the kernel's `chain`, `columns`, …), so a
step is fused loops over the batch; a method without a lanes-last form (an SVD, an
optimistix solver) runs per lane under `per_lane`.
"""

import abc
import functools
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from .. import _checks as checks, _goal, _so3
from .._jacobian import columns, heuristic_axes, retract
from .._joints import BALL
from .._kinematics import Lanes, chain, parent_rotation
from .._limits import bound_normals, project
from ._columns import Columns, block_joints, parts, sparse_transpose_times, sparsity, times
from ._gram import damped_solve, gram

_JACOBIANS = ("analytic", "autodiff", "heuristic")
_barrier = jax.lax.optimization_barrier
_LAST = eqx.if_array(-1)  # arrays along their last axis; other leaves (jaxprs) as they are
#: A joint the projection moves by more than this counts as clipped (`posture_pull`'s
#: active set): above the swing–twist projection's rounding of an interior pose.
_CLIPPED = 1e-3


def per_lane(fn, *args, arm: Lanes | None = None):
    """``fn(*args)`` (or ``fn(arm, *args)``) applied lane by lane: every array leaf of
    ``args`` has the lane axis last; an arm leaf with a lane axis of size 1 (one shared
    arm) is given to every lane. Outputs come back lanes-last."""
    B = jax.tree_util.tree_leaves(args)[0].shape[-1]
    if arm is not None:
        shared = jax.tree_util.tree_map(lambda x: x.shape[-1] == 1 and B != 1, arm)
        arm_one = jax.tree_util.tree_map(lambda x, s: x[..., 0] if s else x, arm, shared)
        arm_axes = jax.tree_util.tree_map(lambda s: None if s else -1, shared)
        in_axes = (arm_axes,) + (_LAST,) * len(args)
        return eqx.filter_vmap(fn, in_axes=in_axes, out_axes=_LAST)(arm_one, *args)
    return eqx.filter_vmap(fn, in_axes=_LAST, out_axes=_LAST)(*args)


def max_leading(x: Float[Array, "n 3 ..."]) -> Float[Array, "..."]:
    """The largest entry over the two leading axes, as maxima of slices (fused)."""
    flat = x.reshape((-1,) + x.shape[2:])
    return functools.reduce(jnp.maximum, [flat[i] for i in range(flat.shape[0])])


class AbstractSolver(eqx.Module):
    """A position-IK method: ``init``/``step``/``terminate`` over its own state."""

    #: The steps of one attempt when ``max_steps`` is not given.
    default_max_steps: ClassVar[int] = 50
    #: Steps an attempt may take without halving its error before it counts as stalled.
    default_patience: ClassVar[int] = 20
    #: Whether the driver may split a batch over several devices (`shard_map`).
    shardable: ClassVar[bool] = True
    #: Whether the method takes pose goals (a packed (13, B) goal, `_goal`; its error
    #: then has 6 rows): off unless a solver says so.
    pose_goals: ClassVar[bool] = False
    #: Whether the method applies a model's posture term (`AbstractModel.with_posture`):
    #: one that does not refuses such a model, rather than ignore its posture.
    posture_term: ClassVar[bool] = False

    def check_model(self, arm: Lanes) -> None:
        """A ``ValueError`` where this method cannot solve the model (an `Arm`, a
        `Skeleton` or the kernel's view of either; its ``is_chain`` says whether it is
        one branch with one effector): by default it solves every chain and tree."""

    def from_q(self, arm: Lanes, q: Float[Array, "n 3 B"]) -> Any:
        return q

    def to_q(self, arm: Lanes, y: Any) -> Float[Array, "n 3 B"]:
        return y

    @abc.abstractmethod
    def init(self, arm: Lanes, goal: Float[Array, "3 B"], y: Any) -> Any:
        """The initial solver state at iterate y."""

    @abc.abstractmethod
    def step(
        self, arm: Lanes, goal: Float[Array, "3 B"], y: Any, state: Any
    ) -> tuple[Float[Array, " B"], Any, Any]:
        """The one method the driver calls each iteration: (‖r(q(y))‖, the next
        iterate, the next state). The error is the goal's residual at y by the kernel's
        FK (`error`), which a step that computes the FK anyway reuses; the driver
        decides on it (stop, keep the best) — so it must be that, not an estimate."""

    @abc.abstractmethod
    def terminate(
        self, arm: Lanes, goal: Float[Array, "3 B"], y: Any, state: Any
    ) -> Bool[Array, " B"]:
        """True per lane when the method has stalled (no further progress possible)."""

    def settled(self, arm: Lanes, y: Any, state: Any, tol) -> Bool[Array, " B"] | bool:
        """Whether a lane at the goals' target may stop: True unless the method also
        pulls toward a posture (`AbstractDifferentialSolver`)."""
        return True

    def carry(self, state: Any) -> Any:
        """What of its state a tracking frame hands to the next (arrays, lanes-last):
        by default nothing — each frame starts afresh from `init`."""
        return None

    def resume(self, arm: Lanes, goal: Float[Array, "3 B"], y: Any, carried: Any) -> Any:
        """The state a tracking frame starts from at y for its own goal, given what the
        last frame handed on (`carry`); by default `init`."""
        return self.init(arm, goal, y)

    def error(self, arm: Lanes, goal: Float[Array, "3 B"], y: Any) -> Float[Array, " B"]:
        """‖r(q(y))‖, r the goal's residual (`_goal.residual`) by the kernel's FK: the
        error `step` returns, for a step that does not compute the FK itself."""
        return _goal.norm(_goal.residual(arm, goal, *chain(arm, self.to_q(arm, y))))


def unmoved(change: Float[Array, " B"], y: Float[Array, "n 3 B"]) -> Bool[Array, " B"]:
    """True where a step's largest joint change no longer moves q in floating point
    (within eps of its size, ~an ulp): the stall test of the solvers whose state is that
    change. Not 4 eps: in float32 that is ~1.4e-6 rad on joints of ~2 rad, the size of
    the last steps to a 1e-6 tol, and it stopped them short (docs/performance.md)."""
    eps = jnp.finfo(y.dtype).eps
    return change <= eps * (1.0 + max_leading(jnp.abs(y)))


def _check_jacobian(method: str) -> None:
    if method not in _JACOBIANS:
        raise ValueError(f"unknown jacobian {method!r}; choose one of {_JACOBIANS}")


def transpose_times(
    C: "Float[Array, 'n 3 k ...'] | Columns", v: Float[Array, "k ..."], reduce: bool = False
) -> Float[Array, "n 3 ..."]:
    """Jᵀ v, with J given by its columns C (n, 3 slots, k, …, or `Columns`): a sum of k
    products, or with ``reduce`` one reduction over k (the rule: `_so3`'s docstring).
    Which one is right depends on the step around it: the fixed-α Jᵀ step reads Jᵀe
    many times and reduces; DLS, LM and SDLS read it once and add (measured:
    docs/performance.md). A tree's adds only the rows each joint moves."""
    C, moves = parts(C)
    if moves is not None:
        return sparse_transpose_times(C, moves, v)
    if reduce:
        return jnp.sum(C * v[None, None], axis=2)
    out = C[:, :, 0] * v[0]
    for i in range(1, v.shape[0]):
        out = out + C[:, :, i] * v[i]
    return out


def tangent_at_rim(arm: Lanes, y: Float[Array, "n 3 B"], Rs, dq: Float[Array, "n 3 B"], C):
    """The columns C with each ball joint that sits on a limit surface and that the step
    dq pushes outward restricted to steps along that surface: the surface's normal
    removed from the joint's three columns (C ← C − u uᵀC over the slots, the normals
    of the surfaces it is pushed against made orthonormal first). The normals are
    `_limits.bound_normals`' (|ω| = θmax, a swing at σmax, a twist at a bound) taken
    to the step's space: the world rotation δ = R_{i-1}n for the manifold retraction
    (``Rs``: a ball's change of ω is J_l(ω)⁻¹R_{i-1}ᵀδ), J_l(ω)ᵀn for the additive
    step (``Rs`` None; ω̂ itself for the |ω| bound, as J_l(ω)ᵀω̂ = ω̂). A surface's
    normals and columns are taken on its rows only (`bound_normals`: the swing and
    twist surfaces are the `swing_twist_joints`')."""
    # (reductions and a barrier, not chains of adds: XLA would inline those into each
    # use, as elsewhere in the step)
    n = y.shape[0]
    on = lambda x, rows: x if rows is None else x[rows]  # noqa: E731
    values, moves = parts(C)
    units: list[tuple[Any, Array]] = []
    for k, (rows, normal) in enumerate(bound_normals(arm, y)):
        joints = range(n) if rows is None else rows.tolist()
        if Rs is not None:
            normal = jnp.stack(
                [_so3.mv(parent_rotation(arm, Rs, i), normal[j]) for j, i in enumerate(joints)]
            )
        elif k > 0:
            at = jnp.moveaxis(on(y, rows), 1, 0)
            normal = jnp.moveaxis(
                _so3.mtv(_so3.left_jacobian(at), jnp.moveaxis(normal, 1, 0)), 0, 1
            )
        step = on(dq, rows)
        if moves is None:  # a chain's few joints: one reduction over the slots
            pushed = jnp.sum(normal * step, axis=1) > 0
        else:  # a tree's many: the slots added (XLA ran that reduction as a library call)
            outward = normal[:, 0] * step[:, 0] + normal[:, 1] * step[:, 1]
            pushed = outward + normal[:, 2] * step[:, 2] > 0
        unit = jnp.where(pushed[:, None], normal, 0.0)
        for taken, u in units:  # orthonormal to the surfaces already taken
            assert taken is None or taken is rows  # every joint's, or these rows'
            u = u if taken is rows else on(u, rows)
            unit = unit - jnp.sum(u * unit, axis=1, keepdims=True) * u
        if k > 0:
            size = jnp.sum(unit * unit, axis=1, keepdims=True)
            unit = unit * jnp.where(size > 1e-6, jax.lax.rsqrt(jnp.where(size > 0, size, 1.0)), 0.0)
        units.append((rows, unit))
    for rows, unit in units:
        unit = _barrier(unit)
        if moves is None:  # a chain's few columns: one fused reduction
            part = on(values, rows)
            radial = jnp.sum(unit[:, :, None] * part, axis=1)
            part = part - unit[:, :, None] * radial[:, None]
            values = part if rows is None else values.at[rows].set(part)
            continue
        # a tree's many, packed (`_columns`): the blocks of these rows' joints, each with
        # its joint's normal; the slots added, materialised after each surface
        spot = {i: j for j, i in enumerate(range(n) if rows is None else rows.tolist())}
        taken = [b for b, i in enumerate(block_joints(moves).tolist()) if i in spot]
        whose = np.asarray([spot[i] for i in block_joints(moves)[taken].tolist()], np.int32)
        unit, part = unit[whose], values[np.asarray(taken, np.int32)]
        radial = unit[:, 0, None] * part[:, 0]
        for s in range(1, part.shape[1]):
            radial = radial + unit[:, s, None] * part[:, s]
        part = part - unit[:, :, None] * radial[:, None]
        whole = len(taken) == values.shape[0]
        values = _barrier(part if whole else values.at[np.asarray(taken, np.int32)].set(part))
    return Columns(values, moves) if isinstance(C, Columns) else values


def posture_pull(
    arm: Lanes, y: Float[Array, "n 3 B"], Rs, C: Columns, held: Bool[Array, "n s B"]
) -> Float[Array, "n s B"]:
    """The posture term's step (`AbstractModel.with_posture`): N·z with z = W(q_ref ⊖ y)
    per joint — a ball's the world rotation δ that takes ω to ω_ref in `retract`'s
    convention (``Rs``; additive in ω where None) — and N = I − Jᵀ(JJᵀ + εI)⁻¹J the
    projector onto the motions that move no goal row to first order, J the goals'
    columns C without the ``held`` slots (z is zero there too).

    N is applied twice (N·N = N): what the first pass leaves in the goals' rows is its
    rounding, ~eps·cond(JJᵀ)·‖z‖ — in float32 above ``tol`` when z is large — and the
    second pass's is that times ‖Nz‖/‖z‖, which vanishes as the posture settles; so the
    pull does not hold the goals' error up. ε = 16·eps·tr(JJᵀ)/k keeps JJᵀ + εI
    definite where J is singular and leaves ε/σ² of each goal direction σ."""
    used = C.shape[1]
    ref, pull = arm.posture, arm.posture_pull
    assert ref is not None and pull is not None
    gap = ref - y
    if Rs is not None and arm.has_balls:
        rows = []
        for i in range(y.shape[0]):
            turn = _so3.compose_rotvec(ref[i], -y[i])  # exp(ω_ref)·exp(ω)ᵀ
            ball = _so3.mv(parent_rotation(arm, Rs, i), turn)
            rows.append(jnp.where(arm.joint_types[i] == BALL, ball, gap[i]))
        gap = jnp.stack(rows)
    z = jnp.where(held, 0.0, pull[:, None] * gap[:, :used])
    C = C.zero_where(held)
    k = C.shape[2]
    A = gram(C)
    trace = jnp.sum(C.values * C.values, axis=(0, 1, 2))
    eps = 16 * jnp.finfo(y.dtype).eps * trace / k + jnp.finfo(y.dtype).tiny ** 0.5
    for _ in range(2):
        z = z - transpose_times(C, damped_solve(A, times(C, z), eps))
    return z


class AbstractDifferentialSolver(AbstractSolver):
    """Solvers of the form Δq = D(J, e) with e the goal's residual (G − E(q) for a
    position goal, 6 rows for a pose goal: `_goal`), then q ← project(q ⊕ Δq).

    ``⊕`` is `retract`: additive for hinge and prismatic joints, a rotation composed
    exactly on the manifold for ball joints (additive in ω with ``jacobian="autodiff"``).
    ``max_step`` caps the largest joint change of one step (the whole step is scaled,
    as in Buss's reference code); ``clamp`` caps ‖e‖ (Buss & Kim's target clamping).
    A joint already at a box limit that the step pushes outward is frozen for that step
    (the step is recomputed without it), and a ball joint on a limit surface — its
    angle limit's sphere, its swing cone, a twist bound — pushed outward keeps only the
    step's part along that surface (one active-set pass, `tangent_at_rim`). The state
    is the size of the last step: the solve has stalled when it no longer moves q in
    floating point.
    """

    jacobian: eqx.AbstractVar[str]
    max_step: eqx.AbstractVar[float | None]
    clamp: eqx.AbstractVar[float | None]

    pose_goals: ClassVar[bool] = True
    posture_term: ClassVar[bool] = True
    #: Whether `direction` takes the columns as `Columns` (with a tree's static
    #: sparsity, read through `gram` and `transpose_times`: jaxik's own rules) rather
    #: than the plain (n, s, k, B) array, the documented form for a custom rule.
    sparse_columns: ClassVar[bool] = False

    def __check_init__(self):
        for name, what in (("max_step", "the largest joint change"), ("clamp", "the bound on ‖e‖")):
            value = getattr(self, name)
            if value is not None and not isinstance(value, jax.core.Tracer):
                checks.number(f"{name} ({what} of a step)", value, positive=True)

    @abc.abstractmethod
    def direction(self, C, e: Float[Array, "k B"], state: Any) -> Float[Array, "n s B"]:
        """The joint step Δq for the Jacobian's columns C (the (n, s, k, B) array, or
        with `sparse_columns` `Columns`) and the (clamped) error e (k = 3 rows, or 6 for
        a pose goal; for a position goal 6 with `spin_rows`; a skeleton's effectors
        stacked), in C's slot layout: s = 3 slots per joint, or 1 for an arm without
        balls (`move`).
        ``state`` is the solver's per-lane state for this step (what `step` hands to
        `move`: LM's damping factor, for one); a stateless rule ignores it."""

    def trial_direction(self, C, e: Float[Array, "k B"], state: Any) -> Float[Array, "n s B"]:
        """The trial step whose signs pick the joints a step pushes against their limits
        (the active set, `move`): `direction` unless a solver has a cheaper stand-in."""
        return self.direction(C, e, state)

    def spin_rows(self) -> bool:
        """Whether `direction` is given a position goal's columns with their angular
        rows too (C with 6 rows against e's 3; analytic and heuristic columns only):
        what LM's curvature term needs. Off by default."""
        return False

    def check_model(self, arm):
        if self.jacobian == "heuristic" and not arm.is_chain:
            raise ValueError(
                "jacobian='heuristic' is the report's ball axis of a chain, toward its one "
                "goal; use 'analytic' or 'autodiff' for a skeleton"
            )
        # through the class: a Module's bound method is a Module built per access, and
        # this runs on every `solve` (docs/performance.md, "the field's protocols")
        if type(self).spin_rows(self) and not arm.is_chain:
            raise ValueError(f"{type(self).__name__}(curvature=True) is for chains")

    def init(self, arm, goal, y):
        return jnp.full(goal.shape[1:], jnp.inf, y.dtype)

    def settled(self, arm, y, state, tol):
        """With a posture term, whether the last step moved no joint more than tol (in
        radians or the model's length unit): the pull has come to rest."""
        if arm.posture is None:
            return True
        change = state if isinstance(state, jax.Array) else state.change
        return change <= tol

    def step(self, arm, goal, y, state):
        frame, e, err = self.evaluate(arm, goal, y)
        y_new, change = self.move(arm, goal, y, frame, e, err, state=state)
        return err, y_new, change

    def evaluate(self, arm, goal, y):
        """The chain's frame (positions, rotations) at y, the residual e and ‖e‖."""
        # The barriers keep XLA from fusing (and so recomputing) the chain's
        # trigonometry into each of its many consumers.
        ps, Rs = _barrier(chain(arm, y))
        e = _goal.residual(arm, goal, ps, Rs)
        return (ps, Rs), e, _goal.norm(e)

    def move(self, arm, goal, y, frame, e, err, cap=None, state=None):
        """The next iterate from y (given `evaluate`'s values there) and the size of
        the step. ``cap`` (per lane) replaces ``clamp`` as the bound on ‖e‖; ``state``
        is handed to `direction`."""
        ps, Rs = frame
        cap = self.clamp if cap is None else cap
        if cap is not None:
            e = e * jnp.minimum(1.0, cap / jnp.where(err > 0, err, 1.0))
        axis = None
        moves = sparsity(arm)  # a tree's: only its non-zero blocks built and kept (packed)
        if self.jacobian == "autodiff":

            def one(a, g, q):  # −∂r/∂q of one lane, as columns (n, 3 slots, k)
                r = jax.jacfwd(lambda x: _goal.residual(a, g, *chain(a, x)))(q)
                return -jnp.moveaxis(r, 0, -1)

            C = Columns.pack(per_lane(one, goal, y, arm=arm), moves)
        else:
            axis = heuristic_axes(ps, goal[:3]) if self.jacobian == "heuristic" else None
            weight, scale = _goal.row_weights(arm, goal)
            if weight is None and self.spin_rows():
                weight = jnp.ones((), y.dtype)
            C = Columns(_barrier(columns(arm, ps, Rs, axis, weight, scale, moves)), moves)
        # An arm without balls moves slot 0 of each joint alone (its other slots are
        # pinned at 0): the step's linear algebra runs on those n columns, not on 3n of
        # which 2n are zero (XLA does not fold a float times a zero).
        used = 3 if arm.has_balls else 1
        C = Columns(C.values[:, :used], C.moves)
        yu, lower, upper = y[:, :used], arm.lower[:, :used], arm.upper[:, :used]
        given = (lambda C: C) if self.sparse_columns else (lambda C: C.dense)
        dq = self.trial_direction(given(C), e, state)
        # Active set, one pass: a joint at a box limit that the step pushes outward is
        # frozen (its column removed) and the step recomputed, so the other joints take
        # up its share instead of losing it to the projection.
        # A ball joint on a limit surface (|ω| = θmax, its swing cone, a twist bound)
        # that the step pushes outward keeps only the step's part along the surface
        # (its normal removed from its columns), so that the others take up the rest
        # instead of the projection.
        blocked = ((yu <= lower) & (dq < 0)) | ((yu >= upper) & (dq > 0))
        C = C.zero_where(blocked)
        manifold = self.jacobian != "autodiff"
        if axis is None and arm.has_balls:
            C = tangent_at_rim(arm, y, Rs if manifold else None, dq, C)
        dq = jnp.where(blocked, 0.0, self.direction(given(C), e, state))
        if arm.posture is not None:
            # held: pushed against a box by the goals, or locked; then (one active-set
            # pass) the joints the projection would clip: what it cuts from the pull
            # would move the goals
            held = blocked | (lower >= upper)
            rows = e.shape[0]  # a chain's position rows, without LM's spin rows
            cols = C if C.shape[2] == rows else Columns(C.values[:, :, :rows])  # a chain's
            frames = Rs if manifold else None
            pull = posture_pull(arm, y, frames, cols, held)
            pulled = dq + pull
            if used < 3:
                pulled = jnp.concatenate([pulled, jnp.zeros_like(y[:, used:])], axis=1)
            free = retract(arm, y, pulled, Rs, axis, manifold)
            cut = jnp.abs(project(arm, free) - free) > _CLIPPED
            clipped = jnp.any(cut, axis=1, keepdims=True)
            pull = posture_pull(arm, y, frames, cols, held | clipped)
            if arm.pull_below is not None:  # the driver's rule: goals first
                pull = jnp.where(err <= arm.pull_below, pull, 0.0)
            dq = dq + pull
        if self.max_step is not None:
            biggest = max_leading(jnp.abs(dq))
            dq = dq * jnp.minimum(1.0, self.max_step / jnp.where(biggest > 0, biggest, 1.0))
        if used < 3:
            dq = jnp.concatenate([dq, jnp.zeros_like(y[:, used:])], axis=1)
        y_new = project(arm, retract(arm, y, dq, Rs, axis, manifold))
        return y_new, max_leading(jnp.abs(y_new - y))

    def terminate(self, arm, goal, y, state):
        return unmoved(state, y)


class _Settling(eqx.Module):
    change: Float[Array, " B"]  # the last step's largest joint change (the stall test)
    sq: Float[Array, " B"]  # ‖e‖² where the last step started
    cap: Float[Array, " B"]  # the bound on ‖e‖ for the next step (inf: none)


class AbstractSettlingSolver(AbstractDifferentialSolver):
    """A differential step whose size does not follow the error (Jᵀ, pinv, DLS, SDLS;
    not LM, whose damping does) with an error clamp that tightens where the error stops
    falling, so that an unreachable goal settles at (or nearer) the closest point.

    At the stretched pose closest to a goal out of reach, e points along the arm, which
    the joints move the tip along only to second order: the linear model misses a
    curvature term ∝ ‖e‖, and a fixed-damping step on the whole of e overshoots the
    stretched pose and oscillates about it. Buss & Kim clamp ‖e‖ to a fixed length
    (``clamp``); with ``settle`` the bound is also divided by 4 (from min(bound, ‖e‖))
    after each step that did not lower ‖e‖ and multiplied by 1.25 after each that did,
    up to ``clamp`` (no bound if None), and never below 16 eps·(1 + ‖G‖), the FK's
    rounding: a lane whose error keeps falling never meets it, one that oscillates
    shrinks its steps until the oscillation dies out. The bound scales all of e, so a
    small bound also slows the sideways correction that a small λ would make quickly
    (docs/solvers.md has the measured effect). ``settle=False``: the textbook step,
    clamped to ``clamp`` alone.
    """

    settle: eqx.AbstractVar[bool]

    def __check_init__(self):
        if not isinstance(self.settle, bool):
            raise TypeError(f"settle must be True or False, got {self.settle!r}")

    def init(self, arm, goal, y):
        inf = jnp.full(goal.shape[1:], jnp.inf, y.dtype)
        top = inf if self.clamp is None else jnp.full_like(inf, self.clamp)
        return _Settling(change=inf, sq=inf, cap=top)

    def terminate(self, arm, goal, y, state):
        return unmoved(state.change, y)

    def step(self, arm, goal, y, state):
        frame, e, err = self.evaluate(arm, goal, y)
        sq, cap = state.sq, state.cap
        if self.settle:
            sq = jnp.sum(e * e, axis=0)  # a reduction, not a chain of adds (see `lm`)
            top = jnp.inf if self.clamp is None else self.clamp
            lowered = sq < state.sq
            cap = jnp.where(lowered, jnp.minimum(1.25 * cap, top), jnp.minimum(cap, err) / 4)
            # not below the FK's rounding: there ‖e‖ rises and falls by noise alone, and a
            # reachable goal's last steps (float32 near tol) would shrink for nothing
            floor = 16 * jnp.finfo(y.dtype).eps * (1 + _goal.norm(_goal.positions(arm, goal)))
            cap = jnp.maximum(cap, jnp.minimum(floor, top))
        new = _Settling(change=state.change, sq=sq, cap=cap)
        y_new, change = self.move(
            arm, goal, y, frame, e, err, cap if self.settle else None, state=new
        )
        return err, y_new, eqx.tree_at(lambda s: s.change, new, change)
