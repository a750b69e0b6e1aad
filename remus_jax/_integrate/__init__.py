"""Integration: trajectories, final states of batches by methods given as values, and the
linear tails (the status codes are `remus_jax.Status`)."""

from ._field import ModelField
from ._methods import METHODS, AbstractBatchMethod, BatchSolution, Lanes, OneSystem, Vmap
from ._simulate import Trajectory, simulate, simulate_final
from ._tails import LinearTails, linear_tails

__all__ = ["METHODS", "AbstractBatchMethod", "BatchSolution", "Lanes", "ModelField", "OneSystem", "Vmap", "Trajectory",
           "simulate", "simulate_final", "LinearTails", "linear_tails"]
