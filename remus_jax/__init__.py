"""remus_jax: differentiable JAX dynamics of the REMUS 100 AUV in ocean current.

A vehicle is an `equinox.Module` (a pytree), so every function of a vehicle can be
jit-compiled, vmapped over states or vehicles, and differentiated. Enable float64 once,
at the start of your program, before creating arrays (remus_jax refuses to compute in
float32):

    import jax
    jax.config.update("jax_enable_x64", True)

This module re-exports the public API; the submodules `remus_jax.plotting` (figures)
and `remus_jax.reproduce` (the paper's results) are public too, everything else
(`remus_jax._*`) is private. docs/architecture.md maps the modules onto the paper.
"""

from ._analysis import Analysis, analyse
from ._continuation import STATUS_NAMES as CONTINUATION_STATUS_NAMES
from ._continuation import Branch, BranchPoint, Fold, continuation, continuation_batch, switch_branch
from ._current import AbstractCurrent, CalmWater, Current, CurrentPath
from ._design import (
    DESIGN_METHODS,
    OBJECTIVES,
    DesignResult,
    Sweep,
    critical_scale,
    eigenvalue_gradients,
    optimise_rudder,
    optimise_rudder_batch,
    robust_rudder,
    rudder_sweep,
    stability_map,
)
from ._equilibria import Equilibrium, TurningCircle, classify, default_starts, find_equilibria, find_equilibria_batch, turning_circle
from ._errors import ParameterError, StoreError, VehicleFileError
from ._fields import body_current, eq11, full_rates, ground_velocity, kinematics, rates, relative_rates, relative_velocity
from ._integrate import (
    METHODS,
    STATUS_NAMES,
    AbstractBatchMethod,
    Lanes,
    LinearTails,
    OneSystem,
    Trajectory,
    Vmap,
    linear_tails,
    simulate,
    simulate_final,
)
from ._misc import is_float64
from ._model import Coefficients, Model, compile_model, reduced_coefficients
from ._montecarlo import (
    DEFAULT_DISTURBANCE,
    STORE_FORMAT,
    Distribution,
    GaussMarkov,
    MonteCarloResult,
    parse_current_variation,
    parse_distribution,
    run_montecarlo,
    sample_currents,
    sample_disturbances,
    sample_inputs,
)
from ._portrait import DEFAULT_BOX, PhasePortrait, equilibrium_label, phase_portrait, sample_box, stable_manifold
from ._stability import (
    StabilityCriteria,
    eigenvalues,
    forward_speed,
    is_straight_line_stable,
    jacobian,
    jacobian_x0,
    margin_constraints,
    stability_criteria,
    stability_margin,
    straight_equilibrium,
    sway_yaw_eigenvalues,
    thrust_for_speed,
)
from ._vehicle import (
    DEFAULT_SPEED,
    HYDRO_FIELDS,
    INERTIA_FIELDS,
    PRESETS,
    REMUS_LENGTH,
    REMUS_TAIL,
    RUDDER_FIELDS,
    Hull,
    Rudder,
    Vehicle,
    cfd,
    nominal_rudder,
    paper_table_values,
    perturbed_vehicles,
    preset,
    prestero,
    scale_rudder,
    stack_vehicles,
    with_rudder,
)
from ._vehicle_file import VEHICLE_FORMAT, load_vehicle, save_vehicle, vehicle_from_toml, vehicle_to_toml

__version__ = "0.2.0"

__all__ = [
    # vehicles and files
    "Hull", "Rudder", "Vehicle", "preset", "cfd", "prestero", "nominal_rudder", "paper_table_values",
    "stack_vehicles", "scale_rudder", "with_rudder", "perturbed_vehicles", "PRESETS", "DEFAULT_SPEED",
    "REMUS_LENGTH", "REMUS_TAIL", "INERTIA_FIELDS", "HYDRO_FIELDS", "RUDDER_FIELDS", "VEHICLE_FORMAT", "load_vehicle",
    "save_vehicle", "vehicle_from_toml", "vehicle_to_toml",
    # the compiled model and the vector fields
    "Model", "compile_model", "Coefficients", "reduced_coefficients", "rates", "eq11", "relative_rates",
    "full_rates", "kinematics", "body_current", "ground_velocity", "relative_velocity",
    # currents
    "AbstractCurrent", "CalmWater", "Current", "CurrentPath",
    # stability and equilibria
    "thrust_for_speed", "forward_speed", "straight_equilibrium", "jacobian", "jacobian_x0", "eigenvalues",
    "StabilityCriteria", "stability_criteria", "is_straight_line_stable", "sway_yaw_eigenvalues",
    "stability_margin", "margin_constraints", "Equilibrium", "TurningCircle", "turning_circle", "classify",
    "default_starts", "find_equilibria", "find_equilibria_batch", "Analysis", "analyse",
    # integration
    "AbstractBatchMethod", "Lanes", "OneSystem", "Vmap", "METHODS", "STATUS_NAMES", "Trajectory", "simulate",
    "simulate_final", "LinearTails", "linear_tails",
    # portraits
    "DEFAULT_BOX", "sample_box", "PhasePortrait", "phase_portrait", "stable_manifold", "equilibrium_label",
    # continuation
    "continuation", "continuation_batch", "switch_branch", "Branch", "BranchPoint", "Fold",
    "CONTINUATION_STATUS_NAMES",
    # design
    "OBJECTIVES", "DESIGN_METHODS", "DesignResult", "Sweep", "critical_scale", "eigenvalue_gradients",
    "rudder_sweep", "stability_map", "optimise_rudder", "optimise_rudder_batch", "robust_rudder",
    # Monte Carlo
    "Distribution", "GaussMarkov", "DEFAULT_DISTURBANCE", "parse_distribution", "parse_current_variation",
    "sample_currents", "sample_disturbances", "sample_inputs", "MonteCarloResult", "run_montecarlo",
    "STORE_FORMAT",
    # errors and settings
    "ParameterError", "StoreError", "VehicleFileError", "is_float64",
]
