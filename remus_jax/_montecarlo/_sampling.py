"""Sampling the inputs of a Monte Carlo run: current speed and direction distributions
(values: `Rayleigh(0.5)`, `Uniform(0, 360)`, ...), the Gauss-Markov variation of a
current, and the initial disturbances. Text forms (`rayleigh:0.5`) are the command line's:
`remus_jax.cli._distributions` parses them; `to_text()` writes them (a run's configuration).

**Randomness.** Sample `i` draws from `fold_in(key(seed), i)`: its current and
disturbance depend on the seed and on `i` only, not on the chunking or the devices.
"""


import abc
import dataclasses
import functools
import math
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._current import Current
from .._errors import ParameterError
from .._misc import module_repr
from .._validate import check, check_count, check_scalar, concrete, require_float64

__all__ = ["Distribution", "Fixed", "Uniform", "Rayleigh", "LogNormal", "VonMises", "GaussMarkov", "sample_currents",
           "sample_disturbances", "sample_inputs", "DEFAULT_DISTURBANCE", "disturbance_sigma", "as_distribution",
           "as_variation", "KINDS", "FIELD_PARAMETERS", "as_field_variation", "sample_field"]


#: The parameters of a field that a Monte Carlo run may vary per sample (`field_variation`;
#: `remus_jax.currents.PerturbedCurrent`): a time offset (s), a shift north and east (m)
#: and a scale of the field's velocity.
FIELD_PARAMETERS = ("time_offset", "shift_north", "shift_east", "scale")
#: Their units, in errors.
_UNITS = {"speed": "m/s", "direction": "degrees towards", "time_offset": "s", "shift_north": "m", "shift_east": "m",
          "scale": "dimensionless"}


def _param(name: str):
    """A distribution's parameter: one finite real number (`check_scalar`), kept as a
    Python float; a traced value (a distribution built inside `jax.vmap` or `jax.jit`) is
    kept as it is, its rule checked by `__check_init__`."""
    return eqx.field(converter=lambda x: x if isinstance(x, jax.core.Tracer)
                     else check_scalar(name, x, "must be one finite real number"))


class Distribution(eqx.Module):
    """A distribution of a current's speed (m/s) or direction (degrees towards: the
    direction the water flows towards, from the earth x axis), or of a field parameter
    (`FIELD_PARAMETERS`: a time offset in s, a shift in m, a scale without unit): a value,
    such as `Rayleigh(0.5)` or `Uniform(0, 360)`. Its numbers are in the unit of the
    quantity it describes (none for a scale).

    Speeds: `Fixed`, `Uniform` (0 <= low), `Rayleigh`, `LogNormal`; directions: `Fixed`,
    `Uniform`, `VonMises`. `sample(key, shape)` draws samples (pure jax: `jit` and `vmap`
    apply; the parameters are leaves, so one compilation serves every value);
    `to_text()` is the command line's form of it (`rayleigh:0.5`).

    **Arguments:** those of the subclass built (each a real number, checked when built;
    a `ParameterError` names the field, for example `Rayleigh.mean`).
    """

    #: The command line's name of the kind, and the quantities it may describe.
    kind: ClassVar[str]
    quantities: ClassVar[tuple[str, ...]] = ("speed", "direction") + FIELD_PARAMETERS

    def sample(self, key, shape=()):
        """Samples of the given `shape` (an int or a tuple), in the distribution's own
        units (m/s for a speed, degrees for a direction, none for a scale), in float64 (without
        `jax_enable_x64` a `ParameterError` names it, as every entry point does:
        float32 samples would be silently coarser)."""
        require_float64(f"{type(self).__name__}.sample")
        return self._draw(key, _shape(shape))

    @abc.abstractmethod
    def _draw(self, key, shape: tuple):
        """The samples, float64 checked and `shape` a tuple."""

    def _radians(self, key, shape):
        # A direction's samples in radians (the runner's unit); von Mises draws radians.
        return jnp.deg2rad(self.sample(key, shape))

    @property
    def params(self) -> tuple[float, ...]:
        """The parameters, in order (floats)."""
        return tuple(float(getattr(self, f.name)) for f in dataclasses.fields(self))

    def to_text(self) -> str:
        """The `KIND:P1[,P2]` text of the command line (exact floats)."""
        return f"{self.kind}:{','.join(repr(p) for p in self.params)}"

    def __repr__(self):
        return module_repr(self)


