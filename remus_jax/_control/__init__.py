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

__all__ = ["AbstractController", "HeadingAutopilot", "LineOfSight", "ClosedLoopResult", "simulate_closed_loop",
           "LinearClosedLoop", "closed_loop_linearisation", "closed_loop_eigenvalues", "HeadingMargins",
           "heading_loop_margins", "heading_design_model", "tune_heading_pole_placement", "tune_heading_lqr"]
