"""Monte Carlo under control: each sample's closed loop (`remus_jax._control`) integrated
in a group and reduced to its statistics.

A group of samples is integrated by `remus_jax._control._simulate.closed_loop_solve`
(the closed-loop vector field `closed_loop_components`, never restated here) with the
run's method (`AbstractBatchMethod.solve`): every sample with its own step (`Lanes`,
stepping onto every save time), a vmapped diffrax solve (`Vmap`) or the group as one
system (`OneSystem`, one step for the group). The saved states of the group (G,
n_times, 13) live only inside the compiled call: what leaves it is the open-loop run's
statistics (`track_statistics`), the profiles, the kept tracks and four signals at the
save times (`closed_loop_series`), which the runner reduces chunk by chunk on the host
(`closed_loop_statistics`) and drops, so 10^5 samples fit in memory.

A slowly varying current (`GaussMarkov`) is a `CurrentPath` whose nodes are the run's
save times: the lanes step onto each, so `Lanes` takes it as `Vmap` does (the path's
t0 and dt one per sample, as every argument of `AbstractBatchMethod.solve`).
"""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._control._controllers import RUDDER, AbstractController, controller_outputs
from .._control._simulate import closed_loop_solve
from .._current import Current, CurrentPath
from .._current_batch import PerturbedCurrent
from .._flows_io import grid_status
from .._errors import ParameterError
from .._misc import pad_to_multiple
from .._validate import concrete
from ._statistics import track_statistics, trapezoid_weights

__all__ = ["check_controller", "controller_config", "closed_loop_series", "closed_loop_statistics",
           "closed_loop_group_solver", "balanced_order", "device_order", "SERIES", "field_currents", "field_statuses",
           "field_water_velocity"]


def check_controller(controller) -> AbstractController:
    """A controller for a Monte Carlo run, validated: a `HeadingAutopilot` or a
    `LineOfSight` with unbatched (scalar) fields whose track is the run's intended track,
    the earth x axis through the start (heading 0; a path through y = 0 with course 0)."""
    if not isinstance(controller, AbstractController):
        raise ParameterError("controller", "must be a remus_jax.HeadingAutopilot or remus_jax.LineOfSight (or None)",
                             type(controller).__name__)
    for leaf in jax.tree.leaves(controller):
        if np.ndim(leaf) != 0:
            raise ParameterError("controller", "one controller for every sample: its fields must be scalars "
                                 "(run several designs, not a batch of gains)", np.shape(leaf))
        if concrete(leaf) is None:
            raise ParameterError("controller", "must hold numbers, not traced values (a run is not differentiable)")
    _, y0, course = (float(a) for a in controller.intended_track())
    if y0 != 0.0 or course != 0.0:
        raise ParameterError(controller.track_field, "the intended track of a Monte Carlo run is the earth x axis, "
                             "along which every sample starts: its track must pass through y = 0 with course 0 "
                             "(a heading autopilot's heading 0)", (y0, course))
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


def device_order(n_groups: int, n_devices: int) -> np.ndarray:
    """The order of a chunk's groups, sorted from the quickest to the slowest, that gives
    every device (a contiguous block of `n_groups / n_devices` groups under `shard_map`)
    a fair share: dealt round by round, every other round backwards (0 1 | 3 2 | 4 5 ...
    for two devices). `n_groups` is a multiple of `n_devices`."""
    rounds = np.arange(n_groups).reshape(-1, n_devices)
    rounds[1::2] = rounds[1::2, ::-1]
    return rounds.T.reshape(-1)


#: What a group under control returns per sample and save time, reduced on the host by
#: `closed_loop_statistics`.
SERIES = ("series_cross_track", "series_heading_error", "series_rudder", "series_saturated")


def closed_loop_series(saved, controller: AbstractController, max_deflection) -> dict:
    """The closed loop's signals at the save times, from its saved states `saved` (G, m, 9)
    (inside the compiled run): the cross-track error (m), the heading error (rad), the
    rudder angle (rad) and whether the command is at +-`max_deflection` (`SERIES`)."""
    heading_error, cross_track, command = controller_outputs(controller, saved, max_deflection)
    return {"series_cross_track": cross_track, "series_heading_error": heading_error,
            "series_rudder": saved[..., RUDDER], "series_saturated": jnp.abs(command) >= max_deflection}


def closed_loop_statistics(ts, series: dict) -> dict:
    """Per-sample closed-loop statistics from a chunk's `closed_loop_series` (numpy, (n, m)
    each) at the save times `ts` (docs/montecarlo.md, "Monte Carlo under control"): RMS
    values by the trapezoid rule over the horizon, the largest heading error and the
    rudder's total variation over the save times, the fraction of the horizon (the
    trapezoid rule of the indicator) with the command at the maximum deflection.

    On the host, in numpy, because XLA may add a reduction's terms (or contract its
    multiply-adds) differently in different programs, and these numbers must be bitwise
    those of any device count, as the trajectories are.
    """
    ts = np.asarray(ts, dtype=float)
    w = trapezoid_weights(ts)
    horizon = ts[-1] - ts[0]
    mean = lambda a: np.sum(w * a, axis=1) / horizon  # noqa: E731
    e, he, d = (np.asarray(series[k], dtype=float) for k in SERIES[:3])
    return {
        "cross_track_rms": np.sqrt(mean(e**2)),
        "heading_error_rms": np.sqrt(mean(he**2)),
        "heading_error_max": np.max(np.abs(he), axis=1),
        "rudder_rms": np.sqrt(mean(d**2)),
        "rudder_total_variation": np.sum(np.abs(np.diff(d, axis=1)), axis=1),
        "saturation_fraction": mean(np.asarray(series[SERIES[3]], dtype=float)),
    }


