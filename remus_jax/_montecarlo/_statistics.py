"""Path-keeping statistics of a Monte Carlo run: per-sample reductions of the saved
track (computed inside the compiled run) and the run's summary with confidence intervals."""

from __future__ import annotations

import json
import math

import jax.numpy as jnp
import numpy as np

from .._integrate._status import INTEGRATION_CODES, final_status
from .._results import Record, result_field
from .._status import Status, status_counts

__all__ = ["MonteCarloResult", "track_statistics", "FIELDS", "FIELD_INFO", "TRACKS_INFO", "COORD_INFO", "save_grid",
           "result_from_arrays", "CONTROL_FIELDS", "CONTROL_FIELD_INFO", "fields_of",
           "FIELD_DRAW_INFO", "FIELD_DRAWS", "water_displacement", "trapezoid_weights"]

#: The per-sample arrays of a run (and of its store).
FIELDS = ("final_x", "final_y", "water_x", "water_y", "heading_change", "line_deviation", "cross_track", "status",
          "current_speed", "current_direction", "disturbance", "profile_xy")

#: Each per-sample array's dimensions, units and long name: the store's metadata and
#: `MonteCarloResult.to_xarray`'s, from this one table. Angles are stored in radians.
FIELD_INFO = {
    "final_x": (("sample",), "m", "final position x (earth frame, along the intended track)"),
    "final_y": (("sample",), "m", "final position y (earth frame, across the intended track)"),
    "water_x": (("sample",), "m", "final position x relative to the water (the current's drift removed)"),
    "water_y": (("sample",), "m", "final position y relative to the water (the current's drift removed)"),
    "heading_change": (("sample",), "rad", "heading change over the horizon"),
    "line_deviation": (("sample",), "m", "largest distance of the track from its best straight line "
                       "(for a circling track: the loops' size, not a departure from a course)"),
    "cross_track": (("sample",), "m", "largest distance |y| from the intended track"),
    "status": (("sample",), "1", "solver status (0 success; remus_jax.Status)"),
    "current_speed": (("sample",), "m/s", "current speed (the initial value for a varying current)"),
    "current_direction": (("sample",), "rad",
                          "current direction, towards which the water flows, from the earth x axis"),
    "disturbance": (("sample", "disturbance_component"), "m/s, rad/s, rad",
                    "initial disturbance (dv_r m/s, dr rad/s, dpsi rad) around x0"),
    "profile_xy": (("sample", "profile_time", "position_component"), "m", "earth-frame position at the profile times"),
}
TRACKS_INFO = (("tracked_sample", "time", "position_component"), "m", "earth-frame track of the first samples")
#: The coordinates: values of a dimension (labels where they are names).
COORD_INFO = {"time": ("s", "save time"), "profile_time": ("s", "profile time"),
              "disturbance_component": ("v_r", "r", "psi"), "position_component": ("x", "y")}
QUANTILES = (0.05, 0.5, 0.95)
#: A sample *circles* when its heading turned through at least this many full turns over
#: the horizon: its track is a train of loops (a turning circle, drifting with the water).
CIRCLING_TURNS = 1.0

#: The per-sample arrays a run under control adds (`run_montecarlo(..., controller=...)`;
#: `remus_jax._montecarlo._closed_loop`), each over the run's save times; angles in radians.
CONTROL_FIELD_INFO = {
    "cross_track_rms": (("sample",), "m", "RMS cross-track error over the horizon (trapezoid rule on the save times)"),
    "heading_error_rms": (("sample",), "rad", "RMS heading error wrap(psi - psi_d) over the horizon"),
    "heading_error_max": (("sample",), "rad", "largest |heading error| at the save times"),
    "rudder_rms": (("sample",), "rad", "RMS rudder angle over the horizon"),
    "rudder_total_variation": (("sample",), "rad", "total variation of the rudder angle over the save times"),
    "saturation_fraction": (("sample",), "1", "fraction of the horizon with the rudder command at the maximum "
                            "deflection"),
    "profile_rudder": (("sample", "profile_time"), "rad", "rudder angle at the profile times"),
}
CONTROL_FIELDS = tuple(CONTROL_FIELD_INFO)

