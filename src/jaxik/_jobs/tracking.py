"""The tracking experiment: solvers follow a moving goal, k steps per frame.

For each arm code, each goal path and each steps-per-frame k, every solver tracks the
goal from the pose that solves the path's first point (SDLS, to 1e-6). All lanes of one
solver (codes × paths × k) run in one compiled call (`follow_batch`). The reading is
the report's Jᵀ gap as a number: the mean distance between goal and end effector while
tracking, and its excess over a static solve of each goal (SDLS with restarts): the
distance the workspace forces, which only the ``outside`` path makes non-zero.

Paths lie in the xy-plane (the plane of the planar codes HHH and PHH), scaled by the
arm's reach R, inside the ±150° hinge range around +y:

- ``circle``: centre (0, 0.55R), radius 0.2R, one turn;
- ``eight``: a figure-eight (Gerono's lemniscate) around (0, 0.55R), 0.35R × 0.15R;
- ``outside``: out along +y from 0.45R to 1.2R and back, swaying in x (it leaves the
  workspace for about a third of the run).
"""

import json
import os
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .. import _checks as checks
from .._arm import Arm, repeat_arms
from .._kinematics import forward
from .._motion import follow_batch
from .._registry import LIVE_SOLVERS, SOLVERS, get_solver, look
from .._solve import solve_batch
from .results import check_dtype, provenance, results_folder

PATHS = ("circle", "eight", "outside")
FIGURES = ("tracking", "tracking_steps")


def path_points(name: str, reach: float, frames: int) -> np.ndarray:
    """The goal path ``name`` for an arm of reach R, (frames, 3), float64."""
    t = np.linspace(0.0, 1.0, frames)
    a = 2 * np.pi * t
    if name == "circle":
        x, y = 0.2 * np.sin(a), 0.55 - 0.2 * np.cos(a)
    elif name == "eight":
        x, y = 0.35 * np.sin(a), 0.55 + 0.15 * np.sin(2 * a)
    elif name == "outside":
        x, y = 0.1 * np.sin(2 * a), 0.45 + 0.75 * np.sin(np.pi * t) ** 2
    else:
        raise ValueError(f"unknown path {name!r}; choose from {PATHS}")
    return reach * np.stack([x, y, np.zeros_like(t)], axis=1)


@dataclass(frozen=True)
class TrackConfig:
    codes: tuple[str, ...] = ("HHH", "BHH", "PHH")
    paths: tuple[str, ...] = PATHS
    solvers: tuple[str, ...] = LIVE_SOLVERS
    max_steps: tuple[int, ...] = (1, 3, 10)
    frames: int = 200
    tol: float = 1e-6
    dtype: str = "float64"
    gif_code: str = "HHH"
    gif_path: str = "eight"
    gif_max_steps: int = 1
    gif_solvers: tuple[str, ...] = ("jt", "dls")

    def validate(self) -> None:
        if self.frames < 2:
            raise ValueError(f"--frames must be ≥ 2, got {self.frames}")
        for name, values in (("codes", self.codes), ("paths", self.paths)):
            if not values:
                raise ValueError(f"--{name} must name at least one")
        checks.distinct("--codes", self.codes)
        checks.distinct("--paths", self.paths)
        checks.distinct("--solvers", self.solvers)
        checks.distinct("--max-steps", self.max_steps)
        if len({len(c) for c in self.codes}) != 1:
            raise ValueError(f"--codes must all have one length, got {list(self.codes)}")
        for c in self.codes:
            Arm.from_code(c)
        bad = [p for p in self.paths if p not in PATHS]
        if bad:
            raise ValueError(f"unknown path(s) {bad}; choose from {list(PATHS)}")
        unknown = [s for s in self.solvers if s not in SOLVERS]
        if unknown or not self.solvers:
            raise ValueError(f"unknown solver(s) {unknown}; choose from {sorted(SOLVERS)}")
        if not self.max_steps or min(self.max_steps) < 1:
            raise ValueError(f"--max-steps must be positive integers, got {list(self.max_steps)}")


