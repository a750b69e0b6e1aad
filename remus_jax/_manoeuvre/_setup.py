"""Validation at the edge: a vehicle (or a batch), its thrust, the rudder's rate, the
integration method, rudder angles and times, checked once before anything is traced."""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from .._current import as_one_current
from .._errors import ParameterError
from .._flows_io import check_time_span
from .._integrate._methods import AbstractBatchMethod, Lanes, check_method
from .._misc import pad_to_multiple
from .._model import Model, compile_model
from .._validate import as_states, batch_shape, check_count, check_deflection, check_devices, check_float64_leaves, \
    check_positive_scalar, check_scalar, number_array, require_float64
from .._vehicle import Vehicle


@dataclasses.dataclass(frozen=True)
class _Setup:
    model: Model  # leaves (n_designs,)
    n_designs: int
    batched: bool
    vehicle: Vehicle  # as given (checked): its rudder's maximum deflection bounds the angles
    max_deflection: np.ndarray  # (n_designs,)
    rate: np.ndarray  # (n_designs,)
    length: np.ndarray
    U0: np.ndarray
    Q: np.ndarray
    method: AbstractBatchMethod
    current: Any = None  # None (calm water), or an AbstractCurrent for every lane
    start: tuple = (0.0, 0.0, 0.0)  # (x0, y0, psi0) (m, m, rad), in a current
    t0: float = 0.0  # the start time (s), in a current


def _with_current(setup: _Setup, current, start, t0) -> _Setup:
    """The set-up in a current (`turning_test`'s and `zigzag_test`'s `current`, `start`,
    `t0`), checked: one current for every item; a start pose (x0, y0, psi0) and a start
    time, which a refusing grid's time axis must hold. None: calm water, the set-up as it
    is (and `start`, `t0` must be left at their defaults)."""
    if current is None:
        if np.any(as_states(start, "start", (3,), batch=False) != 0):
            raise ParameterError("start", "places a manoeuvre in a current: give current=", start)
        if t0 != 0.0:
            raise ParameterError("t0", "places a manoeuvre in a current: give current=", t0)
        return setup
    current = as_one_current(current, "a manoeuvre")
    start = as_states(start, "start", (3,), batch=False)
    t0 = check_scalar("t0", t0, "must be a finite time (s)")
    check_time_span(current, t0, t0, field="t0")
    return dataclasses.replace(setup, current=current, start=tuple(float(x) for x in start), t0=t0)


def _from_start(setup: _Setup, at_y):
    """The ground track at the targets, `at_y` (n, J, 6 or 8), in the frame of the start:
    `(along, across, turned)` (n, J) the distance along the start's heading and across it
    (m) and the heading change since the start (rad)."""
    x0, y0, psi0 = setup.start
    dx, dy = at_y[..., 3] - x0, at_y[..., 4] - y0
    c, s = np.cos(psi0), np.sin(psi0)
    return c * dx + s * dy, -s * dx + c * dy, at_y[..., 5] - psi0


def _setup(vehicle, thrust, rate_limit, method, where: str) -> _Setup:
    require_float64("remus_jax")
    if not isinstance(vehicle, Vehicle):
        raise ParameterError("vehicle", f"{where} takes a remus_jax.Vehicle", type(vehicle).__name__)
    check_float64_leaves(vehicle, "vehicle")
    shape = batch_shape(vehicle)
    if len(shape) > 1:
        raise ParameterError("vehicle", "must be one vehicle or a batch with one leading axis", shape)
    batched = len(shape) == 1
    n = shape[0] if batched else 1
    thrust = np.asarray(thrust, dtype=float)
    if thrust.ndim > 1 or (thrust.ndim == 1 and thrust.shape != (n,)):
        raise ParameterError("thrust", f"must be a number or one per vehicle ({n})", thrust.shape)
    # The model's leaves as numpy arrays, one per design: the lanes are gathered from them
    # in numpy (no XLA program per indexing), and passed to the compiled programs as they are.
    model = compile_model(vehicle, np.broadcast_to(thrust, shape))
    model = jax.tree.map(lambda a: np.broadcast_to(np.asarray(a), (n,)), model)
    rate = np.broadcast_to(np.asarray(vehicle.rudder.rate_limit, float), (n,))
    if rate_limit is not None:
        number_array("rate_limit", rate_limit)  # a number: not text or a bool
        try:
            r = float(rate_limit)
        except (TypeError, ValueError):
            raise ParameterError("rate_limit", "must be a number (rad/s) or None", type(rate_limit).__name__) \
                from None
        if not r > 0:  # NaN too
            raise ParameterError("rate_limit", "must be > 0 (rad/s; inf: the rudder steps instantaneously)", r)
        rate = np.full((n,), r)
    if method is None:
        method = Lanes()
    # By what the method offers, not its type: each lane ends at its own event or time.
    if not (isinstance(method, AbstractBatchMethod) and method.supports_events and method.supports_own_t1):
        raise ParameterError("method", "manoeuvres locate their events on the lanes integrator: give "
                             "remus_jax.Lanes(rtol, atol, max_steps) (a method that supports events and each "
                             "lane's own end time)", type(method).__name__)
    check_method(method)  # tolerances, max_steps, compaction a bool
    if not getattr(method, "compaction", True):
        raise ParameterError("method.compaction", "manoeuvres always compact their lanes (each ends at its own "
                             "event); leave it True", method.compaction)
    return _Setup(model=model, n_designs=n, batched=batched, vehicle=vehicle,
                  max_deflection=np.broadcast_to(np.asarray(vehicle.rudder.max_deflection, float), (n,)),
                  rate=rate, length=np.broadcast_to(np.asarray(vehicle.hull.length, float), (n,)),
                  U0=np.asarray(model.U0), Q=np.asarray(model.coefficients.Q), method=method)