#: The per-sample draws a run in a current field adds (`run_montecarlo(...,
#: current_field=...)`: each sample's `PerturbedCurrent` of the field, drawn from
#: `field_variation`), so that a stored run says what field each sample met.
FIELD_DRAW_INFO = {
    "field_time_offset": (("sample",), "s", "time offset of the field (the field's time at the sample's t = 0)"),
    "field_shift_north": (("sample",), "m", "shift of the field north"),
    "field_shift_east": (("sample",), "m", "shift of the field east"),
    "field_scale": (("sample",), "1", "scale of the field's velocity (no unit)"),
}
FIELD_DRAWS = tuple(FIELD_DRAW_INFO)


def fields_of(config: dict) -> tuple:
    """The per-sample arrays of a run of `config` (and of its store): `FIELDS`,
    `CONTROL_FIELDS` for a run under control, and `FIELD_DRAWS` for a run in a current
    field."""
    return (FIELDS + (CONTROL_FIELDS if config.get("controller") else ())
            + (FIELD_DRAWS if config.get("current_field") else ()))


class MonteCarloResult(Record):
    """Per-sample statistics of a Monte Carlo run (arrays of shape (n,)) and their summary.

    `final_x`, `final_y` (m) the final earth-frame position (every sample starts at the
    origin); `water_x`, `water_y` (m) the final position relative to the water: the final
    position less the current's drift over the horizon (the integral of its velocity),
    where the vehicle would be in still water; `heading_change` (rad); `line_deviation`
    the largest distance (m) of the track from its best straight line (total least
    squares): small for a track that runs straight; for a *circling* track (`circling`:
    it turned through a full turn or more, `turns` of them) it is the size of its loops
    (about the turning radius, the loops strung along the current's drift), not a
    departure from a course;
    `cross_track` the largest |y| (m), the drift from the intended track (the earth x
    axis); both taken over the `n_times` save times of the run; `in_corridor` whether |y|
    stayed within the corridor half-width; `status` (`remus_jax.Status` codes); the
    samples `current_speed` (m/s, the initial value for a varying current),
    `current_direction` (rad) and `disturbance` (n, 3); `profile_ts` (P,) and
    `profile_xy` (n, P, 2), the earth-frame position of every sample at P times (for
    deviation against time); with `keep_tracks=K`, `tracks` (K, n_times, 2) the positions
    of the first K samples on `ts`. `config` is the run's full configuration (an
    extended store's adds `extended_from`, the sample counts it held before);
    `resumed_chunks` the *number* of chunks read back from the store instead of computed
    (an int, as the CLI's JSON key `resumed_chunks`; every chunk for `load_montecarlo`);
    `recomputed_chunks` the indices of the chunks a store held finished but damaged
    (missing, unreadable or altered data), computed again.

    Under control (`run_montecarlo(..., controller=...)`; else None): `controller` the
    controller's configuration (a dict), `cross_track_rms` (m), `heading_error_rms` and
    `heading_error_max` (rad), `rudder_rms` and `rudder_total_variation` (rad),
    `saturation_fraction` (the fraction of the horizon with the rudder command at the
    maximum deflection), each over the save times (`CONTROL_FIELD_INFO`), and
    `profile_rudder` (n, P) the rudder angle at the profile times.

    In a current field (`run_montecarlo(..., current_field=...)`; else None): each
    sample's draws of `field_variation`, `field_time_offset` (s), `field_shift_north`,
    `field_shift_east` (m) and `field_scale` (no unit) (`FIELD_DRAW_INFO`); `water_x`,
    `water_y` are then the final position less the water's displacement along the
    sample's own saved track (`water_displacement`: the current at the vehicle's position,
    integrated by the trapezoid rule over the save times; docs/currents.md, "Monte Carlo
    and the closed loop in a current").
    """

    final_x: np.ndarray
    final_y: np.ndarray
    water_x: np.ndarray
    water_y: np.ndarray
    heading_change: np.ndarray
    line_deviation: np.ndarray
    cross_track: np.ndarray
    in_corridor: np.ndarray
    status: np.ndarray = result_field(status=True)
    current_speed: np.ndarray
    current_direction: np.ndarray
    corridor: float
    horizon: float
    disturbance: np.ndarray | None = None
    profile_ts: np.ndarray | None = None
    profile_xy: np.ndarray | None = None
    ts: np.ndarray | None = None
    tracks: np.ndarray | None = None
    config: dict | None = None
    resumed_chunks: int = 0
    recomputed_chunks: tuple = ()
    controller: dict | None = None
    cross_track_rms: np.ndarray | None = None
    heading_error_rms: np.ndarray | None = None
    heading_error_max: np.ndarray | None = None
    rudder_rms: np.ndarray | None = None
    rudder_total_variation: np.ndarray | None = None
    saturation_fraction: np.ndarray | None = None
    profile_rudder: np.ndarray | None = None
    field_time_offset: np.ndarray | None = None
    field_shift_north: np.ndarray | None = None
    field_shift_east: np.ndarray | None = None
    field_scale: np.ndarray | None = None

    @property
    def distance_from_start(self) -> np.ndarray:
        """The final distance (m) from the start (the origin), per sample."""
        return np.hypot(self.final_x, self.final_y)

    @property
    def turns(self) -> np.ndarray:
        """The full turns of the heading over the horizon, |heading_change| / 2 pi, per sample."""
        return np.abs(np.asarray(self.heading_change, dtype=float)) / (2.0 * math.pi)

    @property
    def circling(self) -> np.ndarray:
        """Whether each sample circled: its heading turned through `CIRCLING_TURNS` (one)
        full turn or more over the horizon (its `line_deviation` is then the loops' size)."""
        return self.turns >= CIRCLING_TURNS

    @property
    def water_distance(self) -> np.ndarray:
        """The final distance (m) from the start relative to the water (the current's
        drift removed), per sample."""
        return np.hypot(self.water_x, self.water_y)

    def summary(self) -> dict:
        """Means with 95 % confidence intervals (normal approximation) over successful samples.

        **Returns:** a JSON-able dict: `samples`, `failed`, `status_counts`, `horizon`,
        `corridor_half_width`; `mean_final_position` [x, y] (m), the vector mean of the
        final positions (endpoints in every direction cancel in it: it is not a typical
        distance); `distance_from_start` and `water_distance` (the distance from the
        start relative to the water), each `{"mean", "ci95", "quantiles"}` with the 5, 50
        and 95 % quantiles; `mean_water_position` [x, y]; and `{"mean", "ci95"}` of
        `final_x`, `final_y`, `heading_change`, `line_deviation`, `cross_track` and
        `corridor_fraction` (the fraction of samples that stayed within the corridor).
        Circling: `circling_fraction` `{"mean", "ci95"}` (the fraction of samples that
        turned through a full turn or more), `turns` `{"mean", "ci95", "quantiles"}` (full
        turns of the heading), and `line_deviation_not_circling` `{"mean", "ci95",
        "samples"}` over the samples that did not circle (None where every sample
        circled): `line_deviation` over all samples mixes straight runs with the loops'
        size of circling ones.
        Under control also `controller`, `cross_track_rms` and `cross_track_max` (m; the
        latter the same numbers as `cross_track`, with its largest value over the samples,
        `max`), `rudder_rms_deg`, `rudder_total_variation_deg`, `saturation_time_fraction`,
        `heading_error_rms_deg` and `heading_error_max_deg`, each `{"mean", "ci95",
        "quantiles"}` (docs/montecarlo.md, "Monte Carlo under control"). The intervals of
        the three fractions are clipped to [0, 1].
        """
        ok = self.status == 0

        def stat(x, quantiles=(), keep=ok, fraction=False):
            x = np.asarray(x, dtype=float)[keep]
            n = int(np.sum(keep))
            if n == 0:
                out = {"mean": None, "ci95": None}
                return {**out, "quantiles": {str(q): None for q in quantiles}} if quantiles else out
            half = 1.96 * float(np.std(x, ddof=1)) / math.sqrt(n) if n > 1 else float("inf")
            m = float(np.mean(x))
            lo, hi = m - half, m + half
            if fraction:  # a fraction's interval within [0, 1]
                lo, hi = max(lo, 0.0), min(hi, 1.0)
            out = {"mean": m, "ci95": [lo, hi]}
            if quantiles:
                out["quantiles"] = {str(q): float(np.quantile(x, q)) for q in quantiles}
            return out

        out = {
            "samples": int(len(self.status)),
            "failed": int(np.sum(~ok)),
            "status_counts": status_counts(self.status),
            "horizon": self.horizon,
            "corridor_half_width": self.corridor,
            "mean_final_position": [stat(self.final_x)["mean"], stat(self.final_y)["mean"]],
            "distance_from_start": stat(self.distance_from_start, QUANTILES),
            "water_distance": stat(self.water_distance, QUANTILES),
            "mean_water_position": [stat(self.water_x)["mean"], stat(self.water_y)["mean"]],
            "final_x": stat(self.final_x),
            "final_y": stat(self.final_y),
            "heading_change": stat(self.heading_change),
            "line_deviation": stat(self.line_deviation),
            "cross_track": stat(self.cross_track),
            "corridor_fraction": stat(self.in_corridor, fraction=True),
            "circling_fraction": stat(self.circling, fraction=True),
            "turns": stat(self.turns, QUANTILES),
            "line_deviation_not_circling": {**stat(self.line_deviation, keep=ok & ~self.circling),
                                            "samples": int(np.sum(ok & ~self.circling))},
        }
        if self.controller is not None:
            out.update(self._control_summary(stat, ok))
        return out

    def _control_summary(self, stat, ok) -> dict:
        """The closed-loop statistics of `summary` (degrees where the key says so)."""
        deg = np.degrees
        worst = np.asarray(self.cross_track, dtype=float)[ok]
        return {
            "controller": self.controller,
            "cross_track_rms": stat(self.cross_track_rms, QUANTILES),
            "cross_track_max": {**stat(self.cross_track, QUANTILES), "max": float(np.max(worst)) if worst.size else None},
            "rudder_rms_deg": stat(deg(self.rudder_rms), QUANTILES),
            "rudder_total_variation_deg": stat(deg(self.rudder_total_variation), QUANTILES),
            "saturation_time_fraction": stat(self.saturation_fraction, QUANTILES, fraction=True),
            "heading_error_rms_deg": stat(deg(self.heading_error_rms), QUANTILES),
            "heading_error_max_deg": stat(deg(self.heading_error_max), QUANTILES),
        }

    def rudder_profile(self, quantiles=(0.05, 0.5, 0.95)) -> dict:
        """|rudder angle(t)| (degrees) over the successful samples of a run under control,
        at `profile_ts`: its mean, the given quantiles and the largest value at each time
        (NaN at every time where no sample succeeded)."""
        if self.profile_rudder is None:
            raise ValueError("rudder_profile: a run under control only (run_montecarlo(..., controller=...))")
        d = _or_nan(np.degrees(np.abs(self.profile_rudder[self.status == 0])))
        return {"t": self.profile_ts.tolist(), "mean": np.mean(d, axis=0).tolist(), "max": np.max(d, axis=0).tolist(),
                "quantiles": {str(q): np.quantile(d, q, axis=0).tolist() for q in quantiles}}

    def deviation_profile(self, quantiles=(0.05, 0.5, 0.95)) -> dict:
        """|y(t)|, the distance from the intended track, over the successful samples at
        `profile_ts`: its mean and the given quantiles at each time (NaN at every time
        where no sample succeeded)."""
        ok = self.status == 0
        y = _or_nan(np.abs(self.profile_xy[ok, :, 1]))
        return {"t": self.profile_ts.tolist(), "mean": np.mean(y, axis=0).tolist(),
                "quantiles": {str(q): np.quantile(y, q, axis=0).tolist() for q in quantiles}}

    def _columns(self) -> dict:
        """The scalar per-sample fields, the derived distances and the disturbance's components."""
        cols = {k: getattr(self, k) for k in FIELDS + CONTROL_FIELDS + FIELD_DRAWS
                if getattr(self, k) is not None and np.ndim(getattr(self, k)) == 1}
        cols["distance_from_start"], cols["water_distance"] = self.distance_from_start, self.water_distance
        cols["turns"], cols["circling"] = self.turns, self.circling
        cols["in_corridor"] = np.asarray(self.in_corridor, dtype=bool)
        if self.disturbance is not None:
            for i, c in enumerate(COORD_INFO["disturbance_component"]):
                cols[f"disturbance_{c}"] = self.disturbance[:, i]
        return cols

    def _units(self) -> dict:
        units = {k: (u, name) for k, (_, u, name) in {**FIELD_INFO, **CONTROL_FIELD_INFO, **FIELD_DRAW_INFO}.items()}
        units["distance_from_start"] = ("m", "final distance from the start")
        units["water_distance"] = ("m", "final distance from the start relative to the water (drift removed)")
        units["in_corridor"] = ("1", "whether |y| stayed within the corridor half-width")
        units["turns"] = ("1", "full turns of the heading over the horizon, |heading_change| / 2 pi")
        units["circling"] = ("1", "whether the heading turned through a full turn or more (a track of loops)")
        for c, u in zip(COORD_INFO["disturbance_component"], ("m/s", "rad/s", "rad")):
            units[f"disturbance_{c}"] = (u, f"initial disturbance d{c}")
        return units

    def to_dataframe(self):
        """One row per sample (index `sample`) of the scalar fields: the final position,
        relative to the earth and to the water, the distances from the start, the
        deviations, `in_corridor`, `status`, the sampled current and the disturbance's
        components (`disturbance_v_r`, `disturbance_r`, `disturbance_psi`). Units and
        long names are in `df.attrs["units"]`, the run's configuration in
        `df.attrs["config"]`. Needs pandas (a dependency of remus_jax).

        **Returns:** a `pandas.DataFrame`; an `ImportError` saying what to install when
        pandas is missing.
        """
        pd = _labelled("pandas", "to_dataframe")

        cols = self._columns()
        df = pd.DataFrame(cols, index=pd.RangeIndex(len(self.status), name="sample"))
        df.attrs["units"] = {k: u for k, (u, _) in self._units().items() if k in cols}
        df.attrs["config"] = self.config
        return df

    def to_xarray(self):
        """The run as a labelled `xarray.Dataset`: dimensions `sample`, `time`,
        `profile_time`, `tracked_sample`, `disturbance_component` (v_r, r, psi) and
        `position_component` (x, y), with coordinates; every variable with `units` and
        `long_name` (angles in radians); the derived distances and `in_corridor`; the
        run's configuration as attributes (flat: `seed`, `vehicle.hull.Yvv` and so on;
        its `format` as `config_format`; netCDF's attribute types only, so a flag is 1 or 0
        and an absent value the text "none"), so `to_netcdf` works with every engine. Needs xarray (a dependency of remus_jax).

        **Returns:** an `xarray.Dataset`; an `ImportError` saying what to install when
        xarray is missing.
        """
        xr = _labelled("xarray", "to_xarray")

        units = self._units()
        data = {}
        for k, v in self._columns().items():
            if not k.startswith("disturbance_"):
                data[k] = (("sample",), np.asarray(v), {"units": units[k][0], "long_name": units[k][1]})
        for k in ("disturbance", "profile_xy", "profile_rudder"):
            if getattr(self, k) is not None:
                dims, u, name = {**FIELD_INFO, **CONTROL_FIELD_INFO}[k]
                data[k] = (dims, np.asarray(getattr(self, k)), {"units": u, "long_name": name})
        if self.tracks is not None:
            dims, u, name = TRACKS_INFO
            data["tracks"] = (dims, np.asarray(self.tracks), {"units": u, "long_name": name})
        # a run in a current field adds the grid's statuses (docs/currents.md)
        codes = INTEGRATION_CODES + ((Status.left_grid, Status.land) if (self.config or {}).get("current_field")
                                     else ())
        data["status"][2].update(flag_values=[int(s) for s in codes], flag_meanings=" ".join(s.name for s in codes))
        coords = {"sample": np.arange(len(self.status)),
                  "disturbance_component": list(COORD_INFO["disturbance_component"]),
                  "position_component": list(COORD_INFO["position_component"])}
        for k, values in (("time", self.ts), ("profile_time", self.profile_ts)):
            if values is not None:
                coords[k] = ((k,), np.asarray(values), {"units": COORD_INFO[k][0], "long_name": COORD_INFO[k][1]})
        if self.tracks is not None:
            coords["tracked_sample"] = np.arange(len(self.tracks))
        attrs = {"title": "remus_jax Monte Carlo of ocean currents", "corridor": self.corridor, "horizon": self.horizon}
        attrs.update({("config_format" if k == "format" else k): v for k, v in _flatten(self.config or {}).items()})
        return xr.Dataset(data, coords=coords, attrs=attrs)


