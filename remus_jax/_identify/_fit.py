"""System identification from logged runs: total coefficients, a steady current, a heading
bias and the segments' initial states fitted to navigation data by multiple shooting
(docs/identification.md, "Method").

Every segment of every run is integrated with the model's one vector field
(`remus_jax.rates`, through diffrax) from its own free initial state, with the logged
rudder angle as the input (piecewise linear between the samples; the integrator steps onto
every sample, the input's kinks). The residuals are the predicted measurements less the
logged ones, each divided by its channel's noise, and the continuity of the segments, the
end of one less the start of the next, weighted heavily. Levenberg-Marquardt
(optimistix's steps, written out so that a batch's fits share one loop) minimises their sum
of squares with the Jacobian by forward-mode AD through the integration, the normal
equations summed segment by segment. The parameters enter scaled: a coefficient as a fraction of its start
value, the current in units of 0.1 m/s, the heading bias in degrees, a state component
in units of its channel's noise.
"""

import dataclasses
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from typing import ClassVar

from .._current import AbstractCurrent, CalmWater, as_current, stack_horizontal, as_position
from .._errors import ParameterError
from .._fields import vector_field
from .._integrate._lanes import tsit5_step
from .._integrate._methods import kink_step_controller
from .._integrate._status import from_diffrax
from .._misc import pad_to_multiple
from .._model import compile_checked
from .._results import Result, result_field
from .._status import Status
from .._validate import (check_count, check_deflection, check_devices, check_positive_scalar, check_single,
                         check_steady_current, check_tolerances)
from .._vehicle import DEFAULT_SPEED, HYDRO_FIELDS, Vehicle
from . import _fit6
from ._data import Run, as_runs

__all__ = ["Identification", "identify", "prepare", "residuals", "residuals_and_jacobian", "n_identified",
           "DEFAULT_NOISE", "CHANNELS", "BATCH_GROUP", "FITTABLE", "GAIN", "STEP", "coefficient", "substeps_for"]

#: The rudder's gain: Yuudr = rho cLa Sfin, the lift per u|u| dr (kg/m per rad; Nuudr =
#: Yuudr xfin follows with the arm; docs/theory.md, "Rudder deflection").
GAIN = "Yuudr"
#: The coefficients a fit may name: the totals of Table 5/6 and the rudder's gain.
FITTABLE = HYDRO_FIELDS + (GAIN,)

#: The measured channels, in the order of the residuals: position (m), heading (rad),
#: body-frame velocity over ground (m/s), yaw rate (rad/s).
CHANNELS = ("x", "y", "psi", "u", "v", "r")
#: A REMUS's navigation accuracy, one standard deviation per channel (SI units): position
#: 0.05 m, heading 0.2 deg, DVL 0.01 m/s, yaw rate 0.2 deg/s.
DEFAULT_NOISE = dict(x=0.05, y=0.05, psi=math.radians(0.2), u=0.01, v=0.01, r=math.radians(0.2))
#: The state (u_r, v_r, r, x, y, psi) component by component: the channel whose noise
#: scales it.
_STATE_CHANNELS = ("u", "v", "r", "x", "y", "psi")
#: The continuity residuals' weight relative to a measurement's: the segments join to
#: 1/1000 of a channel's noise, so the fit is that of one trajectory per run.
CONTINUITY_WEIGHT = 1e3
#: The scale of the current's components (m/s) and of the heading bias (rad).
CURRENT_SCALE = 0.1
BIAS_SCALE = math.radians(1.0)
#: A combination of the scaled parameters whose standard error exceeds this is flagged
#: as not identifiable (0.1: 10 % of a coefficient, 0.01 m/s of current, 0.1 deg of bias).
IDENTIFIABLE = 0.1


class Identification(Result):
    """What `remus_jax.identify` found (docs/identification.md, "The result"): one fit,
    or a batch of fits (`identify(..., batch=True)`), whose array fields then carry the
    batch's leading axis and whose item `result[i]` is fit i.

    **Arguments** (its fields): `fit` the coefficients fitted (their names); `value`,
    `std`, `start` (n_fit,) their total values (Table 5/6 units), standard errors
    (Gauss-Newton covariance scaled by the residual variance) and start values;
    `current_velocity` (2,) the fitted steady current's earth-frame velocity (m/s) and
    `current_covariance` (2, 2) its covariance, or None (no current fitted);
    `heading_bias` (rad) and `heading_bias_std`, or None; `parameters` the names of the
    identified parameters (the coefficients, then `current_x`, `current_y`,
    `heading_bias` where fitted), over which `correlation` (their correlation matrix),
    `singular_values` (of the weighted Jacobian in the scaled parameters, the segments'
    states eliminated) and `condition_number` (the largest over the smallest) are given;
    `residual_rms` (6,) the RMS of the residuals per channel in `channels` (x, y m, psi
    rad, u, v m/s, r rad/s; NaN for a channel no run logs); `channels` the measured
    channels: `CHANNELS`, or a 6-DOF fit's 12 (`_fit6.CHANNELS6`, docs/identification.md,
    "The vertical plane (6-DOF)"), which then replace the 6 in the shapes here;
    `noise_scale` the residuals' RMS in units of the stated noise (about 1 when the noise was stated right);
    `n_measurements`, `n_segments`, `iterations`; `status` a `remus_jax.Status` code
    (`success`, `not_converged`, or the integration's); `warnings` sentences naming what
    the data do not determine, and what was repaired in them (of a batch: one tuple per
    fit); `vehicle` the fitted `Vehicle` (its hull shares changed by the fitted changes
    of the totals, the rudder kept); `states` (K, 6) the segments' fitted initial
    states; `times` (K, W), `measured` and `predicted` (K, W, 6) and `logged` (K, W, 6)
    the samples of each segment (padded to one width W), the logged and the fitted
    model's measurements in `CHANNELS` order, and where a sample is logged (the figure
    of `remus-jax identify --out`). The fits of a batch are padded to one K and W:
    `n_segments` of the K segments are the fit's, and `logged` marks its samples.
    """

    fit: tuple = result_field(None, static=True)
    value: Any = result_field(None)
    std: Any = result_field(None)
    start: Any = result_field(None)
    current_velocity: Any = result_field(None)
    current_covariance: Any = result_field(None)
    heading_bias: Any = result_field(None)
    heading_bias_std: Any = result_field(None)
    parameters: tuple = result_field(None, static=True)
    correlation: Any = result_field(None)
    singular_values: Any = result_field(None)
    condition_number: Any = result_field(None)
    residual_rms: Any = result_field(None)
    noise_scale: Any = result_field(None)
    n_measurements: Any = result_field(None)
    n_segments: Any = result_field(None)
    iterations: Any = result_field(None)
    status: Any = result_field(None)
    warnings: tuple = result_field(None, static=True)
    vehicle: Vehicle = result_field(None)
    states: Any = result_field(None)
    times: Any = result_field(None)
    measured: Any = result_field(None)
    predicted: Any = result_field(None)
    logged: Any = result_field(None)
    channels: tuple = result_field(None, static=True, default=CHANNELS)

    def __getitem__(self, index):
        """Fit `index` of a batch (or a sub-batch), its warnings with it."""
        item = super().__getitem__(index)
        picked = np.arange(len(self))[index]
        warnings = self.warnings[int(picked)] if np.ndim(picked) == 0 else tuple(self.warnings[i] for i in picked)
        return dataclasses.replace(item, warnings=warnings)

    @property
    def converged(self):
        """Whether the fit ended as asked (`status` is `success`); of a batch, a boolean
        array, fit by fit."""
        ok = np.asarray(self.status) == Status.success
        return bool(ok) if ok.ndim == 0 else ok

    @property
    def coefficients(self) -> dict:
        """`{name: {"value", "std", "start"}}` of the fitted coefficients (floats; of one
        fit: index a batch first)."""
        self.check_single()
        return {k: {"value": float(v), "std": float(s), "start": float(s0)}
                for k, v, s, s0 in zip(self.fit, self.value, self.std, self.start)}

    @property
    def current(self) -> dict | None:
        """The fitted current: `speed` (m/s), `direction_deg` (towards which the water
        flows, from the x axis), their standard errors `speed_std`, `direction_std_deg`
        (first order); None where no current was fitted (of one fit: index a batch
        first)."""
        self.check_single()
        if self.current_velocity is None:
            return None
        c = np.asarray(self.current_velocity, dtype=float)
        cov = np.asarray(self.current_covariance, dtype=float)
        speed = float(np.hypot(*c))
        g_speed = c / speed if speed > 0 else np.zeros(2)
        g_dir = np.array([-c[1], c[0]]) / speed**2 if speed > 0 else np.zeros(2)
        return {"speed": speed, "direction_deg": math.degrees(math.atan2(c[1], c[0])),
                "speed_std": float(np.sqrt(g_speed @ cov @ g_speed)),
                "direction_std_deg": math.degrees(float(np.sqrt(g_dir @ cov @ g_dir))) if speed > 0 else None}

    def _item_dict(self) -> dict:
        """`to_dict` of one fit (of a batch, the fits' dicts stacked key by key): JSON-ready
        Python: `coefficients` (`{name: {value, std, start}}`), `current`
        (with a fitted current), `heading_bias_deg`, `heading_bias_std_deg` (with a fitted
        bias), `residual_rms` (by channel, the channels logged), `noise_scale`,
        `condition_number`, `singular_values`, `correlation` (`{"parameters", "matrix"}`),
        `n_measurements`, `n_segments`, `iterations`, `status` (its name), `warnings`,
        `converged`."""
        d: dict = {"coefficients": self.coefficients}
        if self.current_velocity is not None:
            d["current"] = self.current
        if self.heading_bias is not None:
            d["heading_bias_deg"] = math.degrees(float(self.heading_bias))
            d["heading_bias_std_deg"] = math.degrees(float(self.heading_bias_std))
        d["residual_rms"] = {c: float(v) for c, v in zip(self.channels, np.asarray(self.residual_rms))
                             if np.isfinite(v)}
        d["noise_scale"] = float(self.noise_scale)
        d["condition_number"] = float(self.condition_number)
        d["singular_values"] = np.asarray(self.singular_values, dtype=float).tolist()
        d["correlation"] = {"parameters": list(self.parameters),
                            "matrix": np.asarray(self.correlation, dtype=float).tolist()}
        d["n_measurements"] = int(self.n_measurements)
        d["n_segments"] = int(self.n_segments)
        d["iterations"] = int(self.iterations)
        d["status"] = Status(int(self.status)).name
        d["warnings"] = list(self.warnings)
        d["converged"] = self.converged
        return d


