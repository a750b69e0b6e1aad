"""Rudder design: the measure of stability as a function of the rudder (critical scales,
sweeps, maps, eigenvalue gradients), a generic constrained optimiser, and the minimal
rudder change for straight-line stability; the trade-off front against turning and
movable rudders."""

from ._critical import critical_scale, eigenvalue_gradients, stability_map
from ._objective import AbstractObjective, Area, Arm, Log, Relative, Weighted
from ._optimiser import AugmentedLagrangian, KKTNewton
from ._rudder import DESIGN_CONSTRAINTS, DESIGN_METHODS, OBJECTIVES, DesignResult, optimise_rudder
from ._front import FRONT_FAMILIES, DesignFront, design_front
from ._movable import MOVABLE_CONSTRAINTS, MovableDesign, movable_rudder

__all__ = ["critical_scale", "eigenvalue_gradients", "stability_map", "DESIGN_CONSTRAINTS",
           "DESIGN_METHODS",
           "OBJECTIVES", "AbstractObjective", "Relative", "Log", "Area", "Arm", "Weighted", "DesignResult",
           "optimise_rudder", "KKTNewton", "AugmentedLagrangian",
           "FRONT_FAMILIES", "DesignFront", "design_front", "MOVABLE_CONSTRAINTS", "MovableDesign", "movable_rudder"]
