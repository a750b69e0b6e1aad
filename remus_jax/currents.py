"""Currents that vary in time and space (docs/currents.md): the one interface
(`AbstractCurrent`: `earth_velocity(t, position)`, `gradient`, `time_derivative`, `uniform`,
`steady`), tidal harmonics, a linear shear, a vortex, their sums and gridded fields read
from an xarray Dataset; files read and written (`open_current`, `example_dataset`,
`sample_dataset`, `check_time_span`), and which points of paths leave a grid or meet land
(`path_report`). Not in the top-level namespace: `from remus_jax import currents`.

The 3-DOF vector field takes every one of them in the full state (u_r, v_r, r, x, y, psi):
`simulate`, `simulate_final` and `remus_jax.rates` add the current's Eq. 2 terms (the
water's acceleration along the path and the rate of strain) to the relative dynamics
(docs/theory.md, "Non-uniform and unsteady current (Eq. 2, Eq. 3)"). What still refuses
them, and why, is in docs/currents.md, "What the vector field takes today". The closed
loop, Monte Carlo and the co-design take them too, one per trajectory (`stack`,
`PerturbedCurrent`) or shared (docs/currents.md, "Monte Carlo and the closed loop in a
current").
"""

from ._current import AbstractCurrent, CalmWater, Current, CurrentPath
from ._current_batch import CurrentBatch, PerturbedCurrent, stack
from ._flows import TIDAL_PERIODS, GriddedCurrent, ShearCurrent, SumCurrent, TidalCurrent, Vortex, local_metres
from ._flows_io import (EXAMPLE_KINDS, PathReport, check_time_span, example_current, example_dataset, grid_status,
                        open_current, path_report, sample_dataset)

__all__ = [
    "AbstractCurrent",
    "CalmWater",
    "Current",
    "CurrentBatch",
    "CurrentPath",
    "EXAMPLE_KINDS",
    "GriddedCurrent",
    "PathReport",
    "PerturbedCurrent",
    "ShearCurrent",
    "SumCurrent",
    "TIDAL_PERIODS",
    "TidalCurrent",
    "Vortex",
    "check_time_span",
    "example_current",
    "example_dataset",
    "grid_status",
    "local_metres",
    "open_current",
    "path_report",
    "sample_dataset",
    "stack",
]
