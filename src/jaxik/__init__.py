"""jaxik: differentiable, JIT-compiled inverse kinematics in JAX.

Typical use::

    import jaxik as jk
    arm = jk.Arm.from_code("BHH")
    sol = jk.solve(arm, goal=[1.0, 1.5, 0.5])

Names are imported on first use: ``import jaxik`` alone imports neither JAX nor the
viewer layer (`Session`, `Viewer`).
"""

import importlib
from typing import TYPE_CHECKING

# Every public name is imported on first use (PEP 562), so that ``import jaxik`` — and the
# ``jaxik`` command before it has parsed its arguments — does not import JAX: a Ctrl-C in
# the first seconds of a command is then the command's own one-line message, and
# ``jaxik --help`` is instant. Type checkers read the imports below.
if TYPE_CHECKING:
    from ._arm import (
        BALL as BALL,
        DEFAULT_BALL_LIMIT as DEFAULT_BALL_LIMIT,
        DEFAULT_HINGE_LIMITS as DEFAULT_HINGE_LIMITS,
        DEFAULT_PRISMATIC_LIMITS as DEFAULT_PRISMATIC_LIMITS,
        HINGE as HINGE,
        PRISMATIC as PRISMATIC,
        Arm as Arm,
        all_codes as all_codes,
        concat_arms as concat_arms,
        repeat_arms as repeat_arms,
        stack_arms as stack_arms,
        urdf_joints as urdf_joints,
    )
    from ._bvh import Clip as Clip, write_bvh as write_bvh
    from ._cache import use_compilation_cache as use_compilation_cache
    from ._constraints import (
        from_unconstrained as from_unconstrained,
        project as project,
        to_unconstrained as to_unconstrained,
        within_limits as within_limits,
    )
    from ._jacobian import (
        ball_jacobian_map as ball_jacobian_map,
        heuristic_ball_axis as heuristic_ball_axis,
        jacobian as jacobian,
    )
    from ._kinematics import (
        Frames as Frames,
        effector_poses as effector_poses,
        effector_positions as effector_positions,
        end_effector as end_effector,
        end_pose as end_pose,
        forward as forward,
        frames as frames,
    )
    from ._motion import (
        Motion as Motion,
        animate as animate,
        follow as follow,
        follow_batch as follow_batch,
        interpolate as interpolate,
    )
    from ._registry import SOLVERS as SOLVERS, get_solver as get_solver
    from ._sample import (
        mixed_batch as mixed_batch,
        random_pose as random_pose,
        reachable_goals as reachable_goals,
    )
    from ._skeleton import Skeleton as Skeleton
    from ._solution import Result as Result, Solution as Solution
    from ._solve import (
        DEFAULT_TOL as DEFAULT_TOL,
        MAX_STEPS as MAX_STEPS,
        Options as Options,
        solve as solve,
        solve_batch as solve_batch,
    )
    from ._solver import (
        AbstractDifferentialSolver as AbstractDifferentialSolver,
        AbstractSolver as AbstractSolver,
        CyclicCoordinateDescent as CyclicCoordinateDescent,
        DampedLeastSquares as DampedLeastSquares,
        ForwardAndBackwardReaching as ForwardAndBackwardReaching,
        JacobianTranspose as JacobianTranspose,
        LevenbergMarquardt as LevenbergMarquardt,
        Optimistix as Optimistix,
        PseudoInverse as PseudoInverse,
        SelectivelyDampedLeastSquares as SelectivelyDampedLeastSquares,
    )
    from ._viewer.server import Viewer as Viewer
    from ._viewer.session import JointSpec as JointSpec, Session as Session
    from ._vocabulary import DEFAULT_SOLVER as DEFAULT_SOLVER
    from .robots import (
        HUMANOID_BVH as HUMANOID_BVH,
        IIWA14_URDF as IIWA14_URDF,
        PANDA_URDF as PANDA_URDF,
    )
    from .robots._humanoid import humanoid as humanoid

_MODULES = {  # where each public name lives
    "._arm": (
        "Arm",
        "BALL",
        "DEFAULT_BALL_LIMIT",
        "DEFAULT_HINGE_LIMITS",
        "DEFAULT_PRISMATIC_LIMITS",
        "HINGE",
        "PRISMATIC",
        "all_codes",
        "concat_arms",
        "repeat_arms",
        "stack_arms",
        "urdf_joints",
    ),
    "._jacobian": ("ball_jacobian_map", "heuristic_ball_axis", "jacobian"),
    "._bvh": ("Clip", "write_bvh"),
    "._kinematics": (
        "Frames",
        "effector_poses",
        "effector_positions",
        "end_effector",
        "end_pose",
        "forward",
        "frames",
    ),
    "._skeleton": ("Skeleton",),
    "._cache": ("use_compilation_cache",),
    "._constraints": ("from_unconstrained", "project", "to_unconstrained", "within_limits"),
    "._motion": ("Motion", "animate", "follow", "follow_batch", "interpolate"),
    "._sample": ("mixed_batch", "random_pose", "reachable_goals"),
    "._solution": ("Result", "Solution"),
    "._registry": ("SOLVERS", "get_solver"),
    "._vocabulary": ("DEFAULT_SOLVER",),
    "._solve": ("DEFAULT_TOL", "MAX_STEPS", "Options", "solve", "solve_batch"),
    "._solver": (
        "AbstractDifferentialSolver",
        "AbstractSolver",
        "CyclicCoordinateDescent",
        "DampedLeastSquares",
        "ForwardAndBackwardReaching",
        "JacobianTranspose",
        "LevenbergMarquardt",
        "Optimistix",
        "PseudoInverse",
        "SelectivelyDampedLeastSquares",
    ),
    "._viewer.server": ("Viewer",),
    "._viewer.session": ("JointSpec", "Session"),
    ".robots": ("HUMANOID_BVH", "IIWA14_URDF", "PANDA_URDF"),
    ".robots._humanoid": ("humanoid",),
}
_WHERE = {name: module for module, names in _MODULES.items() for name in names}


def __getattr__(name: str):
    if name == "__version__":
        from importlib.metadata import version

        return version("jaxik")
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name], __name__), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module 'jaxik' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = sorted(_WHERE)
