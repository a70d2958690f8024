"""The ``jaxik animate`` job: two keys → joint- and task-space motions, a GIF, arrays.

Writes ``animation.gif`` (``.mp4`` too where ffmpeg exists; panels side by side, one
per mode), ``motion.npz`` (per mode: padded poses, goals, end effector, per-frame IK
error and steps) and ``animation.json`` (provenance and a per-mode summary).
"""

import json
import os
import warnings
from dataclasses import dataclass
from typing import Literal

import jax
import jax.numpy as jnp
import numpy as np

from .._arm import Arm
from .._kinematics import forward
from .._motion import TIMINGS, animate
from .._registry import SOLVERS
from .._sample import random_pose
from .._vocabulary import DEFAULT_SOLVER
from .results import check_dtype, check_out, provenance, results_folder

MODES = ("joint", "task")


@dataclass(frozen=True)
class AnimateConfig:
    code: str = "BHH"
    start: tuple[float, ...] | None = None  # flat joint values; default Arm.default_pose
    end: tuple[float, ...] | None = None  # default: a random in-limit pose (seed)
    start_goal: tuple[float, ...] | None = None  # goals instead of poses (both or neither)
    end_goal: tuple[float, ...] | None = None
    frames: int = 60
    modes: tuple[str, ...] = MODES
    timing: str = "minimum-jerk"
    solver: str = DEFAULT_SOLVER
    max_steps: int = 50
    tol: float = 1e-6
    seed: int = 3
    dtype: str = "float64"
    fps: int = 20

    def validate(self) -> None:
        Arm.from_code(self.code)
        if self.seed < 0:
            raise ValueError(f"--seed must be ≥ 0, got {self.seed}")
        if self.frames < 2:
            raise ValueError(f"--frames must be ≥ 2, got {self.frames}")
        if not self.modes or any(m not in MODES for m in self.modes):
            raise ValueError(f"--mode must be joint, task or both, got {list(self.modes)}")
        if self.timing not in TIMINGS:
            raise ValueError(f"unknown --timing {self.timing!r}; choose from {sorted(TIMINGS)}")
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown --solver {self.solver!r}; choose from {sorted(SOLVERS)}")
        goals = (self.start_goal is None, self.end_goal is None)
        if goals[0] != goals[1]:
            raise ValueError("give both --start-goal and --end-goal, or neither")
        if not goals[0] and (self.start is not None or self.end is not None):
            raise ValueError("give key poses (--start/--end) or key goals, not both")
        for name in ("start_goal", "end_goal"):
            value = getattr(self, name)
            if value is not None and len(value) != 3:
                raise ValueError(f"--{name.replace('_', '-')} takes x,y,z, got {list(value)}")
        if self.max_steps < 1:
            raise ValueError(f"--max-steps must be ≥ 1, got {self.max_steps}")


def _keys(config: AnimateConfig, arm: Arm):
    if config.start_goal is not None:
        return jnp.asarray(config.start_goal, arm.dtype), jnp.asarray(config.end_goal, arm.dtype)
    start = arm.default_pose() if config.start is None else jnp.asarray(config.start, arm.dtype)
    if config.end is None:
        end = random_pose(jax.random.key(config.seed), arm)
    else:
        end = jnp.asarray(config.end, arm.dtype)
    return start, end


def _motions(config: AnimateConfig, arm: Arm, start, end, keys) -> dict:
    return {
        mode: animate(
            arm,
            start,
            end,
            config.frames,
            mode=mode,  # type: ignore[arg-type]
            keys=keys,
            timing=config.timing,
            solver=config.solver,
            max_steps=config.max_steps,
            tol=config.tol,
        )
        for mode in config.modes
    }


def run_animation(config: AnimateConfig, out: str, *, overwrite: bool = False) -> dict:
    """Make the motions of ``config`` and write the folder ``out`` (atomically)."""
    from .render import save_animation

    config.validate()
    check_dtype(config.dtype)
    check_out(out, "animate", overwrite)  # before any work
    dtype = jnp.float64 if config.dtype == "float64" else jnp.float32
    arm = Arm.from_code(config.code, dtype=dtype)
    start, end = _keys(config, arm)
    keys: Literal["pose", "goal"] = "goal" if config.start_goal is not None else "pose"
    with warnings.catch_warnings():  # unreached keys are reported in the summary instead
        warnings.simplefilter("ignore")
        motions = _motions(config, arm, start, end, keys)
    with results_folder(out, "animate", overwrite) as tmp:
        arrays: dict[str, np.ndarray] = {}
        summary: dict[str, dict] = {}
        panels: list[dict] = []
        for mode, m in motions.items():
            arrays.update(
                {
                    f"{mode}/{k}": np.asarray(getattr(m, k))
                    for k in m.__dataclass_fields__
                    if getattr(m, k) is not None
                }
            )
            summary[mode] = {
                "max_error": float(np.max(np.asarray(m.error))),
                "final_error": float(np.asarray(m.error)[-1]),
                "max_joint_move_per_frame": float(m.largest_move()),
                "total_steps": int(np.sum(np.asarray(m.steps))),
                "start_q": np.asarray(arm.to_flat(m.q[0])).tolist(),
                "end_q": np.asarray(arm.to_flat(m.q[-1])).tolist(),
                "key_error": np.asarray(m.key_error).tolist(),
                "key_converged": np.asarray(m.key_converged).tolist(),
            }
            title = f"{config.code}, {mode} space"
            if mode == "task":
                title += f" ({config.solver}, max err {summary[mode]['max_error']:.1e})"
            pos = jax.vmap(lambda q: forward(arm, q))(m.q)
            panels.append(dict(positions=pos, goals=m.goals, code=arm.code, title=title))
        np.savez_compressed(os.path.join(tmp, "motion.npz"), **arrays)  # type: ignore[arg-type]
        results: dict = {"provenance": provenance(config), "summary": summary}
        with open(os.path.join(tmp, "animation.json"), "w") as f:
            json.dump(results, f, indent=1)
        results["files"] = [
            os.path.join(out, os.path.basename(p))
            for p in save_animation(os.path.join(tmp, "animation"), panels, fps=config.fps)
        ]
    return results