class _Problem(eqx.Module):
    """The data of a fit, segment by segment (jax arrays; K segments of W samples, the
    shorter ones padded with unweighted samples): times `ts` (K, W), the rudder `rudder`
    (K, W) (rad), the measurements `z` (K, W, 6) in `CHANNELS` order, their weights
    `w` (K, W, 6) (1/noise, 0 where not measured), the index `end` (K,) of the sample
    at which segment k meets segment k+1, `joined` (K,) 1 where it does (0 at a run's
    end), the start states `s0` (K, 6), the state components' noise `state_noise` (6,),
    a fitted current's start `current0` (2,), and `live` (K,) 1 for a segment of the
    data, 0 for one that only pads a batch's item to the batch's K (its state held at its
    start by a residual of its own), or None (no padding)."""

    ts: Any
    rudder: Any
    z: Any
    w: Any
    end: Any
    joined: Any
    s0: Any
    state_noise: Any
    current0: Any
    live: Any = None


class _Setup(eqx.Module):
    """The static part of a fit: the vehicle at the start, its thrust, what is fitted and
    the integration's settings."""

    vehicle: Vehicle
    thrust: Any
    current: Any  # a fixed Current, or None
    fit: tuple = eqx.field(static=True)
    fit_current: bool = eqx.field(static=True)
    fit_bias: bool = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    substeps: int | None = eqx.field(static=True, default=None)


def coefficient(vehicle: Vehicle, name: str):
    """The fittable coefficient `name` (`FITTABLE`) of `vehicle`: a total (`vehicle.Yuv`,
    ...) or the rudder's gain `Yuudr` = rho cLa Sfin."""
    if name == GAIN:
        return vehicle.rudder.rho * vehicle.rudder.cl_alpha * vehicle.rudder.area
    if name == _fit6.PLANE_GAIN:
        return _fit6.plane_gain(vehicle)
    return getattr(vehicle, name)


def _starts(setup: _Setup):
    return jnp.stack([jnp.asarray(coefficient(setup.vehicle, k)) for k in setup.fit])


def _scales(setup: _Setup):
    s = jnp.abs(_starts(setup))
    return jnp.where(s > 0, s, 1.0)


def n_identified(setup: _Setup) -> int:
    """The number of identified parameters (the coefficients, the current's two
    components, the heading bias): they lead the scaled parameter vector, the segments'
    state steps (6 each) follow."""
    return len(setup.fit) + 2 * setup.fit_current + setup.fit_bias


def _identified(g, setup: _Setup, data: "_Problem"):
    """The identified parameters `g` (scaled) as (coefficient totals, current (cx, cy) or
    None, heading bias)."""
    n = len(setup.fit)
    coeffs = _starts(setup) + _scales(setup) * g[:n]
    current = data.current0 + CURRENT_SCALE * g[n:n + 2] if setup.fit_current else None
    bias = BIAS_SCALE * g[n + 2 * setup.fit_current] if setup.fit_bias else jnp.zeros((), g.dtype)
    return coeffs, current, bias


def _unpack(zvec, setup: _Setup, data: "_Problem"):
    """The scaled parameter vector as (coefficient totals, current (cx, cy) or None,
    heading bias, segment state steps (K, 6) in noise units)."""
    n = n_identified(setup)
    return *_identified(zvec[:n], setup, data), zvec[n:].reshape(data.s0.shape)


def with_totals(vehicle: Vehicle, names, totals) -> Vehicle:
    """`vehicle` with the total coefficients `names` set to `totals`: each hull share
    changed by the change of its total, the rudder kept (docs/theory.md, "The rudder
    split"); the gain `Yuudr` among them sets the rudder's lift slope cLa, the totals
    kept (the hull's shares take the change of the rudder's). A 6-DOF vehicle's vertical
    totals and planes' gain: `_fit6.with_vertical_totals`."""
    if vehicle.six_dof:
        vehicle, names, totals = _fit6.with_vertical_totals(vehicle, names, totals)
        if not names:
            return vehicle
    if GAIN in names:
        i = list(names).index(GAIN)
        rudder = vehicle.rudder
        new_rudder = eqx.tree_at(lambda r: r.cl_alpha, rudder, totals[i] / (rudder.rho * rudder.area))
        old, new = rudder.share(), new_rudder.share()
        vehicle = eqx.tree_at(lambda v: [v.rudder] + [getattr(v.hull, k) for k in old], vehicle,
                              [new_rudder] + [getattr(vehicle.hull, k) + old[k] - new[k] for k in old])
        names, totals = [k for k in names if k != GAIN], [t for k, t in zip(names, totals) if k != GAIN]
    hull = vehicle.hull
    new = [getattr(hull, k) + (t - getattr(vehicle, k)) for k, t in zip(names, totals)]
    return eqx.tree_at(lambda v: [getattr(v.hull, k) for k in names], vehicle, new)


def _measure(ys, ts, current, bias):
    """The measurements (..., 6) in `CHANNELS` order predicted from states (..., 6) at
    times `ts` (...)."""
    u, v, r, x, y, psi = (ys[..., i] for i in range(6))
    uc, vc = current.body(psi, ts)
    return jnp.stack([x, y, psi + bias, u + uc, v + vc, r], axis=-1)


def _solve_segment(setup: _Setup, model, current, y0, ts, dr):
    """One segment integrated from the state `y0` through its sample times `ts`, the
    rudder `dr` (rad) piecewise linear between them: (W, 6) states and the integration's
    status. With `setup.substeps` a number, by that many fixed Tsit5 steps per sample
    interval (`_fixed_segment`); with None, by diffrax's adaptive Tsit5 at `setup.rtol`,
    `setup.atol` (docs/identification.md, "Method")."""
    if setup.substeps is not None:
        return _fixed_segment(setup.substeps, model, current, y0, ts, dr)
    rudder = lambda t, y: jnp.interp(t, ts, dr)  # noqa: E731 - the logged input, piecewise linear
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field), diffrax.Tsit5(), t0=ts[0], t1=ts[-1], dt0=None, y0=y0,
        args=(model, current, rudder), saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=kink_step_controller(setup.rtol, setup.atol, ts),
        adjoint=diffrax.ForwardMode(), max_steps=setup.max_steps, throw=False,
    )
    return sol.ys, from_diffrax(sol.result, jnp.all(jnp.isfinite(sol.ys)))


