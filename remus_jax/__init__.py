"""remus_jax: differentiable JAX dynamics of the REMUS 100 AUV in ocean current.

A vehicle is an `equinox.Module` (a pytree), so every function of a vehicle can be
jit-compiled, vmapped over states or vehicles, and differentiated. Without float64
every public function raises `ParameterError`, and float32 input is refused too
(docs/usage.md, "Float64"); the one single precision on offer is asked for by name, with
float64 on: `phase_portrait(..., dtype=jnp.float32)` integrates a portrait's trajectories
in float32 (with `Lanes`, rtol >= 1e-6) and returns float64 arrays. So enable float64
once, at the start of your program, before creating arrays:

    import jax
    jax.config.update("jax_enable_x64", True)

This module re-exports what a user calls or constructs; what the library only returns
(the result types) is in `remus_jax.results`, its constant tables in `remus_jax.tables`.
The submodules `remus_jax.plotting` (figures) and `remus_jax.reproduce` (the paper's
results) are public too, everything else (`remus_jax._*`) is private. docs/architecture.md maps the modules onto the paper.
"""

from __future__ import annotations

import importlib

# The public names and where they live: the one list of them (`__all__` is its keys, and
# remus_jax/__init__.pyi, for static tools, is generated from it: tests/test_api.py). They
# are imported on first use (PEP 562), so `import remus_jax` (and `remus-jax --help`) does
# not start JAX; every name behaves as if imported eagerly.
_EXPORTS = {
    # vehicles and files
    "Hull": ("._vehicle", "Hull"),
    "Rudder": ("._vehicle", "Rudder"),
    "Vehicle": ("._vehicle", "Vehicle"),
    "preset": ("._vehicle", "preset"),
    "stack_vehicles": ("._vehicle", "stack_vehicles"),
    "scale_rudder": ("._vehicle", "scale_rudder"),
    "with_rudder": ("._vehicle", "with_rudder"),
    "perturbed_vehicles": ("._vehicle", "perturbed_vehicles"),
    "load_vehicle": ("._vehicle_file", "load_vehicle"),
    "save_vehicle": ("._vehicle_file", "save_vehicle"),
    # the compiled model and the vector fields
    "Model": ("._model", "Model"),
    "compile_model": ("._model", "compile_model"),
    "reduced_coefficients": ("._model", "reduced_coefficients"),
    "rates": ("._fields", "rates"),
    "kinematics": ("._fields", "kinematics"),
    "ground_velocity": ("._fields", "ground_velocity"),
    # currents
    "AbstractCurrent": ("._current", "AbstractCurrent"),
    "CalmWater": ("._current", "CalmWater"),
    "Current": ("._current", "Current"),
    "CurrentPath": ("._current", "CurrentPath"),
    # stability and equilibria
    "thrust_for_speed": ("._stability", "thrust_for_speed"),
    "forward_speed": ("._stability", "forward_speed"),
    "straight_equilibrium": ("._stability", "straight_equilibrium"),
    "jacobian": ("._stability", "jacobian"),
    "eigenvalues": ("._stability", "eigenvalues"),
    "stability_criteria": ("._stability", "stability_criteria"),
    "stability_margin": ("._stability", "stability_margin"),
    "turning_circle": ("._equilibria", "turning_circle"),
    "find_equilibria": ("._equilibria", "find_equilibria"),
    "analyse": ("._analysis", "analyse"),
    # the one status enumeration of every per-item outcome
    "Status": ("._status", "Status"),
    # integration
    "AbstractBatchMethod": ("._integrate", "AbstractBatchMethod"),
    "ModelField": ("._integrate", "ModelField"),
    "Lanes": ("._integrate", "Lanes"),
    "OneSystem": ("._integrate", "OneSystem"),
    "Vmap": ("._integrate", "Vmap"),
    "simulate": ("._integrate", "simulate"),
    "simulate_final": ("._integrate", "simulate_final"),
    "linear_tails": ("._integrate", "linear_tails"),
    # portraits
    "sample_box": ("._portrait", "sample_box"),
    "phase_portrait": ("._portrait", "phase_portrait"),
    "stable_manifold": ("._portrait", "stable_manifold"),
    # continuation
    "continuation": ("._continuation", "continuation"),
    "PseudoArclength": ("._continuation", "PseudoArclength"),
    "switch_branch": ("._continuation", "switch_branch"),
    # manoeuvres: the spiral curve and Fig. 14 by continuation
    "spiral_curve": ("._spiral", "spiral_curve"),
    "bifurcation_diagram": ("._spiral", "bifurcation_diagram"),
    # design
    "critical_scale": ("._design", "critical_scale"),
    "eigenvalue_gradients": ("._design", "eigenvalue_gradients"),
    "stability_map": ("._design", "stability_map"),
    "optimise_rudder": ("._design", "optimise_rudder"),
    "KKTNewton": ("._design", "KKTNewton"),
    "AugmentedLagrangian": ("._design", "AugmentedLagrangian"),
    # design for turning: the steady turn at a rudder angle, the design's constraints
    "steady_turning_diameter": ("._turning", "steady_turning_diameter"),
    # the trade-off front of stability against turning; movable rudders (Fig. 13)
    "design_front": ("._design", "design_front"),
    "movable_rudder": ("._design", "movable_rudder"),
    # manoeuvres (simulated)
    "RudderRamp": ("._actuator", "RudderRamp"),
    "turning_test": ("._manoeuvre", "turning_test"),
    "zigzag_test": ("._manoeuvre", "zigzag_test"),
    "manoeuvre_history": ("._manoeuvre", "manoeuvre_history"),
    "pullout_test": ("._manoeuvre", "pullout_test"),
    "spiral_test": ("._manoeuvre", "spiral_test"),
    "reverse_spiral_test": ("._manoeuvre", "reverse_spiral_test"),
    "nomoto": ("._manoeuvre", "nomoto"),
    "fit_nomoto": ("._manoeuvre", "fit_nomoto"),
    "imo_criteria": ("._manoeuvre", "imo_criteria"),
    # control: autopilots, path following, the closed loop
    "AbstractController": ("._control", "AbstractController"),
    "HeadingAutopilot": ("._control", "HeadingAutopilot"),
    "LineOfSight": ("._control", "LineOfSight"),
    "simulate_closed_loop": ("._control", "simulate_closed_loop"),
    "closed_loop_linearisation": ("._control", "closed_loop_linearisation"),
    "closed_loop_eigenvalues": ("._control", "closed_loop_eigenvalues"),
    "heading_loop_margins": ("._control", "heading_loop_margins"),
    "tune_heading_pole_placement": ("._control", "tune_heading_pole_placement"),
    "tune_heading_lqr": ("._control", "tune_heading_lqr"),
    # co-design of the rudder and the gains
    "closed_loop_cost": ("._control", "closed_loop_cost"),
    "codesign": ("._control", "codesign"),
    "codesign_parameters": ("._control", "codesign_parameters"),
    "apply_codesign": ("._control", "apply_codesign"),
    # Monte Carlo
    "Distribution": ("._montecarlo", "Distribution"),
    "Fixed": ("._montecarlo", "Fixed"),
    "Uniform": ("._montecarlo", "Uniform"),
    "Rayleigh": ("._montecarlo", "Rayleigh"),
    "LogNormal": ("._montecarlo", "LogNormal"),
    "VonMises": ("._montecarlo", "VonMises"),
    "GaussMarkov": ("._montecarlo", "GaussMarkov"),
    "sample_currents": ("._montecarlo", "sample_currents"),
    "sample_disturbances": ("._montecarlo", "sample_disturbances"),
    "sample_inputs": ("._montecarlo", "sample_inputs"),
    "run_montecarlo": ("._montecarlo", "run_montecarlo"),
    "load_montecarlo": ("._montecarlo", "load_montecarlo"),
    # identification from logged runs
    "read_run": ("._identify", "read_run"),
    "identify": ("._identify", "identify"),
    # errors and settings
    "ParameterError": ("._errors", "ParameterError"),
    "PhysicsWarning": ("._errors", "PhysicsWarning"),
    "StoreError": ("._errors", "StoreError"),
    "VehicleFileError": ("._errors", "VehicleFileError"),
    "enable_compilation_cache": ("._compilation_cache", "enable_compilation_cache"),
}
# Public submodules, also loaded on first use.
_SUBMODULES = ("results", "tables", "objectives", "plotting", "reproduce", "cli", "sixdof", "currents",
               "identification")

__all__ = list(_EXPORTS)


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
