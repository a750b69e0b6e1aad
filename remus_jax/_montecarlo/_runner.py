"""Monte Carlo of ocean currents: sampling, a sharded runner with path-keeping statistics,
and chunked storage that resumes.

Each sample is a current (speed, direction; steady, or slowly varying by a first-order
Gauss-Markov process) and a disturbance of (v_r, r, psi) around x0. The vehicle starts at
the origin heading along the earth x axis (the intended track) and the full 6-state
system is integrated over the horizon.

**How a batch is integrated.** Samples are taken in *groups* of `group` consecutive
samples, and the groups of a chunk are split across the local devices with
`jax.shard_map` over a 1-D mesh (`NamedSharding`), each device running its groups one
after another, so one device and two give bitwise the same numbers. With the default
method, `Lanes`, every sample of a group has its own Tsit5 step (the lanes integrator),
steps exactly onto every save time, and once its relative state is within the path
radius of a stable equilibrium (a turning circle, or x0 for a straight-line-stable
design) the rest of its path is computed in closed form (`path_tail`: the linearised
relative motion, its heading and position integrated exactly to first order, the
water's displacement added; the path radius keeps what the closed form neglects within
1 % of the position error scale, and tests/test_montecarlo.py finds it within 1e-8 of
stepping on to the horizon). With `OneSystem`
each group is one diffrax system with one max-norm step size (its results depend on the
grouping at the level of the tolerance); a group whose shared solve fails is integrated
again trajectory by trajectory (vmapped, each with its own step control and status).

**Storage.** With `store=PATH` the results are written chunk by chunk into a Zarr store
(`remus_jax._montecarlo._store`), with the full configuration and a checksum per chunk;
a rerun with the same configuration verifies the finished chunks, skips the intact ones
and computes the damaged ones again (saying so), and a store of another configuration
is refused.

**Under control** (`controller=`): each sample is the closed loop of the vehicle and a
heading autopilot or line of sight (`remus_jax._montecarlo._closed_loop`), its statistics
those of the open-loop run and the closed loop's (cross-track error, heading error,
rudder activity and saturation), stored, resumed and verified the same way.
"""


import dataclasses
import functools
import os
import shutil
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from .._current import AbstractCurrent, Current, CurrentPath
from .._equilibria import find_equilibria
from .._errors import ParameterError, StoreError
from .._integrate._field import ModelField
from .._integrate._methods import AbstractBatchMethod, Lanes, check_method
from .._integrate._tails import tails_of
from .._misc import pad_to_multiple
from .._validate import check_count, check_devices, check_memory, check_positive_scalar, check_single
from .._model import compile_checked
from .._sharding import device_map, gather, put
from .._vehicle import Vehicle
from ._closed_loop import (
    SERIES,
    balanced_order,
    check_controller,
    closed_loop_group_solver,
    closed_loop_statistics,
    controller_config,
    device_order,
    field_currents,
    field_statuses,
    field_water_velocity,
)
from ._sampling import (Distribution, GaussMarkov, Rayleigh, Uniform, as_distribution, as_field_variation, as_variation,
                        disturbance_sigma, sample_field, sample_inputs)
from ._statistics import (MonteCarloResult, fields_of, result_from_arrays, save_grid, track_statistics,
                          water_displacement)
from ._store import (
    MonteCarloStore,
    describe_damage,
    format_bytes,
    run_layout,
    sample_bytes,
    segments,
    stored_config,
)

__all__ = ["run_montecarlo", "CONTROL_GROUP"]

#: The default group size of a run under control: with the groups sorted by cross current
#: (`balanced_order`), smaller groups finish sooner (docs/montecarlo.md, "Monte Carlo
#: under control", says what was measured).
CONTROL_GROUP = 512
#: What `water_x`, `water_y` remove in a current field (the run's configuration says so):
#: the water's displacement along the sample's saved track, the current at the vehicle's
#: position integrated by the trapezoid rule over the save times.
WATER_RULE = "along the saved track, trapezoid rule over the save times"