def _shape(shape) -> tuple:
    return (shape,) if isinstance(shape, int) else tuple(shape)


class Fixed(Distribution):
    """One value, always.

    **Arguments:** `value` (m/s, >= 0 for a speed; degrees for a direction; finite).
    """

    kind: ClassVar[str] = "fixed"
    value: float = _param("Fixed.value")

    def __check_init__(self):
        check("Fixed.value", self.value, "", None)

    def _draw(self, key, shape):
        return jnp.full(shape, self.value, dtype=jnp.result_type(float))


class Uniform(Distribution):
    """Uniform on [low, high].

    **Arguments:** `low`, `high` (low <= high; m/s with 0 <= low for a speed, degrees for
    a direction: an interval across 0 is written like `Uniform(-10, 10)`).
    """

    kind: ClassVar[str] = "uniform"
    low: float = _param("Uniform.low")
    high: float = _param("Uniform.high")

    def __check_init__(self):
        check("Uniform.low", self.low, "", None)
        check("Uniform.high", self.high, "", None)
        lo, hi = concrete(self.low), concrete(self.high)
        if lo is not None and hi is not None and not lo <= hi:
            raise ParameterError("Uniform", "needs low <= high (an interval of directions across 0 is written like "
                                 "Uniform(-10, 10))", [float(lo), float(hi)])

    def _draw(self, key, shape):
        return jax.random.uniform(key, shape, minval=self.low, maxval=self.high, dtype=jnp.result_type(float))


class Rayleigh(Distribution):
    """Rayleigh, speeds only: sigma = mean / sqrt(pi/2).

    **Arguments:** `mean` (m/s, > 0).
    """

    kind: ClassVar[str] = "rayleigh"
    quantities: ClassVar[tuple[str, ...]] = ("speed",)
    mean: float = _param("Rayleigh.mean")

    def __check_init__(self):
        check("Rayleigh.mean", self.mean, "must be > 0 (m/s)", lambda v: v > 0)

    def _draw(self, key, shape):
        sigma = self.mean / math.sqrt(math.pi / 2)  # the Rayleigh mean is sigma sqrt(pi/2)
        return sigma * jnp.sqrt(-2.0 * jnp.log1p(-jax.random.uniform(key, shape, dtype=jnp.result_type(float))))


class LogNormal(Distribution):
    """Log-normal, of a speed or a field's scale: the log of the value is normal.

    **Arguments:** `median` (> 0; m/s for a speed, without unit for a scale) and `sigma`
    (the standard deviation of the log, >= 0, without unit).
    """

    kind: ClassVar[str] = "lognormal"
    quantities: ClassVar[tuple[str, ...]] = ("speed", "scale")
    median: float = _param("LogNormal.median")
    sigma: float = _param("LogNormal.sigma")

    def __check_init__(self):
        check("LogNormal.median", self.median, "must be > 0 (m/s for a speed, no unit for a scale)",
              lambda v: v > 0)
        check("LogNormal.sigma", self.sigma, "must be >= 0", lambda v: v >= 0)

    def _draw(self, key, shape):
        return self.median * jnp.exp(self.sigma * jax.random.normal(key, shape, dtype=jnp.result_type(float)))


