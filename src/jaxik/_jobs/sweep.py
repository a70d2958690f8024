"""The 27-configuration sweep: every solver on reachable and unreachable goals of every
code, one compiled call per solver; results with provenance, then figures.

Compute and save here; `plots` only reads the files this writes:

- ``results.csv`` / ``results.json``: a row per (code, solver), plus provenance;
- ``histories.npz``: per solver, the error-history quantiles per code and overall, and
  every reachable goal's final error (for the CDF);
- ``poses.json``: the solved poses drawn as the report's figures.
"""

import csv
import json
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks as checks
from .._arm import Arm, all_codes, repeat_arms, stack_arms
from .._batching import compile_count
from .._jacobian import ball_jacobian_map, jacobian
from .._kinematics import end_effector, forward
from .._registry import SOLVERS, get_solver
from .._sample import random_pose
from .._solve import compile_batch, prepare_batch, solve_batch
from .results import check_dtype, provenance, results_folder

COLUMNS = [
    "code",
    "solver",
    "n_reachable",
    "success_1e-3",
    "success_1e-6",
    "median_error",
    "p95_error",
    "median_steps",
    "median_restarts",
    "n_unreachable",
    "unreachable_median_error",
    "unreachable_median_excess",
    "solves_per_s",
    "compile_s",
    "compilations",
]


#: A ball joint's limits in each sweep variant (`--ball-limits`): the report's |ω| ≤ 120°
#: (`Arm.from_code`'s default), or a swing cone of 60° about the link and a twist of
#: ±90° about it, the kind of limit animators set on a shoulder or a hip.
BALL_LIMITS: dict[str, dict] = {
    "angle": {},
    "swing-twist": {"swing_limit": math.pi / 3, "twist_limits": (-math.pi / 2, math.pi / 2)},
}


@dataclass(frozen=True)
class SweepConfig:
    targets: int = 20  # reachable goals per code
    unreachable: int = 5  # unreachable goals per code
    seed: int = 0
    dtype: str = "float64"
    solvers: tuple[str, ...] = tuple(SOLVERS)
    codes: tuple[str, ...] = tuple(all_codes())
    max_steps: int | None = None  # None: each solver's default
    reference_samples: int = 4096  # poses per code for the closest-point reference
    ball_limits: str = "angle"  # a key of BALL_LIMITS
    urdf: str | None = None  # a URDF's chain instead of coded arms (its code is the one code)
    tip: str | None = None

    def arm(self, code: str, dtype) -> Arm:
        """The sweep's arm for ``code``: the report's, with this variant's ball limits — or,
        with ``urdf``, the URDF's chain to ``tip``."""
        if self.urdf is not None:
            return Arm.from_urdf(self.urdf, tip=self.tip or "", dtype=dtype)
        return Arm.from_code(code, dtype=dtype, **BALL_LIMITS[self.ball_limits])

    def validate(self) -> None:
        if self.targets < 1:
            raise ValueError(f"--targets must be ≥ 1, got {self.targets}")
        if self.unreachable < 0:
            raise ValueError(f"--unreachable must be ≥ 0, got {self.unreachable}")
        if self.dtype not in ("float32", "float64"):
            raise ValueError(f"--dtype must be float32 or float64, got {self.dtype!r}")
        unknown = [s for s in self.solvers if s not in SOLVERS]
        if unknown or not self.solvers:
            raise ValueError(f"unknown solver(s) {unknown}; choose from {sorted(SOLVERS)}")
        if not self.codes:
            raise ValueError("--codes must name at least one arm code")
        checks.distinct("--solvers", self.solvers)
        checks.distinct("--codes", self.codes)
        if self.seed < 0:
            raise ValueError(f"--seed must be ≥ 0, got {self.seed}")
        lengths = {len(c) for c in self.codes}
        if len(lengths) != 1:
            raise ValueError(f"--codes must all have one length, got {sorted(self.codes)}")
        for c in self.codes:
            Arm.from_code(c)  # raises on unknown letters
        if (self.urdf is None) != (self.tip is None):
            raise ValueError("--urdf FILE and --tip LINK go together")
        if self.urdf is not None:
            code = Arm.from_urdf(self.urdf, tip=self.tip or "").code
            if self.codes != (code,):
                raise ValueError(
                    f"a --urdf sweep has the chain's one code {code!r}, got {self.codes}"
                )
            if self.ball_limits != "angle":
                raise ValueError(
                    "--ball-limits is for coded arms (a URDF chain has no ball joints)"
                )
        if self.ball_limits not in BALL_LIMITS:
            raise ValueError(
                f"--ball-limits must be one of {sorted(BALL_LIMITS)}, got {self.ball_limits!r}"
            )
        if self.max_steps is not None and self.max_steps < 1:
            raise ValueError(f"--max-steps must be ≥ 1, got {self.max_steps}")


