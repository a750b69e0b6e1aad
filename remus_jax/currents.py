"""Currents that vary in time and space (docs/currents.md): the one interface
(`AbstractCurrent`: `earth_velocity(t, position)`, `gradient`, `time_derivative`, `uniform`,
`steady`), tidal harmonics, a linear shear, a vortex, their sums and gridded fields read
from an xarray Dataset. Not in the top-level namespace: `from remus_jax import currents`.

The vector field does not take the space-varying ones yet: `simulate`, the portraits,
the closed loop and Monte Carlo refuse them with a ParameterError naming the current
(docs/currents.md, "What the vector field takes today").
"""

from ._current import AbstractCurrent, CalmWater, Current, CurrentPath
from ._flows import TIDAL_PERIODS, GriddedCurrent, ShearCurrent, SumCurrent, TidalCurrent, Vortex, local_metres

__all__ = [
    "AbstractCurrent",
    "CalmWater",
    "Current",
    "CurrentPath",
    "GriddedCurrent",
    "ShearCurrent",
    "SumCurrent",
    "TIDAL_PERIODS",
    "TidalCurrent",
    "Vortex",
    "local_metres",
]
