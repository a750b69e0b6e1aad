"""remus_jax: differentiable JAX dynamics of the REMUS 100 AUV in ocean current.

A vehicle is an `equinox.Module` (a pytree), so every function of a vehicle can be
jit-compiled, vmapped over states or vehicles, and differentiated. Enable float64 once,
at the start of your program, before creating arrays:

    import jax
    jax.config.update("jax_enable_x64", True)
"""

from ._errors import ParameterError, StoreError, VehicleFileError
from .analysis import Analysis, analyse
from .coefficients import Coefficients, reduced_coefficients
from .dynamics import (
    Current,
    CurrentPath,
    body_current,
    current_velocity,
    eq11,
    full_rates,
    full_rates_from_coefficients,
    ground_velocity,
    kinematics,
    relative_rates,
    relative_velocity,
)
from .design import (
    DESIGN_METHODS,
    METHOD_NAMES,
    OBJECTIVES,
    DesignResult,
    Sweep,
    critical_scale,
    eigenvalue_gradients,
    margin_constraints,
    optimise_rudder,
    optimise_rudder_batch,
    robust_rudder,
    rudder_sweep,
    stability_map,
    stability_margin,
)
from .montecarlo import (
    GaussMarkov,
    MonteCarloResult,
    parse_current_variation,
    parse_distribution,
    run_montecarlo,
    sample_currents,
    sample_disturbances,
    sample_inputs,
)
from .portrait import DEFAULT_BOX, PhasePortrait, equilibrium_label, phase_portrait, sample_box, stable_manifold
from .simulate import METHODS, STATUS_NAMES, LinearTails, Trajectory, linear_tails, simulate, simulate_final
from .stability import (
    Equilibrium,
    StabilityCriteria,
    TurningCircle,
    classify,
    default_starts,
    eigenvalues,
    find_equilibria,
    find_equilibria_batch,
    forward_speed,
    is_straight_line_stable,
    jacobian,
    jacobian_x0,
    stability_criteria,
    straight_equilibrium,
    sway_yaw_eigenvalues,
    thrust_for_speed,
    turning_circle,
)
from .vehicle import (
    DEFAULT_SPEED,
    HYDRO_FIELDS,
    INERTIA_FIELDS,
    PRESETS,
    REMUS_LENGTH,
    RUDDER_FIELDS,
    Hull,
    Rudder,
    Vehicle,
    cfd,
    is_float64,
    nominal_rudder,
    paper_table_values,
    perturbed_vehicles,
    preset,
    prestero,
    scale_rudder,
    stack_vehicles,
    with_rudder,
)
from .vehicle_file import FORMAT, load_vehicle, save_vehicle, vehicle_from_toml, vehicle_to_toml

__version__ = "0.1.0"
