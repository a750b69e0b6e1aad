"""Sampling the inputs of a Monte Carlo run: current speed and direction distributions,
the Gauss-Markov variation of a current, and the initial disturbances.

**Randomness.** Sample `i` draws from `fold_in(key(seed), i)`: its current and
disturbance depend on the seed and on `i` only, not on the chunking or the devices.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from .._current import Current
from .._errors import ParameterError
from .._misc import check_count

__all__ = ["Distribution", "GaussMarkov", "parse_distribution", "parse_current_variation", "sample_currents",
           "sample_disturbances", "sample_inputs", "DEFAULT_DISTURBANCE", "disturbance_sigma", "as_distribution",
           "as_variation"]


_SPEED_KINDS = {"fixed": 1, "uniform": 2, "rayleigh": 1, "lognormal": 2}
_DIRECTION_KINDS = {"fixed": 1, "uniform": 2, "vonmises": 2}


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A distribution of current speed (m/s) or direction (degrees), parsed from text.

    Speeds: `fixed:S`, `uniform:A,B` (0 <= A <= B), `rayleigh:MEAN` (MEAN > 0),
    `lognormal:MEDIAN,SIGMA` (of log speed; MEDIAN > 0, SIGMA >= 0). Directions (the
    direction the water flows towards, degrees from the earth x axis): `fixed:D`,
    `uniform:A,B` (A <= B), `vonmises:MEAN,KAPPA` (KAPPA >= 0, the concentration).

    **Arguments:** `quantity` "speed" or "direction"; `kind` one of the kinds above;
    `params` its parameters (m/s or degrees). Build it from text with
    `parse_distribution`, which checks them; `sample(key, n)` draws n values (m/s, or
    rad for a direction).
    """

    quantity: str
    kind: str
    params: tuple[float, ...]

    def to_text(self) -> str:
        """The `KIND:P1[,P2]` text this distribution parses from (exact floats)."""
        return f"{self.kind}:{','.join(repr(float(p)) for p in self.params)}"

    @property
    def form(self) -> tuple:
        """What a compiled draw depends on: the quantity, the kind, and for von Mises
        whether the concentration is 0 (uniform on the circle). The parameters are not:
        they enter as values (`constants`), so one compilation serves them all."""
        return self.quantity, self.kind, self.kind == "vonmises" and self.params[1] == 0

    def constants(self) -> np.ndarray:
        """The sampler's constants, computed on the host from the parameters: the values
        `sample` uses (the Rayleigh sigma, the von Mises mean in radians, kappa and Best and
        Fisher's r; otherwise the parameters themselves)."""
        p = self.params
        if self.kind == "rayleigh":
            return np.array([p[0] / math.sqrt(math.pi / 2)])  # the Rayleigh mean is sigma sqrt(pi/2)
        if self.kind == "vonmises":
            kappa = p[1]
            if kappa == 0:
                return np.zeros(3)
            tau = 1.0 + math.sqrt(1.0 + 4.0 * kappa**2)
            rho = (tau - math.sqrt(2.0 * tau)) / (2.0 * kappa)
            return np.array([math.radians(p[0]), kappa, (1.0 + rho**2) / (2.0 * rho)])
        return np.array(p, dtype=float)

    def sample(self, key, n: int):
        """`n` samples; directions in radians, speeds in m/s."""
        return _sample(self.form, jnp.asarray(self.constants(), dtype=jnp.result_type(float)), key, n)


def _sample(form, c, key, n: int):
    """`n` samples of a distribution of this `form` and `constants` `c` (traced)."""
    quantity, kind, circle = form
    dtype = jnp.result_type(float)
    if kind == "fixed":
        x = jnp.full((n,), c[0], dtype=dtype)
    elif kind == "uniform":
        x = jax.random.uniform(key, (n,), minval=c[0], maxval=c[1], dtype=dtype)
    elif kind == "rayleigh":
        x = c[0] * jnp.sqrt(-2.0 * jnp.log1p(-jax.random.uniform(key, (n,), dtype=dtype)))
    elif kind == "lognormal":
        x = c[0] * jnp.exp(c[1] * jax.random.normal(key, (n,), dtype=dtype))
    else:  # vonmises about the mean direction; concentration 0 is uniform on the circle
        if circle:
            return jax.random.uniform(key, (n,), minval=-math.pi, maxval=math.pi, dtype=dtype)
        return c[0] + _von_mises(key, c[1], c[2], n, dtype)
    return jnp.deg2rad(x) if quantity == "direction" else x