class VonMises(Distribution):
    """Von Mises, directions only, drawn by Best and Fisher's (1979) rejection method.

    **Arguments:** `mean` the mean direction (degrees towards); `kappa` the concentration
    (>= 0; 0 is uniform on the circle).
    """

    kind: ClassVar[str] = "vonmises"
    quantities: ClassVar[tuple[str, ...]] = ("direction",)
    mean: float = _param("VonMises.mean")
    kappa: float = _param("VonMises.kappa")

    def __check_init__(self):
        check("VonMises.mean", self.mean, "", None)
        check("VonMises.kappa", self.kappa, "must be >= 0 (the concentration)", lambda v: v >= 0)

    def _draw(self, key, shape):
        return jnp.rad2deg(self._radians(key, shape))

    def _radians(self, key, shape):
        shape, dtype = _shape(shape), jnp.result_type(float)
        kappa = jnp.asarray(self.kappa, dtype=dtype)
        circle = kappa == 0
        k = jnp.where(circle, 1.0, kappa)  # kappa 0: uniform on the circle (no rejection constants)
        tau = 1.0 + jnp.sqrt(1.0 + 4.0 * k**2)
        rho = (tau - jnp.sqrt(2.0 * tau)) / (2.0 * k)
        r = (1.0 + rho**2) / (2.0 * rho)
        about_mean = jnp.deg2rad(jnp.asarray(self.mean, dtype=dtype)) + _von_mises(key, k, r, shape, dtype)
        return jnp.where(circle, jax.random.uniform(key, shape, minval=-math.pi, maxval=math.pi, dtype=dtype),
                         about_mean)


def _von_mises(key, kappa, r, shape: tuple, dtype, rounds: int = 40):
    """Von Mises samples about 0 by Best and Fisher's (1979) rejection method, vectorised:
    `rounds` proposals per sample, the first accepted kept (`r` from kappa as in
    `VonMises._radians`). Each proposal is accepted with probability >= 0.65 for every
    kappa, so all 40 fail with probability < 1e-18 (such a sample would take the last
    proposal)."""
    u = jax.random.uniform(key, (3, rounds, *shape), dtype=dtype, minval=1e-300)
    z = jnp.cos(math.pi * u[0])
    f = (1.0 + r * z) / (r + z)
    c = kappa * (r - f)
    accept = (c * (2.0 - c) - u[1] > 0) | (jnp.log(c / u[1]) + 1.0 - c >= 0)
    theta = jnp.sign(u[2] - 0.5) * jnp.arccos(jnp.clip(f, -1.0, 1.0))
    first = jnp.argmax(accept, axis=0)
    return jnp.take_along_axis(theta, first[None], axis=0)[0]


#: The distributions by their command-line kind.
KINDS = {cls.kind: cls for cls in (Fixed, Uniform, Rayleigh, LogNormal, VonMises)}


def as_distribution(value, quantity: str, field: str | None = None) -> Distribution:
    """A run's `speed` or `direction` argument (or a field parameter's, `FIELD_PARAMETERS`)
    as a `Distribution` checked for the quantity: a `Distribution` of a kind this quantity
    takes (a speed >= 0), or a plain number, meaning that fixed value (m/s, degrees
    towards, ...: `Fixed(value)`). Anything else (text, a bool, None, a list, ...) raises
    a `ParameterError` naming `field` (default "current QUANTITY distribution") and the
    types accepted."""
    field = f"current {quantity} distribution" if field is None else field
    unit = _UNITS[quantity]
    if _is_number(value):
        check(field, value, "", None)
        value = Fixed(float(value))
    if not isinstance(value, Distribution):
        example = "remus_jax.Rayleigh(0.5)" if quantity == "speed" else "remus_jax.Uniform(0, 360)"
        also = (f"; text such as {value!r} is the command line's form of it" if isinstance(value, str) else "")
        raise ParameterError(field, f"must be a remus_jax.Distribution (for example {example}) or a number (a fixed "
                             f"value, {unit}){also}", value if isinstance(value, str) else type(value).__name__)
    if quantity not in value.quantities:
        raise ParameterError(field, f"{type(value).__name__} is a distribution of current "
                             f"{' or '.join(value.quantities)}, not of {quantity}", value.to_text())
    if quantity == "speed":
        low = value.value if isinstance(value, Fixed) else value.low if isinstance(value, Uniform) else None
        if low is not None and concrete(low) is not None and not low >= 0:
            rule = "speed must be >= 0" if isinstance(value, Fixed) else "needs 0 <= low <= high (m/s)"
            raise ParameterError(field, rule, value.to_text())
    return value


