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
    from ._viewer.server import Viewer as Viewer
    from ._viewer.session import JointSpec as JointSpec, Session as Session

_WHERE = {
    "Arm": "._arm",
    "BALL": "._arm",
    "DEFAULT_BALL_LIMIT": "._arm",
    "DEFAULT_HINGE_LIMITS": "._arm",
    "DEFAULT_PRISMATIC_LIMITS": "._arm",
    "HINGE": "._arm",
    "PRISMATIC": "._arm",
    "all_codes": "._arm",
    "repeat_arms": "._arm",
    "stack_arms": "._arm",
    "ball_jacobian_map": "._jacobian",
    "heuristic_ball_axis": "._jacobian",
    "jacobian": "._jacobian",
    "Frames": "._kinematics",
    "end_effector": "._kinematics",
    "forward": "._kinematics",
    "frames": "._kinematics",
    "from_unconstrained": "._limits",
    "project": "._limits",
    "to_unconstrained": "._limits",
    "within_limits": "._limits",
    "Motion": "._motion",
    "animate": "._motion",
    "follow": "._motion",
    "follow_batch": "._motion",
    "interpolate": "._motion",
    "mixed_batch": "._sample",
    "random_pose": "._sample",
    "reachable_goals": "._sample",
    "Result": "._solution",
    "Solution": "._solution",
    "DEFAULT_TOL": "._solve",
    "Options": "._solve",
    "SOLVERS": "._solve",
    "get_solver": "._solve",
    "solve": "._solve",
    "solve_batch": "._solve",
    "AbstractDifferentialSolver": "._solver",
    "AbstractSolver": "._solver",
    "DampedLeastSquares": "._solver",
    "JacobianTranspose": "._solver",
    "LevenbergMarquardt": "._solver",
    "Optimistix": "._solver",
    "PseudoInverse": "._solver",
    "SelectivelyDampedLeastSquares": "._solver",
    "Viewer": "._viewer.server",
    "JointSpec": "._viewer.session",
    "Session": "._viewer.session",
}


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
