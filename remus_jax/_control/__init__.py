"""Control: heading autopilot and line-of-sight path following as pytrees, the closed loop
integrated for a batch, and its linear analysis (docs/control.md)."""

from ._controllers import AbstractController, HeadingAutopilot, LineOfSight
from ._simulate import ClosedLoopResult, simulate_closed_loop

__all__ = ["AbstractController", "HeadingAutopilot", "LineOfSight", "ClosedLoopResult", "simulate_closed_loop"]
