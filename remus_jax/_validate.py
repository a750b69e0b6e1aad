"""The edge checks of the package: one rule per kind of value (docs/architecture.md,
"Validation").

Every public function checks what it is given here, before it computes: a number or an
array of numbers (`float_array`, `number_array`), a finite value with a rule (`check`),
one number (`check_scalar`), a positive value (`check_positive`), a count
(`check_count`), tolerances (`check_tolerances`), float64 (`require_float64`,
`check_float64_leaves`), a batch (`batch_length`, `batch_shape`), a state or a batch of
states (`as_states`), the memory a request needs (`check_memory`), devices
(`check_devices`), a (lower, upper) pair (`check_bounds_pair`), a rudder angle within the
fin's maximum deflection (`check_deflection`), the vehicle (`check_vehicle`,
`check_single`), the compiled model (`check_model`) and a steady current
(`check_steady_current`). A broken rule is a `ParameterError` naming the field.

Concrete values are checked at once. A traced value (inside a user's `jax.jit`) is
never skipped: what can be read from its dtype and shape is checked at once, and `check`
returns the value carrying its rule (`eqx.error_if`), so a wrong value raises when the
program runs, with the same message. The package's own batch programs are not checked
this way: their items report a status instead.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import _misc
from ._errors import ParameterError, physics_warning


def concrete(x) -> np.ndarray | None:
    """The value of `x` as a numpy array, or None while it is being traced."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def show(v: np.ndarray):
    """A value for an error message: a float, or a list for an array."""
    v = np.asarray(v)
    return v.tolist() if v.ndim or v.dtype.kind == "c" else float(v)


def _check_dtype(field: str, dt) -> None:
    """The rule of every number's dtype: no bools, nothing but numbers, no float32 (or
    complex64): a value of less than double precision has lost its digits already."""
    dt = np.dtype(dt)
    if dt.kind == "b":
        raise ParameterError(field, "must be a number, not a bool")
    if dt.kind not in "fiuc":
        raise ParameterError(field, "must be a number", dt.name)
    if dt.kind in "fc" and dt.itemsize < (8 if dt.kind == "f" else 16):
        raise ParameterError(field, f"holds {dt.name} values, which have lost digits already: give Python floats "
                             "or float64 arrays (and enable float64 before building any array)")


def _refuse_non_number(field: str, x) -> None:
    if isinstance(x, (str, bytes, bool, np.bool_)) or x is None:
        raise ParameterError(field, "must be a number", x)


def float_array(x, field: str | None = None):
    """`x` as an array of the default float dtype (float64 once `jax_enable_x64` is on).

    Refused with a ParameterError naming `field`: text and bools (a number was meant, and
    `True` would silently be 1.0), and floats of less than double precision (a float32
    value has lost its digits already: `np.float32(3.12)` is 3.119999886)."""
    name = field or "value"
    _refuse_non_number(name, x)
    dt = getattr(x, "dtype", None)
    if dt is not None:
        _check_dtype(name, dt)
    try:
        if not isinstance(x, jax.Array):  # numbers through numpy: no XLA program for the conversion
            x = np.asarray(x, dtype=jnp.result_type(float))
        return jnp.asarray(x, dtype=jnp.result_type(float))
    except (TypeError, ValueError):
        raise ParameterError(name, "must be a number or an array of numbers", type(x).__name__) from None


def float_field(name: str, rule: str | None = None, ok=None, *, finite: bool = True, **kwargs):
    """An equinox field of floats converted by `float_array` (refusing text, bools and
    float32 with a ParameterError naming `name`). With a `rule` (and `ok`, as `check`
    takes them) the field declares its rule: `check_fields` applies it to a concrete
    value, and a traced value is converted to one that carries it, so a Module built
    inside `jax.jit` with a wrong value raises when the program runs."""
    def convert(x):
        x = float_array(x, name)
        if rule is not None and isinstance(x, jax.core.Tracer):
            x = check(name, x, rule, ok, finite=finite)
        return x

    metadata = {"rule": (name, rule, ok, finite)} if rule is not None else {}
    return eqx.field(converter=convert, metadata=metadata, **kwargs)


def check_fields(module) -> None:
    """The rules the fields of `module` declare (`float_field`), in the order of the
    fields, on their concrete values (traced values carry them already)."""
    for f in dataclasses.fields(module):
        if "rule" in f.metadata:
            name, rule, ok, finite = f.metadata["rule"]
            value = getattr(module, f.name)
            if not isinstance(value, jax.core.Tracer):
                check(name, value, rule, ok, finite=finite)


