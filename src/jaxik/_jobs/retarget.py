"""The ``jaxik retarget`` job: a BVH clip's effector motion solved on another skeleton.

Each frame's source effectors (the effector names both skeletons have), relative to
the source's root pivot and scaled by the ratio of the two skeletons' sizes (the summed
distances from the root to those effectors at the rest pose q = 0), become the target's
goals relative to its root; `follow` solves them frame by frame, each frame warm-started
from the last. The target's other effectors are free (weight 0). Writes
``retarget.bvh`` (the solved motion, the root's track scaled; for a target with one
root joint), ``effector_errors.csv`` (per frame, each shared effector's distance to
its goal), ``motion.npz`` (padded q, goals, errors, steps), ``retarget.gif`` (and
``.mp4`` where ffmpeg exists: source and result side by side) and ``retarget.json``
(provenance and a summary).
"""

import csv
import json
import os
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from .._bvh import write_bvh
from .._kinematics import chain, effector_positions, lanes
from .._motion import follow
from .._registry import SOLVERS
from .._skeleton import Skeleton
from .._urdf import effector_links
from .._vocabulary import DEFAULT_SOLVER
from .results import check_dtype, check_out, provenance, results_folder

#: Frames drawn in the GIF at most (every m-th frame of a longer clip).
GIF_FRAMES = 120


