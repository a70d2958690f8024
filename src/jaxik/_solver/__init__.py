from ._base import (
    AbstractDifferentialSolver as AbstractDifferentialSolver,
    AbstractSolver as AbstractSolver,
)
from .ccd import CyclicCoordinateDescent as CyclicCoordinateDescent
from .dls import DampedLeastSquares as DampedLeastSquares
from .fabrik import ForwardAndBackwardReaching as ForwardAndBackwardReaching
from .jacobian_transpose import JacobianTranspose as JacobianTranspose
from .lm import LevenbergMarquardt as LevenbergMarquardt
from .optimistix import Optimistix as Optimistix
from .pseudo_inverse import PseudoInverse as PseudoInverse
from .sdls import SelectivelyDampedLeastSquares as SelectivelyDampedLeastSquares