def _von_mises(key, kappa, r, n: int, dtype, rounds: int = 40):
    """Von Mises samples about 0 by Best and Fisher's (1979) rejection method, vectorised:
    `rounds` proposals per sample, the first accepted kept (`r` from kappa as in
    `Distribution.constants`). Each proposal is accepted with probability >= 0.65 for
    every kappa, so all 40 fail with probability < 1e-18 (such a sample would take the
    last proposal)."""
    u = jax.random.uniform(key, (3, rounds, n), dtype=dtype, minval=1e-300)
    z = jnp.cos(math.pi * u[0])
    f = (1.0 + r * z) / (r + z)
    c = kappa * (r - f)
    accept = (c * (2.0 - c) - u[1] > 0) | (jnp.log(c / u[1]) + 1.0 - c >= 0)
    theta = jnp.sign(u[2] - 0.5) * jnp.arccos(jnp.clip(f, -1.0, 1.0))
    first = jnp.argmax(accept, axis=0)
    return jnp.take_along_axis(theta, first[None], axis=0)[0]


def parse_distribution(text: str, quantity: str) -> Distribution:
    """Parse a distribution's text, `KIND:P1[,P2]` (kinds and rules in `Distribution`).

    **Arguments:** `text` for example "rayleigh:0.5" (m/s) or "uniform:0,360" (degrees);
    `quantity` "speed" or "direction".

    **Returns:** a `Distribution`; a `ParameterError` naming the rule broken otherwise.
    """
    if quantity not in ("speed", "direction"):
        raise ParameterError("quantity", 'must be "speed" or "direction"', quantity)
    field = f"current {quantity} distribution"
    kinds = _SPEED_KINDS if quantity == "speed" else _DIRECTION_KINDS
    if not isinstance(text, str) or ":" not in text:
        raise ParameterError(field, f"must look like KIND:PARAMS with KIND one of {', '.join(kinds)}", text)
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    if kind not in kinds:
        raise ParameterError(field, f"unknown kind {kind!r} (expected one of {', '.join(kinds)})", text)
    try:
        params = tuple(float(x) for x in rest.split(","))
    except ValueError:
        raise ParameterError(field, "parameters must be numbers", text) from None
    if len(params) != kinds[kind]:
        raise ParameterError(field, f"{kind} takes {kinds[kind]} parameter(s)", text)
    if not all(math.isfinite(x) for x in params):
        raise ParameterError(field, "parameters must be finite", text)
    ok = {
        ("speed", "fixed"): params[0] >= 0,
        ("speed", "uniform"): 0 <= params[0] <= params[-1],
        ("speed", "rayleigh"): params[0] > 0,
        ("speed", "lognormal"): params[0] > 0 and params[-1] >= 0,
        ("direction", "fixed"): True,
        ("direction", "uniform"): params[0] <= params[-1],
        ("direction", "vonmises"): params[-1] >= 0,
    }[(quantity, kind)]
    if not ok:
        rules = {
            "fixed": "speed must be >= 0",
            "uniform": "needs 0 <= A <= B (m/s)" if quantity == "speed"
            else "needs A <= B (degrees; an interval across 0 is written like uniform:-10,10)",
            "rayleigh": "mean must be > 0", "lognormal": "needs MEDIAN > 0 and SIGMA >= 0",
            "vonmises": "concentration must be >= 0",
        }
        raise ParameterError(field, rules[kind], text)
    return Distribution(quantity=quantity, kind=kind, params=params)