def number_array(field: str, value) -> np.ndarray | None:
    """The concrete value of `value` as a float numpy array (None while traced, once its
    dtype is checked); text, a bool, None, float32 or anything else that is not a number
    of double precision is a ParameterError naming `field`."""
    if isinstance(value, jax.core.Tracer):
        _check_dtype(field, value.dtype)
        return None
    _refuse_non_number(field, value)
    a = np.asarray(value)
    if a.dtype.kind == "b":
        raise ParameterError(field, "must be a number, not a bool", show(a))
    if a.dtype.kind not in "fiuc":
        raise ParameterError(field, "must be a number", value if a.ndim == 0 else type(value).__name__)
    _check_dtype(field, a.dtype)
    return a.astype(float) if a.dtype.kind != "c" else a


def check(field: str, value, rule: str, ok, *, finite: bool = True):
    """`value`, checked: every element finite (unless `finite=False`) and `ok(value)`
    true (`ok=None`: finiteness alone); else a ParameterError for `field` with `rule`.

    A traced value is returned carrying the same rule (`eqx.error_if`): use the returned
    value, and a wrong value raises when the program runs."""
    v = number_array(field, value)
    if v is None:
        a = jnp.asarray(value)
        if finite:
            value = eqx.error_if(value, ~jnp.all(jnp.isfinite(a)), f"{field}: must be finite")
        if ok is not None:
            value = eqx.error_if(value, ~jnp.all(ok(a)), f"{field}: {rule}")
        return value
    if finite and not np.all(np.isfinite(v)):
        raise ParameterError(field, "must be finite", show(v))
    if ok is not None and not np.all(ok(v)):
        raise ParameterError(field, rule, show(v))
    return value


def check_scalar(field: str, value, rule: str = "must be a finite number", ok=None) -> float:
    """One concrete, finite real number (not an array, text, a bool or a traced value) for
    which `ok` (if given) holds, as a float; otherwise a ParameterError naming `field` with
    `rule`."""
    v = number_array(field, value)
    if v is None:
        raise ParameterError(field, rule + " (a concrete number, not a traced value)", type(value).__name__)
    if v.ndim != 0 or v.dtype.kind == "c" or not np.isfinite(v) or (ok is not None and not ok(v)):
        raise ParameterError(field, rule, show(v))
    return float(v)


def check_positive_scalar(field: str, value, rule: str = "must be a number > 0") -> float:
    """One concrete, finite number > 0, as a float (`check_scalar`)."""
    return check_scalar(field, value, rule, lambda v: v > 0)


def check_positive(field: str, value):
    """`value` finite and > 0 (every element): `check` with the rule "must be > 0"."""
    return check(field, value, "must be > 0", lambda v: v > 0)


def check_count(field: str, value, minimum: int | None = 1, rule: str | None = None) -> int:
    """`value` as an int, checked: a whole number (an int, a numpy integer, or a float
    with no fraction such as `1e5`), >= `minimum` (None: any). A fraction (`1.5`), a
    bool, text or NaN raise a ParameterError naming `field`: a count is never rounded
    silently. `rule` replaces the default rule for a value below `minimum`."""
    if isinstance(value, jax.core.Tracer):
        raise ParameterError(field, "must be a whole number (a concrete count, not a traced value)")
    x = value.item() if isinstance(value, (np.ndarray, np.generic, jax.Array)) and np.ndim(value) == 0 else value
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise ParameterError(field, "must be a whole number", value)
    if isinstance(x, (float, np.floating)) and not (np.isfinite(x) and float(x).is_integer()):
        raise ParameterError(field, "must be a whole number (a count is not rounded)", value)
    n = int(x)
    if minimum is not None and n < minimum:
        raise ParameterError(field, rule or f"must be >= {minimum}", value)
    return n