def _is_number(value) -> bool:
    """A real number (an int, a float, a numpy scalar or 0-d array), not a bool."""
    if isinstance(value, (np.ndarray, jax.Array)) and np.ndim(value) == 0:
        value = value.item()
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def as_variation(value) -> "GaussMarkov | None":
    """A run's `variation` argument: None (a steady current) or a `GaussMarkov`; anything
    else raises a `ParameterError` naming `current variation`."""
    if value is None or isinstance(value, GaussMarkov):
        return value
    also = f"; text such as {value!r} is the command line's form of it" if isinstance(value, str) else ""
    raise ParameterError("current variation", "must be None (a steady current) or a remus_jax.GaussMarkov" + also,
                         value if isinstance(value, str) else type(value).__name__)


class GaussMarkov(eqx.Module):
    """A slowly varying current: speed and direction each follow a first-order
    Gauss-Markov (Ornstein-Uhlenbeck) process about the sample's own values.

    **Arguments:** `tau` (s, > 0) the correlation time; `speed_sigma` (m/s, >= 0) and
    `direction_sigma_deg` (degrees, >= 0) the stationary standard deviations. The
    process is sampled exactly on the run's save grid (step dt):
    `x[k+1] = m + (x[k] - m) a + sigma sqrt(1 - a^2) xi`, `a = exp(-dt / tau)`,
    starting at the mean `m`; the speed is reflected at 0. Between the nodes the
    earth-frame current velocity is interpolated linearly (`remus_jax.CurrentPath`).
    `to_text()` is the command line's form, `gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG`.
    """

    tau: float = _param("GaussMarkov.tau")
    speed_sigma: float = _param("GaussMarkov.speed_sigma")
    direction_sigma_deg: float = _param("GaussMarkov.direction_sigma_deg")

    def __check_init__(self):
        check("GaussMarkov.tau", self.tau, "must be > 0 (the correlation time, s)", lambda v: v > 0)
        check("GaussMarkov.speed_sigma", self.speed_sigma, "must be >= 0 (a standard deviation, m/s)",
              lambda v: v >= 0)
        check("GaussMarkov.direction_sigma_deg", self.direction_sigma_deg,
              "must be >= 0 (a standard deviation, degrees)", lambda v: v >= 0)

    def to_text(self) -> str:
        return f"gauss-markov:{self.tau!r},{self.speed_sigma!r},{self.direction_sigma_deg!r}"

    def __repr__(self):
        return module_repr(self)


#: Standard deviations of the default disturbance: v_r and r per unit U0 (r in 1/m), psi in degrees.
DEFAULT_DISTURBANCE = {"v": 0.02, "r": 0.02, "psi_deg": 2.0}


def disturbance_sigma(U0: float, disturbance: str) -> np.ndarray:
    if not isinstance(disturbance, str):
        raise ParameterError("disturbance", 'must be "default" or "none" (text)', disturbance)
    if disturbance == "none":
        return np.zeros(3)
    if disturbance != "default":
        raise ParameterError("disturbance", 'must be "default" or "none"', disturbance)
    return np.array([DEFAULT_DISTURBANCE["v"] * U0, DEFAULT_DISTURBANCE["r"] * U0,
                     math.radians(DEFAULT_DISTURBANCE["psi_deg"])])