@jax.jit
def _sample_effectors(arms: Arm, keys):
    """Per row: a random in-limit pose and its end effector (one compiled call)."""
    poses = jax.vmap(random_pose)(keys, arms)
    return poses, jax.vmap(end_effector)(arms, poses)


def _row_keys(seed: int, per_code: int, n_codes: int):
    base = jax.random.key(seed)
    return jnp.concatenate(
        [jax.random.split(jax.random.fold_in(base, i), per_code) for i in range(n_codes)]
    )


def make_problems(config: SweepConfig, dtype):
    """The batch: per code, reachable goals (FK of random in-limit poses) then goals at
    1.25–2× the arm's largest reach in random directions (unreachable)."""
    singles = [config.arm(c, dtype) for c in config.codes]
    per_code = config.targets + config.unreachable
    arms = repeat_arms(singles, [per_code] * len(singles))
    _, effectors = _sample_effectors(arms, _row_keys(config.seed, per_code, len(singles)))
    rng = np.random.default_rng(config.seed)
    direction = rng.normal(size=(len(effectors), 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    reach = np.repeat([a.reach() for a in singles], per_code)
    base = np.repeat(np.stack([np.asarray(a.base) for a in singles]), per_code, axis=0)
    far = base + direction * (reach * rng.uniform(1.25, 2.0, len(effectors)))[:, None]
    reachable = np.tile(np.arange(per_code) < config.targets, len(singles))
    goals = jnp.where(jnp.asarray(reachable)[:, None], effectors, jnp.asarray(far, dtype))
    codes = np.repeat(np.asarray(config.codes), per_code)
    return arms, goals, codes, reachable


def reference_distances(config: SweepConfig, goals, codes, reachable, dtype) -> np.ndarray:
    """For unreachable goals: the distance to the nearest of ``reference_samples`` random
    in-limit poses per code (an upper bound on the true closest-point distance)."""
    ref = np.full(len(goals), np.nan)
    if reachable.all():
        return ref
    singles = [config.arm(c, dtype) for c in config.codes]
    m = config.reference_samples
    arms = repeat_arms(singles, [m] * len(singles))
    _, E = _sample_effectors(arms, _row_keys(config.seed + 1, m, len(singles)))
    E = np.asarray(E).reshape(len(singles), m, 3)
    g = np.asarray(goals)
    for i, code in enumerate(config.codes):
        sel = (codes == code) & ~reachable
        ref[sel] = np.linalg.norm(g[sel][:, None, :] - E[i][None], axis=-1).min(axis=1)
    return ref


def jacobian_check(codes: Sequence[str], seed: int, poses: int = 100, arm_of=None) -> list[dict]:
    """Per code: max |J_autodiff − J_analytic·M| and max |J_tangent − J_analytic| over
    random in-limit poses (in the run's dtype); one compiled call for all codes.
    ``arm_of(code)`` gives each code's arm (default `Arm.from_code`)."""
    arm_of = arm_of or Arm.from_code
    arms = repeat_arms([arm_of(c) for c in codes], [poses] * len(codes))
    keys = jax.random.split(jax.random.key(seed + 2), len(codes) * poses)

    def diffs(arm, k):
        q = random_pose(k, arm)
        Jn = jacobian(arm, q, "analytic")
        a = jnp.abs(jacobian(arm, q, "autodiff") - Jn @ ball_jacobian_map(arm, q))
        return jnp.max(a), jnp.max(jnp.abs(jacobian(arm, q, "tangent") - Jn))

    a, t = jax.jit(jax.vmap(diffs))(arms, keys)
    a = np.asarray(a).reshape(len(codes), poses)
    t = np.asarray(t).reshape(len(codes), poses)
    return [
        {
            "code": c,
            "poses": poses,
            "max_abs_autodiff_vs_analytic": float(a[i].max()),
            "max_abs_tangent_vs_analytic": float(t[i].max()),
        }
        for i, c in enumerate(codes)
    ]


def seed_poses(dtype) -> list[dict]:
    """The seed report's figures, re-solved with SDLS in one batched call: "HHH" reaching
    a goal, "BHH" with a non-planar solution (two views), "PHH" with its prismatic joint
    stretched and shrunk."""
    cases = [
        ("HHH", "hhh", [-1.6, 1.7, 0.0], None),
        ("BHH", "bhh", [1.2, 1.4, 1.3], None),
        ("PHH", "phh_stretched", [0.3, 3.4, 0.0], None),  # beyond 3: d must be > 0.4
        ("PHH", "phh_shrunk", [0.0, 2.6, 0.0], [-0.3, 0.0, 0.0]),  # straight start
    ]
    single = [Arm.from_code(c, dtype=dtype) for c, *_ in cases]
    q0 = jnp.stack(
        [
            a.default_pose() if q is None else a.to_padded(jnp.asarray(q, dtype))
            for a, (*_, q) in zip(single, cases, strict=True)
        ]
    )
    arms = stack_arms(single)
    goals = jnp.asarray([g for _, _, g, _ in cases], dtype)
    sol = solve_batch(arms, goals, q0, solver="sdls")
    positions = jax.vmap(forward)(arms, sol.q)
    return [
        {
            "name": name,
            "code": code,
            "goal": goal,
            "q": np.asarray(single[i].to_flat(sol.q[i])).tolist(),
            "positions": np.asarray(positions[i]).tolist(),
            "error": float(sol.error[i]),
        }
        for i, (code, name, goal, _) in enumerate(cases)
    ]


def _quantiles(h: np.ndarray) -> np.ndarray:
    return np.percentile(h, [25, 50, 75], axis=0) if len(h) else np.zeros((3, h.shape[1]))


CHUNK = 16384  # goals per compiled call; larger batches run in equal-sized chunks


def run_solver(name, config, arms, goals, progress=None):
    """One solver over all goals: compile ahead of time (timed on its own), then run in
    equal chunks (the last one padded), so that a --full run needs one compilation and
    bounded memory. Returns host arrays and timings."""
    solver = get_solver(name)
    n = len(goals)
    size = min(n, CHUNK)
    before = compile_count()
    t0 = time.perf_counter()
    first = jax.tree_util.tree_map(lambda x: x[:size], arms)
    settings = dict(solver=solver, max_steps=config.max_steps, history=True)
    compiled = compile_batch(first, goals[:size], **settings)
    compile_s = time.perf_counter() - t0
    if progress is not None:
        progress.update(1)
    parts = []
    t0 = time.perf_counter()
    for start in range(0, n, size):
        idx = np.arange(start, start + size) % n  # pad by wrapping around
        sub = jax.tree_util.tree_map(lambda x, idx=idx: x[idx], arms)
        sol = compiled(*prepare_batch(sub, goals[idx], **settings))
        keep = min(size, n - start)
        parts.append(jax.tree_util.tree_map(lambda x, keep=keep: np.asarray(x[:keep]), sol))
    steady = time.perf_counter() - t0
    if progress is not None:
        progress.update(1)
    sol = jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *parts)
    return sol, {
        "compile_s": compile_s,
        "steady_s": steady,
        "solves_per_s": n / steady,
        "compilations": compile_count() - before,
        "max_steps": int(sol.history.shape[1] - 1),
    }


def history_quantiles(name, hist, codes, reachable) -> dict[str, np.ndarray]:
    arrays = {}
    for code in dict.fromkeys(codes.tolist()):
        arrays[f"{name}/code/{code}"] = _quantiles(hist[(codes == code) & reachable])
    arrays[f"{name}/all"] = _quantiles(hist[reachable])
    return arrays


def summarise(name, err, steps, restarts, timing, codes, reachable, ref) -> list[dict]:
    """The (code, solver) rows from final errors, steps and restarts per goal."""
    err = np.asarray(err, dtype=np.float64)
    rows = []
    for code in dict.fromkeys(codes.tolist()):
        r = (codes == code) & reachable
        u = (codes == code) & ~reachable
        e = err[r]
        rows.append(
            {
                "code": code,
                "solver": name,
                "n_reachable": int(r.sum()),
                "success_1e-3": float(np.mean(e < 1e-3)),
                "success_1e-6": float(np.mean(e < 1e-6)),
                "median_error": float(np.median(e)),
                "p95_error": float(np.percentile(e, 95)),
                "median_steps": float(np.median(steps[r])),
                "median_restarts": float(np.median(restarts[r])),
                "n_unreachable": int(u.sum()),
                "unreachable_median_error": float(np.median(err[u])) if u.any() else math.nan,
                "unreachable_median_excess": float(np.median(err[u] - ref[u]))
                if u.any()
                else math.nan,
                "solves_per_s": timing["solves_per_s"],
                "compile_s": timing["compile_s"],
                "compilations": timing["compilations"],
            }
        )
    return rows


def run_sweep(
    config: SweepConfig, out: str, *, show_progress: bool = True, overwrite: bool = False
) -> dict:
    """Run the sweep and write the results folder ``out`` (atomically: a temporary
    folder is renamed at the end, so an interrupted run leaves nothing half-written)."""
    from tqdm.auto import tqdm

    config.validate()
    check_dtype(config.dtype)
    dtype = jnp.float64 if config.dtype == "float64" else jnp.float32
    with results_folder(out, "sweep", overwrite) as tmp:
        arms, goals, codes, reachable = make_problems(config, dtype)
        ref = reference_distances(config, goals, codes, reachable, dtype)
        arrays: dict[str, np.ndarray] = {}
        timings, finals = {}, {}
        for name in config.solvers:
            with tqdm(total=3, desc=f"{name:>7}", disable=not show_progress, leave=True) as bar:
                sol, timing = run_solver(name, config, arms, goals, bar)
                arrays.update(history_quantiles(name, np.asarray(sol.history), codes, reachable))
                arrays[f"{name}/final_errors"] = np.asarray(sol.error)[reachable]
                bar.update(1)
            finals[name] = (sol.error, sol.steps, sol.restarts)
            timings[name] = timing
        # the closest known point: the sampled reference or the best solver, if closer
        best = np.min(np.stack([np.asarray(f[0], np.float64) for f in finals.values()]), axis=0)
        ref = np.where(reachable, np.nan, np.fmin(ref, best))
        rows: list[dict] = []
        for name, (e, k, r) in finals.items():
            rows.extend(summarise(name, e, k, r, timings[name], codes, reachable, ref))
        results = {
            "provenance": provenance(config),
            "solver_settings": {n: repr(get_solver(n)) for n in config.solvers},
            "timings": timings,
            "n_goals": int(len(goals)),
            "rows": rows,
            "jacobian_check": jacobian_check(
                config.codes, config.seed, arm_of=lambda c: config.arm(c, None)
            ),
        }
        with open(os.path.join(tmp, "results.json"), "w") as f:
            json.dump(results, f, indent=1, allow_nan=True)
        with open(os.path.join(tmp, "results.csv"), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=COLUMNS)
            w.writeheader()
            w.writerows(rows)
        np.savez_compressed(os.path.join(tmp, "histories.npz"), **arrays)  # type: ignore[arg-type]
        with open(os.path.join(tmp, "poses.json"), "w") as f:
            json.dump(seed_poses(dtype), f, indent=1)
        from .plots import plot_results

        plot_results(tmp)
    return results