def _current(path, cs, cd, cx, cy, ts):
    if path:
        return CurrentPath(t0=ts[0], dt=ts[1] - ts[0], cx=cx, cy=cy)
    return Current(speed=cs, direction=cd)


def _drift(path, cs, cd, cx, cy, ts):
    """The current's displacement (dx, dy) over the horizon (`AbstractCurrent.displacement`,
    exact: for a path, the integral of its linear interpolation)."""
    return _current(path, cs, cd, cx, cy, ts).displacement(ts[0], ts[-1])


def _solve_group(consts, b, *, method, keep, path, field=False):
    """One group of samples by the run's method (`AbstractBatchMethod.solve` of the model's
    field, `ModelField`, saving the position and heading at the save times): with
    `Lanes` each sample steps onto every save time and a settled sample's path is
    finished in closed form; with `OneSystem` the group shares one step (redone sample by
    sample, inside the same call, if the shared solve fails). `remus_jax._sharding.device_map`
    maps it over the groups. With `field` the samples run in the field (the last
    constant), moved and scaled by their own parameters (the last three columns:
    `field_currents`), and no tails."""
    model, bound, ts, profile_idx, tails = consts[:5]
    g = b[0].shape[0]
    # Groups in multiples of 8 lanes (the lanes integrator's padding), the per-sample
    # currents with them; a repeated sample changes no other sample's steps.
    cols = [pad_to_multiple(x, 8) for x in b]
    y0, cs, cd, cx, cy = cols[:5]
    current = field_currents(consts[5], cs, cd, *cols[5:]) if field else _current(path, cs, cd, cx, cy, ts)
    sol = method.solve(ModelField(model, current), y0, ts[0], ts[-1], None, ts=ts, components=(3, 4, 5), bound=bound,
                       tails=tails)
    final, saved, status = sol.final[:g], sol.saved[:g], sol.status[:g]
    out = track_statistics(ts, saved[..., 0], saved[..., 1], saved[..., 2], final, bound, profile_idx, keep,
                           _drift(path, *b[1:5], ts))
    out["status"] = jnp.where(status == 0, out["status"], status).astype(jnp.int32)
    if field:
        mine = field_currents(consts[5], *b[1:3], *b[5:])
        out["status"] = field_statuses(mine, ts, saved[..., :2], final, out["status"])
        out["series_water"] = field_water_velocity(mine, ts, saved[..., :2])
    return out


@functools.lru_cache(maxsize=None)
def _group_solver(method, keep: int, path: bool, field: bool = False):
    return functools.partial(_solve_group, method=method, keep=keep, path=path, field=field)