def _fixed_segment(substeps: int, model, current, y0, ts, dr, interval_field=None):
    """`_solve_segment` by `substeps` equal Tsit5 steps in each interval between samples
    (diffrax's tableau, `tsit5_step`): inside an interval the logged rudder is linear, the
    vector field smooth, so the method keeps its fifth order, and the states at the
    samples come from the steps themselves (no interpolation). The steps are fixed, so
    every segment, every iteration and every fit of a batch costs the same: no step-size
    control, no rejected steps (docs/identification.md, "Method"). `interval_field` the
    field of an interval (`_interval_field`'s arguments; default it: a 6-DOF fit gives
    its own, `dr` then (W, 2) the rudder and the planes).

    **Returns:** (W, 6) states at `ts` and the status (`non_finite` where a state is not
    finite, else `success`).
    """

    interval_field = _interval_field if interval_field is None else interval_field

    def interval(carry, piece):
        ta, tb, da, db = piece
        h = (tb - ta) / substeps
        field = interval_field(model, current, ta, tb, da, db)
        step = lambda j, yf: tsit5_step(field, ta + j * h, h, *yf)[::2]  # noqa: E731 - (y1, f1)
        y, f = step(0, carry) if substeps == 1 else jax.lax.fori_loop(0, substeps, step, carry)
        return (y, f), jnp.stack(y)

    y = tuple(y0[i] for i in range(y0.shape[0]))
    f0 = interval_field(model, current, ts[0], ts[1], dr[0], dr[1])(ts[0], y)
    _, ys = jax.lax.scan(interval, (y, f0), (ts[:-1], ts[1:], dr[:-1], dr[1:]))
    ys = jnp.concatenate([y0[None], ys])
    finite = jnp.all(jnp.isfinite(ys))
    return ys, jnp.where(finite, Status.success, Status.non_finite).astype(jnp.int32)


def _interval_field(model, current, ta, tb, da, db):
    """The model's vector field (structure-of-arrays form) with the rudder linear from `da`
    at `ta` to `db` at `tb` (the logged input between two samples)."""
    slope = (db - da) / (tb - ta)
    args = (model, current, lambda t, y: da + slope * (t - ta))
    return lambda t, y: vector_field(t, y, args)


def _segments(setup: _Setup, data: _Problem, coeffs, current, states):
    """Every segment integrated from its state: (K, W, 6) states and (K,) integration
    statuses."""
    model = compile_checked(with_totals(setup.vehicle, setup.fit, coeffs), setup.thrust)
    return jax.vmap(lambda y0, ts, dr: _solve_segment(setup, model, current, y0, ts, dr))(states, data.ts, data.rudder)


class _FittedCurrent(AbstractCurrent):
    """A fitted steady uniform current by its earth-frame components `cx`, `cy` (m/s):
    smooth through zero speed, where `remus_jax.Current`'s direction is not (a fit starts
    there), and a constant in the vector field (no lookup per evaluation)."""

    cx: Any
    cy: Any

    steady: ClassVar[bool] = True

    def velocity_at(self, t):
        return self.cx, self.cy

    def earth_velocity(self, t, position):
        return stack_horizontal(self.cx, self.cy, as_position(position))


def _current_of(setup: _Setup, current_xy):
    """The current the model integrates in: the fitted (cx, cy) (`_FittedCurrent`), the
    fixed current given, or calm water."""
    if current_xy is not None:
        return _FittedCurrent(cx=current_xy[0], cy=current_xy[1])
    return as_current(setup.current)


def _segment_terms(setup: _Setup, data: _Problem, g, dz, ts, dr, z, w, s0, end):
    """One segment's part of the residuals from the identified parameters `g` and its own
    state step `dz` (6,) (noise units), the segment's rows of `data` given (`ts`, `dr`,
    `z`, `w`, `s0`, `end`): `(weighted measurement residuals (W * 6,), end state (6,))`,
    and `(predicted measurements (W, 6), integration status)`. A 6-DOF fit's:
    `_fit6.segment_terms`."""
    if setup.vehicle.six_dof:
        return _fit6.segment_terms(setup, data, g, dz, ts, dr, z, w, s0, end)
    coeffs, current_xy, bias = _identified(g, setup, data)
    current = _current_of(setup, current_xy)
    model = compile_checked(with_totals(setup.vehicle, setup.fit, coeffs), setup.thrust)
    ys, status = _solve_segment(setup, model, current, s0 + data.state_noise * dz, ts, dr)
    pred = _measure(ys, ts, current, bias)
    return (((pred - z) * w).reshape(-1), ys[end]), (pred, status)


def _per_segment(data: _Problem, dz):
    """What `_segment_terms` maps over, segment by segment."""
    return dz, data.ts, data.rudder, data.z, data.w, data.s0, data.end


def _gap_weights(data: _Problem):
    """(K, 6): the continuity residuals' weights, `CONTINUITY_WEIGHT` over the state
    noise where segment k meets k + 1, 0 at a run's end (the last segment's among them)."""
    return data.joined[:, None] * CONTINUITY_WEIGHT / data.state_noise


def _blocks_of(data: _Problem, meas, ends, dz):
    """The residuals segment by segment, (K, W * C + 2 S): segment k's measurements, the
    continuity of its end `ends[k]` with the next segment's start (zero weight at a run's
    end), and its padding residual (its state step, where `data.live` marks it padding;
    zero where `data.live` is None)."""
    states = data.s0 + data.state_noise * dz
    gap = (ends - jnp.roll(states, -1, axis=0)) * _gap_weights(data)
    pad = jnp.zeros_like(dz) if data.live is None else dz * (1 - data.live)[:, None]
    return jnp.concatenate([meas, gap, pad], axis=1)


def _dense(data: _Problem, blocks):
    """The residual vector (or the Jacobian's rows) from the blocks (K, W * C + 2 S, ...),
    C channels and S states (6 and 6 in 3-DOF, 12 and 12 in 6-DOF): the measurements'
    (K * W * C), then the continuity rows of the K - 1 joins, then, where `data.live` is
    given, the padding segments' state steps (S K)."""
    S = data.s0.shape[-1]
    m = blocks.shape[1] - 2 * S
    flat = lambda a: a.reshape((-1,) + blocks.shape[2:])  # noqa: E731
    parts = [flat(blocks[:, :m]), flat(blocks[:-1, m:m + S])]
    return jnp.concatenate(parts + ([] if data.live is None else [flat(blocks[:, m + S:])]))


def _n_rows(data: _Problem) -> int:
    """The length of the residual vector (`_dense`)."""
    K, W = data.ts.shape[-2:]
    C, S = data.z.shape[-1], data.s0.shape[-1]
    return K * W * C + S * (K - 1) + (0 if data.live is None else S * K)


def _residual_blocks(zvec, setup: _Setup, data: _Problem):
    """The residual blocks (`_blocks_of`) at the scaled parameters `zvec`, the predicted
    measurements (K, W, C) and the integration statuses (K,)."""
    n = n_identified(setup)
    g, dz = zvec[:n], zvec[n:].reshape(data.s0.shape[-2:])
    (meas, ends), (pred, status) = jax.vmap(lambda *rows: _segment_terms(setup, data, g, *rows))(
        *_per_segment(data, dz))
    return _blocks_of(data, meas, ends, dz), pred, status


def residuals(zvec, args):
    """The weighted residuals (measurements, then continuity) at the scaled parameters
    `zvec` (zero: the start) of the problem `args = (setup, data)` (`prepare`)."""
    setup, data = args
    return _dense(data, _residual_blocks(zvec, setup, data)[0])


def _jacobian_blocks(zvec, setup: _Setup, data: _Problem):
    """The residual blocks (`_blocks_of`) and their Jacobian block by block by forward-mode
    AD: segment k's rows depend on the identified parameters and its own state, its
    continuity rows on the next segment's start too (linearly), so each segment carries
    `n_identified + S` tangents (S states a segment: 6, or 12 in 6-DOF), not one per
    parameter of the problem (docs/identification.md, "Method").

    **Returns:** `(blocks (K, R), local Jacobians (K, R, n + 2 S) over the columns
    (identified parameters, state k, state k + 1), predicted measurements (K, W, C),
    integration statuses (K,))`, R = W * C + 2 S (C channels); `_columns` places the
    local columns.
    """
    n, (K, S) = n_identified(setup), data.s0.shape[-2:]  # S states a segment
    meas, ends, j_meas, j_end, pred, status, dz = _local_terms(zvec, setup, data)
    zeros = lambda *shape: jnp.zeros(shape, zvec.dtype)  # noqa: E731
    eye = jnp.eye(S, dtype=zvec.dtype)
    w = _gap_weights(data)
    pad = zeros(K) if data.live is None else 1 - data.live
    local_jac = jnp.concatenate([
        jnp.concatenate([j_meas, zeros(K, j_meas.shape[1], S)], axis=2),  # the measurements: no next state
        jnp.concatenate([j_end * w[..., None], -(w * data.state_noise)[..., None] * eye], axis=2),  # continuity
        jnp.concatenate([zeros(K, S, n), pad[:, None, None] * eye, zeros(K, S, S)], axis=2),  # padding
    ], axis=1)
    return _blocks_of(data, meas, ends, dz), local_jac, pred, status


