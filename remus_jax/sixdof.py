"""The six-degree-of-freedom model of the REMUS 100 (docs/sixdof.md): Prestero's 2001
equations arranged so that they reduce exactly to Li & Su's horizontal model.

A 6-DOF vehicle is `remus_jax.preset(name, dof=6)` (or a vehicle file with `[vertical]`
and `[planes]`); `compile_model6` compiles it, `rates6` is its vector field on the 12
components, `SixDofField` that field for the integration methods and `simulate6`
integrates it.
"""

from ._current import Current3D
from ._sixdof._control import (
    N_CLOSED_LOOP6,
    AbstractController6,
    ClosedLoop6,
    DepthAutopilot,
    DepthHold,
    DepthStep,
    LineOfSight3D,
    MonteCarlo6,
    PathFollowing,
    depth_step,
    follow_path,
    montecarlo6,
    simulate_closed_loop6,
)
from ._sixdof._field import (
    COS_LIMIT,
    N_STATES,
    SixDofField,
    accelerations,
    forces,
    kinematics6,
    matrix_forces,
    rates6,
)
from ._sixdof._design import PlaneDesign, TailDesign, optimise_planes, optimise_tail
from ._sixdof._manoeuvre import (
    PitchZigzag,
    SternPlaneStep,
    TurningCircle6,
    along_across,
    pitch_zigzag,
    stern_plane_step,
    turning_circle6,
)
from ._sixdof._map import VerticalStabilityMap, vertical_stability_map
from ._sixdof._model import Model6, compile_model6, lumped_coefficients, mass_matrix
from ._sixdof._simulate import Simulation6, initial_state, simulate6
from ._sixdof._stability import (
    HEAVE_PITCH,
    ROLL,
    VERTICAL,
    HopfPoint,
    VerticalStability,
    critical_plane_scale,
    critical_speed_vs_scale,
    hopf_speed,
    jacobian6,
    plane_eigenvalue_gradients,
    scale_planes,
    vertical_stability,
)
from ._sixdof._trim import MaxBuoyancy, Trim, max_buoyancy, trim
from ._vehicle import VERTICAL_FIELDS, VERTICAL_HYDRO_FIELDS, VERTICAL_INERTIA_FIELDS, VerticalHull

__all__ = [
    "AbstractController6",
    "COS_LIMIT",
    "ClosedLoop6",
    "Current3D",
    "DepthAutopilot",
    "DepthHold",
    "DepthStep",
    "HEAVE_PITCH",
    "HopfPoint",
    "LineOfSight3D",
    "MaxBuoyancy",
    "Model6",
    "MonteCarlo6",
    "N_CLOSED_LOOP6",
    "N_STATES",
    "PathFollowing",
    "PitchZigzag",
    "PlaneDesign",
    "ROLL",
    "Simulation6",
    "SixDofField",
    "SternPlaneStep",
    "TailDesign",
    "Trim",
    "TurningCircle6",
    "VERTICAL",
    "VERTICAL_FIELDS",
    "VERTICAL_HYDRO_FIELDS",
    "VERTICAL_INERTIA_FIELDS",
    "VerticalHull",
    "VerticalStability",
    "VerticalStabilityMap",
    "accelerations",
    "along_across",
    "compile_model6",
    "critical_plane_scale",
    "critical_speed_vs_scale",
    "depth_step",
    "follow_path",
    "forces",
    "hopf_speed",
    "initial_state",
    "jacobian6",
    "kinematics6",
    "lumped_coefficients",
    "mass_matrix",
    "matrix_forces",
    "max_buoyancy",
    "montecarlo6",
    "optimise_planes",
    "optimise_tail",
    "pitch_zigzag",
    "plane_eigenvalue_gradients",
    "rates6",
    "scale_planes",
    "simulate6",
    "simulate_closed_loop6",
    "stern_plane_step",
    "trim",
    "turning_circle6",
    "vertical_stability",
    "vertical_stability_map",
]