def run_montecarlo(
    vehicle: Vehicle,
    thrust,
    samples: int,
    *,
    speed: Distribution | float = Rayleigh(0.5),
    direction: Distribution | float = Uniform(0.0, 360.0),
    disturbance: str = "default",
    variation: GaussMarkov | None = None,
    horizon: float = 300.0,
    corridor: float = 10.0,
    seed: int = 0,
    n_times: int = 301,
    n_profile: int = 31,
    group: int | None = None,
    chunk: int = 8192,
    method: AbstractBatchMethod | str | None = None,
    tails: bool | None = None,
    devices=None,
    store=None,
    progress=None,
    keep_tracks: int = 0,
    controller=None,
    current_field=None,
    field_variation: dict | None = None,
) -> MonteCarloResult:
    """Integrate `samples` vehicles in sampled currents and measure how they keep the track.

    Every sample starts at x0 (relative state (U0, 0, 0)) plus its disturbance, at the
    origin, heading 0 (the intended track is the earth x axis), and is integrated (6
    states, by `method`) over `horizon` seconds, saved at `n_times` times.

    **Arguments:**

    - `vehicle` a single vehicle; `thrust` T (N, > 0); `samples` the number of samples
      (a whole number >= 1).
    - `speed`, `direction` the current's distributions (values: default `Rayleigh(0.5)`
      m/s towards `Uniform(0, 360)` degrees), or a plain number meaning that fixed value
      (`speed=0.5` is `Fixed(0.5)`); `variation` a `GaussMarkov` for a slowly varying
      current, None (default) for a steady one; `disturbance` "default" (normal, `DEFAULT_DISTURBANCE`)
      or "none".
    - `horizon` (s, > 0, default 300) the time integrated; `corridor` (m, > 0, default
      10) the half-width of the corridor about the intended track; `seed` (default 0).
    - `n_times` (>= 3, default 301) save times over the horizon, on which the path
      statistics are taken; `n_profile` (2 .. n_times, default 31) of them kept per
      sample for the deviation profile.
    - `method` the integration method, a value: `remus_jax.Lanes(rtol=1e-8,
      atol=1e-10, max_steps=100_000)` (the default: each sample with its own step,
      stepping onto every save time) or `remus_jax.OneSystem(...)` (each group as one
      system with one max-norm step); `tails` (the linear tails; default: on with `Lanes`): a sample
      whose relative state has settled close enough to a stable equilibrium is finished
      in closed form, its path too (docs/montecarlo.md).
    - `group` (default 2048, and `CONTROL_GROUP` = 512 under control, where the groups
      are sorted by cross current and smaller ones finish sooner: docs/montecarlo.md) the
      samples integrated together (with `OneSystem` they share one step size, and results
      depend on the grouping at the level of the tolerance; with `Lanes` they do not); `chunk` (default 8192) the samples per chunk
      (a multiple of `group`; the unit of storage, resume and progress).
    - `devices` the devices to split each chunk across (default: all devices, those of
      every process after `jax.distributed.initialize`).
    - `store` a folder for a Zarr store (`remus_jax.load_montecarlo` reads it back;
      default None, nothing stored): finished chunks are written as they finish, with
      their checksums, and a rerun resumes, computing again (with a warning, and listed
      in `recomputed_chunks`) any finished chunk whose data are missing, unreadable or
      altered. A store of the same configuration with fewer samples is **extended**: its
      samples are kept (bitwise) and the rest computed, in the groups a fresh run of
      `samples` uses (the store's `extended_from` records the earlier counts); a store
      with more samples, or of another configuration, is refused.
    - `progress(chunks_done, chunks, samples_done)` is called once before the store is
      verified and the first chunk computed, with `(0, chunks, 0)`, then after each chunk
      (a chunk read back from the store counts as done);
      `keep_tracks=K` (0 <= K <= min(group, samples), default 0) keeps the full tracks of
      the first K samples.

    **Returns:** a `MonteCarloResult`: per-sample numpy arrays of shape (samples,), the
    configuration, `resumed_chunks` (how many chunks were read back from the store),
    and `summary()`, `to_xarray()`, `to_dataframe()`.

    **Raises:** `ParameterError` naming the argument for a value of the wrong type or
    out of its domain, and for `samples` whose results would not fit in the memory
    available (every sample's results are held in memory: `sample_bytes` a sample);
    `StoreError` for a store that cannot be used (module `_store`).

    `controller` (default None: no control, the rudder at zero): a
    `remus_jax.HeadingAutopilot` (heading 0) or `remus_jax.LineOfSight` (the path along
    the earth x axis, `LineOfSight()`), the same for every sample, steering each sample's
    rudder (its `max_deflection` and `rate_limit` bound it): the closed loop (9 states)
    is integrated by `Lanes` (the default; no linear tails) or `Vmap`, and the result
    adds the closed-loop statistics (`cross_track_rms`, `rudder_rms`, ...; `summary()`'s
    keys `cross_track_rms`, `cross_track_max`, `rudder_rms_deg`,
    `rudder_total_variation_deg`, `saturation_time_fraction`, `heading_error_rms_deg`,
    `heading_error_max_deg`; docs/montecarlo.md, "Monte Carlo under control"). Its
    results are bitwise those of one device when every device integrates two groups or
    more a chunk (the default does, on up to 8 devices): a device given a single group
    is compiled differently by XLA and differs in the last bits.

    `current_field` (default None): any current (`remus_jax.currents`: a tide, a vortex, a
    gridded field read by `remus_jax.currents.open_current`, ...) that every sample runs
    in, with its Eq. 2 terms, added to the sample's steady uniform current (`speed`,
    `direction`; `speed=0` for the field alone); `field_variation` {parameter:
    distribution or number} moves and scales it per sample (`time_offset` s, `shift_north`,
    `shift_east` m, `scale`; `remus_jax.currents.PerturbedCurrent`): tidal phases, vortex
    positions and strengths, perturbed gridded fields (docs/currents.md, "Monte Carlo and
    the closed loop in a current"). No linear tails, and no `variation`. A sample whose
    path leaves the field's grid or meets land gets the status `Status.left_grid` or
    `Status.land`; its statistics are left out of `summary()` as every failed sample's.
    `water_x`, `water_y` remove the water's displacement along each sample's own track
    (the field and its uniform current at the vehicle's saved positions, integrated by the
    trapezoid rule over the `n_times` save times: `WATER_RULE`), and the result holds
    each sample's draws (`field_time_offset`, `field_shift_north`, `field_shift_east`,
    `field_scale`), stored and checked with the rest.

    The same configuration and `seed` give bitwise the same results, on any number of
    devices, fresh or resumed.
    """
    if group is None:
        group = 2048 if controller is None else CONTROL_GROUP
    check_single(vehicle, "run_montecarlo")
    if not isinstance(thrust, (str, bytes)) and np.ndim(thrust) != 0:
        raise ParameterError("thrust", "run_montecarlo takes one thrust (N), not a batch", np.shape(thrust))
    model = compile_checked(vehicle, check_positive_scalar("thrust", thrust, "must be one number > 0 (N)"))
    n = check_count("samples", samples)
    seed = check_count("seed", seed, None)
    horizon = check_positive_scalar("horizon", horizon, "must be one number > 0 (s)")
    corridor = check_positive_scalar("corridor", corridor, "half-width must be one number > 0 (m)")
    n_times = check_count("n_times", n_times, 3)
    n_profile = check_count("n_profile", n_profile, 2)
    if n_profile > n_times:
        raise ParameterError("n_profile", "must be between 2 and n_times", n_profile)
    group = check_count("group", group)
    rule = f"must be a positive multiple of group ({group})"
    chunk = check_count("chunk", chunk, 1, rule)
    if chunk % group:
        raise ParameterError("chunk", rule, chunk)
    if tails is not None and not isinstance(tails, (bool, np.bool_)):
        raise ParameterError("tails", "must be True, False or None (the method's default)", tails)
    method = check_method(Lanes(max_steps=100_000) if method is None else method)
    if controller is not None:
        controller = check_controller(controller)
        if tails:
            raise ParameterError("tails", "the linear tails are the open loop's attractors: not under control")
        tails = False
    if current_field is not None:
        current_field = check_field(current_field, variation)
        if tails:
            raise ParameterError("tails", "the linear tails are calm water's: not in a current field (its Eq. 2 terms)")
        tails = False
    field_dists = as_field_variation(field_variation)
    if current_field is None and field_variation is not None:
        raise ParameterError("field_variation", "varies a current_field: give one")
    use_tails = method.supports_tails if tails is None else bool(tails)
    if use_tails and not method.supports_tails:
        raise ParameterError("tails", f"linear tails are offered by Lanes only, not {type(method).__name__}")
    rtol, atol, max_steps = method.rtol, method.atol, method.max_steps
    keep_tracks = check_count("keep_tracks", keep_tracks, 0, "must be between 0 and min(group, samples)")
    if keep_tracks > min(group, n):
        raise ParameterError("keep_tracks", "must be between 0 and min(group, samples)", keep_tracks)
    speed = as_distribution(speed, "speed")
    direction = as_distribution(direction, "direction")
    variation = as_variation(variation)
    disturbance_sigma(1.0, disturbance)
    devices = check_devices(devices)
    if store is not None and not isinstance(store, (str, os.PathLike)):
        raise ParameterError("store", "must be a folder's path (str or pathlib.Path), or None", type(store).__name__)
    if progress is not None and not callable(progress):
        raise ParameterError("progress", "must be callable as progress(chunks_done, chunks, samples_done), or None",
                             type(progress).__name__)

    U0 = float(model.U0)
    G, C = run_layout(group, chunk, n)
    keep = int(keep_tracks)
    ts, profile_idx = save_grid(horizon, n_times, n_profile)
    config = {
        "format": "remus_jax.montecarlo/1",
        "vehicle": _vehicle_config(vehicle), "thrust": float(model.thrust), "samples": n, "seed": int(seed),
        "current_speed_dist": speed.to_text(), "current_direction_dist": direction.to_text(),
        "current_variation": "steady" if variation is None else variation.to_text(),
        "disturbance": disturbance, "horizon": float(horizon), "corridor": float(corridor),
        "n_times": int(n_times), "n_profile": int(n_profile), "group": G, "chunk": C, "rtol": float(rtol),
        "atol": float(atol), "max_steps": int(max_steps), "keep_tracks": keep,
        "method": type(method).__name__, "linear_tail": bool(use_tails),
    }
    if controller is not None:
        config["controller"] = controller_config(controller)
    if current_field is not None:
        config["current_field"] = field_config(current_field)
        config["field_variation"] = {k: d.to_text() for k, d in field_dists.items()}
        # What `water_x`, `water_y` remove (a store of the earlier rule, the uniform part's
        # drift alone, is another run).
        config["water_displacement"] = WATER_RULE
    # Before anything is allocated: the results of every sample are held in memory (once:
    # each array is allocated whole and filled chunk by chunk).
    per_sample = sample_bytes(config)
    check_memory("samples", n, per_sample, "samples' results (a MonteCarloResult holds them all)")
    n_chunks = -(-n // C)
    st, done, damaged, kept = None, np.zeros(n_chunks, dtype=bool), np.zeros(n_chunks, dtype=bool), {}
    # Several processes (jax.distributed): every process runs every chunk of the global
    # mesh; process 0 alone opens, verifies and writes the store (on a filesystem all hosts
    # share) and tells the others which chunks are done, which were damaged and which an
    # extension left partly filled.
    writer = jax.process_index() == 0
    if store is not None and writer:
        st = MonteCarloStore.open(store, config, requested=(group, chunk))
        config = st.config  # the stored one: an extended store's history included
    if progress is not None:  # before the store is verified and the first chunk compiled
        progress(0, n_chunks, 0)
    if store is not None:
        if writer:
            damage = st.check()
            if damage:
                warnings.warn(f"{st.path}: {len(damage)} finished chunk(s) damaged, computed again: "
                              f"{describe_damage(damage)}", stacklevel=2)
                st.forget(damage)
            damaged[list(damage)] = True
            done = st._done.copy()
            kept = {j: stop for j, (stop, _) in st.kept.items()}
            _check_disk(st, per_sample)
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            part = np.array(next(iter(kept.items()), (-1, -1)), dtype=np.int64)
            done, damaged, part = map(np.asarray, multihost_utils.broadcast_one_to_all((done, damaged, part)))
            kept = {int(part[0]): int(part[1])} if part[0] >= 0 else {}
            if not writer:  # the history of an extended store, as process 0 wrote it
                config = stored_config(store) or config

    dtype = jnp.result_type(float)
    tails = tails_of(model, find_equilibria(model), rtol=rtol, atol=atol, horizon=float(horizon)) if use_tails else None
    consts = (model, jnp.asarray(100.0 * U0, dtype=dtype), jnp.asarray(ts, dtype=dtype), jnp.asarray(profile_idx),
              None if tails is None else tails.astuple(dtype))
    in_field = current_field is not None
    if controller is None:
        consts = consts + ((current_field,) if in_field else ())
        solver, mesh = device_map(_group_solver(method, keep, variation is not None, in_field), devices)
    else:  # the controller and the rudder's limits join the replicated constants
        consts = consts + (controller, jnp.asarray(vehicle.rudder.max_deflection, dtype=dtype),
                           jnp.asarray(vehicle.rudder.rate_limit, dtype=dtype)) + ((current_field,) if in_field else ())
        solver, mesh = device_map(closed_loop_group_solver(method, keep, variation is not None, in_field), devices)
    consts_rep = put(consts, mesh, split=False)

    def compute(a, b, g):
        """Samples a..b-1 in groups of g from a: their per-sample results and (from 0) the kept tracks."""
        inp = sample_inputs(seed, a, b, speed=speed, direction=direction, U0=U0, disturbance=disturbance,
                            variation=variation, ts=ts)
        m = b - a
        y0 = np.zeros((m, 6))
        y0[:, 0] = U0
        y0[:, 1:3] = inp["disturbance"][:, :2]
        y0[:, 5] = inp["disturbance"][:, 2]
        if variation is None:
            cx = cy = np.zeros((m, 1))
        else:
            cx, cy = inp["path_cx"], inp["path_cy"]
        cols = [y0, inp["current_speed"], inp["current_direction"], cx, cy]
        if in_field:  # each sample's own time offset, shift and scale of the field
            drawn = sample_field(seed, a, b, field_dists)
            cols += [drawn["field_time_offset"], drawn["field_shift"], drawn["field_scale"]]
        # Under control the groups take samples of similar cross currents (`balanced_order`).
        order = None if controller is None else balanced_order(inp, keep if a == 0 else 0)
        if order is not None:
            cols = [c[order] for c in cols]
        # Pad to whole groups, and to a whole number of groups per device, by repeating the
        # last sample: a repeated sample leaves its group's max norm, so its steps, unchanged.
        n_groups = -(-m // g)
        n_groups += (-n_groups) % len(devices)
        cols = [pad_to_multiple(c, n_groups * g).reshape((n_groups, g) + c.shape[1:]) for c in cols]
        if order is not None:  # and the sorted groups dealt out evenly over the devices
            deal = device_order(n_groups, len(devices))
            cols = [c[deal] for c in cols]
        out = gather(solver(consts_rep, put(tuple(cols), mesh, split=True)))
        if order is not None:
            out = {k: v[np.argsort(deal)] for k, v in out.items()}
        res = {k: v.reshape((-1,) + v.shape[2:])[:m] for k, v in out.items() if k != "tracks"}
        if order is not None:  # back into the order of the samples, the signals reduced
            res = {k: v[np.argsort(order)] for k, v in res.items()}
            res.update(closed_loop_statistics(ts, {k: res.pop(k) for k in SERIES}))
        if in_field:  # relative to the water: its displacement along each sample's own track
            water = water_displacement(ts, res.pop("series_water"))
            res["water_x"], res["water_y"] = res["final_x"] - water[:, 0], res["final_y"] - water[:, 1]
            res["field_time_offset"], res["field_scale"] = drawn["field_time_offset"], drawn["field_scale"]
            res["field_shift_north"], res["field_shift_east"] = drawn["field_shift"][:, 0], drawn["field_shift"][:, 1]
        res["current_speed"], res["current_direction"] = inp["current_speed"], inp["current_direction"]
        res["disturbance"] = inp["disturbance"]
        return res, (out["tracks"][0] if a == 0 and keep else None)

    history = segments(config)
    cat, resumed, tracks = None, 0, None
    for j in range(n_chunks):
        a, b = j * C, min((j + 1) * C, n)
        if done[j]:
            resumed += 1
            if progress is not None:
                progress(j + 1, n_chunks, b)
            continue
        # The chunk's samples in the groups of the run that first computed them (an
        # extended store's history), after the samples an extension kept.
        parts, start = [], a
        if j in kept:
            data = st.kept[j][1] if st is not None else None
            if data is not None:
                parts.append({k: v for k, v in data.items() if k != "tracks"})
                tracks = data.get("tracks") if j == 0 else tracks
            start = kept[j]
        for lo, hi, g in history:
            lo, hi = max(lo, start), min(hi, b)
            if lo < hi:
                res, t = compute(lo, hi, g)
                parts.append(res)
                tracks = t if t is not None else tracks
        res = parts[0] if len(parts) == 1 else {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        if st is not None:
            st.write(j, a, b, res, tracks=tracks if j == 0 else None)
        elif store is None:
            if cat is None:  # allocated once (the memory was checked above), filled chunk by chunk
                cat = {k: np.empty((n,) + np.shape(v)[1:], dtype=np.asarray(v).dtype) for k, v in res.items()}
            for k, v in res.items():
                cat[k][a:b] = v
        if progress is not None:
            progress(j + 1, n_chunks, b)
    if store is not None:
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            multihost_utils.sync_global_devices("remus_jax.montecarlo: store written")
            st = st or MonteCarloStore.open_readonly(store)
        cat, tracks, problems = st.read()
        if problems:  # the store changed under this run (another writer, or the disk)
            raise StoreError(st.path, f"chunk(s) changed while this run wrote them: {describe_damage(problems)}; "
                                      "rerun the same command to recompute them")
    else:
        cat = {k: cat[k] for k in fields_of(config)}
    return result_from_arrays(cat, tracks, config, resumed_chunks=resumed,
                              recomputed_chunks=tuple(int(j) for j in np.flatnonzero(damaged)))


def check_field(current, variation):
    """A run's `current_field`: one current (not a batch), with no Gauss-Markov
    `variation` beside it; a `ParameterError` naming `current_field` else."""
    from .._current_batch import batch_of
    from .._current import as_current

    if current is None or not isinstance(current, AbstractCurrent):
        raise ParameterError("current_field", "must be a current (remus_jax.currents: a tide, a vortex, a gridded "
                             "field, ...)", type(current).__name__)
    as_current(current)
    if batch_of(current, "current_field")[2] is not None:
        raise ParameterError("current_field", "must be one field, shared by the samples (field_variation varies it)")
    if variation is not None:
        raise ParameterError("current variation", "a Gauss-Markov current and a current_field are not combined: "
                             "give one or the other")
    return current


def field_config(current) -> dict:
    """The field of a run, for its configuration: its kind, its static fields and a
    checksum of its numbers (a store of another field is another run)."""
    import hashlib

    h = hashlib.sha256()
    for leaf in jax.tree.leaves(current):
        a = np.ascontiguousarray(np.asarray(leaf))
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(a.tobytes())
    static = {k: str(getattr(current, k)) for k in ("edge", "origin", "time_origin", "kind") if hasattr(current, k)}
    return {"type": type(current).__name__, **static, "sha256": h.hexdigest()}


def _check_disk(st, per_sample: int) -> None:
    """Warn when the chunks still to write may not fit on the store's disk (their size
    uncompressed: compression saves a little on these numbers)."""
    need = (st.geometry["n"] - st.done_samples) * per_sample
    try:
        free = shutil.disk_usage(st.path).free
    except OSError:
        return
    if need > free:
        warnings.warn(f"{st.path}: the samples still to compute may need up to {format_bytes(need)} of disk "
                      f"(uncompressed), more than the {format_bytes(free)} free there; a write that fails stops the "
                      "run with the finished chunks kept (a rerun resumes)", stacklevel=3)


def _vehicle_config(vehicle: Vehicle) -> dict:
    """The vehicle as plain floats (hull and rudder fields), for the run's configuration."""
    return {part: {f.name: float(getattr(getattr(vehicle, part), f.name))
                   for f in dataclasses.fields(getattr(vehicle, part))} for part in ("hull", "rudder")}