# The distributions are arguments (pytrees): their kinds are compiled, their parameters
# traced, so one compilation per pair of kinds (and number of samples) serves every value.
@functools.partial(jax.jit, static_argnames=("varying", "n_grid"))
def _draw(key, index, sigma, dt, speed, direction, gm_c, *, varying, n_grid):
    def one(i):
        ks, kd, kn, kg = jax.random.split(jax.random.fold_in(key, i), 4)
        s = speed.sample(ks, (1,))[0]
        d = direction._radians(kd, (1,))[0]
        dist = jax.random.normal(kn, (3,), dtype=sigma.dtype) * sigma
        if not varying:
            return s, d, dist, None, None
        a = jnp.exp(-dt / gm_c[0])
        xi = jax.random.normal(kg, (2, n_grid - 1), dtype=sigma.dtype) * jnp.sqrt(1.0 - a**2)

        def step(dev, x):
            dev = dev * a + x
            return dev, dev

        scale = gm_c[1:]  # the speed's (m/s) and the direction's (rad) standard deviations
        _, devs = jax.lax.scan(step, jnp.zeros(2, dtype=sigma.dtype), xi.T * scale)
        devs = jnp.concatenate([jnp.zeros((1, 2), dtype=sigma.dtype), devs])
        sp = jnp.abs(s + devs[:, 0])  # reflected at zero
        di = d + devs[:, 1]
        return s, d, dist, sp * jnp.cos(di), sp * jnp.sin(di)

    return jax.vmap(one)(index)


def sample_inputs(seed: int, start: int, stop: int, *, speed: Distribution, direction: Distribution, U0: float,
                  disturbance: str = "default", variation: GaussMarkov | None = None, ts=None) -> dict:
    """The random inputs of samples `start <= i < stop` of a run with `seed`. Sample `i`
    depends on (seed, i) only.

    **Arguments:** `seed` the run's seed; `start`, `stop` the sample indices; `speed`,
    `direction` the current's `Distribution`s (m/s, degrees towards; a number is that
    fixed value); `U0` (m/s) scales the disturbance;
    `disturbance` "default" or "none"; `variation` a `GaussMarkov` or None; `ts` the
    uniform save grid (s) the Gauss-Markov path is sampled on.

    **Returns:** a dict of numpy arrays: `current_speed` (m/s), `current_direction` (rad),
    `disturbance` (n, 3) = (dv_r, dr, dpsi), and with a `variation`, the current velocity
    `path_cx`, `path_cy` (n, len(ts)) on `ts`.
    """
    speed, direction = as_distribution(speed, "speed"), as_distribution(direction, "direction")
    variation = as_variation(variation)
    sigma = jnp.asarray(disturbance_sigma(U0, disturbance), dtype=jnp.result_type(float))
    index = jnp.arange(check_count("start", start, 0), check_count("stop", stop, 0))
    n_grid = 0 if variation is None else len(ts)
    dt = 0.0 if variation is None else float(ts[1] - ts[0])
    dtype = jnp.result_type(float)
    gm_c = np.zeros(3) if variation is None else np.array([variation.tau, variation.speed_sigma,
                                                           math.radians(variation.direction_sigma_deg)])
    s, d, dist, cx, cy = _draw(jax.random.key(check_count("seed", seed, None)), index, sigma, dt, speed, direction,
                               jnp.asarray(gm_c, dtype=dtype), varying=variation is not None, n_grid=n_grid)
    out = {"current_speed": np.asarray(s), "current_direction": np.asarray(d), "disturbance": np.asarray(dist)}
    if variation is not None:
        out["path_cx"], out["path_cy"] = np.asarray(cx), np.asarray(cy)
    return out


#: The tag folded into a sample's key for its field parameters (so the draws of runs
#: without a field stay what they were).
_FIELD_TAG = 0x6669656C


@jax.jit
def _draw_field(key, index, dists):
    def one(i):
        k = jax.random.fold_in(jax.random.fold_in(key, i), _FIELD_TAG)
        keys = jax.random.split(k, len(FIELD_PARAMETERS))
        return tuple(d.sample(kk, (1,))[0] for d, kk in zip(dists, keys))

    return jax.vmap(one)(index)