def _is_number(value) -> bool:
    """A real number (an int, a float, a numpy scalar or 0-d array), not a bool."""
    if isinstance(value, (np.ndarray, jax.Array)) and np.ndim(value) == 0:
        value = value.item()
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def as_distribution(value, quantity: str) -> Distribution:
    """A run's `speed` or `direction` argument as a checked `Distribution`: a
    `Distribution` (its quantity and parameters checked as `parse_distribution` checks
    text), its text (`parse_distribution`), or a plain number, meaning that fixed value
    (m/s, or degrees towards: `fixed:VALUE`). Anything else (a bool, None, a list, ...)
    raises a `ParameterError` naming the distribution and the types accepted."""
    field = f"current {quantity} distribution"
    unit = "m/s" if quantity == "speed" else "degrees towards"
    if isinstance(value, Distribution):
        if value.quantity != quantity:
            raise ParameterError(field, f"is a distribution of current {value.quantity}, not of {quantity}", value)
        params = value.params if isinstance(value.params, (tuple, list)) else (value.params,)
        if not all(_is_number(p) for p in params):
            raise ParameterError(field, "a Distribution's params must be numbers", value.params)
        return parse_distribution(f"{value.kind}:{','.join(repr(float(p)) for p in params)}", quantity)
    if isinstance(value, str):
        return parse_distribution(value, quantity)
    if _is_number(value):
        return parse_distribution(f"fixed:{float(value)!r}", quantity)
    raise ParameterError(field, f"must be a remus_jax.Distribution, its text (for example "
                         f"{'rayleigh:0.5' if quantity == 'speed' else 'uniform:0,360'!r}) or a number (a fixed "
                         f"value, {unit})", type(value).__name__)


def as_variation(value) -> GaussMarkov | None:
    """A run's `variation` argument as a checked `GaussMarkov`, or None for a steady
    current: None, "steady", a `GaussMarkov` (its fields checked as its text is) or its
    text; anything else raises a `ParameterError` naming `current variation`."""
    if value is None:
        return None
    if isinstance(value, GaussMarkov):
        fields = (value.tau, value.speed_sigma, value.direction_sigma_deg)
        if not all(_is_number(x) for x in fields):
            raise ParameterError("current variation", "a GaussMarkov's fields must be numbers", fields)
        return parse_current_variation("gauss-markov:" + ",".join(repr(float(x)) for x in fields))
    if isinstance(value, str):
        return parse_current_variation(value)
    raise ParameterError("current variation", 'must be None, "steady", a remus_jax.GaussMarkov or its text '
                         '"gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG"', type(value).__name__)


@dataclasses.dataclass(frozen=True)
class GaussMarkov:
    """A slowly varying current: speed and direction each follow a first-order
    Gauss-Markov (Ornstein-Uhlenbeck) process about the sample's own values.

    **Arguments:** `tau` (s, > 0) the correlation time; `speed_sigma` (m/s, >= 0) and
    `direction_sigma_deg` (degrees, >= 0) the stationary standard deviations (checked by
    `parse_current_variation`, which builds it from its text). The
    process is sampled exactly on the run's save grid (step dt):
    `x[k+1] = m + (x[k] - m) a + sigma sqrt(1 - a^2) xi`, `a = exp(-dt / tau)`,
    starting at the mean `m`; the speed is reflected at 0. Between the nodes the
    earth-frame current velocity is interpolated linearly (`remus_jax.CurrentPath`).
    Text form: `gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG`.
    """

    tau: float
    speed_sigma: float
    direction_sigma_deg: float

    def to_text(self) -> str:
        return f"gauss-markov:{self.tau!r},{self.speed_sigma!r},{self.direction_sigma_deg!r}"


