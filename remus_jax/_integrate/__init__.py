"""Integration: trajectories, final states of batches by methods given as values, the
shared status table and the linear tails."""

from ._methods import METHODS, AbstractBatchMethod, BatchSolution, Lanes, OneSystem, Vmap
from ._simulate import Trajectory, simulate, simulate_final
from ._status import STATUS_NAMES
from ._tails import LinearTails, linear_tails

__all__ = ["METHODS", "AbstractBatchMethod", "BatchSolution", "Lanes", "OneSystem", "Vmap", "Trajectory", "simulate",
           "simulate_final", "STATUS_NAMES", "LinearTails", "linear_tails"]