def _check_angles(field, angles, setup: _Setup, *, allow_zero=False, what="rudder angle"):
    """Rudder angles (rad): finite, within every design's maximum deflection (the one
    rule, `check_deflection`), nonzero unless `allow_zero`. Returns a 1-D numpy array."""
    number_array(field, angles)  # numbers: not text, bools or float32
    try:
        a = np.asarray(angles, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(field, f"must be a {what} in rad, or an array of them") from None
    scalar = a.ndim == 0
    a = np.atleast_1d(a)
    if a.ndim != 1 or a.size < 1:
        raise ParameterError(field, f"must be a {what} in rad or a 1-D array of them", a.shape)
    if not np.all(np.isfinite(a)):
        raise ParameterError(field, "must be finite (rad)", a.tolist() if not scalar else float(a[0]))
    check_deflection(a, setup.vehicle, field)
    if not allow_zero and np.any(a == 0):
        raise ParameterError(field, f"must be nonzero (a {what} of 0 gives no manoeuvre)", 0.0)
    return a


def _seconds(field, value, default) -> float:
    """A time (s): a number > 0 and finite, or `default` for None."""
    return default if value is None else check_positive_scalar(field, value)


def _times(setup: _Setup, settle_time, max_time, settle_field="settle_time", settle_default=400.0):
    # Time scales with L/U0 (Eq. 11 is homogeneous of degree 2 in the speeds). A hold for
    # a steady state ends once settled, so a long default costs only where none is reached:
    # 400 L/U0 lets a steady state of decay rate down to about 0.03 U0/L settle.
    scale = float(np.max(setup.length / setup.U0))
    return (_seconds(settle_field, settle_time, settle_default * scale),
            _seconds("max_time", max_time, 400.0 * scale))


def _turn_setup(vehicle, thrust, rudder, rate_limit, method, where, settle_time, max_time, settle_tol):
    """The prologue of a test that starts with a turn at `rudder` (the turning circle, the
    pull-out): the set-up, the rudder angles (default the smallest maximum deflection of
    the batch), the hold and time limits, and the settle tolerance, each checked."""
    setup = _setup(vehicle, thrust, rate_limit, method, where)
    if rudder is None:
        rudder = float(np.min(setup.max_deflection))
    rudders = _check_angles("rudder", rudder, setup)
    settle_time, max_time = _times(setup, settle_time, max_time)
    return setup, rudder, rudders, settle_time, max_time, check_positive_scalar("settle_tol", settle_tol)


def _lanes_of(setup: _Setup, n_per_design: int):
    """(model with one leaf per lane, design index per lane, lane count padded to 8)."""
    idx = np.repeat(np.arange(setup.n_designs), n_per_design)
    n = idx.size
    padded = pad_to_multiple(idx, 8)
    model = jax.tree.map(lambda a: a[padded], setup.model)
    return model, idx, n, padded


def _check_chunking(chunk, devices):
    rule = "must be a positive multiple of 8"
    n = check_count("chunk", chunk, 8, rule)
    if n % 8:
        raise ParameterError("chunk", rule, chunk)
    return n, check_devices(devices)


def _single(vehicle, where):
    if isinstance(vehicle, Vehicle) and batch_shape(vehicle) != ():
        raise ParameterError("vehicle", f"{where} takes a single vehicle, not a batch")