def parse_current_variation(text: str) -> GaussMarkov | None:
    """Parse the text of a current's variation in time.

    **Arguments:** `text` "steady" or `gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG`
    (TAU s > 0; the standard deviations in m/s and degrees, >= 0).

    **Returns:** None for "steady", else a `GaussMarkov`; a `ParameterError` naming the
    rule for any other text.
    """
    field = "current variation"
    if not isinstance(text, str):
        raise ParameterError(field, 'must be "steady" or "gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG"', text)
    if text.strip().lower() == "steady":
        return None
    kind, _, rest = text.partition(":")
    if kind.strip().lower() != "gauss-markov":
        raise ParameterError(field, 'must be "steady" or "gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG"', text)
    try:
        params = tuple(float(x) for x in rest.split(","))
    except ValueError:
        raise ParameterError(field, "parameters must be numbers", text) from None
    if len(params) != 3:
        raise ParameterError(field, "gauss-markov takes 3 parameters: TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG", text)
    tau, ss, ds = params
    if not all(math.isfinite(x) for x in params):
        raise ParameterError(field, "parameters must be finite", text)
    if not tau > 0:
        raise ParameterError(field, "TAU (the correlation time, s) must be > 0", text)
    if ss < 0 or ds < 0:
        raise ParameterError(field, "the standard deviations must be >= 0", text)
    return GaussMarkov(tau=tau, speed_sigma=ss, direction_sigma_deg=ds)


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


# The distributions' forms are static and their constants traced: one compilation per
# form (and number of samples), whatever the parameters.
@functools.partial(jax.jit, static_argnames=("speed", "direction", "varying", "n_grid"))
def _draw(key, index, sigma, dt, speed_c, direction_c, gm_c, *, speed, direction, varying, n_grid):
    def one(i):
        ks, kd, kn, kg = jax.random.split(jax.random.fold_in(key, i), 4)
        s = _sample(speed, speed_c, ks, 1)[0]
        d = _sample(direction, direction_c, kd, 1)[0]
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
    `direction` the current's `Distribution`s; `U0` (m/s) scales the disturbance;
    `disturbance` "default" or "none"; `variation` a `GaussMarkov` or None; `ts` the
    uniform save grid (s) the Gauss-Markov path is sampled on.

    **Returns:** a dict of numpy arrays: `current_speed` (m/s), `current_direction` (rad),
    `disturbance` (n, 3) = (dv_r, dr, dpsi), and with a `variation`, the current velocity
    `path_cx`, `path_cy` (n, len(ts)) on `ts`.
    """
    sigma = jnp.asarray(disturbance_sigma(U0, disturbance), dtype=jnp.result_type(float))
    index = jnp.arange(check_count("start", start, 0), check_count("stop", stop, 0))
    n_grid = 0 if variation is None else len(ts)
    dt = 0.0 if variation is None else float(ts[1] - ts[0])
    dtype = jnp.result_type(float)
    gm_c = np.zeros(3) if variation is None else np.array([variation.tau, variation.speed_sigma,
                                                           math.radians(variation.direction_sigma_deg)])
    s, d, dist, cx, cy = _draw(jax.random.key(check_count("seed", seed, None)), index, sigma, dt,
                               jnp.asarray(speed.constants(), dtype=dtype), jnp.asarray(direction.constants(), dtype=dtype),
                               jnp.asarray(gm_c, dtype=dtype), speed=speed.form, direction=direction.form,
                               varying=variation is not None, n_grid=n_grid)
    out = {"current_speed": np.asarray(s), "current_direction": np.asarray(d), "disturbance": np.asarray(dist)}
    if variation is not None:
        out["path_cx"], out["path_cy"] = np.asarray(cx), np.asarray(cy)
    return out


def sample_currents(key_or_seed, n: int, speed: Distribution, direction: Distribution) -> Current:
    """The steady currents of samples 0..n-1 of a run with this seed: the same draws as
    `run_montecarlo` makes.

    **Arguments:** `key_or_seed` the run's seed (an integer); `n` the number of samples
    (>= 1); `speed`, `direction` the `Distribution`s.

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
    fixed = Distribution("speed", "fixed", (0.0,))
    x = sample_inputs(_seed(key_or_seed), 0, check_count("n", n), speed=fixed, direction=Distribution("direction", "fixed", (0.0,)),
                      U0=U0, disturbance=disturbance)
    return x["disturbance"]


def _seed(key_or_seed) -> int:
    if isinstance(key_or_seed, (int, np.integer)):
        return int(key_or_seed)
    raise ParameterError("seed", "must be an integer (the run's seed)", key_or_seed)