def _currents(path, per_sample, cs, cd, cx, cy, ts):
    """The samples' currents (one per sample): steady, or the Gauss-Markov path on the
    save times (its t0 and dt one per sample with `per_sample`, as
    `AbstractBatchMethod.solve` takes its arguments, else shared)."""
    if not path:
        return Current(speed=cs, direction=cd)
    t0, dt = ts[0], ts[1] - ts[0]
    if per_sample:
        t0, dt = jnp.full(cx.shape[:1], t0), jnp.full(cx.shape[:1], dt)
    return CurrentPath(t0=t0, dt=dt, cx=cx, cy=cy)


def field_currents(field, cs, cd, tau, shift, scale):
    """The samples' currents in a field (one per sample, `run_montecarlo`'s
    `current_field`): the field moved by each sample's time offset `tau` and `shift`,
    scaled by its `scale`, plus its steady uniform current (`cs`, `cd`), a
    `PerturbedCurrent` whose leaves but the field's are one per sample.

    Built inside the compiled group, so the draws are put into a `PerturbedCurrent` of
    the field (`eqx.tree_at`) rather than passed to its constructor, which would add its
    finiteness rules to the program as `eqx.error_if`, a host callback: a program with
    one is never written to JAX's persistent compilation cache, so every run compiled it
    again. The draws are checked on the host instead (`sample_field`)."""
    return eqx.tree_at(lambda p: (p.time_offset, p.shift, p.scale, p.mean), PerturbedCurrent(field),
                       (tau, shift, scale, Current(speed=cs, direction=cd)))


def field_statuses(current, ts, xy, final, status):
    """Each sample's status in a field (`remus_jax._flows_io.grid_status`, mapped over the
    samples with their currents): `Status.left_grid` or `Status.land` for a sample whose
    path left the field's grid or met land."""
    return jax.vmap(grid_status, in_axes=(current.batch_axes(), None, 0, 0, 0))(current, ts, xy, final, status)


def field_water_velocity(current, ts, xy):
    """The water's earth-frame velocity (m/s) at each sample's saved positions `xy`
    (G, m, 2) at the save times `ts` (m,), in its own current (`field_currents`): (G, m, 2),
    which the runner integrates on the host into the water's displacement along the track
    (`remus_jax._montecarlo._statistics.water_displacement`)."""
    along = lambda c, p: jax.vmap(c.earth_velocity)(ts, p)  # noqa: E731
    return jax.vmap(along, in_axes=(current.batch_axes(), 0))(current, xy)


def _solve_group(consts, b, *, method, keep, path, field=False):
    """One group of samples under control: `closed_loop_solve`, then the statistics.
    `remus_jax._sharding.device_map` maps it over the groups. With `field` the samples
    run in the field (the last constant), moved and scaled by their own parameters (the
    last three columns: `field_currents`)."""
    model, bound, ts, profile_idx, _, controller, limit, rate = consts[:8]  # (no linear tails)
    g = b[0].shape[0]
    # Groups in multiples of 8 lanes, as the lanes integrator pads (a repeated sample
    # changes no other sample's steps).
    cols = [pad_to_multiple(x, 8) for x in b]
    y0, cs, cd, cx, cy = cols[:5]
    n = y0.shape[0]
    per_lane = lambda tree: jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), tree)  # noqa: E731
    if field:
        current = field_currents(consts[8], cs, cd, *cols[5:])
        axes = current.batch_axes()
    else:
        current, axes = _currents(path, True, cs, cd, cx, cy, ts), None
    # The controller's states and the running costs start at 0.
    y0 = controller.initial_state(y0)
    saved, final, status = closed_loop_solve(method, per_lane(model), per_lane(controller), y0, ts, current,
                                             per_lane(limit), per_lane(rate), jnp.zeros((n, 2), y0.dtype), bound,
                                             axes)
    saved, final, status = saved[:g], final[:g], status[:g]
    # The water's drift: the samples' uniform current's (in a field the runner replaces
    # it on the host by the water's displacement along each track: "series_water").
    drift = _currents(path, False, *b[1:5], ts).displacement(ts[0], ts[-1])
    out = track_statistics(ts, saved[..., 3], saved[..., 4], saved[..., 5], final[:, :6], bound, profile_idx, keep,
                           drift)
    out.update(closed_loop_series(saved, controller, limit))
    out["profile_rudder"] = saved[:, profile_idx, RUDDER]
    out["status"] = jnp.where(status == 0, out["status"], status).astype(jnp.int32)
    if field:
        mine = field_currents(consts[8], *b[1:3], *b[5:])
        out["status"] = field_statuses(mine, ts, saved[..., 3:5], final, out["status"])
        out["series_water"] = field_water_velocity(mine, ts, saved[..., 3:5])
    return out


@functools.lru_cache(maxsize=None)
def closed_loop_group_solver(method, keep: int, path: bool, field: bool = False):
    """The group solver of a run under control (hashable and stable, for `device_map`)."""
    return functools.partial(_solve_group, method=method, keep=keep, path=path, field=field)