def _local_terms(zvec, setup: _Setup, data: _Problem):
    """Each segment's residuals and their Jacobian over its local columns (the identified
    parameters and its own state) by forward-mode AD (`_segment_jacobian` where
    `_closed_form` holds): `(measurement residuals (K, W * C), end states (K, S), their
    Jacobians (K, W * C, n + S), (K, S, n + S), predicted measurements, integration
    statuses, the state steps dz (K, S))`."""
    n, (K, S) = n_identified(setup), data.s0.shape[-2:]
    g, dz = zvec[:n], zvec[n:].reshape(K, S)

    def local(dzk, *rows):
        if _closed_form(setup):
            return _segment_jacobian(setup, data, g, dzk, *rows)

        def f(p):
            out, aux = _segment_terms(setup, data, p[:n], p[n:], *rows)
            return out, (out, aux)

        jac, (out, aux) = jax.jacfwd(f, has_aux=True)(jnp.concatenate([g, dzk]))
        return out, jac, aux

    (meas, ends), (j_meas, j_end), (pred, status) = jax.vmap(local)(*_per_segment(data, dz))
    return meas, ends, j_meas, j_end, pred, status, dz


def _normal_blocks(zvec, setup: _Setup, data: _Problem):
    """The residual blocks (`_blocks_of`), J^T J (N, N) and J^T r (N,) at `zvec`: what
    `_normal_equations` makes of `_jacobian_blocks`, each segment's (n + 2 S)-square
    block formed from its pieces (the measurements' Jacobian, the continuity's, the
    padding's identity) without the local Jacobian (K, R, n + 2 S) in memory, the part of
    a batch's iteration that its size made slow (docs/identification.md, "Method").

    **Returns:** `(blocks (K, R), J^T J, J^T r, predicted measurements, integration
    statuses)`.
    """
    n, (K, S) = n_identified(setup), data.s0.shape[-2:]
    meas, ends, j_meas, j_end, pred, status, dz = _local_terms(zvec, setup, data)
    blocks = _blocks_of(data, meas, ends, dz)
    m = meas.shape[1]
    gap, padres = blocks[:, m:m + S], blocks[:, m + S:]
    a = j_end * _gap_weights(data)[..., None]  # continuity rows over (g, state k)
    b = -(_gap_weights(data) * data.state_noise)  # ... over state k + 1 (a diagonal)
    pad = jnp.zeros(K, zvec.dtype) if data.live is None else 1 - data.live
    eye = jnp.eye(S, dtype=zvec.dtype)
    own = jnp.einsum("kra,krb->kab", j_meas, j_meas) + jnp.einsum("kra,krb->kab", a, a)
    own = own.at[:, n:, n:].add((pad**2)[:, None, None] * eye)
    cross = a * b[..., None]  # (K, S, n + S): the rows' products with state k + 1's columns
    gram = jnp.concatenate([jnp.concatenate([own, jnp.swapaxes(cross, 1, 2)], axis=2),
                            jnp.concatenate([cross, b[..., None] ** 2 * eye], axis=2)], axis=1)
    grad_own = jnp.einsum("kra,kr->ka", j_meas, meas) + jnp.einsum("kra,kr->ka", a, gap)
    grad_own = grad_own.at[:, n:].add(pad[:, None] * padres)
    grad = jnp.concatenate([grad_own, b * gap], axis=1)
    P = _columns(n, K, S, zvec.dtype)
    return blocks, jnp.einsum("kai,kab,kbj->ij", P, gram, P), jnp.einsum("kai,ka->i", P, grad), pred, status


def _closed_form(setup: _Setup) -> bool:
    """Whether a segment's sensitivities to the current, the heading bias and its start's
    x, y, psi are taken in closed form (`_segment_jacobian`): a 3-DOF fit by fixed steps in
    a steady uniform current (fitted, fixed or calm water), where the relative velocities
    (u_r, v_r, r) do not feel the current, the position or the heading (docs/theory.md,
    "Steady uniform current (Eq. 8, Eq. 18)")."""
    current = None if setup.fit_current else as_current(setup.current)
    return (not setup.vehicle.six_dof and setup.substeps is not None
            and (current is None or not current.eq2_terms))


def _segment_jacobian(setup: _Setup, data: _Problem, g, dz, ts, dr, z, w, s0, end):
    """`_segment_terms`' outputs and their Jacobian (W * 6 + 6, n + 6) over (`g`, `dz`),
    where `_closed_form` holds: the segment integrated once, in calm water from (u_r, v_r, r)
    and x = y = psi = 0, with forward tangents for the coefficients and the start's u_r,
    v_r, r only (n_fit + 3, not n + 6); the start's x, y, psi and the current enter in
    closed form, Eq. 16's position and heading being quadratures of the relative
    velocities: psi = psi0 + psi~, (x, y) = (x0, y0) + Rot(psi0) (x~, y~) + c (t - t0).
    The fixed Tsit5 steps commute with that rotation and shift, so the states are those
    of `_segment_terms`' integration to rounding (docs/identification.md, "Method").

    **Returns:** `((residuals (W * 6,), end state (6,)), (their Jacobians (W * 6, n + 6),
    (6, n + 6)), (predicted (W, 6), integration status))`, as `jax.jacfwd` of
    `_segment_terms` gives them.
    """
    nf, n = len(setup.fit), n_identified(setup)
    starts, scales = _starts(setup), _scales(setup)

    def relative(q):  # the calm-water trajectory from (u_r, v_r, r), x = y = psi = 0
        model = compile_checked(with_totals(setup.vehicle, setup.fit, starts + scales * q[:nf]), setup.thrust)
        y0 = jnp.concatenate([s0[:3] + data.state_noise[:3] * q[nf:], jnp.zeros(3, s0.dtype)])
        ys, status = _fixed_segment(setup.substeps, model, CalmWater(), y0, ts, dr)
        return ys, (ys, status)

    q = jnp.concatenate([g[:nf], dz[:3]])
    d_rel, (rel, status) = jax.jacfwd(relative, has_aux=True)(q)  # (W, 6, nf + 3)

    def placed(rel, p):  # the segment's outputs from the relative trajectory and (g, dz)
        _, current_xy, bias = _identified(p[:n], setup, data)
        current = _current_of(setup, current_xy)
        x0, y0, psi0 = s0[3:] + data.state_noise[3:] * p[n + 3:]
        cx, cy = current.velocity_at(ts)
        c, s = jnp.cos(psi0), jnp.sin(psi0)
        since = ts - ts[0]
        ys = jnp.stack([rel[:, 0], rel[:, 1], rel[:, 2], x0 + c * rel[:, 3] - s * rel[:, 4] + cx * since,
                        y0 + s * rel[:, 3] + c * rel[:, 4] + cy * since, psi0 + rel[:, 5]], axis=-1)
        pred = _measure(ys, ts, current, bias)
        return jnp.concatenate([((pred - z) * w).reshape(-1), ys[end]]), pred

    p = jnp.concatenate([g, dz])
    out, pred = placed(rel, p)
    direct = jax.jacfwd(lambda p: placed(rel, p)[0])(p)  # x0, y0, psi0, the current, the bias: closed form
    through = jax.vmap(lambda t: jax.jvp(lambda r: placed(r, p)[0], (rel,), (t,))[1], in_axes=-1, out_axes=-1)(d_rel)
    jac = direct.at[:, :nf].add(through[:, :nf]).at[:, n:n + 3].add(through[:, nf:])
    m = out.size - s0.shape[-1]
    return (out[:m], out[m:]), (jac[:m], jac[m:]), (pred, status)


def _columns(n: int, K: int, S: int, dtype):
    """(K, n + 2 S, n + S K), S states a segment: where segment k's local columns
    (`_jacobian_blocks`) sit among the problem's, one-hot (the last segment has no next
    state: zeros)."""
    P = np.zeros((K, n + 2 * S, n + S * K))
    for k in range(K):
        P[k, :n, :n] = np.eye(n)
        P[k, n:n + S, n + S * k:n + S * k + S] = np.eye(S)
        if k + 1 < K:
            P[k, n + S:, n + S * k + S:n + S * k + 2 * S] = np.eye(S)
    return jnp.asarray(P, dtype)


def residuals_and_jacobian(zvec, args):
    """`residuals` and their Jacobian (M, N) at `zvec` by forward-mode AD, segment by
    segment (`_jacobian_blocks`), the Jacobian assembled from the blocks
    (docs/identification.md, "Method").

    **Returns:** `(residuals (M,), jacobian (M, N), predicted measurements (K, W, 6),
    integration statuses (K,))`.
    """
    setup, data = args
    blocks, local_jac, pred, status = _jacobian_blocks(zvec, setup, data)
    P = _columns(n_identified(setup), *data.s0.shape, zvec.dtype)
    return _dense(data, blocks), _dense(data, jnp.einsum("kra,kaj->krj", local_jac, P)), pred, status


def _normal_equations(blocks, local_jac, P):
    """J^T J (N, N) and J^T r (N,) of the residuals `blocks` and their local Jacobians
    (`_jacobian_blocks`), block by block: K products of (n + 2 S)-column blocks, never the
    dense (M, N) Jacobian."""
    gram = jnp.einsum("kra,krb->kab", local_jac, local_jac)
    grad = jnp.einsum("kra,kr->ka", local_jac, blocks)
    return jnp.einsum("kai,kab,kbj->ij", P, gram, P), jnp.einsum("kai,ka->i", P, grad)


