"""Control: heading autopilot and line-of-sight path following as pytrees, the closed loop
integrated for a batch, and its linear analysis (docs/control.md)."""

from ._controllers import AbstractController, HeadingAutopilot, LineOfSight
from ._linear import (
    HeadingMargins,
    LinearClosedLoop,
    closed_loop_eigenvalues,
    closed_loop_linearisation,
    heading_design_model,
    heading_loop_margins,
    tune_heading_lqr,
    tune_heading_pole_placement,
)
from ._simulate import ClosedLoopResult, simulate_closed_loop
from ._codesign import (
    CODESIGN_PARAMETERS,
    DEFAULT_CODESIGN_BOUNDS,
    ClosedLoopCost,
    CodesignResult,
    CodesignRun,
    apply_codesign,
    closed_loop_cost,
    codesign,
    codesign_parameters,
)

__all__ = ["AbstractController", "HeadingAutopilot", "LineOfSight", "ClosedLoopResult", "simulate_closed_loop",
           "LinearClosedLoop", "closed_loop_linearisation", "closed_loop_eigenvalues", "HeadingMargins",
           "heading_loop_margins", "heading_design_model", "tune_heading_pole_placement", "tune_heading_lqr"]
# Co-design of the rudder and the gains (docs/codesign.md).
__all__ += ["CODESIGN_PARAMETERS", "DEFAULT_CODESIGN_BOUNDS", "ClosedLoopCost", "CodesignResult", "CodesignRun",
            "closed_loop_cost", "codesign", "codesign_parameters", "apply_codesign"]
