"""remus_jax: differentiable JAX dynamics of the REMUS 100 AUV in ocean current.

A vehicle is an `equinox.Module` (a pytree), so every function of a vehicle can be
jit-compiled, vmapped over states or vehicles, and differentiated. Without float64
every public function raises `ParameterError`, and float32 input is refused too
(docs/usage.md, "Float64"); the one single precision on offer is asked for by name, with
float64 on: `phase_portrait(..., dtype="float32")` integrates a portrait's trajectories
in float32 (with `Lanes`, rtol >= 1e-6) and returns float64 arrays. So enable float64
once, at the start of your program, before creating arrays:

    import jax
    jax.config.update("jax_enable_x64", True)

This module re-exports the public API; the submodules `remus_jax.plotting` (figures) and
`remus_jax.reproduce` (the paper's results) are public too, everything else (`remus_jax._*`)
is private. docs/architecture.md maps the modules onto the paper.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

# The public names and where they live. They are imported on first use (PEP 562), so
# `import remus_jax` (and `remus-jax --help`) does not start JAX; every name behaves as
# if imported eagerly.
_EXPORTS = {
    "Analysis": ("._analysis", "Analysis"),
    "analyse": ("._analysis", "analyse"),
    "Branch": ("._continuation", "Branch"),
    "BranchPoint": ("._continuation", "BranchPoint"),
    "Fold": ("._continuation", "Fold"),
    "continuation": ("._continuation", "continuation"),
    "PseudoArclength": ("._continuation", "PseudoArclength"),
    "switch_branch": ("._continuation", "switch_branch"),
    "AbstractController": ("._control", "AbstractController"),
    "ClosedLoopResult": ("._control", "ClosedLoopResult"),
    "HeadingAutopilot": ("._control", "HeadingAutopilot"),
    "LineOfSight": ("._control", "LineOfSight"),
    "simulate_closed_loop": ("._control", "simulate_closed_loop"),
    "HeadingMargins": ("._control", "HeadingMargins"),
    "LinearClosedLoop": ("._control", "LinearClosedLoop"),
    "closed_loop_eigenvalues": ("._control", "closed_loop_eigenvalues"),
    "closed_loop_linearisation": ("._control", "closed_loop_linearisation"),
    "heading_design_model": ("._control", "heading_design_model"),
    "heading_loop_margins": ("._control", "heading_loop_margins"),
    "tune_heading_lqr": ("._control", "tune_heading_lqr"),
    "tune_heading_pole_placement": ("._control", "tune_heading_pole_placement"),
    "CODESIGN_PARAMETERS": ("._control", "CODESIGN_PARAMETERS"),
    "DEFAULT_CODESIGN_BOUNDS": ("._control", "DEFAULT_CODESIGN_BOUNDS"),
    "ClosedLoopCost": ("._control", "ClosedLoopCost"),
    "CodesignResult": ("._control", "CodesignResult"),
    "CodesignRun": ("._control", "CodesignRun"),
    "closed_loop_cost": ("._control", "closed_loop_cost"),
    "codesign": ("._control", "codesign"),
    "codesign_parameters": ("._control", "codesign_parameters"),
    "apply_codesign": ("._control", "apply_codesign"),
    "AbstractCurrent": ("._current", "AbstractCurrent"),
    "CalmWater": ("._current", "CalmWater"),
    "Current": ("._current", "Current"),
    "CurrentPath": ("._current", "CurrentPath"),
    "DESIGN_CONSTRAINTS": ("._design", "DESIGN_CONSTRAINTS"),
    "DESIGN_METHODS": ("._design", "DESIGN_METHODS"),
    "OBJECTIVES": ("._design", "OBJECTIVES"),
    "DesignResult": ("._design", "DesignResult"),
    "critical_scale": ("._design", "critical_scale"),
    "eigenvalue_gradients": ("._design", "eigenvalue_gradients"),
    "optimise_rudder": ("._design", "optimise_rudder"),
    "KKTNewton": ("._design", "KKTNewton"),
    "AugmentedLagrangian": ("._design", "AugmentedLagrangian"),
    "stability_map": ("._design", "stability_map"),
    "FRONT_FAMILIES": ("._design", "FRONT_FAMILIES"),
    "DesignFront": ("._design", "DesignFront"),
    "design_front": ("._design", "design_front"),
    "MOVABLE_CONSTRAINTS": ("._design", "MOVABLE_CONSTRAINTS"),
    "MovableDesign": ("._design", "MovableDesign"),
    "movable_rudder": ("._design", "movable_rudder"),
    "Equilibrium": ("._equilibria", "Equilibrium"),
    "TurningCircle": ("._equilibria", "TurningCircle"),
    "classify": ("._equilibria", "classify"),
    "default_starts": ("._equilibria", "default_starts"),
    "find_equilibria": ("._equilibria", "find_equilibria"),
    "turning_circle": ("._equilibria", "turning_circle"),
    "ParameterError": ("._errors", "ParameterError"),
    "PhysicsWarning": ("._errors", "PhysicsWarning"),
    "enable_compilation_cache": ("._compilation_cache", "enable_compilation_cache"),
    "StoreError": ("._errors", "StoreError"),
    "VehicleFileError": ("._errors", "VehicleFileError"),
    "body_current": ("._fields", "body_current"),
    "eq11": ("._fields", "eq11"),
    "ground_velocity": ("._fields", "ground_velocity"),
    "kinematics": ("._fields", "kinematics"),
    "rates": ("._fields", "rates"),
    "relative_velocity": ("._fields", "relative_velocity"),
    "METHODS": ("._integrate", "METHODS"),
    "AbstractBatchMethod": ("._integrate", "AbstractBatchMethod"),
    "BatchSolution": ("._integrate", "BatchSolution"),
    "Lanes": ("._integrate", "Lanes"),
    "LinearTails": ("._integrate", "LinearTails"),
    "OneSystem": ("._integrate", "OneSystem"),
    "Trajectory": ("._integrate", "Trajectory"),
    "Vmap": ("._integrate", "Vmap"),
    "linear_tails": ("._integrate", "linear_tails"),
    "simulate": ("._integrate", "simulate"),
    "simulate_final": ("._integrate", "simulate_final"),
    "RudderRamp": ("._manoeuvre", "RudderRamp"),
    "TurningTest": ("._manoeuvre", "TurningTest"),
    "turning_test": ("._manoeuvre", "turning_test"),
    "ZigZagTest": ("._manoeuvre", "ZigZagTest"),
    "zigzag_test": ("._manoeuvre", "zigzag_test"),
    "manoeuvre_history": ("._manoeuvre", "manoeuvre_history"),
    "PullOutTest": ("._manoeuvre", "PullOutTest"),
    "pullout_test": ("._manoeuvre", "pullout_test"),
    "SpiralTest": ("._manoeuvre", "SpiralTest"),
    "spiral_test": ("._manoeuvre", "spiral_test"),
    "reverse_spiral_test": ("._manoeuvre", "reverse_spiral_test"),
    "NomotoModel": ("._manoeuvre", "NomotoModel"),
    "nomoto": ("._manoeuvre", "nomoto"),
    "fit_nomoto": ("._manoeuvre", "fit_nomoto"),
    "Criterion": ("._manoeuvre", "Criterion"),
    "imo_criteria": ("._manoeuvre", "imo_criteria"),
    "is_float64": ("._misc", "is_float64"),
    "Coefficients": ("._model", "Coefficients"),
    "FinStall": ("._model", "FinStall"),
    "Model": ("._model", "Model"),
    "compile_model": ("._model", "compile_model"),
    "reduced_coefficients": ("._model", "reduced_coefficients"),
    "DEFAULT_DISTURBANCE": ("._montecarlo", "DEFAULT_DISTURBANCE"),
    "STORE_FORMAT": ("._montecarlo", "STORE_FORMAT"),
    "Distribution": ("._montecarlo", "Distribution"),
    "GaussMarkov": ("._montecarlo", "GaussMarkov"),
    "Fixed": ("._montecarlo", "Fixed"),
    "Uniform": ("._montecarlo", "Uniform"),
    "Rayleigh": ("._montecarlo", "Rayleigh"),
    "LogNormal": ("._montecarlo", "LogNormal"),
    "VonMises": ("._montecarlo", "VonMises"),
    "MonteCarloResult": ("._montecarlo", "MonteCarloResult"),
    "load_montecarlo": ("._montecarlo", "load_montecarlo"),
    "run_montecarlo": ("._montecarlo", "run_montecarlo"),
    "sample_currents": ("._montecarlo", "sample_currents"),
    "sample_disturbances": ("._montecarlo", "sample_disturbances"),
    "sample_inputs": ("._montecarlo", "sample_inputs"),
    "DEFAULT_BOX": ("._portrait", "DEFAULT_BOX"),
    "PhasePortrait": ("._portrait", "PhasePortrait"),
    "equilibrium_label": ("._portrait", "equilibrium_label"),
    "phase_portrait": ("._portrait", "phase_portrait"),
    "sample_box": ("._portrait", "sample_box"),
    "stable_manifold": ("._portrait", "stable_manifold"),
    "portrait_times": ("._portrait", "portrait_times"),
    "BifurcationDiagram": ("._spiral", "BifurcationDiagram"),
    "DiagramBranch": ("._spiral", "DiagramBranch"),
    "SpiralBranch": ("._spiral", "SpiralBranch"),
    "SpiralCurve": ("._spiral", "SpiralCurve"),
    "SpiralFold": ("._spiral", "SpiralFold"),
    "bifurcation_diagram": ("._spiral", "bifurcation_diagram"),
    "spiral_curve": ("._spiral", "spiral_curve"),
    "StabilityCriteria": ("._stability", "StabilityCriteria"),
    "eigenvalues": ("._stability", "eigenvalues"),
    "forward_speed": ("._stability", "forward_speed"),
    "is_straight_line_stable": ("._stability", "is_straight_line_stable"),
    "jacobian": ("._stability", "jacobian"),
    "jacobian_x0": ("._stability", "jacobian_x0"),
    "margin_constraints": ("._stability", "margin_constraints"),
    "stability_criteria": ("._stability", "stability_criteria"),
    "stability_margin": ("._stability", "stability_margin"),
    "straight_equilibrium": ("._stability", "straight_equilibrium"),
    "sway_yaw_eigenvalues": ("._stability", "sway_yaw_eigenvalues"),
    "thrust_for_speed": ("._stability", "thrust_for_speed"),
    "Status": ("._status", "Status"),
    "SteadyTurn": ("._turning", "SteadyTurn"),
    "steady_turning_diameter": ("._turning", "steady_turning_diameter"),
    "DEFAULT_SPEED": ("._vehicle", "DEFAULT_SPEED"),
    "HYDRO_FIELDS": ("._vehicle", "HYDRO_FIELDS"),
    "INERTIA_FIELDS": ("._vehicle", "INERTIA_FIELDS"),
    "PRESETS": ("._vehicle", "PRESETS"),
    "REMUS_LENGTH": ("._vehicle", "REMUS_LENGTH"),
    "REMUS_TAIL": ("._vehicle", "REMUS_TAIL"),
    "RUDDER_FIELDS": ("._vehicle", "RUDDER_FIELDS"),
    "Hull": ("._vehicle", "Hull"),
    "Rudder": ("._vehicle", "Rudder"),
    "Vehicle": ("._vehicle", "Vehicle"),
    "cfd": ("._vehicle", "cfd"),
    "nominal_rudder": ("._vehicle", "nominal_rudder"),
    "paper_table_values": ("._vehicle", "paper_table_values"),
    "perturbed_vehicles": ("._vehicle", "perturbed_vehicles"),
    "preset": ("._vehicle", "preset"),
    "prestero": ("._vehicle", "prestero"),
    "scale_rudder": ("._vehicle", "scale_rudder"),
    "stack_vehicles": ("._vehicle", "stack_vehicles"),
    "with_rudder": ("._vehicle", "with_rudder"),
    "VEHICLE_FORMAT": ("._vehicle_file", "VEHICLE_FORMAT"),
    "load_vehicle": ("._vehicle_file", "load_vehicle"),
    "save_vehicle": ("._vehicle_file", "save_vehicle"),
    "vehicle_from_toml": ("._vehicle_file", "vehicle_from_toml"),
    "vehicle_to_toml": ("._vehicle_file", "vehicle_to_toml"),
}
# Public submodules, also loaded on first use.
_SUBMODULES = ("plotting", "reproduce", "cli")

if TYPE_CHECKING:  # for type checkers and documentation tools, which read imports statically
    from ._analysis import Analysis, analyse
    from ._continuation import Branch, BranchPoint, Fold, PseudoArclength, continuation, switch_branch
    from ._control import (
        AbstractController,
        ClosedLoopResult,
        HeadingAutopilot,
        HeadingMargins,
        LineOfSight,
        LinearClosedLoop,
        closed_loop_eigenvalues,
        closed_loop_linearisation,
        heading_design_model,
        heading_loop_margins,
        simulate_closed_loop,
        tune_heading_lqr,
        tune_heading_pole_placement,
    )
    from ._control import (
        CODESIGN_PARAMETERS,
        DEFAULT_CODESIGN_BOUNDS,
        ClosedLoopCost,
        CodesignResult,
        CodesignRun,
        apply_codesign,
        closed_loop_cost,
        codesign,
        codesign_parameters,
    )
    from ._current import AbstractCurrent, CalmWater, Current, CurrentPath
    from ._design import (
        DESIGN_CONSTRAINTS,
        DESIGN_METHODS,
        OBJECTIVES,
        DesignResult,
        critical_scale,
        eigenvalue_gradients,
        optimise_rudder,
        KKTNewton,
        AugmentedLagrangian,
        stability_map,
    )
    from ._design import FRONT_FAMILIES, MOVABLE_CONSTRAINTS, DesignFront, MovableDesign, design_front, movable_rudder
    from ._equilibria import Equilibrium, TurningCircle, classify, default_starts, find_equilibria, turning_circle
    from ._compilation_cache import enable_compilation_cache
    from ._errors import ParameterError, PhysicsWarning, StoreError, VehicleFileError
    from ._fields import body_current, eq11, ground_velocity, kinematics, rates, relative_velocity
    from ._integrate import (
        METHODS,
        AbstractBatchMethod,
        BatchSolution,
        Lanes,
        LinearTails,
        OneSystem,
        Trajectory,
        Vmap,
        linear_tails,
        simulate,
        simulate_final,
    )
    from ._manoeuvre import (
        Criterion,
        NomotoModel,
        PullOutTest,
        RudderRamp,
        SpiralTest,
        TurningTest,
        ZigZagTest,
        fit_nomoto,
        imo_criteria,
        manoeuvre_history,
        nomoto,
        pullout_test,
        reverse_spiral_test,
        spiral_test,
        turning_test,
        zigzag_test,
    )
    from ._misc import is_float64
    from ._model import Coefficients, FinStall, Model, compile_model, reduced_coefficients
    from ._montecarlo import (
        DEFAULT_DISTURBANCE,
        STORE_FORMAT,
        Distribution,
        Fixed,
        GaussMarkov,
        LogNormal,
        MonteCarloResult,
        Rayleigh,
        Uniform,
        VonMises,
        load_montecarlo,
        run_montecarlo,
        sample_currents,
        sample_disturbances,
        sample_inputs,
    )
    from ._portrait import (
        DEFAULT_BOX,
        PhasePortrait,
        equilibrium_label,
        phase_portrait,
        portrait_times,
        sample_box,
        stable_manifold,
    )
    from ._spiral import (
        BifurcationDiagram,
        DiagramBranch,
        SpiralBranch,
        SpiralCurve,
        SpiralFold,
        bifurcation_diagram,
        spiral_curve,
    )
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
    from ._status import Status
    from ._turning import SteadyTurn, steady_turning_diameter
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


def __getattr__(name: str):
    if name in _EXPORTS:
        module, attr = _EXPORTS[name]
        value = getattr(importlib.import_module(module, __name__), attr)
        globals()[name] = value
        return value
    if name in _SUBMODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'remus_jax' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__) | set(_SUBMODULES))


from ._version import __version__  # noqa: E402  (one place: remus_jax/_version.py)

__all__ = [
    # vehicles and files
    "Hull", "Rudder", "Vehicle", "preset", "cfd", "prestero", "nominal_rudder", "paper_table_values",
    "stack_vehicles", "scale_rudder", "with_rudder", "perturbed_vehicles", "PRESETS", "DEFAULT_SPEED",
    "REMUS_LENGTH", "REMUS_TAIL", "INERTIA_FIELDS", "HYDRO_FIELDS", "RUDDER_FIELDS", "VEHICLE_FORMAT", "load_vehicle",
    "save_vehicle", "vehicle_from_toml", "vehicle_to_toml",
    # the compiled model and the vector fields
    "Model", "compile_model", "Coefficients", "FinStall", "reduced_coefficients", "rates", "eq11",
    "kinematics", "body_current", "ground_velocity", "relative_velocity",
    # currents
    "AbstractCurrent", "CalmWater", "Current", "CurrentPath",
    # stability and equilibria
    "thrust_for_speed", "forward_speed", "straight_equilibrium", "jacobian", "jacobian_x0", "eigenvalues",
    "StabilityCriteria", "stability_criteria", "is_straight_line_stable", "sway_yaw_eigenvalues",
    "stability_margin", "margin_constraints", "Equilibrium", "TurningCircle", "turning_circle", "classify",
    "default_starts", "find_equilibria", "Analysis", "analyse",
    # integration
    "AbstractBatchMethod", "BatchSolution", "Lanes", "OneSystem", "Vmap", "METHODS", "Status", "Trajectory", "simulate",
    "simulate_final", "LinearTails", "linear_tails",
    # portraits
    "DEFAULT_BOX", "sample_box", "PhasePortrait", "phase_portrait", "stable_manifold", "equilibrium_label",
    "portrait_times",
    # continuation
    "continuation", "PseudoArclength", "switch_branch", "Branch", "BranchPoint", "Fold",
    # manoeuvres: the spiral curve and Fig. 14 by continuation
    "spiral_curve", "SpiralCurve", "SpiralBranch", "SpiralFold", "bifurcation_diagram",
    "BifurcationDiagram", "DiagramBranch",
    # design
    "OBJECTIVES", "DESIGN_METHODS", "DesignResult", "critical_scale", "eigenvalue_gradients",
    "stability_map", "optimise_rudder", "KKTNewton", "AugmentedLagrangian",
    # design for turning: the steady turn at a rudder angle, the design's constraints
    "SteadyTurn", "steady_turning_diameter", "DESIGN_CONSTRAINTS",
    # the trade-off front of stability against turning; movable rudders (Fig. 13)
    "FRONT_FAMILIES", "DesignFront", "design_front", "MOVABLE_CONSTRAINTS", "MovableDesign", "movable_rudder",
    # manoeuvres (simulated)
    "RudderRamp", "TurningTest", "turning_test",
    "ZigZagTest", "zigzag_test", "manoeuvre_history", "PullOutTest", "pullout_test",
    "SpiralTest", "spiral_test", "reverse_spiral_test", "NomotoModel", "nomoto", "fit_nomoto", "Criterion",
    "imo_criteria",
    # control: autopilots, path following, the closed loop
    "AbstractController", "HeadingAutopilot", "LineOfSight", "ClosedLoopResult", "simulate_closed_loop",
    "LinearClosedLoop", "closed_loop_linearisation", "closed_loop_eigenvalues", "HeadingMargins",
    "heading_loop_margins", "heading_design_model", "tune_heading_pole_placement", "tune_heading_lqr",
    # co-design of the rudder and the gains
    "CODESIGN_PARAMETERS", "DEFAULT_CODESIGN_BOUNDS", "closed_loop_cost", "ClosedLoopCost", "codesign",
    "codesign_parameters", "apply_codesign", "CodesignRun", "CodesignResult",
    # Monte Carlo
    "Distribution", "Fixed", "Uniform", "Rayleigh", "LogNormal", "VonMises", "GaussMarkov", "DEFAULT_DISTURBANCE",
    "sample_currents", "sample_disturbances", "sample_inputs", "MonteCarloResult", "run_montecarlo",
    "STORE_FORMAT", "load_montecarlo",
    # errors and settings
    "ParameterError", "PhysicsWarning", "StoreError", "VehicleFileError", "is_float64", "enable_compilation_cache",
]