#: Levenberg-Marquardt's trust region (optimistix's `ClassicalTrustRegion`, the damping
#: lam = 1 / its step size, from 1): a step is accepted where the cost falls by at least
#: `ACCEPT` of the reduction the linearisation predicts, the damping divided by `GROW`
#: where by `GOOD` of it, multiplied by `SHRINK` where a step is refused.
ACCEPT, GOOD, GROW, SHRINK = 0.01, 0.99, 3.5, 4.0


class _Lanes(eqx.Module):
    """Levenberg-Marquardt's state for S fits side by side (leaves with the leading axis
    S): the point `z`, its residual blocks `r`, J^T J `hess` and J^T r `grad` there, the
    cost, the predicted measurements `pred` and the integration statuses `integration`
    there, the damping `lam` (`ACCEPT`), `done`, and the `steps` taken."""

    z: Any
    r: Any
    hess: Any
    grad: Any
    cost: Any
    pred: Any
    integration: Any
    lam: Any
    done: Any
    steps: Any


def _levenberg_marquardt(setup: _Setup, data: _Problem, z0, max_iterations: int, tol: float) -> _Lanes:
    """Levenberg-Marquardt on S fits at once (`data`, `z0` with the leading axis S), as
    optimistix's `LevenbergMarquardt` steps (docs/identification.md, "Method"): every
    iteration one damped Gauss-Newton step per fit, (J^T J + lam I) dz = -J^T r by
    Cholesky of the normal equations (assembled block by block, `_normal_blocks`),
    accepted and the damping changed by the trust-region rule (`ACCEPT`); a fit stops
    where a step changes each scaled parameter by less than `tol` (1 + its size) and each
    residual by less than `tol` (1 + its size) (optimistix's Cauchy termination). One
    loop for all S fits, not one per fit: a fit that has stopped is held (`done`), the
    loop ends when every fit has stopped or at `max_iterations`.

    **Returns:** the final `_Lanes`: at its point `z` the residuals, J^T J and the
    predicted measurements of the Jacobian's evaluation there (no evaluation more).
    """

    def evaluate(z):
        r, hess, grad, pred, integration = jax.vmap(lambda zi, d: _normal_blocks(zi, setup, d))(z, data)
        return r, hess, grad, 0.5 * jnp.sum(r**2, axis=(1, 2)), pred, integration

    S, N = z0.shape
    r, hess, grad, cost, pred, integration = evaluate(z0)
    state = _Lanes(z=z0, r=r, hess=hess, grad=grad, cost=cost, pred=pred, integration=integration,
                   lam=jnp.ones(S, z0.dtype), done=jnp.zeros(S, bool), steps=jnp.zeros(S, jnp.int32))
    eye = jnp.eye(N, dtype=z0.dtype)

    def step(s: _Lanes) -> _Lanes:
        active = ~s.done
        chol = jnp.linalg.cholesky(s.hess + s.lam[:, None, None] * eye)
        dz = -jax.vmap(lambda c, b: jax.scipy.linalg.cho_solve((c, True), b))(chol, s.grad)
        dz = jnp.where(active[:, None] & jnp.all(jnp.isfinite(dz), axis=1, keepdims=True), dz, 0.0)
        z = s.z + dz
        new = evaluate(z)
        r, cost = new[0], new[3]
        predicted = -jnp.sum(dz * s.grad, axis=1) - 0.5 * jnp.einsum("si,sij,sj->s", dz, s.hess, dz)
        accept = active & jnp.isfinite(cost) & (s.cost - cost >= ACCEPT * predicted)
        good = accept & (predicted > 0) & (s.cost - cost > GOOD * predicted)
        small = (jnp.all(jnp.abs(dz) < tol * (1 + jnp.abs(z)), axis=1)
                 & jnp.all(jnp.abs(r - s.r) < tol * (1 + jnp.abs(s.r)), axis=(1, 2)))
        keep = lambda a, b: jnp.where(accept.reshape((S,) + (1,) * (a.ndim - 1)), a, b)  # noqa: E731
        kept = [keep(a, b) for a, b in zip((z,) + new, (s.z, s.r, s.hess, s.grad, s.cost, s.pred, s.integration))]
        lam = jnp.where(good, s.lam / GROW, jnp.where(active & ~accept, s.lam * SHRINK, s.lam))
        return _Lanes(*kept, lam=lam, done=s.done | (active & small), steps=s.steps + active.astype(jnp.int32))

    def going(s: _Lanes):
        return jnp.any(~s.done) & (jnp.max(s.steps) < max_iterations)

    return jax.lax.while_loop(going, step, state)


def _fit_lanes(setup: _Setup, data: _Problem, max_iterations: int, tol: float, z0=None):
    """The fits of S problems side by side (`data` with the leading axis S; `z0` (S, N)
    their starts, default zero steps): `_levenberg_marquardt`, and what the Jacobian at
    each solution says (covariance, singular values: `_summary`). **Returns:**
    `_fit_one`'s outputs, each with the leading axis S."""
    S, K = data.s0.shape[:2]
    if z0 is None:  # the start: zero steps
        z0 = jnp.zeros((S, n_identified(setup) + data.s0.shape[-2] * data.s0.shape[-1]), data.s0.dtype)
    lm = _levenberg_marquardt(setup, data, z0, max_iterations, tol)
    rows = _n_rows(jax.tree.map(lambda a: a[0], data))
    return jax.vmap(lambda *a: _summary(setup, rows, *a))(data, lm.z, lm.r, lm.hess, lm.pred, lm.integration,
                                                           lm.done, lm.steps)


def _summary(setup: _Setup, rows: int, data: _Problem, z, blocks, hess, pred, integration, converged, steps):
    """One fit's outputs at its solution `z` (residual `blocks`, J^T J `hess`, predicted
    measurements, integration statuses; whether it `converged`, in how many `steps`)."""
    n_int = n_identified(setup)
    coeffs, current_xy, bias, dz = _unpack(z, setup, data)
    states = data.s0 + data.state_noise * dz
    mask = data.w > 0
    n_meas = jnp.sum(mask)
    n_joins = jnp.sum(data.joined[:-1])
    n_padding = 0 if data.live is None else jnp.sum(1 - data.live)
    S = data.s0.shape[-1]  # states a segment
    dof = jnp.maximum(n_meas - (z.size - S * n_joins - S * n_padding), 1)
    s2 = jnp.sum(blocks**2) / dof
    # The covariance of the scaled parameters from the eigenvalues of J^T J, J the
    # weighted Jacobian (the squared singular values of J; one below the rounding of
    # J^T J is taken at that level: a huge variance), then the block of the identified
    # parameters: its inverse is their information with the segments' states eliminated
    # (a Schur complement), whose square roots are the singular values.
    lam_all, vec_all = jnp.linalg.eigh(hess)  # ascending
    floor = lam_all[-1] * jnp.finfo(lam_all.dtype).eps * rows  # below it an eigenvalue is rounding
    cov_all = (vec_all / jnp.maximum(lam_all, floor)) @ vec_all.T
    cov = cov_all[:n_int, :n_int]
    lam, vec = jnp.linalg.eigh(cov)  # ascending: the last is the least determined combination
    reduced_sv = 1.0 / jnp.sqrt(lam)  # descending
    diff = jnp.where(mask, pred - data.z, 0.0)
    counts = jnp.sum(mask, axis=(0, 1))
    rms = jnp.where(counts > 0, jnp.sqrt(jnp.sum(diff**2, axis=(0, 1)) / jnp.maximum(counts, 1)), jnp.nan)
    worst = jnp.max(jnp.where(integration != Status.success, integration, 0))
    status = jnp.where(worst != 0, worst, jnp.where(converged, Status.success, Status.not_converged)).astype(jnp.int32)
    return dict(z=z, coeffs=coeffs, current=current_xy, bias=bias, states=states, cov=cov * s2, s2=s2,
                singular=reduced_sv, vectors=vec, rms=rms, n_meas=n_meas, status=status, predicted=pred,
                iterations=steps)


def _fit_one(setup: _Setup, data: _Problem, max_iterations: int, tol: float, z0=None):
    """The fit's core, traceable: `_fit_lanes` of the one problem `data` (`z0` its start,
    default zero steps). **Returns:** a dict of the fit's outputs (`_result` reads them)."""
    out = _fit_lanes(setup, jax.tree.map(lambda a: a[None], data), max_iterations, tol,
                     None if z0 is None else jnp.asarray(z0)[None])
    return jax.tree.map(lambda a: a[0], out)


#: The longest fixed integration step by default (s): one step per sample interval at
#: 10 Hz, which moves a fit by about 1 % of its standard errors (docs/identification.md,
#: "Method"; tests/test_identify.py checks it against the adaptive integration).
STEP = 0.1

