"""jaxik: differentiable, JIT-compiled inverse kinematics in JAX.

Typical use::

    import jaxik as jk
    arm = jk.Arm.from_code("BHH")
    sol = jk.solve(arm, goal=[1.0, 1.5, 0.5])

The viewer layer (`Session`, `Viewer`) is imported on first use, not with the package.
"""

import importlib
import importlib.metadata

from ._arm import (
    BALL as BALL,
    DEFAULT_BALL_LIMIT as DEFAULT_BALL_LIMIT,
    DEFAULT_HINGE_LIMITS as DEFAULT_HINGE_LIMITS,
    DEFAULT_PRISMATIC_LIMITS as DEFAULT_PRISMATIC_LIMITS,
    HINGE as HINGE,
    PRISMATIC as PRISMATIC,
    Arm as Arm,
    all_codes as all_codes,
    repeat_arms as repeat_arms,
    stack_arms as stack_arms,
)
from ._jacobian import (
    ball_jacobian_map as ball_jacobian_map,
    heuristic_ball_axis as heuristic_ball_axis,
    jacobian as jacobian,
)
from ._kinematics import (
    Frames as Frames,
    end_effector as end_effector,
    forward as forward,
    frames as frames,
)
from ._limits import (
    from_unconstrained as from_unconstrained,
    project as project,
    to_unconstrained as to_unconstrained,
    within_limits as within_limits,
)
from ._motion import (
    Motion as Motion,
    animate as animate,
    follow as follow,
    follow_batch as follow_batch,
    interpolate as interpolate,
)
from ._sample import (
    mixed_batch as mixed_batch,
    random_pose as random_pose,
    reachable_goals as reachable_goals,
)
from ._solution import Result as Result, Solution as Solution
from ._solve import (
    DEFAULT_TOL as DEFAULT_TOL,
    SOLVERS as SOLVERS,
    Options as Options,
    get_solver as get_solver,
    solve as solve,
    solve_batch as solve_batch,
)
from ._solver import (
    AbstractDifferentialSolver as AbstractDifferentialSolver,
    AbstractSolver as AbstractSolver,
    DampedLeastSquares as DampedLeastSquares,
    JacobianTranspose as JacobianTranspose,
    LevenbergMarquardt as LevenbergMarquardt,
    Optimistix as Optimistix,
    PseudoInverse as PseudoInverse,
    SelectivelyDampedLeastSquares as SelectivelyDampedLeastSquares,
)

__version__ = importlib.metadata.version("jaxik")

_LAZY = {"JointSpec": "._interactive", "Session": "._interactive", "Viewer": "._viewer"}


def __getattr__(name: str):
    if name in _LAZY:  # the viewer layer, on first use
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module 'jaxik' has no attribute {name!r}")


__all__ = [
    "BALL",
    "DEFAULT_BALL_LIMIT",
    "DEFAULT_HINGE_LIMITS",
    "DEFAULT_PRISMATIC_LIMITS",
    "DEFAULT_TOL",
    "HINGE",
    "PRISMATIC",
    "SOLVERS",
    "AbstractDifferentialSolver",
    "AbstractSolver",
    "Arm",
    "DampedLeastSquares",
    "Frames",
    "JacobianTranspose",
    "JointSpec",
    "LevenbergMarquardt",
    "Motion",
    "Optimistix",
    "Options",
    "PseudoInverse",
    "Result",
    "SelectivelyDampedLeastSquares",
    "Session",
    "Solution",
    "Viewer",
    "all_codes",
    "animate",
    "ball_jacobian_map",
    "end_effector",
    "follow",
    "follow_batch",
    "forward",
    "frames",
    "from_unconstrained",
    "get_solver",
    "heuristic_ball_axis",
    "interpolate",
    "jacobian",
    "mixed_batch",
    "project",
    "random_pose",
    "reachable_goals",
    "repeat_arms",
    "solve",
    "solve_batch",
    "stack_arms",
    "to_unconstrained",
    "within_limits",
]