def _labelled(module: str, method: str):
    """`module` (xarray or pandas), imported now (never by `import remus_jax`: they take
    a second to import); a clear `ImportError` saying what to install if it is missing."""
    import importlib

    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        raise ImportError(f"MonteCarloResult.{method}() needs {module}, which is not installed here ({e}): "
                          f'pip install "remus_jax[labelled]" (or pip install {module}); remus_jax installs it '
                          "by default, so it was left out (pip --no-deps?) or removed") from e


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f"{prefix}{k}."))
        elif isinstance(v, (list, tuple)):  # (an extended store's history): JSON text, which netCDF holds
            out[f"{prefix}{k}"] = json.dumps(v)
        elif isinstance(v, (bool, np.bool_)):  # netCDF attributes are strings and numbers: 1 or 0
            out[f"{prefix}{k}"] = int(v)
        elif v is None:  # (netCDF has no null)
            out[f"{prefix}{k}"] = "none"
        else:
            out[f"{prefix}{k}"] = v
    return out


def save_grid(horizon: float, n_times: int, n_profile: int):
    """The save times `ts` of a run and the indices of its profile times in them."""
    ts = np.linspace(0.0, float(horizon), int(n_times))
    profile_idx = np.unique(np.round(np.linspace(0, len(ts) - 1, int(n_profile))).astype(np.int32))
    return ts, profile_idx