def as_field_variation(value) -> dict:
    """A run's `field_variation` argument: None (the field as it is) or a dict
    {parameter: distribution or number} over `FIELD_PARAMETERS`; every parameter not given
    is fixed (time offset and shifts 0, scale 1). **Returns:** the full dict of
    `Distribution`s, in the order of `FIELD_PARAMETERS`."""
    out = {"time_offset": Fixed(0.0), "shift_north": Fixed(0.0), "shift_east": Fixed(0.0), "scale": Fixed(1.0)}
    if value is None:
        return out
    if not isinstance(value, dict):
        raise ParameterError("field_variation", f"must be None or a dict {{parameter: distribution}} over "
                             f"{', '.join(FIELD_PARAMETERS)}", type(value).__name__)
    for k, v in value.items():
        if k not in FIELD_PARAMETERS:
            raise ParameterError("field_variation", f"unknown parameter {k!r}: one of {', '.join(FIELD_PARAMETERS)}",
                                 k)
        out[k] = as_distribution(v, k, f"field_variation[{k!r}]")
    return out


def sample_field(seed: int, start: int, stop: int, variation: dict) -> dict:
    """The field parameters of samples `start <= i < stop` of a run with `seed`
    (`as_field_variation`'s dict): sample `i` depends on (seed, i) only, from a key of its
    own (the speed, direction and disturbance draws are unchanged).

    **Returns:** a dict of numpy arrays: `field_time_offset` (s), `field_shift` (n, 2)
    (north, east; m), `field_scale`."""
    variation = as_field_variation(variation)
    index = jnp.arange(check_count("start", start, 0), check_count("stop", stop, 0))
    tau, sn, se, k = _draw_field(jax.random.key(check_count("seed", seed, None)), index,
                                 tuple(variation[p] for p in FIELD_PARAMETERS))
    for name, drawn in zip(FIELD_PARAMETERS, (tau, sn, se, k)):  # (a log-normal of a huge sigma overflows)
        bad = ~np.isfinite(np.asarray(drawn))
        if bad.any():
            raise ParameterError(f"field_variation[{name!r}]", "drew a value that is not finite (its distribution's "
                                 "parameters are too large)", int(np.asarray(index)[bad][0]))
    return {"field_time_offset": np.asarray(tau), "field_shift": np.stack([np.asarray(sn), np.asarray(se)], axis=-1),
            "field_scale": np.asarray(k)}


def sample_currents(key_or_seed, n: int, speed: Distribution, direction: Distribution) -> Current:
    """The steady currents of samples 0..n-1 of a run with this seed: the same draws as
    `run_montecarlo` makes.

    **Arguments:** `key_or_seed` the run's seed (an integer); `n` the number of samples
    (>= 1); `speed`, `direction` the `Distribution`s (for example `Rayleigh(0.5)` m/s
    and `Uniform(0, 360)` degrees towards; a number is that fixed value).

    **Returns:** a `Current` with leaves of shape (n,) (m/s, rad).
    """
    x = sample_inputs(_seed(key_or_seed), 0, check_count("n", n), speed=speed, direction=direction, U0=1.0,
                      disturbance="none")
    return Current(speed=x["current_speed"], direction=x["current_direction"])


def sample_disturbances(key_or_seed, n: int, U0: float, disturbance: str = "default"):
    """The initial disturbances (dv_r, dr, dpsi), shape (n, 3), of samples 0..n-1 of a run
    with this seed: normal with the `DEFAULT_DISTURBANCE` standard deviations, or zeros
    for "none"; the same draws as `run_montecarlo` makes.

    **Arguments:** `key_or_seed` the run's seed (an integer); `n` the number of samples
    (>= 1); `U0` (m/s) scales the sway and yaw-rate deviations; `disturbance` "default"
    or "none".

    **Returns:** a numpy array of shape (n, 3): (dv_r m/s, dr rad/s, dpsi rad).
    """
    x = sample_inputs(_seed(key_or_seed), 0, check_count("n", n), speed=Fixed(0.0), direction=Fixed(0.0), U0=U0,
                      disturbance=disturbance)
    return x["disturbance"]


def _seed(key_or_seed) -> int:
    if isinstance(key_or_seed, (int, np.integer)):
        return int(key_or_seed)
    raise ParameterError("seed", "must be an integer (the run's seed)", key_or_seed)