#: The compiled fit of one problem (compiled once per problem's shape and setup).
_fit = eqx.filter_jit(_fit_one)


#: The fits of a batch run side by side in groups of this many (the groups split across the
#: devices, each device fitting its groups one after another): wide enough to fill a
#: CPU's vector units, small enough that a group's Jacobians (a few MB a fit) fit in memory.
BATCH_GROUP = 64
#: A batch's fits run this many iterations together (one loop: a group costs its slowest
#: fit's iterations); the few that have not converged by then go on one by one from where
#: they stopped, by the single fit's program (docs/identification.md, "Method", its paragraph on batches).
BATCH_ITERATIONS = 14


def _start(setup: _Setup, data: _Problem):
    """The scaled parameters' start: zero steps (every fit starts there)."""
    return np.zeros(n_identified(setup) + math.prod(data.s0.shape[-2:]))


def identify(vehicle: Vehicle, runs, fit=("Yuv", "Nuv", "Yur", "Nur"), *, current=False, heading_bias: bool = False,
             noise: dict | None = None, segment: float = 10.0, speed=None, thrust=None, rtol: float = 1e-8,
             atol: float = 1e-10, max_iterations: int = 100, tol: float = 1e-6,
             max_steps: int = 100_000, step: float | None = STEP, batch: bool = False,
             devices=None) -> Identification:
    """Fit total coefficients of `vehicle` (and a steady current, a heading bias) to logged
    runs by multiple shooting (docs/identification.md); or, with `batch=True`, many such
    fits in one call.

    **Arguments:**

    - `vehicle`: one `Vehicle`: the start of the fit, and everything not fitted. A 6-DOF
      vehicle (`preset(name, dof=6)`) is fitted by the 6-DOF model to runs that log the
      depth and the pitch (docs/identification.md, "The vertical plane (6-DOF)").
    - `runs`: one run or a list of them, each a `Run` (`remus_jax.read_run`) or what
      `read_run` reads (a CSV or NetCDF path, an xarray Dataset, a mapping of columns).
      With `batch=True`, a list of fits' runs, each what `runs` is for one fit (noise
      seeds or bootstrap resamples of a run, one run per vehicle of a fleet).
    - `fit`: the total coefficients fitted, names of Table 5/6 (`Xuu`, `Yvv`, `Yrr`,
      `Yuv`, `Yur`, `Nvv`, `Nrr`, `Nuv`, `Nur`) and the rudder's gain `Yuudr` (rho cLa
      Sfin, docs/theory.md, "Rudder deflection"); of a 6-DOF vehicle also the vertical
      totals `Zww`, `Zqq`, `Zuw`, `Zuq`, `Mww`, `Mqq`, `Muw`, `Muq`, `Kpp` and the stern
      planes' gain `Zuuds` (-rho cLa Sfin); default the sway-yaw four. A total's
      change goes to the hull's share; the rudder is kept (docs/theory.md, "The rudder
      split"), except that a fitted gain sets its lift slope (the totals kept).
    - `current`: False (default: calm water), True (fit a steady uniform current, from
      calm water; of a 6-DOF fit a horizontal one) or a `remus_jax.Current` (known, held
      fixed; of a 6-DOF fit also a `remus_jax.sixdof.Current3D`).
    - `heading_bias`: fit a constant offset of the logged heading (rad; default False).
    - `noise`: the channels' standard deviations, a dict over `x`, `y` (m), `psi` (rad),
      `u`, `v` (m/s), `r` (rad/s) (of a 6-DOF fit also `z` (m), `phi`, `theta` (rad), `w`
      (m/s), `p`, `q` (rad/s)); the channels not given keep `DEFAULT_NOISE` (a REMUS's
      navigation: 0.05 m, 0.2 deg, 0.01 m/s, 0.2 deg/s; the 6-DOF ones alike, depth
      0.05 m).
    - `segment`: the length of a shooting segment (s, > 0; default 10); each starts from
      a free state, joined to the next by the fit.
    - `speed` (U0, m/s) or `thrust` (N): the propeller's constant thrust, at most one;
      default the thrust of `vehicle` at 1.5 m/s. The thrust is held fixed.
    - `step`: the integration's step (s; default `STEP`, 0.1 s): each interval between
      two samples is crossed by the fewest equal fixed Tsit5 steps no longer than `step`
      (one at 10 Hz); None: adaptive Tsit5 steps at `rtol`, `atol` (docs/identification.md,
      "Method": at 0.1 s the fit moves by about 1 % of a standard error).
    - `rtol`, `atol`, `max_steps`: the adaptive integration (`step=None`; Tsit5, default
      1e-8, 1e-10); `max_iterations` (default 100) and `tol` Levenberg-Marquardt's: it stops where a step
      changes each scaled parameter by less than `tol` (1 + its size) and each residual by
      less than `tol` (1 + its size). The default 1e-6 is set by what the data resolve:
      the scaled standard errors are about 1e-3 (the current) to 1e-2 (a coefficient), so
      the answer is within 1e-3 of a standard error of the converged one, and above the
      residuals' rounding (docs/identification.md, "Method").
    - `batch`: False (default: one fit) or True (`runs` a list of fits: they are fitted
      by one compiled program, side by side in groups of `BATCH_GROUP`, the groups split across
      `devices`; each fit's answer is the one it gets alone, to the solver's tolerance).
    - `devices`: the devices a batch is split across (default all of JAX's).

    **Returns:** an `Identification`: values, standard errors, correlations, singular
    values and condition number, residual RMS per channel, warnings, status, the fitted
    vehicle; with `batch=True` one whose fields have the batch's leading axis, `result[i]`
    fit i, each with its own `status` (a fit that fails does not stop the others).
    """
    tol = check_positive_scalar("tol", tol)
    max_iterations = check_count("max_iterations", max_iterations)
    if not isinstance(batch, (bool, np.bool_)):
        raise ParameterError("batch", "must be True or False", batch)
    options = dict(current=current, heading_bias=heading_bias, noise=noise, segment=segment, speed=speed,
                   thrust=thrust, rtol=rtol, atol=atol, max_steps=max_steps, step=step)
    if not batch:
        if devices is not None:
            raise ParameterError("devices", "split a batch of fits: give batch=True")
        setup, data, runs = prepare(vehicle, runs, fit, **options)
        out = jax.device_get(_fit(setup, data, max_iterations, tol, _start(setup, data)))
        return _result(setup, data, out, runs)
    devices = check_devices(devices)
    if isinstance(runs, (str, Path, Mapping, Run)) or hasattr(runs, "data_vars") or not isinstance(runs, Sequence) \
            or len(runs) == 0:
        raise ParameterError("runs", "with batch=True must be a non-empty list of fits' runs (each a run or a list "
                             "of runs)", type(runs).__name__)
    prepared = []
    for i, item in enumerate(runs):
        try:
            prepared.append(prepare(vehicle, item, fit, **options))
        except ParameterError as e:
            raise ParameterError(f"runs[{i}]" + ("" if e.field == "runs" else f".{e.field}"), e.rule, e.value) from None
    setup = prepared[0][0]
    if setup.substeps is not None:  # one program: every fit at the finest of their step counts
        setup = dataclasses.replace(setup, substeps=max(s.substeps for s, _, _ in prepared))
    shapes = {tuple(data.ts.shape) for _, data, _ in prepared}
    K, W = max(k for k, _ in shapes), max(w for _, w in shapes)
    live = any(k != K for k, _ in shapes)
    datas = [_padded(data, K, W, live) for _, data, _ in prepared]
    stacked = jax.tree.map(lambda *a: np.stack([np.asarray(x) for x in a]), *datas)
    out = _fit_batch(setup, stacked, max_iterations, tol, devices)
    return _result(setup, stacked, out, [item_runs for _, _, item_runs in prepared])


def _fit_groups_one(setup: _Setup, groups: _Problem, max_iterations: int, tol: float):
    """`_fit_lanes` of every problem of `groups` (leaves (G, S, ...): G groups of S
    problems): each group's S fits side by side, the groups one after another (`lax.map`)."""
    return jax.lax.map(lambda group: _fit_lanes(setup, group, max_iterations, tol), groups)


#: The compiled fit of groups of problems (compiled once per shape and setup).
_fit_groups = eqx.filter_jit(_fit_groups_one)


