"""The result types: what remus_jax's functions return (a user reads them, never builds
them), each a class whose docstring lists its fields. Each is listed once here;
the functions that build them are in `remus_jax` (docs/architecture.md, "Public names").
"""

from ._analysis import Analysis as Analysis
from ._continuation import Branch as Branch
from ._continuation import BranchPoint as BranchPoint
from ._continuation import Fold as Fold
from ._control import ClosedLoopResult as ClosedLoopResult
from ._control import HeadingMargins as HeadingMargins
from ._control import LinearClosedLoop as LinearClosedLoop
from ._control import ClosedLoopCost as ClosedLoopCost
from ._control import CodesignResult as CodesignResult
from ._control import CodesignRun as CodesignRun
from ._design import DesignResult as DesignResult
from ._design import DesignFront as DesignFront
from ._design import MovableDesign as MovableDesign
from ._equilibria import Equilibrium as Equilibrium
from ._equilibria import TurningCircle as TurningCircle
from ._identify import Identification as Identification
from ._identify import Run as Run
from ._integrate import BatchSolution as BatchSolution
from ._integrate import Trajectory as Trajectory
from ._integrate import LinearTails as LinearTails
from ._manoeuvre import TurningTest as TurningTest
from ._manoeuvre import ZigZagTest as ZigZagTest
from ._manoeuvre import PullOutTest as PullOutTest
from ._manoeuvre import SpiralTest as SpiralTest
from ._manoeuvre import NomotoModel as NomotoModel
from ._manoeuvre import Criterion as Criterion
from ._model import BodyInertia as BodyInertia
from ._model import Coefficients as Coefficients
from ._model import FinStall as FinStall
from ._montecarlo import MonteCarloResult as MonteCarloResult
from ._portrait import PhasePortrait as PhasePortrait
from ._spiral import BifurcationDiagram as BifurcationDiagram
from ._spiral import DiagramBranch as DiagramBranch
from ._spiral import SpiralBranch as SpiralBranch
from ._spiral import SpiralCurve as SpiralCurve
from ._spiral import SpiralFold as SpiralFold
from ._stability import StabilityCriteria as StabilityCriteria
from ._turning import SteadyTurn as SteadyTurn

__all__ = sorted(name for name in dir() if not name.startswith("_"))
