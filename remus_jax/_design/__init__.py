"""Rudder design: the measure of stability as a function of the rudder (critical scales,
sweeps, maps, eigenvalue gradients), a generic constrained optimiser, and the minimal
rudder change for straight-line stability."""

from ._critical import Sweep, critical_scale, eigenvalue_gradients, rudder_sweep, stability_map
from ._rudder import (DESIGN_CONSTRAINTS, DESIGN_METHODS, OBJECTIVES, DesignResult, optimise_rudder,
                      optimise_rudder_batch, robust_rudder)

__all__ = ["Sweep", "critical_scale", "eigenvalue_gradients", "rudder_sweep", "stability_map", "DESIGN_CONSTRAINTS",
           "DESIGN_METHODS",
           "OBJECTIVES", "DesignResult", "optimise_rudder", "optimise_rudder_batch", "robust_rudder"]