def _fit_batch(setup: _Setup, stacked: _Problem, max_iterations: int, tol: float, devices: tuple) -> dict:
    """`_fit_one` of every problem of `stacked` (one shape, stacked on a leading axis):
    side by side in groups of `BATCH_GROUP` (`_fit_lanes`) (the batch padded by repeating its last problem),
    the groups dealt out to `devices` in equal shares, each device's share dispatched at
    once (JAX runs them side by side) and fitted group after group, for at most
    `BATCH_ITERATIONS` iterations; a fit not converged by then goes on alone from where it
    stopped (`_fit`, up to `max_iterations` in all). **Returns:** the fits' outputs, each
    with the batch's leading axis."""
    n = stacked.ts.shape[0]
    size = min(BATCH_GROUP, n)
    n_groups = -(-n // size)
    n_groups += (-n_groups) % len(devices)
    groups = jax.tree.map(lambda a: pad_to_multiple(a, n_groups * size).reshape((n_groups, size) + a.shape[1:]),
                          stacked)
    share = n_groups // len(devices)
    # (the setup goes uncommitted: each call runs where its share was put)
    cap = min(max_iterations, BATCH_ITERATIONS)
    outs = [_fit_groups(setup, jax.device_put(jax.tree.map(lambda a: a[j * share:(j + 1) * share], groups), d),
                        cap, float(tol)) for j, d in enumerate(devices)]
    out = jax.tree.map(lambda *a: np.concatenate([np.asarray(x) for x in a]), *jax.device_get(outs))
    out = jax.tree.map(lambda a: np.array(a.reshape((-1,) + a.shape[2:])[:n]), out)
    if cap < max_iterations:
        for j in np.flatnonzero((out["status"] == Status.not_converged) & (out["iterations"] >= cap)):
            one = jax.device_get(_fit(setup, jax.tree.map(lambda a: a[j], stacked), max_iterations - cap, float(tol),
                                      out["z"][j]))
            for key, value in one.items():
                if value is not None:
                    out[key][j] = value + (cap if key == "iterations" else 0)
    return out


def prepare(vehicle, runs, fit, *, current, heading_bias, noise, segment, speed, thrust, rtol, atol,
            max_steps, step) -> tuple[_Setup, _Problem, list[Run]]:
    """`identify`'s arguments checked and its problem built: the static setup, the
    segments' data and the runs (the arguments as `identify` takes them)."""
    check_single(vehicle, "identify")
    six = vehicle.six_dof  # the 6-DOF fit: docs/identification.md, "The vertical plane (6-DOF)"
    names = _check_fit(fit, FITTABLE + _fit6.VERTICAL_FITTABLE if six else FITTABLE)
    runs = as_runs(runs)
    fixed_current = None
    if not isinstance(current, (bool, np.bool_)):
        fixed_current = _fit6.fixed_current(current) if six else current
        if not six:
            check_steady_current(current)
    if not isinstance(heading_bias, (bool, np.bool_)):
        raise ParameterError("heading_bias", "must be True or False", heading_bias)
    sigma = _check_noise(noise, {**DEFAULT_NOISE, **_fit6.DEFAULT_NOISE6} if six else DEFAULT_NOISE)
    segment = check_positive_scalar("segment", segment, "must be a number > 0 (s)")
    check_tolerances(rtol, atol)
    max_steps = check_count("max_steps", max_steps)
    if step is not None:
        step = check_positive_scalar("step", step, "must be a number > 0 (s), or None (adaptive steps)")
    elif six:
        raise ParameterError("step", "must be a number > 0 (s): a 6-DOF fit integrates by fixed steps", step)
    if speed is not None and thrust is not None:
        raise ParameterError("thrust, speed", "give at most one of the two")
    for run in runs:
        check_deflection(run.rudder, vehicle, "rudder_deg")
    if six:
        runs = _fit6.check_runs(runs, vehicle)
    compile_ = _fit6.compile_model6 if six else compile_checked
    model = compile_(vehicle, thrust, speed=speed) if (speed, thrust) != (None, None) else \
        compile_(vehicle, speed=DEFAULT_SPEED)
    data = _problem(runs, sigma, segment, float(model.U0) if current is True else None, six)
    n_int = len(names) + 2 * (current is True) + heading_bias
    n_meas = int(np.sum(np.asarray(data.w) > 0))
    if n_meas <= n_int + data.s0.shape[-1] * len(runs):
        raise ParameterError("runs", f"hold {n_meas} measurements, too few for {n_int} parameters and each run's "
                             "initial state")
    setup = _Setup(vehicle=vehicle, thrust=model.thrust, current=fixed_current, fit=names,
                   fit_current=current is True, fit_bias=bool(heading_bias), rtol=float(rtol), atol=float(atol),
                   max_steps=max_steps, substeps=None if step is None else substeps_for(data, step))
    return setup, data, runs


def substeps_for(data: _Problem, step: float) -> int:
    """The fixed steps per sample interval that keep every step of `data`'s segments
    within `step` (s): the longest interval over the step, rounded up."""
    longest = float(np.max(np.diff(np.asarray(data.ts), axis=1)))
    return max(1, math.ceil(longest / step * (1 - 1e-12)))


def _check_fit(fit, fittable=FITTABLE) -> tuple:
    if isinstance(fit, str):
        fit = tuple(s.strip() for s in fit.split(","))
    try:
        names = tuple(fit)
    except TypeError:
        raise ParameterError("fit", "must be names of coefficients", type(fit).__name__) from None
    unknown = [k for k in names if k not in fittable]
    if unknown or not names:
        raise ParameterError("fit", f"must name coefficients among {', '.join(fittable)}", list(names))
    if len(set(names)) != len(names):
        raise ParameterError("fit", "names a coefficient twice", list(names))
    return names


def _check_noise(noise, defaults=DEFAULT_NOISE) -> dict:
    sigma = dict(defaults)
    if noise is None:
        return sigma
    if not isinstance(noise, dict):
        raise ParameterError("noise", f"must be a dict over {', '.join(defaults)}", type(noise).__name__)
    unknown = [k for k in noise if k not in defaults]
    if unknown:
        raise ParameterError("noise", f"unknown channel(s) {', '.join(map(str, unknown))}: the channels are "
                             f"{', '.join(defaults)}")
    for k, v in noise.items():
        sigma[k] = check_positive_scalar(f"noise.{k}", v, "must be a number > 0 (the channel's standard deviation, "
                                         "SI units)")
    return sigma


def _problem(runs: list[Run], sigma: dict, segment: float, speed: float | None, six: bool = False) -> _Problem:
    """The runs cut into segments of about `segment` seconds, padded to one width; with
    `speed` (U0, m/s) a fitted current's start estimated from the runs (`_current_start`),
    else calm water. With `six` a 6-DOF fit's: 12 channels and states, the rudder and
    the planes as inputs (`_fit6`)."""
    c0 = np.zeros(2) if speed is None else _current_start(runs, speed)
    pieces = []
    for run in runs:
        n = run.t.size
        dt = float(np.median(np.diff(run.t)))
        k = max(1, int(round(run.duration / segment)))
        bounds = np.unique(np.round(np.linspace(0, n - 1, k + 1)).astype(int))
        if bounds.size < 2 or np.min(np.diff(bounds)) < 2:
            raise ParameterError("segment", f"is too short for {run.source}: a segment needs at least two samples "
                                 f"(the samples are {dt:g} s apart)", segment)
        z = _fit6.measured(run) if six else \
            np.stack([run.x, run.y, run.psi] + [np.full(n, np.nan) if getattr(run, c) is None else getattr(run, c)
                                                for c in ("u", "v", "r")], axis=-1)
        s0 = _fit6.start_states(run, _ground_velocity(run), c0) if six else _start_states(run, c0)
        inputs = _fit6.fins(run) if six else run.rudder
        for j, (a, b) in enumerate(zip(bounds[:-1], bounds[1:])):
            last = j == bounds.size - 2
            pieces.append((run, dt, a, b, last, z, s0, inputs))
    width = max(b - a + 1 for _, _, a, b, _, _, _, _ in pieces)
    channels, state_channels = (_fit6.CHANNELS6, _fit6.STATE_CHANNELS6) if six else (CHANNELS, _STATE_CHANNELS)
    noise = np.array([sigma[c] for c in channels])
    K = len(pieces)
    ts = np.zeros((K, width))
    dr = np.zeros((K, width) + pieces[0][7].shape[1:])
    zz = np.zeros((K, width, len(channels)))
    ww = np.zeros((K, width, len(channels)))
    end = np.zeros(K, dtype=np.int32)
    joined = np.zeros(K)
    s0s = np.zeros((K, len(state_channels)))
    for i, (run, dt, a, b, last, z, s0, inputs) in enumerate(pieces):
        m = b - a + 1
        ts[i, :m] = run.t[a:b + 1]
        ts[i, m:] = run.t[b] + dt * np.arange(1, width - m + 1)
        dr[i, :m] = inputs[a:b + 1]
        dr[i, m:] = inputs[b]
        stop = m if last else m - 1  # the shared sample b is measured by the next segment
        zi = z[a:a + stop]
        ok = np.isfinite(zi)
        zz[i, :stop] = np.where(ok, zi, 0.0)
        ww[i, :stop] = np.where(ok, 1.0 / noise, 0.0)
        end[i] = m - 1
        joined[i] = 0.0 if last else 1.0
        s0s[i] = s0[a]
    state_noise = np.array([sigma[c] for c in state_channels])
    as_j = lambda a: jnp.asarray(a)  # noqa: E731
    return _Problem(ts=as_j(ts), rudder=as_j(dr), z=as_j(zz), w=as_j(ww), end=jnp.asarray(end), joined=as_j(joined),
                    s0=as_j(s0s), state_noise=as_j(state_noise), current0=as_j(c0))


def _padded(data: _Problem, K: int, W: int, live: bool) -> _Problem:
    """`data` padded to `K` segments of `W` samples, a batch's common shape: a segment's
    times go on at its last interval, its rudder holds, the samples added are unweighted;
    the segments added repeat the last one's times and start, unweighted and joined to
    nothing. With `live` the segments are marked (`_Problem.live`)."""
    d = jax.tree.map(np.asarray, data)
    k, w = d.ts.shape
    extra = np.arange(1, W - w + 1)
    ts = np.concatenate([d.ts, d.ts[:, -1:] + (d.ts[:, -1:] - d.ts[:, -2:-1]) * extra], axis=1)
    rudder = np.concatenate([d.rudder, np.repeat(d.rudder[:, -1:], W - w, axis=1)], axis=1)
    zeros = np.zeros((k, W - w, d.z.shape[-1]))
    z, wt = np.concatenate([d.z, zeros], axis=1), np.concatenate([d.w, zeros], axis=1)
    more = lambda a, fill=None: np.concatenate([a, np.repeat(a[-1:], K - k, axis=0) if fill is None  # noqa: E731
                                                else np.full((K - k,) + a.shape[1:], fill, a.dtype)])
    return _Problem(ts=jnp.asarray(more(ts)), rudder=jnp.asarray(more(rudder)), z=jnp.asarray(more(z, 0.0)),
                    w=jnp.asarray(more(wt, 0.0)), end=jnp.asarray(more(d.end)), joined=jnp.asarray(more(d.joined, 0.0)),
                    s0=jnp.asarray(more(d.s0)), state_noise=data.state_noise, current0=data.current0,
                    live=jnp.asarray((np.arange(K) < k).astype(float)) if live else None)


def _ground_velocity(run: Run):
    """The body-frame velocity over ground (u, v) at every sample: the logged one where
    there is, else the derivative of the logged track."""
    t = run.t
    dx, dy = np.gradient(run.x, t), np.gradient(run.y, t)
    c, s = np.cos(run.psi), np.sin(run.psi)
    track = (c * dx + s * dy, -s * dx + c * dy)
    return tuple(fb if value is None else np.where(np.isfinite(value), value, fb)
                 for value, fb in zip((run.u, run.v), track))


def _current_start(runs: list[Run], speed: float) -> np.ndarray:
    """A fitted current's start (cx, cy) (m/s), by linear least squares over every sample
    of the runs: the body-frame velocity over ground is the current's body components plus
    the relative velocity, taken as (`speed`, 0); the sway equations (no drift through the
    water) weigh 1, the surge ones (a straight-running speed, which a turn lowers) 0.1."""
    rows, rhs = [], []
    for run in runs:
        u, v = _ground_velocity(run)
        c, s = np.cos(run.psi), np.sin(run.psi)
        rows += [np.stack([-s, c], axis=-1), 0.1 * np.stack([c, s], axis=-1)]
        rhs += [v, 0.1 * (u - speed)]
    return np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)[0]