def check_memory(field: str, n: int, bytes_per_item: float, what: str) -> None:
    """Refuse, before allocating, a request of `n` items of about `bytes_per_item` bytes
    each (the peak, copies included) that would not fit in the memory available now: a
    ParameterError naming `field`, the estimate and the largest `n` that fits."""
    need = float(n) * float(bytes_per_item)
    have = _misc.available_memory()
    if have is None or need <= have:
        return
    fits = max(1, int(have // bytes_per_item))
    raise ParameterError(field, f"{n:,} {what} need about {need / 2**30:,.1f} GiB of memory, and "
                         f"{have / 2**30:,.1f} GiB is available: ask for at most about {fits:,} at once", n)


def check_tolerances(rtol, atol, prefix: str = "") -> None:
    """rtol and atol: numbers, finite and > 0 (the fields named `prefix + "rtol"`, ...);
    a traced tolerance is refused (a tolerance sets the program, it is not data)."""
    for name, value in ((prefix + "rtol", rtol), (prefix + "atol", atol)):
        check_scalar(name, value, "must be > 0", lambda x: x > 0)


def require_float64(where: str) -> None:
    """Refuse to compute in float32: the tolerances and verdicts of this package need
    float64, and float32 would silently return wrong answers (None, [] or an unconverged
    design)."""
    if not jax.config.jax_enable_x64:
        raise ParameterError(
            "jax_enable_x64",
            f"{where} needs float64: call jax.config.update(\"jax_enable_x64\", True) at the start of "
            "your program, before creating any vehicle or array (or set JAX_ENABLE_X64=1)",
        )


def check_float64_leaves(tree, field: str) -> None:
    """Refuse a pytree holding float32 leaves (built before float64 was switched on)."""
    for leaf in jax.tree.leaves(tree):
        dt = getattr(leaf, "dtype", None)
        if dt is not None and jnp.issubdtype(dt, jnp.floating) and jnp.dtype(dt) != jnp.float64:
            raise ParameterError(
                field,
                f"holds {jnp.dtype(dt).name} values: it was built before jax_enable_x64 was switched on; "
                "build it again after jax.config.update(\"jax_enable_x64\", True)",
            )


def batch_shape(tree) -> tuple:
    """The common shape of the leaves of a pytree of scalars-or-batches ((): one item)."""
    shapes = {np.shape(x) for x in jax.tree.leaves(tree)}
    if len(shapes) != 1:
        raise ParameterError("vehicle", "leaves disagree on the batch shape", sorted(shapes))
    return shapes.pop()


def batch_length(tree, field: str, *, single: bool = False) -> int | None:
    """The length n of a batch: every leaf of `tree` with the same single leading axis n.
    With `single=True` one item (every leaf a scalar) is allowed too and gives None.
    Anything else raises a ParameterError naming `field`. The one test of "is a batch"."""
    shapes = {np.shape(x) for x in jax.tree.leaves(tree)}
    if single and shapes <= {()}:
        return None
    if len(shapes) == 1 and len(shape := next(iter(shapes))) == 1:
        return shape[0]
    rule = f"must be one {field} or a batch" if single else "must be a batch"
    raise ParameterError(field, f"{rule}: every leaf with the same single leading axis", sorted(shapes))


def as_states(y, field: str, n_components=(3, 6), *, batch: bool | None = None) -> np.ndarray:
    """A state or a batch of states as a float numpy array, checked: finite, last axis of
    one of `n_components` lengths (None: any length >= 1); `batch=True` requires shape
    (n, k) with n >= 1, `batch=False` shape (k,). A traced state is refused (states are
    data the package batches and pads on the host)."""
    if isinstance(y, jax.core.Tracer):
        raise ParameterError(field, "must be concrete states (an array), not a traced value")
    raw = np.asarray(y)
    if raw.dtype.kind in "bUS":
        raise ParameterError(field, "must be an array of numbers", raw.dtype.name)
    if raw.dtype.kind == "f" and raw.dtype.itemsize < 8:
        raise ParameterError(field, f"holds {raw.dtype.name} values, which have lost digits already: give float64")
    try:
        a = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(field, "must be an array of numbers") from None
    want = "k" if n_components is None else " or ".join(str(k) for k in n_components)
    if n_components is None and (a.ndim < 1 or a.shape[-1] < 1):
        raise ParameterError(field, "must hold at least one state component", a.shape)
    if n_components is not None and (a.ndim < 1 or a.shape[-1] not in n_components):
        raise ParameterError(field, f"last axis must have {want} components", a.shape)
    if batch is True and (a.ndim != 2 or a.shape[0] < 1):
        raise ParameterError(field, f"must have shape (n, {want}) with n >= 1", a.shape)
    if batch is False and a.ndim != 1:
        raise ParameterError(field, f"must have shape ({want},)", a.shape)
    if not np.all(np.isfinite(a)):
        raise ParameterError(field, "must be finite")
    return a


def check_devices(devices) -> tuple:
    """The devices a batch is split across, as a tuple: all of JAX's for None, else a
    non-empty sequence of distinct `jax.Device`s (a `ParameterError` naming `devices`
    otherwise; a single device is a sequence of one, `[device]`)."""
    if devices is None:
        return tuple(jax.devices())
    try:
        devices = tuple(devices)
    except TypeError:
        raise ParameterError("devices", "must be a sequence of jax devices (jax.devices())",
                             type(devices).__name__) from None
    if not devices or not all(isinstance(d, jax.Device) for d in devices):
        raise ParameterError("devices", "must be a non-empty sequence of jax devices (jax.devices())",
                             [type(d).__name__ for d in devices])
    if len(set(devices)) < len(devices):
        raise ParameterError("devices", "must not name a device twice", [str(d) for d in devices])
    return devices


def check_bounds_pair(name, pair, *, positive: bool = True, strict: bool = True, what: str = "numbers",
                      shape: tuple | None = None, finite: bool = True):
    """(lower, upper) as two floats: a pair of finite numbers (`what` names them in the
    message; text, bools and float32 refused as `number_array` refuses them), lower <
    upper (`strict=False`: lower <= upper) and, with `positive` (scale factors, bounds on
    a log scale), 0 < lower; else a ParameterError naming `name`.

    With `shape` (a box, e.g. `(n,)`) each bound is a number or an array broadcast to
    `shape`, the order holds in every component, and the pair is returned as two float
    numpy arrays; `finite=False` lets a bound be infinite (an open side; NaN is refused
    all the same)."""
    def refuse():
        many = "" if shape is None else f" or arrays of shape {tuple(shape)}"
        raise ParameterError(name, f"must be a pair (lower, upper) of {what}{many}",
                             pair if isinstance(pair, (str, bytes, tuple, list, float, int)) else type(pair).__name__)

    if isinstance(pair, (str, bytes)) or not hasattr(pair, "__len__") or len(pair) != 2:
        refuse()
    lo, hi = (number_array(name, x) for x in pair)
    if lo is None or hi is None:
        raise ParameterError(name, f"must be a pair (lower, upper) of concrete {what}, not traced values")
    if lo.dtype.kind == "c" or hi.dtype.kind == "c" or (shape is None and (lo.ndim or hi.ndim)):
        refuse()
    if shape is not None:
        try:
            lo, hi = (np.broadcast_to(b, tuple(shape)).copy() for b in (lo, hi))
        except ValueError:
            refuse()
    shown = (show(lo), show(hi))
    if np.any(np.isnan(lo)) or np.any(np.isnan(hi)) or (finite and not (np.all(np.isfinite(lo))
                                                                        and np.all(np.isfinite(hi)))):
        raise ParameterError(name, "must be finite" if finite else "must not be NaN", shown)
    if positive and np.any(lo <= 0):
        raise ParameterError(name, "lower bound must be > 0 (factors are positive)", shown)
    if strict and not np.all(lo < hi):
        raise ParameterError(name, "must satisfy lower < upper (empty or inverted bounds)"
                             + ("" if shape is None else " in every component"), shown)
    if not strict and not np.all(lo <= hi):
        raise ParameterError(name, "min must be <= max", shown)
    return (float(lo), float(hi)) if shape is None else (lo, hi)


def check_deflection(angle, vehicle, field: str = "rudder", fin: str = "rudder"):
    """`angle`, a fixed fin deflection (rad), refused beyond the vehicle's maximum
    deflection (`Rudder.max_deflection` of its fin pair `fin`, "rudder" or "planes" (the
    stern planes); the smallest over a batch); nothing to check for a fin angle given as
    a function (which must saturate itself). A traced angle (or vehicle) is returned
    carrying the rule (`eqx.error_if`)."""
    if angle is None or callable(angle):
        return angle
    pair = getattr(vehicle, fin)
    what = "the rudder's" if fin == "rudder" else "the stern planes'"
    where = "Rudder.max_deflection" if fin == "rudder" else "vehicle.planes.max_deflection"
    v, limit = concrete(angle), concrete(pair.max_deflection)
    if v is None or limit is None:
        lim = jnp.min(jnp.asarray(pair.max_deflection))
        a = jnp.asarray(angle)
        return eqx.error_if(angle, jnp.any(jnp.isfinite(a)) & jnp.any(jnp.abs(a) > lim * (1 + 1e-12)),
                            f"{field}: must be within {what} maximum deflection ({where})")
    limit = float(np.min(limit))
    if np.any(np.isfinite(v)) and np.any(np.abs(v) > limit * (1 + 1e-12)):
        raise ParameterError(field, f"must be within {what} maximum deflection of +-{np.degrees(limit):.4g} deg "
                             f"(+-{limit:.6g} rad; {where})", show(v))
    return angle


#: How many hull lengths from the centre of buoyancy a rudder may sit before a warning.
ARM_LENGTHS = 5.0


def check_vehicle(vehicle, where: str) -> None:
    """The edge check of every public function of a vehicle: float64 on, a `Vehicle`,
    its leaves float64 (not built before float64 was switched on). Called once per public
    call: the package's inner functions take a checked vehicle (or its `Model`)."""
    from ._vehicle import Vehicle

    require_float64(where)
    if not isinstance(vehicle, Vehicle):
        raise ParameterError("vehicle", f"{where} takes a remus_jax.Vehicle", type(vehicle).__name__)
    check_float64_leaves(vehicle, "vehicle")
    arm, length = concrete(vehicle.rudder.arm), concrete(vehicle.hull.length)
    if arm is not None and length is not None and np.any(np.abs(arm) > ARM_LENGTHS * length):
        physics_warning(f"rudder.arm = {show(arm)} m: the rudders sit more than {ARM_LENGTHS:g} hull lengths from "
                        "the centre of buoyancy, far beyond any tail; computing on")


def check_single(vehicle, where: str) -> None:
    """`check_vehicle`, and raise a ParameterError unless `vehicle` is one vehicle (every
    leaf a scalar)."""
    check_vehicle(vehicle, where)
    if any(np.ndim(x) != 0 for x in jax.tree.leaves(vehicle)):
        raise ParameterError("vehicle", f"{where} takes a single vehicle, not a batch")


def check_model(model, field: str) -> None:
    """The reduced coefficients and U0 of a compiled `Model` finite (a coefficient or
    rudder scale beyond float64's range overflows there, and every result would be NaN);
    U0 below the speed of sound; a `PhysicsWarning` for a speed far beyond the
    coefficients' range. For a model built from traced values these follow from the
    vehicle's and the thrust's own rules, checked when they were given."""
    from ._model import _COEFFICIENT_NAMES, PLAUSIBLE_SPEED, SOUND_SPEED

    leaves = {name: concrete(getattr(model.coefficients, name)) for name in _COEFFICIENT_NAMES}
    if any(v is None for v in leaves.values()):
        return
    bad = [name for name, v in leaves.items() if not np.all(np.isfinite(v))]
    if bad:
        raise ParameterError("coefficients", f"the reduced coefficients of Eq. 12 are not finite ({', '.join(bad)}): a "
                             "coefficient or rudder scale is beyond float64's range")
    u0 = concrete(model.U0)
    if u0 is not None and np.any(u0 > SOUND_SPEED):
        raise ParameterError(field, f"gives a straight-running speed U0 = {float(np.max(u0)):.4g} m/s, beyond the "
                             f"speed of sound in sea water ({SOUND_SPEED:g} m/s), where a model of incompressible "
                             "flow means nothing", show(concrete(model.thrust) if field == "thrust" else u0))
    if u0 is not None and np.any(u0 > PLAUSIBLE_SPEED):
        physics_warning(f"U0 = {float(np.max(u0)):.4g} m/s: the straight-running speed is beyond {PLAUSIBLE_SPEED:g} "
                        "m/s, far outside the range the coefficients describe (the REMUS 100 runs at up to about "
                        "2.6 m/s); computing on")


def check_steady_current(current, field: str = "current") -> None:
    """None or one steady uniform `Current` (not a batch, built in float64), else a
    ParameterError naming `field`."""
    from ._current import Current

    if current is None:
        return
    if not isinstance(current, Current):
        raise ParameterError(field, "must be a steady uniform remus_jax.Current (e.g. "
                             "rj.Current.from_degrees(0.5, 90)) or None", type(current).__name__)
    check_float64_leaves(current, field)
    if jnp.ndim(current.speed) != 0 or jnp.ndim(current.direction) != 0:
        raise ParameterError(field, "must be one current, not a batch", tuple(jnp.shape(current.speed)))