def result_from_arrays(cat: dict, tracks, config: dict, *, resumed_chunks: int = 0,
                       recomputed_chunks=()) -> MonteCarloResult:
    """A `MonteCarloResult` from the per-sample arrays `cat` (`FIELDS`) of a run of `config`."""
    ts, profile_idx = save_grid(config["horizon"], config["n_times"], config["n_profile"])
    corridor = float(config["corridor"])
    return MonteCarloResult(
        **{k: cat[k] for k in FIELDS if k not in ("disturbance", "profile_xy")},
        in_corridor=cat["cross_track"] <= corridor, corridor=corridor, horizon=float(config["horizon"]),
        disturbance=cat["disturbance"], profile_ts=ts[profile_idx], profile_xy=cat["profile_xy"], ts=ts,
        tracks=tracks if config["keep_tracks"] else None, config=config, resumed_chunks=int(resumed_chunks),
        recomputed_chunks=tuple(recomputed_chunks),
        **({"controller": config["controller"], **{k: cat[k] for k in CONTROL_FIELDS}} if config.get("controller")
           else {}),
        **({k: cat[k] for k in FIELD_DRAWS} if config.get("current_field") else {}),
    )


def track_statistics(ts, x, y, psi, final, bound, profile_idx, keep, drift):
    """Per-sample statistics from the saved positions x, y and headings psi (G, n_t) and
    the current's drift (dx, dy) (each (G,)) over the horizon."""
    xy = jnp.stack([x, y], axis=-1)
    centred = xy - jnp.mean(xy, axis=1, keepdims=True)
    cov = jnp.einsum("gti,gtj->gij", centred, centred)
    _, vecs = jnp.linalg.eigh(cov)
    normal = vecs[:, :, 0]  # the direction of least spread: normal to the best straight line
    line_dev = jnp.max(jnp.abs(jnp.einsum("gti,gi->gt", centred, normal)), axis=1)
    # The integration's own status of the final states; a track that is not finite makes
    # its sample non-finite, as a final state would.
    track_finite = jnp.all(jnp.isfinite(xy), axis=(1, 2))
    status = final_status(jnp.where(track_finite[:, None], final, jnp.nan), bound)
    return {
        "final_x": x[:, -1], "final_y": y[:, -1], "water_x": x[:, -1] - drift[0], "water_y": y[:, -1] - drift[1],
        "heading_change": psi[:, -1] - psi[:, 0],
        "line_deviation": line_dev, "cross_track": jnp.max(jnp.abs(y), axis=1), "status": status,
        "profile_xy": xy[:, profile_idx], "tracks": xy[:keep],
    }