def _start_states(run: Run, current) -> np.ndarray:
    """Start states (n, 6) (u_r, v_r, r, x, y, psi) at every sample: the velocity over
    ground (`_ground_velocity`) less the start current `current` (cx, cy) in the body
    frame, the logged yaw rate (else the heading's derivative), the logged position and
    heading."""
    u, v = _ground_velocity(run)
    c, s = np.cos(run.psi), np.sin(run.psi)
    r_track = np.gradient(run.psi, run.t)
    r = r_track if run.r is None else np.where(np.isfinite(run.r), run.r, r_track)
    uc, vc = current[0] * c + current[1] * s, -current[0] * s + current[1] * c
    return np.stack([u - uc, v - vc, r, run.x, run.y, run.psi], axis=-1)


def _result(setup: _Setup, data: _Problem, out: dict, runs: list) -> Identification:
    """The `Identification` of the fit's outputs `out` on `data`: of one fit (`runs` its
    runs), or of a batch at once (`data` and `out` with the batch's leading axis, `runs`
    a list of each fit's runs): the arithmetic on the whole batch, only the warnings
    fit by fit."""
    names = setup.fit
    batch = np.shape(out["status"])  # () for one fit, (B,) for a batch
    items = [runs] if not batch else runs
    params = list(names) + (["current_x", "current_y"] if setup.fit_current else []) + \
        (["heading_bias"] if setup.fit_bias else [])
    cov = np.asarray(out["cov"])
    scale = np.concatenate([np.asarray(_scales(setup)), np.full(2 * setup.fit_current, CURRENT_SCALE),
                            np.full(int(setup.fit_bias), BIAS_SCALE)])
    cov_phys = cov * np.outer(scale, scale)
    sd_scaled = np.sqrt(np.diagonal(cov, axis1=-2, axis2=-1))
    sd = sd_scaled * scale
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov_phys / (sd[..., :, None] * sd[..., None, :])
    n = len(names)
    sv = np.asarray(out["singular"])
    noise_scale = np.sqrt(np.asarray(out["s2"]))
    pick = (lambda a, j: a[j]) if batch else (lambda a, j: a)  # noqa: E731
    warnings = tuple(tuple(_warnings(params, pick(sd_scaled, j), pick(sv, j), pick(np.asarray(out["vectors"]), j),
                                     float(pick(noise_scale, j))) + [note for run in item for note in run.notes])
                     for j, item in enumerate(items))
    coeffs = np.asarray(out["coeffs"])
    start = _starts(setup)
    base = setup.vehicle if not batch else jax.tree.map(lambda a: jnp.broadcast_to(a, batch + jnp.shape(a)),
                                                        setup.vehicle)
    fitted = with_totals(base, names, jnp.moveaxis(jnp.asarray(coeffs), -1, 0))
    i = n
    current_xy = current_cov = bias = bias_std = None
    if setup.fit_current:
        current_xy, current_cov = np.asarray(out["current"]), cov_phys[..., i:i + 2, i:i + 2]
        i += 2
    if setup.fit_bias:
        bias, bias_std = np.asarray(out["bias"]), np.asarray(sd[..., i])
    K = np.shape(data.s0)[-2]
    return Identification(
        fit=names, value=coeffs, std=sd[..., :n], start=np.broadcast_to(np.asarray(start), coeffs.shape),
        current_velocity=current_xy, current_covariance=current_cov, heading_bias=bias, heading_bias_std=bias_std,
        parameters=tuple(params), correlation=corr, singular_values=sv,
        condition_number=np.asarray(sv[..., 0] / sv[..., -1]), residual_rms=np.asarray(out["rms"]),
        noise_scale=np.asarray(noise_scale), n_measurements=np.asarray(out["n_meas"]),
        n_segments=np.asarray(np.full(batch, K) if data.live is None else np.sum(np.asarray(data.live), axis=-1)),
        iterations=np.asarray(out["iterations"]), status=np.asarray(out["status"]),
        warnings=warnings[0] if not batch else warnings, vehicle=fitted, states=np.asarray(out["states"]),
        times=np.asarray(data.ts), measured=np.asarray(data.z), predicted=np.asarray(out["predicted"]),
        logged=np.asarray(data.w) > 0, channels=_fit6.CHANNELS6 if setup.vehicle.six_dof else CHANNELS,
    )


def _warnings(params, sd_scaled, sv, vectors, noise_scale) -> list[str]:
    """Sentences naming what the data do not determine: the least determined combination
    of the scaled parameters where its standard error exceeds `IDENTIFIABLE` (the
    parameters that make it up), and each other parameter whose own does."""
    out, named = [], set()
    worst = noise_scale / sv[-1] if sv[-1] > 0 else math.inf
    if worst > IDENTIFIABLE:
        v = vectors[:, -1]
        v = v / v[np.argmax(np.abs(v))]
        parts = [(p, c) for p, c in zip(params, v) if abs(c) >= 0.2]
        named = {p for p, _ in parts}
        combo = " ".join(f"{'+' if c > 0 else '-'} {abs(c):.2g} {p}" for p, c in parts).lstrip("+ ")
        out.append(f"not identifiable from these data: {' and '.join(p for p, _ in parts)} (the combination "
                   f"{combo}, scaled, has a standard error of {_percent(worst)}); fit fewer of them, or add a run "
                   "that excites them (another manoeuvre, a larger rudder)")
    out += [f"{p} is poorly determined: standard error {_percent(s)} of its scale"
            for p, s in zip(params, sd_scaled) if s > IDENTIFIABLE and p not in named]
    return out


def _percent(x: float) -> str:
    return "inf" if not math.isfinite(x) else f"{100 * x:.3g} %"