def _lanes(config: TrackConfig, dtype):
    """One lane per (code, path, k): arms, goal paths (lanes, T, 3), k, labels, start
    poses and the reference error of every goal.

    The reference is a static solve of each goal on its own (SDLS with restarts; in the
    sweep it reaches every reachable goal and the closest point of unreachable ones): the
    distance the workspace forces, which tracking can at best match. Frame 0 of each
    lane starts from that solve's pose for the path's first goal.
    """
    pairs = [(c, p) for c in config.codes for p in config.paths]
    arms1 = [Arm.from_code(c, dtype=dtype) for c, _ in pairs]
    paths = np.stack(
        [path_points(p, a.reach(), config.frames) for a, (_, p) in zip(arms1, pairs, strict=True)]
    )
    T = config.frames
    ref = solve_batch(
        repeat_arms(arms1, [T] * len(pairs)),
        jnp.asarray(paths.reshape(-1, 3), dtype),
        solver="sdls",
    )
    ref_err = np.asarray(ref.error, np.float64).reshape(len(pairs), T)
    ref_q0 = ref.q.reshape((len(pairs), T) + ref.q.shape[1:])[:, 0]
    idx = np.repeat(np.arange(len(pairs)), len(config.max_steps))
    ks = np.tile(np.asarray(config.max_steps), len(pairs))
    labels = [pairs[i] + (int(k),) for i, k in zip(idx, ks, strict=True)]
    arms = repeat_arms(arms1, [len(config.max_steps)] * len(pairs))
    return arms, jnp.asarray(paths[idx], dtype), ks, labels, ref_q0[idx], ref_err[idx]


def run_tracking(
    config: TrackConfig, out: str, *, show_progress: bool = True, overwrite: bool = False
) -> dict:
    """Run the experiment and write ``out``: tracking.json (rows + provenance),
    tracking.npz (per-lane error over time), the figures and one GIF."""
    from tqdm.auto import tqdm

    config.validate()
    check_dtype(config.dtype)
    dtype = jnp.float64 if config.dtype == "float64" else jnp.float32
    with results_folder(out, "track", overwrite) as tmp:
        arms, goals, ks, labels, q0, forced = _lanes(config, dtype)
        errors, moves, motions = {}, {}, {}
        for name in tqdm(config.solvers, disable=not show_progress, desc="tracking"):
            m = follow_batch(
                arms, goals, q0, solver=name, max_steps=jnp.asarray(ks), tol=config.tol
            )
            errors[name] = np.asarray(m.error, np.float64)
            moves[name] = np.asarray(m.largest_move(), np.float64)
            motions[name] = m
        rows = []
        for name, err in errors.items():
            for lane, (code, path, k) in enumerate(labels):
                e = err[lane]
                rows.append(
                    dict(
                        code=code,
                        path=path,
                        solver=name,
                        max_steps=int(k),
                        mean_error=float(e.mean()),
                        mean_excess=float(np.mean(e - forced[lane])),
                        p95_error=float(np.quantile(e, 0.95)),
                        max_error=float(e.max()),
                        max_joint_move=float(moves[name][lane]),
                    )
                )
        results = {
            "provenance": provenance(config),
            "solver_settings": {n: repr(get_solver(n)) for n in config.solvers},
            "rows": rows,
            "gif": _gif_note(config, labels),
        }
        with open(os.path.join(tmp, "tracking.json"), "w") as f:
            json.dump(results, f, indent=1)
        np.savez_compressed(
            os.path.join(tmp, "tracking.npz"),
            goals=np.asarray(goals),
            forced=forced,
            max_steps=ks,
            codes=np.asarray([lab[0] for lab in labels]),
            paths=np.asarray([lab[1] for lab in labels]),
            **{f"{n}/error": e for n, e in errors.items()},  # type: ignore[arg-type]
        )
        plot_tracking(tmp)
        _tracking_gif(config, labels, motions, arms, tmp)
    return results


