"""The constant tables of remus_jax: field names, presets, defaults, the names of
methods, objectives and constraints, and the file formats' versions. Each is listed once
here (docs/architecture.md, "Public names").
"""

from ._vehicle import PRESETS as PRESETS
from ._vehicle import DEFAULT_SPEED as DEFAULT_SPEED
from ._vehicle import REMUS_LENGTH as REMUS_LENGTH
from ._vehicle import REMUS_TAIL as REMUS_TAIL
from ._vehicle import INERTIA_FIELDS as INERTIA_FIELDS
from ._vehicle import HYDRO_FIELDS as HYDRO_FIELDS
from ._vehicle import RUDDER_FIELDS as RUDDER_FIELDS
from ._vehicle_file import VEHICLE_FORMAT as VEHICLE_FORMAT
from ._vehicle import paper_table_values as paper_table_values
from ._integrate import METHODS as METHODS
from ._portrait import DEFAULT_BOX as DEFAULT_BOX
from ._design import OBJECTIVES as OBJECTIVES
from ._design import DESIGN_METHODS as DESIGN_METHODS
from ._design import DESIGN_CONSTRAINTS as DESIGN_CONSTRAINTS
from ._design import FRONT_FAMILIES as FRONT_FAMILIES
from ._design import MOVABLE_CONSTRAINTS as MOVABLE_CONSTRAINTS
from ._control import CODESIGN_PARAMETERS as CODESIGN_PARAMETERS
from ._control import DEFAULT_CODESIGN_BOUNDS as DEFAULT_CODESIGN_BOUNDS
from ._montecarlo import DEFAULT_DISTURBANCE as DEFAULT_DISTURBANCE
from ._montecarlo import STORE_FORMAT as STORE_FORMAT

__all__ = sorted(name for name in dir() if not name.startswith("_"))