def water_displacement(ts, velocity) -> np.ndarray:
    """The water's displacement along each sample's saved track, (n, 2) (m): the current's
    earth-frame velocity at the vehicle's saved positions `velocity` (n, m, 2) (m/s, at
    the save times `ts` (m,)) integrated by the trapezoid rule (docs/currents.md, "Monte
    Carlo and the closed loop in a current"). Exact for a steady uniform current (to
    rounding); else its error is about horizon dt^2 / 12 times the second time derivative
    of the current met along the track.

    On the host, in numpy, as `closed_loop_statistics` reduces its series: the sums are
    then bitwise those of any device count.

    **Arguments:** `ts` the save times (s); `velocity` (n, m, 2) the velocities there.

    **Returns:** (n, 2) numpy array (north, east) (m); NaN where a velocity is (a track
    that left a refusing grid)."""
    return np.einsum("t,ntk->nk", trapezoid_weights(ts), np.asarray(velocity, dtype=float))


def trapezoid_weights(ts) -> np.ndarray:
    """The trapezoid rule's weights on the save times `ts` (m,) (s): sum(w f) integrates f."""
    dt = np.diff(np.asarray(ts, dtype=float))
    return np.concatenate([dt[:1], dt[1:] + dt[:-1], dt[-1:]]) / 2.0


def _or_nan(a):
    """The (samples, times) profile `a`, or one row of NaN where it holds no sample (a run
    whose samples all failed: its profiles are not computed, not an error)."""
    return a if a.shape[0] else np.full((1,) + a.shape[1:], np.nan)
