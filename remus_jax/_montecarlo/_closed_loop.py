"""Monte Carlo under control: each sample's closed loop (`remus_jax._control`) integrated
in a group, reduced to its statistics inside the compiled run.

A group of samples is integrated by `remus_jax._control._simulate.closed_loop_solve`
(the closed-loop vector field `closed_loop_components`, never restated here), every
sample with its own step (`Lanes`, stepping onto every save time) or a vmapped diffrax
solve (`Vmap`). The saved states of the group (G, n_times, 9) live only inside the
compiled call: what leaves it is the statistics per sample (`track_statistics`, the
open-loop run's, and `closed_loop_statistics`), the profiles and the kept tracks, so 10^5
samples fit in memory.

A slowly varying current (`GaussMarkov`) is a `CurrentPath` whose nodes are the run's
save times: the lanes step onto each, so `Lanes` takes it as `Vmap` does (the lanes
carry the path's t0 and dt one per lane).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._control._controllers import RUDDER, AbstractController, HeadingAutopilot, LineOfSight, controller_outputs
from .._control._simulate import closed_loop_solve
from .._current import Current, CurrentPath
from .._errors import ParameterError
from .._integrate._methods import Lanes, OneSystem, Vmap
from .._misc import concrete, pad_to_multiple
from ._statistics import track_statistics

__all__ = ["check_controller", "controller_config", "closed_loop_statistics", "closed_loop_group_solver",
           "balanced_order"]


def check_controller(controller) -> AbstractController:
    """A controller for a Monte Carlo run, validated: a `HeadingAutopilot` or a
    `LineOfSight` with unbatched (scalar) fields whose track is the run's intended track,
    the earth x axis through the start (heading 0; a path through y = 0 with course 0)."""
    if not isinstance(controller, (HeadingAutopilot, LineOfSight)):
        raise ParameterError("controller", "must be a remus_jax.HeadingAutopilot or remus_jax.LineOfSight (or None)",
                             type(controller).__name__)
    for leaf in jax.tree.leaves(controller):
        if np.ndim(leaf) != 0:
            raise ParameterError("controller", "one controller for every sample: its fields must be scalars "
                                 "(run several designs, not a batch of gains)", np.shape(leaf))
        if concrete(leaf) is None:
            raise ParameterError("controller", "must hold numbers, not traced values (a run is not differentiable)")
    pilot = controller.pilot
    if float(pilot.heading) != 0.0 and isinstance(controller, HeadingAutopilot):
        raise ParameterError("controller.heading", "must be 0: the intended track of a Monte Carlo run is the earth "
                             "x axis, along which every sample starts", float(pilot.heading))
    if isinstance(controller, LineOfSight) and (float(controller.y0) != 0.0 or float(controller.course) != 0.0):
        raise ParameterError("controller", "the path must be the earth x axis (y0 = 0, course = 0): the intended "
                             "track of a Monte Carlo run", (float(controller.y0), float(controller.course)))
    return controller


def controller_config(controller: AbstractController) -> dict:
    """The controller as plain floats by field (its type under `type`), for the run's
    configuration: a store of other gains is another run."""
    def fields(m):
        out = {"type": type(m).__name__}
        for f in dataclasses.fields(m):
            v = getattr(m, f.name)
            out[f.name] = fields(v) if isinstance(v, AbstractController) else float(v)
        return out

    return fields(controller)


def balanced_order(inputs: dict, first: int = 0) -> np.ndarray:
    """The order in which a chunk's samples are grouped under control: by their current's
    component across the track (|Uc sin beta|, its mean over a Gauss-Markov path), the
    first `first` samples (the kept tracks) ahead in their own order.

    Why: every lane of a group runs until the group's slowest is done, and the steps a
    closed loop takes grow with the cross current (correlation 0.96 over 256 default
    samples: 700 steps in a weak one, up to 1,750 near 1.3 m/s across; docs/montecarlo.md).
    Sorted, each group runs for about its own samples' steps. Each sample's own steps do
    not depend on its group (every lane has its own step), so the results are those of
    any order, and the order depends on the samples only: reproducible.
    """
    if "path_cy" in inputs:
        across = np.mean(np.abs(inputs["path_cy"]), axis=1)
    else:
        across = np.abs(inputs["current_speed"] * np.sin(inputs["current_direction"]))
    key = np.where(np.arange(len(across)) < first, -1.0, across)
    return np.argsort(key, kind="stable")


def _trapezoid_weights(ts):
    """Weights w with sum(w f) the trapezoid rule of f over the save times `ts`."""
    dt = jnp.diff(ts)
    return jnp.concatenate([dt[:1], dt[1:] + dt[:-1], dt[-1:]]) / 2.0


def closed_loop_statistics(ts, saved, controller: AbstractController, max_deflection, profile_idx) -> dict:
    """Per-sample closed-loop statistics from the saved closed-loop states `saved`
    (G, m, 9) at the save times `ts` (m,) (docs/montecarlo.md, "Monte Carlo under
    control"): RMS values by the trapezoid rule over the horizon, extremes and the total
    variation over the save times, the fraction of the horizon (trapezoid rule of the
    indicator) with the rudder command at +-`max_deflection`, the rudder at the profile
    times."""
    heading_error, cross_track, command = controller_outputs(controller, saved, max_deflection)
    w = _trapezoid_weights(ts)
    horizon = ts[-1] - ts[0]
    rms = lambda a: jnp.sqrt(jnp.sum(w * a**2, axis=1) / horizon)  # noqa: E731
    rudder = saved[..., RUDDER]
    saturated = (jnp.abs(command) >= max_deflection).astype(ts.dtype)
    return {
        "cross_track_rms": rms(cross_track),
        "heading_error_rms": rms(heading_error),
        "heading_error_max": jnp.max(jnp.abs(heading_error), axis=1),
        "rudder_rms": rms(rudder),
        "rudder_total_variation": jnp.sum(jnp.abs(jnp.diff(rudder, axis=1)), axis=1),
        "saturation_fraction": jnp.sum(w * saturated, axis=1) / horizon,
        "profile_rudder": rudder[:, profile_idx],
    }


def _currents(path, lanes, cs, cd, cx, cy, ts):
    """The samples' currents (one per sample): steady, or the Gauss-Markov path on the
    save times (t0 and dt one per lane for the lanes, shared for a vmapped solve)."""
    if not path:
        return Current(speed=cs, direction=cd)
    t0, dt = ts[0], ts[1] - ts[0]
    if lanes:
        t0, dt = jnp.full(cx.shape[:1], t0), jnp.full(cx.shape[:1], dt)
    return CurrentPath(t0=t0, dt=dt, cx=cx, cy=cy)


def _solve_group(consts, b, *, method, keep, path):
    """One group of samples under control: `closed_loop_solve`, then the statistics.
    `remus_jax._sharding.device_map` maps it over the groups."""
    model, bound, ts, profile_idx, _, controller, limit, rate = consts  # (no linear tails)
    g = b[0].shape[0]
    # Groups in multiples of 8 lanes, as the lanes integrator pads (a repeated sample
    # changes no other sample's steps).
    y0, cs, cd, cx, cy = (pad_to_multiple(x, 8) for x in b)
    n = y0.shape[0]
    per_lane = lambda tree: jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), tree)  # noqa: E731
    current = _currents(path, isinstance(method, Lanes), cs, cd, cx, cy, ts)
    y0 = jnp.concatenate([y0, jnp.zeros((n, 3), y0.dtype)], axis=1)
    saved, final, status = closed_loop_solve(method, per_lane(model), per_lane(controller), y0, ts, current,
                                             per_lane(limit), per_lane(rate), jnp.zeros((n, 2), y0.dtype), bound)
    saved, final, status = saved[:g], final[:g], status[:g]
    drift = _currents(path, False, *b[1:], ts).displacement(ts[0], ts[-1])
    out = track_statistics(ts, saved[..., 3], saved[..., 4], saved[..., 5], final[:, :6], bound, profile_idx, keep,
                           drift)
    out.update(closed_loop_statistics(ts, saved, controller, limit, profile_idx))
    out["status"] = jnp.where(status == 0, out["status"], status).astype(jnp.int32)
    return out


@functools.lru_cache(maxsize=None)
def closed_loop_group_solver(method, keep: int, path: bool):
    """The group solver of a run under control (hashable and stable, for `device_map`)."""
    if isinstance(method, OneSystem) or not isinstance(method, (Lanes, Vmap)):
        raise ParameterError("method", "a run under control is integrated by Lanes() or Vmap(), not "
                             f"{type(method).__name__}()")
    return functools.partial(_solve_group, method=method, keep=keep, path=path)