def _gif_note(config, labels) -> str:
    """tracking.gif, or why this run writes none (its lanes or solvers are not in it)."""
    key = (config.gif_code, config.gif_path, config.gif_max_steps)
    if key in labels and any(n in config.solvers for n in config.gif_solvers):
        return "tracking.gif"
    return (
        f"no tracking.gif: it shows {config.gif_code} on the {config.gif_path} path at "
        f"k={config.gif_max_steps} with {'/'.join(config.gif_solvers)}, which this run leaves out"
    )


def _tracking_gif(config, labels, motions, arms, folder) -> None:
    from .render import save_animation

    key = (config.gif_code, config.gif_path, config.gif_max_steps)
    if key not in labels:
        return
    lane = labels.index(key)
    arm = Arm.from_code(config.gif_code, dtype=arms.dtype)
    panels = []
    for name in config.gif_solvers:
        if name not in motions:
            continue
        m = motions[name]
        pos = jax.vmap(lambda q: forward(arm, q))(m.q[lane])
        mean = float(np.mean(np.asarray(m.error[lane])))
        title = f"{name}, k={config.gif_max_steps}: mean error {mean:.3f}"
        panels.append(dict(positions=pos, goals=m.goals[lane], code=arm.code, title=title))
    if panels:
        step = max(1, config.frames // 100)  # at most ~100 frames in the GIF
        panels = [
            {**p, "positions": p["positions"][::step], "goals": p["goals"][::step]} for p in panels
        ]
        for p in panels:
            p.update(elev=90, azim=-90)  # the paths are planar: look down on them
        save_animation(os.path.join(folder, "tracking"), panels, fps=15)


def plot_tracking(folder: str) -> list[str]:
    """Figures from tracking.json / tracking.npz: error over time (rows: paths,
    columns: codes; one line per solver at the middle k) and mean excess vs k."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(os.path.join(folder, "tracking.json")) as f:
        results = json.load(f)
    data = dict(np.load(os.path.join(folder, "tracking.npz")))
    cfg = results["provenance"]["config"]
    codes, paths, steps = cfg["codes"], cfg["paths"], cfg["max_steps"]
    solvers = list(dict.fromkeys(r["solver"] for r in results["rows"]))
    k_mid = steps[len(steps) // 2]
    fig, axes = plt.subplots(
        len(paths), len(codes), figsize=(4 * len(codes), 2.8 * len(paths)), squeeze=False
    )
    for i, path in enumerate(paths):
        for j, code in enumerate(codes):
            ax = axes[i][j]
            lane = int(
                np.flatnonzero(
                    (data["codes"] == code) & (data["paths"] == path) & (data["max_steps"] == k_mid)
                )[0]
            )
            for name in solvers:
                ax.semilogy(np.maximum(data[f"{name}/error"][lane], 1e-12), lw=1.2, **look(name))
            if path == "outside":
                ax.semilogy(np.maximum(data["forced"][lane], 1e-12), "k:", lw=1, label="static IK")
            ax.set_title(f"{code}, {path}, k={k_mid}", fontsize=9)
            ax.set_ylim(1e-9, 3)
            if i == len(paths) - 1:
                ax.set_xlabel("frame")
            if j == 0:
                ax.set_ylabel("‖goal − effector‖")
    handles = [plt.Line2D([], [], label=n, **look(n)) for n in solvers]
    fig.legend(handles=handles, loc="upper center", ncol=len(solvers), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    written = _save(fig, folder, "tracking")

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for name in solvers:
        means = [
            np.mean(
                [
                    r["mean_excess"]
                    for r in results["rows"]
                    if r["solver"] == name and r["max_steps"] == k
                ]
            )
            for k in steps
        ]
        ax.loglog(steps, np.maximum(means, 1e-12), label=name, **{**look(name), "markevery": 1})
    ax.set_xlabel("step budget a frame k")
    ax.set_ylabel("mean excess tracking error")
    ax.set_title(f"{len(codes)} codes × {len(paths)} paths, {cfg['frames']} frames", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return written + _save(fig, folder, "tracking_steps")


def _save(fig, folder, name) -> list[str]:
    import matplotlib.pyplot as plt

    paths = [os.path.join(folder, f"{name}.png")]
    fig.savefig(paths[0], dpi=130, bbox_inches="tight")
    plt.close(fig)
    return paths