@dataclass(frozen=True)
class RetargetConfig:
    clip: str
    onto: str | None = None  # a .bvh or .urdf file; default: the clip's own skeleton
    effectors: tuple[str, ...] = ()  # a URDF target's effectors, "name=link"
    solver: str = DEFAULT_SOLVER
    max_steps: int = 50
    tol: float = 1e-6
    dtype: str = "float64"

    def validate(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown --solver {self.solver!r}; choose from {sorted(SOLVERS)}")
        if self.max_steps < 1:
            raise ValueError(f"--max-steps must be ≥ 1, got {self.max_steps}")
        kind = _kind(self.onto)
        if kind == "urdf" and not self.effectors:
            raise ValueError("a URDF target needs --effectors name=link,... (the clip's names)")
        if kind != "urdf" and self.effectors:
            raise ValueError("--effectors names a URDF target's links: give --onto FILE.urdf")
        effector_links(self.effectors)


def _kind(onto: str | None) -> str | None:
    if onto is None:
        return None
    ext = os.path.splitext(onto)[1].lower()
    if ext not in (".bvh", ".urdf"):
        raise ValueError(f"--onto takes a .bvh or .urdf file, got {onto!r}")
    return ext[1:]


def _target(config: RetargetConfig, source: Skeleton, dtype) -> Skeleton:
    kind = _kind(config.onto)
    if kind is None:
        return source
    if kind == "bvh":
        return Skeleton.from_bvh(config.onto, dtype=dtype)[0]
    return Skeleton.from_urdf(config.onto, effectors=effector_links(config.effectors), dtype=dtype)


def _root_point(skeleton: Skeleton) -> np.ndarray:
    """The pivot of the skeleton's first root joint (in its world frame)."""
    return np.asarray(skeleton.offsets[skeleton.parents.index(-1)], np.float64)


def _rest(skeleton: Skeleton) -> np.ndarray:
    return np.asarray(effector_positions(skeleton, jnp.zeros((skeleton.n_joints, 3))))


def pivots(skeleton: Skeleton, qs) -> np.ndarray:
    """Every joint's pivot then every effector, per frame (T, n + k, 3), for poses
    (T, n_dof) or padded (T, n, 3)."""
    qs = jnp.asarray(qs)
    if qs.ndim == 2:
        qs = jax.vmap(skeleton.to_padded)(qs)
    ps, _ = chain(lanes(skeleton), jnp.moveaxis(qs, 0, -1))
    return np.moveaxis(np.asarray(jnp.stack(ps)), -1, 0)


def retarget_goals(source: Skeleton, clip, target: Skeleton):
    """The target's goals per frame (T, k_target, 3), which of its effectors are shared
    with the source, and the scale (module docstring)."""
    shared = [name in source.effector_names for name in target.effector_names]
    if not any(shared):
        raise ValueError(
            f"the skeletons share no effector name: the clip has {list(source.effector_names)}, "
            f"the target {list(target.effector_names)}"
        )
    mine = np.flatnonzero(shared)
    idx = [source.effector_names.index(target.effector_names[i]) for i in mine]
    src_root, tgt_root = _root_point(source), _root_point(target)
    size_src = np.linalg.norm(_rest(source)[idx] - src_root, axis=-1).sum()
    size_tgt = np.linalg.norm(_rest(target)[mine] - tgt_root, axis=-1).sum()
    if not size_src > 0:
        raise ValueError("the clip's shared effectors all sit at its root: nothing to scale by")
    scale = float(size_tgt / size_src)
    moved = jax.vmap(lambda q: effector_positions(source, q))(jnp.asarray(clip.q))
    goals = np.broadcast_to(_rest(target), (clip.frames,) + _rest(target).shape).copy()
    goals[:, mine] = tgt_root + scale * (np.asarray(moved)[:, idx] - src_root)
    return goals, np.asarray(shared), scale


def run_retarget(config: RetargetConfig, out: str, *, overwrite: bool = False) -> dict:
    """Retarget ``config.clip`` and write the folder ``out`` (atomically)."""
    from .render import save_animation

    config.validate()
    check_dtype(config.dtype)
    check_out(out, "retarget", overwrite)  # before any work
    dtype = jnp.float64 if config.dtype == "float64" else jnp.float32
    source, clip = Skeleton.from_bvh(config.clip, dtype=dtype)
    if clip.frames == 0:
        raise ValueError(f"the clip {config.clip!r} has no frames")
    target = _target(config, source, dtype)
    goals, shared, scale = retarget_goals(source, clip, target)
    free = target.replace(weights=np.where(shared, np.asarray(target.weights), 0.0))
    motion = follow(free, goals, solver=config.solver, max_steps=config.max_steps, tol=config.tol)
    reached = np.asarray(motion.effector)
    errors = np.linalg.norm(reached - goals, axis=-1)[:, shared]  # (T, shared)
    names = [n for n, s in zip(target.effector_names, shared, strict=True) if s]
    q = np.asarray(motion.q)
    with results_folder(out, "retarget", overwrite) as tmp:
        written = []
        one_root = target.parents.count(-1) == 1
        if one_root:
            track = _root_point(target) + scale * (clip.root - _root_point(source))
            write_bvh(os.path.join(tmp, "retarget.bvh"), target, q, track, clip.frame_time)
            written.append("retarget.bvh")
        with open(os.path.join(tmp, "effector_errors.csv"), "w", newline="") as f:
            rows = csv.writer(f)
            rows.writerow(["frame"] + names)
            rows.writerows([t] + [f"{e:.6g}" for e in row] for t, row in enumerate(errors))
        np.savez_compressed(
            os.path.join(tmp, "motion.npz"),
            q=q,
            goals=goals,
            error=np.asarray(motion.error),
            steps=np.asarray(motion.steps),
        )
        summary = {
            "frames": clip.frames,
            "shared_effectors": names,
            "scale": scale,
            "max_effector_error": float(errors.max()),
            "mean_effector_error": float(errors.mean()),
            "frames_within_tol": float(np.mean(errors.max(axis=1) <= config.tol)),
            "total_steps": int(np.asarray(motion.steps).sum()),
            "bvh": "retarget.bvh" if one_root else "not written: the target has several roots",
        }
        results: dict = {"provenance": provenance(config), "summary": summary}
        with open(os.path.join(tmp, "retarget.json"), "w") as f:
            json.dump(results, f, indent=1)
        every = max(1, -(-clip.frames // GIF_FRAMES))
        frames = np.arange(0, clip.frames, every)
        src_world = pivots(source, clip.q[frames])
        src_world = src_world - _root_point(source) + clip.root[frames, None]
        panels = [
            dict(points=src_world, parents=source.parents, ends=source.effector_joints,
                 goals=None, title=f"source ({os.path.basename(config.clip)})", vertical="y"),
            dict(points=pivots(target, q[frames]), parents=target.parents,
                 ends=target.effector_joints, goals=goals[frames][:, shared],
                 title=f"result ({config.solver}, max err {summary['max_effector_error']:.1e})",
                 vertical="z" if _kind(config.onto) == "urdf" else "y"),
        ]  # fmt: skip
        fps = int(round(1.0 / (clip.frame_time * every))) or 1
        gifs = save_animation(os.path.join(tmp, "retarget"), panels, fps=min(fps, 30))
        written += ["effector_errors.csv", "motion.npz", "retarget.json"]
        written += [os.path.basename(p) for p in gifs]
        results["files"] = [os.path.join(out, name) for name in written]
    return results
