"""Monte Carlo of ocean currents: sampling, a sharded runner with path-keeping statistics,
and chunked storage that resumes.

Each sample is a current (speed, direction; steady, or slowly varying by a first-order
Gauss-Markov process) and a disturbance of (v_r, r, psi) around x0. The vehicle starts at
the origin heading along the earth x axis (the intended track) and the full 6-state
system is integrated over the horizon.

**How a batch is integrated.** Samples are taken in *groups* of `group` consecutive
samples; each group is integrated as one diffrax system in a structure-of-arrays layout
(Tsit5, one step size per group set by the max norm over its samples, as
`remus_jax.simulate_final` does), and the groups of a chunk are split across the local
devices with `jax.shard_map` over a 1-D mesh (`NamedSharding`), each device running its
groups one after another. The step sizes therefore depend on the group, never on the
number of devices: one device and two give bitwise the same numbers. A group whose shared
solve fails is integrated again trajectory by trajectory (vmapped, each with its own step
control and status).

**Randomness.** Sample `i` draws from `fold_in(key(seed), i)`: its current and
disturbance depend on the seed and on `i` only, not on the chunking or the devices.

**Storage.** With `store=PATH` the results are written chunk by chunk into a Zarr store
(`remus_jax.store`), with the full configuration; a rerun with the same configuration
skips finished chunks, and a store of another configuration is refused.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
from ._errors import ParameterError
from .coefficients import reduced_coefficients
from .dynamics import Current, CurrentPath
from .sharding import device_map, gather, put
from .simulate import STATUS_NAMES, _integrate, _max_norm, _soa_field, step_controller
from .stability import forward_speed
from .vehicle import Vehicle, check_single

__all__ = ["Distribution", "GaussMarkov", "parse_distribution", "parse_current_variation", "sample_currents",
           "sample_disturbances", "sample_inputs", "MonteCarloResult", "run_montecarlo", "DEFAULT_DISTURBANCE"]

_SPEED_KINDS = {"fixed": 1, "uniform": 2, "rayleigh": 1, "lognormal": 2}
_DIRECTION_KINDS = {"fixed": 1, "uniform": 2, "vonmises": 2}


@dataclasses.dataclass(frozen=True)
class Distribution:
    """A distribution of current speed (m/s) or direction (degrees), parsed from text.

    Speeds: `fixed:S`, `uniform:A,B` (0 <= A <= B), `rayleigh:MEAN` (MEAN > 0),
    `lognormal:MEDIAN,SIGMA` (of log speed; MEDIAN > 0, SIGMA >= 0). Directions (the
    direction the water flows towards, degrees from the earth x axis): `fixed:D`,
    `uniform:A,B` (A <= B), `vonmises:MEAN,KAPPA` (KAPPA >= 0, the concentration).
    """

    quantity: str
    kind: str
    params: tuple[float, ...]

    def to_text(self) -> str:
        """The `KIND:P1[,P2]` text this distribution parses from (exact floats)."""
        return f"{self.kind}:{','.join(repr(float(p)) for p in self.params)}"

    def sample(self, key, n: int):
        """`n` samples; directions in radians, speeds in m/s."""
        p = self.params
        dtype = jnp.result_type(float)
        if self.kind == "fixed":
            x = jnp.full((n,), p[0], dtype=dtype)
        elif self.kind == "uniform":
            x = jax.random.uniform(key, (n,), minval=p[0], maxval=p[1], dtype=dtype)
        elif self.kind == "rayleigh":
            sigma = p[0] / math.sqrt(math.pi / 2)  # the Rayleigh mean is sigma sqrt(pi/2)
            x = sigma * jnp.sqrt(-2.0 * jnp.log1p(-jax.random.uniform(key, (n,), dtype=dtype)))
        elif self.kind == "lognormal":
            x = p[0] * jnp.exp(p[1] * jax.random.normal(key, (n,), dtype=dtype))
        else:  # vonmises about the mean direction; concentration 0 is uniform on the circle
            if p[1] == 0:
                return jax.random.uniform(key, (n,), minval=-math.pi, maxval=math.pi, dtype=dtype)
            return math.radians(p[0]) + _von_mises(key, p[1], n, dtype)
        return jnp.deg2rad(x) if self.quantity == "direction" else x


def _von_mises(key, kappa: float, n: int, dtype, rounds: int = 40):
    """Von Mises samples about 0 by Best and Fisher's (1979) rejection method, vectorised:
    `rounds` proposals per sample, the first accepted kept. Each proposal is accepted with
    probability >= 0.65 for every kappa, so all 40 fail with probability < 1e-18 (such a
    sample would take the last proposal)."""
    tau = 1.0 + math.sqrt(1.0 + 4.0 * kappa**2)
    rho = (tau - math.sqrt(2.0 * tau)) / (2.0 * kappa)
    r = (1.0 + rho**2) / (2.0 * rho)
    u = jax.random.uniform(key, (3, rounds, n), dtype=dtype, minval=1e-300)
    z = jnp.cos(math.pi * u[0])
    f = (1.0 + r * z) / (r + z)
    c = kappa * (r - f)
    accept = (c * (2.0 - c) - u[1] > 0) | (jnp.log(c / u[1]) + 1.0 - c >= 0)
    theta = jnp.sign(u[2] - 0.5) * jnp.arccos(jnp.clip(f, -1.0, 1.0))
    first = jnp.argmax(accept, axis=0)
    return jnp.take_along_axis(theta, first[None], axis=0)[0]


def parse_distribution(text: str, quantity: str) -> Distribution:
    """Parse `KIND:P1[,P2]` for `quantity` "speed" or "direction"; errors name the rule."""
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
            "fixed": "speed must be >= 0", "uniform": "needs A <= B (and A >= 0 for a speed)",
            "rayleigh": "mean must be > 0", "lognormal": "needs MEDIAN > 0 and SIGMA >= 0",
            "vonmises": "concentration must be >= 0",
        }
        raise ParameterError(field, rules[kind], text)
    return Distribution(quantity=quantity, kind=kind, params=params)




@dataclasses.dataclass(frozen=True)
class GaussMarkov:
    """A slowly varying current: speed and direction each follow a first-order
    Gauss-Markov (Ornstein-Uhlenbeck) process about the sample's own values.

    `tau` (s, > 0) the correlation time; `speed_sigma` (m/s, >= 0) and
    `direction_sigma_deg` (degrees, >= 0) the stationary standard deviations. The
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
    """`steady` (None) or `gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG`."""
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


def _disturbance_sigma(U0: float, disturbance: str) -> np.ndarray:
    if disturbance == "none":
        return np.zeros(3)
    if disturbance != "default":
        raise ParameterError("disturbance", 'must be "default" or "none"', disturbance)
    return np.array([DEFAULT_DISTURBANCE["v"] * U0, DEFAULT_DISTURBANCE["r"] * U0,
                     math.radians(DEFAULT_DISTURBANCE["psi_deg"])])


@functools.partial(jax.jit, static_argnames=("speed", "direction", "gm", "n_grid"))
def _draw(key, index, sigma, dt, *, speed, direction, gm, n_grid):
    def one(i):
        ks, kd, kn, kg = jax.random.split(jax.random.fold_in(key, i), 4)
        s = speed.sample(ks, 1)[0]
        d = direction.sample(kd, 1)[0]
        dist = jax.random.normal(kn, (3,), dtype=sigma.dtype) * sigma
        if gm is None:
            return s, d, dist, None, None
        a = jnp.exp(-dt / gm.tau)
        xi = jax.random.normal(kg, (2, n_grid - 1), dtype=sigma.dtype) * jnp.sqrt(1.0 - a**2)

        def step(dev, x):
            dev = dev * a + x
            return dev, dev

        scale = jnp.array([gm.speed_sigma, math.radians(gm.direction_sigma_deg)], dtype=sigma.dtype)
        _, devs = jax.lax.scan(step, jnp.zeros(2, dtype=sigma.dtype), xi.T * scale)
        devs = jnp.concatenate([jnp.zeros((1, 2), dtype=sigma.dtype), devs])
        sp = jnp.abs(s + devs[:, 0])  # reflected at zero
        di = d + devs[:, 1]
        return s, d, dist, sp * jnp.cos(di), sp * jnp.sin(di)

    return jax.vmap(one)(index)


def sample_inputs(seed: int, start: int, stop: int, *, speed: Distribution, direction: Distribution, U0: float,
                  disturbance: str = "default", variation: GaussMarkov | None = None, ts=None) -> dict:
    """The random inputs of samples `start <= i < stop` of a run with `seed` (numpy arrays):
    `current_speed` (m/s), `current_direction` (rad), `disturbance` (n, 3) = (dv_r, dr,
    dpsi), and with a `variation`, the current velocity `path_cx`, `path_cy` (n, len(ts))
    on the uniform grid `ts`. Sample `i` depends on (seed, i) only."""
    sigma = jnp.asarray(_disturbance_sigma(U0, disturbance), dtype=jnp.result_type(float))
    index = jnp.arange(int(start), int(stop))
    n_grid = 0 if variation is None else len(ts)
    dt = 0.0 if variation is None else float(ts[1] - ts[0])
    s, d, dist, cx, cy = _draw(jax.random.key(int(seed)), index, sigma, dt, speed=speed, direction=direction,
                               gm=variation, n_grid=n_grid)
    out = {"current_speed": np.asarray(s), "current_direction": np.asarray(d), "disturbance": np.asarray(dist)}
    if variation is not None:
        out["path_cx"], out["path_cy"] = np.asarray(cx), np.asarray(cy)
    return out


def sample_currents(key_or_seed, n: int, speed: Distribution, direction: Distribution) -> Current:
    """The steady currents of samples 0..n-1 of a run with this seed (a `Current` with
    leaves of shape (n,)); the same draws as `run_montecarlo` makes."""
    x = sample_inputs(_seed(key_or_seed), 0, n, speed=speed, direction=direction, U0=1.0, disturbance="none")
    return Current(speed=x["current_speed"], direction=x["current_direction"])


def sample_disturbances(key_or_seed, n: int, U0: float, disturbance: str = "default"):
    """The initial disturbances (dv_r, dr, dpsi), shape (n, 3), of samples 0..n-1 of a run
    with this seed: normal with the `DEFAULT_DISTURBANCE` standard deviations, or zeros
    for "none"."""
    fixed = Distribution("speed", "fixed", (0.0,))
    x = sample_inputs(_seed(key_or_seed), 0, n, speed=fixed, direction=Distribution("direction", "fixed", (0.0,)),
                      U0=U0, disturbance=disturbance)
    return x["disturbance"]


def _seed(key_or_seed) -> int:
    if isinstance(key_or_seed, (int, np.integer)):
        return int(key_or_seed)
    raise ParameterError("seed", "must be an integer (the run's seed)", key_or_seed)


@dataclasses.dataclass(frozen=True)
class MonteCarloResult:
    """Per-sample statistics of a Monte Carlo run (arrays of shape (n,)) and their summary.

    `final_x`, `final_y` (m); `heading_change` (rad); `line_deviation` the largest
    distance (m) of the track from its best straight line (least squares); `cross_track`
    the largest |y| (m), the drift from the intended track (the earth x axis); both
    taken over the `n_times` save times of the run; `in_corridor` whether |y| stayed
    within the corridor half-width; `status` (`remus_jax.STATUS_NAMES`); the samples
    `current_speed` (m/s, the initial value for a varying current), `current_direction`
    (rad) and `disturbance` (n, 3); `profile_ts` (P,) and `profile_xy` (n, P, 2), the
    earth-frame position of every sample at P times (for deviation against time); with
    `keep_tracks=K`, `tracks` (K, n_times, 2) the positions of the first K samples on
    `ts`. `config` is the run's full configuration; `resumed_chunks` the chunks read back
    from the store instead of computed.
    """

    final_x: np.ndarray
    final_y: np.ndarray
    heading_change: np.ndarray
    line_deviation: np.ndarray
    cross_track: np.ndarray
    in_corridor: np.ndarray
    status: np.ndarray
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
    resumed_chunks: tuple = ()

    def summary(self) -> dict:
        """Means with 95 % confidence intervals (normal approximation) over successful samples."""
        ok = self.status == 0
        n = int(np.sum(ok))

        def stat(x):
            x = np.asarray(x, dtype=float)[ok]
            if n == 0:
                return {"mean": None, "ci95": None}
            half = 1.96 * float(np.std(x, ddof=1)) / math.sqrt(n) if n > 1 else float("inf")
            m = float(np.mean(x))
            return {"mean": m, "ci95": [m - half, m + half]}

        return {
            "samples": int(len(self.status)),
            "failed": int(np.sum(~ok)),
            "status_counts": {STATUS_NAMES[int(k)]: int(c) for k, c in zip(*np.unique(self.status, return_counts=True))},
            "horizon": self.horizon,
            "corridor_half_width": self.corridor,
            "mean_final_position": [stat(self.final_x)["mean"], stat(self.final_y)["mean"]],
            "final_x": stat(self.final_x),
            "final_y": stat(self.final_y),
            "heading_change": stat(self.heading_change),
            "line_deviation": stat(self.line_deviation),
            "cross_track": stat(self.cross_track),
            "corridor_fraction": stat(self.in_corridor),
        }

    def deviation_profile(self, quantiles=(0.05, 0.5, 0.95)) -> dict:
        """|y(t)|, the distance from the intended track, over the successful samples at
        `profile_ts`: its mean and the given quantiles at each time."""
        ok = self.status == 0
        y = np.abs(self.profile_xy[ok, :, 1])
        return {"t": self.profile_ts.tolist(), "mean": np.mean(y, axis=0).tolist(),
                "quantiles": {str(q): np.quantile(y, q, axis=0).tolist() for q in quantiles}}


# ---- integration ---------------------------------------------------------------------


def _stats(ts, x, y, psi, final, bound, profile_idx, keep):
    """Per-sample statistics from the saved positions x, y and headings psi (G, n_t)."""
    xy = jnp.stack([x, y], axis=-1)
    centred = xy - jnp.mean(xy, axis=1, keepdims=True)
    cov = jnp.einsum("gti,gtj->gij", centred, centred)
    _, vecs = jnp.linalg.eigh(cov)
    normal = vecs[:, :, 0]  # the direction of least spread: normal to the best straight line
    line_dev = jnp.max(jnp.abs(jnp.einsum("gti,gi->gt", centred, normal)), axis=1)
    finite = jnp.all(jnp.isfinite(final), axis=1) & jnp.all(jnp.isfinite(xy), axis=(1, 2))
    outside = jnp.any(jnp.abs(final[:, :3]) > bound, axis=1)
    status = jnp.where(finite, jnp.where(outside, 4, 0), 2).astype(jnp.int32)
    return {
        "final_x": x[:, -1], "final_y": y[:, -1], "heading_change": psi[:, -1] - psi[:, 0],
        "line_deviation": line_dev, "cross_track": jnp.max(jnp.abs(y), axis=1), "status": status,
        "profile_xy": xy[:, profile_idx], "tracks": xy[:keep],
    }


def _current(path, cs, cd, cx, cy, ts):
    if path:
        return CurrentPath(t0=ts[0], dt=ts[1] - ts[0], cx=cx, cy=cy)
    return Current(speed=cs, direction=cd)


def _solve_group(consts, b, *, rtol, atol, max_steps, keep, path):
    """One group (G samples) as one system; `remus_jax.sharding.device_map` maps it over the groups."""
    coeffs, thrust, bound, ts, profile_idx = consts
    y0, cs, cd, cx, cy = b
    current = _current(path, cs, cd, cx, cy, ts)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_soa_field),
        diffrax.Tsit5(),
        t0=ts[0],
        t1=ts[-1],
        dt0=None,
        y0=tuple(y0[:, i] for i in range(6)),
        args=(coeffs, thrust, current, bound),
        saveat=diffrax.SaveAt(subs=[diffrax.SubSaveAt(ts=ts, fn=lambda t, y, a: (y[3], y[4], y[5])),
                                    diffrax.SubSaveAt(t1=True)]),
        # One step size for the group, set by the worst component of any of its samples.
        stepsize_controller=step_controller(rtol, atol, current, norm=_max_norm),
        max_steps=max_steps,
        throw=False,
    )
    (x, y, psi), final = sol.ys
    final = jnp.stack([leaf[-1] for leaf in final], axis=-1)
    out = _stats(ts, x.T, y.T, psi.T, final, bound, profile_idx, keep)
    return out, sol.result == diffrax.RESULTS.successful


@functools.lru_cache(maxsize=None)
def _group_solver(rtol: float, atol: float, max_steps: int, keep: int, path: bool):
    return functools.partial(_solve_group, rtol=rtol, atol=atol, max_steps=max_steps, keep=keep, path=path)


@functools.partial(jax.jit, static_argnames=("rtol", "atol", "max_steps", "keep", "path"))
def _per_trajectory(consts, batch, *, rtol, atol, max_steps, keep, path):
    """The fallback for a group whose shared solve failed: each sample with its own step
    control and diffrax status (`remus_jax.simulate`'s integrator), vmapped."""
    coeffs, thrust, bound, ts, profile_idx = consts
    y0, cs, cd, cx, cy = batch

    def one(y, s, d, a, b):
        ys, status = _integrate(y[None], coeffs, thrust, _current(path, s, d, a, b, ts), ts, rtol, atol, max_steps,
                                diffrax.Tsit5(), lambda t, yy: (yy[3], yy[4], yy[5], yy[0:3]))
        return ys, status[0]

    (x, y, psi, nu), status = jax.vmap(one)(y0, cs, cd, cx, cy)
    final = jnp.concatenate([nu[:, 0, -1], x[:, :, -1], y[:, :, -1], psi[:, :, -1]], axis=-1)
    out = _stats(ts, x[:, 0], y[:, 0], psi[:, 0], final, bound, profile_idx, keep)
    out["status"] = jnp.where(status == 0, out["status"], status).astype(jnp.int32)
    return out


_FIELDS = ("final_x", "final_y", "heading_change", "line_deviation", "cross_track", "status", "current_speed",
           "current_direction", "disturbance", "profile_xy")


def run_montecarlo(
    vehicle: Vehicle,
    thrust,
    samples: int,
    *,
    speed: Distribution | str = "rayleigh:0.5",
    direction: Distribution | str = "uniform:0,360",
    disturbance: str = "default",
    variation: GaussMarkov | str | None = None,
    horizon: float = 300.0,
    corridor: float = 10.0,
    seed: int = 0,
    n_times: int = 301,
    n_profile: int = 31,
    group: int = 2048,
    chunk: int = 8192,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 100_000,
    devices=None,
    store=None,
    progress=None,
    keep_tracks: int = 0,
) -> MonteCarloResult:
    """Integrate `samples` vehicles in sampled currents and measure how they keep the track.

    Every sample starts at x0 (relative state (U0, 0, 0)) plus its disturbance, at the
    origin, heading 0 (the intended track is the earth x axis), and is integrated (6
    states, Tsit5 at `rtol`, `atol`) over `horizon` seconds, saved at `n_times` times.

    **Arguments** beyond the obvious: `variation` a `GaussMarkov` (or its text) for a
    slowly varying current, None for a steady one; `group` the samples integrated as one
    system (one shared step size; results depend on it at the level of the tolerance);
    `chunk` the samples per chunk (a multiple of `group`; the unit of storage, resume and
    progress); `devices` the devices to split each chunk across (default: all devices,
    those of every process after `jax.distributed.initialize`); `store` a folder for a Zarr store (see `remus_jax.store`): finished chunks
    are written as they finish and a rerun resumes; `progress(chunks_done, chunks,
    samples_done)` is called after each chunk; `keep_tracks=K` (K <= group) keeps the full
    tracks of the first K samples.

    The same configuration and `seed` give bitwise the same results, on any number of
    devices, fresh or resumed.
    """
    check_single(vehicle, "run_montecarlo")
    n = int(samples)
    if n < 1:
        raise ParameterError("samples", "must be >= 1", samples)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ParameterError("horizon", "must be > 0 (s)", horizon)
    if not (math.isfinite(corridor) and corridor > 0):
        raise ParameterError("corridor", "half-width must be > 0 (m)", corridor)
    if int(n_times) < 3:
        raise ParameterError("n_times", "must be >= 3", n_times)
    if not 2 <= int(n_profile) <= int(n_times):
        raise ParameterError("n_profile", "must be between 2 and n_times", n_profile)
    if int(group) < 1:
        raise ParameterError("group", "must be >= 1", group)
    if int(chunk) < 1 or int(chunk) % int(group):
        raise ParameterError("chunk", "must be a positive multiple of group", (chunk, group))
    if not (rtol > 0 and atol > 0):
        raise ParameterError("rtol, atol", "must be > 0", (rtol, atol))
    if int(keep_tracks) < 0 or int(keep_tracks) > min(int(group), n):
        raise ParameterError("keep_tracks", "must be between 0 and min(group, samples)", keep_tracks)
    speed = parse_distribution(speed, "speed") if isinstance(speed, str) else speed
    direction = parse_distribution(direction, "direction") if isinstance(direction, str) else direction
    variation = parse_current_variation(variation) if isinstance(variation, str) else variation
    _disturbance_sigma(1.0, disturbance)
    devices = tuple(jax.devices() if devices is None else devices)
    if not devices:
        raise ParameterError("devices", "must name at least one device", devices)

    U0 = float(forward_speed(vehicle, thrust))
    G = min(int(group), n)
    C = min(int(chunk), -(-n // G) * G)
    keep = int(keep_tracks)
    ts = np.linspace(0.0, float(horizon), int(n_times))
    profile_idx = np.unique(np.round(np.linspace(0, len(ts) - 1, int(n_profile))).astype(np.int32))
    config = {
        "format": "remus_jax.montecarlo/1",
        "vehicle": _vehicle_config(vehicle), "thrust": float(thrust), "samples": n, "seed": int(seed),
        "current_speed_dist": speed.to_text(), "current_direction_dist": direction.to_text(),
        "current_variation": "steady" if variation is None else variation.to_text(),
        "disturbance": disturbance, "horizon": float(horizon), "corridor": float(corridor),
        "n_times": int(n_times), "n_profile": int(n_profile), "group": G, "chunk": C, "rtol": float(rtol),
        "atol": float(atol), "max_steps": int(max_steps), "keep_tracks": keep,
    }
    n_chunks = -(-n // C)
    st, done = None, np.zeros(n_chunks, dtype=bool)
    # Several processes (jax.distributed): every process runs every chunk of the global
    # mesh; process 0 alone opens and writes the store (on a filesystem all hosts share)
    # and tells the others which chunks are already done.
    writer = jax.process_index() == 0
    if store is not None:
        from .store import MonteCarloStore

        open_store = functools.partial(MonteCarloStore.open, store, config, n=n, chunk=C, n_chunks=n_chunks,
                                       n_profile=len(profile_idx), n_times=len(ts), keep=keep)
        if writer:
            st = open_store()
            done = st._done.copy()
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            done = np.asarray(multihost_utils.broadcast_one_to_all(done))

    dtype = jnp.result_type(float)
    coeffs = reduced_coefficients(vehicle)
    consts = (coeffs, jnp.asarray(thrust, dtype=dtype), jnp.asarray(100.0 * U0, dtype=dtype), jnp.asarray(ts, dtype=dtype),
              jnp.asarray(profile_idx))
    solver, mesh = device_map(_group_solver(float(rtol), float(atol), int(max_steps), keep, variation is not None),
                              devices)
    consts_rep = put(consts, mesh, split=False)
    chunks, resumed, tracks = [], [], None
    for j in range(n_chunks):
        a, b = j * C, min((j + 1) * C, n)
        if done[j]:
            resumed.append(j)
            if progress is not None:
                progress(j + 1, n_chunks, b)
            continue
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
        # Pad to whole groups, and to a whole number of groups per device, by repeating the
        # last sample: a repeated sample leaves its group's max norm, so its steps, unchanged.
        n_groups = -(-m // G)
        n_groups += (-n_groups) % len(devices)
        pad = n_groups * G - m
        cols = [np.concatenate([c, np.repeat(c[-1:], pad, axis=0)]).reshape((n_groups, G) + c.shape[1:]) for c in cols]
        out, ok = gather(solver(consts_rep, put(tuple(cols), mesh, split=True)))
        for g in np.flatnonzero(~ok):
            redo = gather(_per_trajectory(consts, tuple(jnp.asarray(c[g]) for c in cols), rtol=float(rtol),
                                           atol=float(atol), max_steps=int(max_steps), keep=keep,
                                           path=variation is not None))
            for k in out:
                out[k][g] = redo[k]
        res = {k: v.reshape((-1,) + v.shape[2:])[:m] for k, v in out.items() if k != "tracks"}
        res["current_speed"], res["current_direction"] = inp["current_speed"], inp["current_direction"]
        res["disturbance"] = inp["disturbance"]
        if j == 0 and keep:
            tracks = out["tracks"][0]
        if st is not None:
            st.write(j, a, b, res, tracks=tracks if j == 0 else None)
        else:
            chunks.append(res)
        if progress is not None:
            progress(j + 1, n_chunks, b)
    if store is not None:
        if jax.process_count() > 1:
            from jax.experimental import multihost_utils

            multihost_utils.sync_global_devices("remus_jax.montecarlo: store written")
            st = st or open_store()
        cat, tracks = st.read()
    else:
        cat = {k: np.concatenate([c[k] for c in chunks]) for k in _FIELDS}
    return MonteCarloResult(
        final_x=cat["final_x"], final_y=cat["final_y"], heading_change=cat["heading_change"],
        line_deviation=cat["line_deviation"], cross_track=cat["cross_track"],
        in_corridor=cat["cross_track"] <= corridor, status=cat["status"], current_speed=cat["current_speed"],
        current_direction=cat["current_direction"], disturbance=cat["disturbance"], corridor=float(corridor),
        horizon=float(horizon), profile_ts=ts[profile_idx], profile_xy=cat["profile_xy"], ts=ts,
        tracks=tracks if keep else None, config=config, resumed_chunks=tuple(resumed),
    )


def _vehicle_config(vehicle: Vehicle) -> dict:
    """The vehicle as plain floats (hull and rudder fields), for the run's configuration."""
    return {part: {f.name: float(getattr(getattr(vehicle, part), f.name))
                   for f in dataclasses.fields(getattr(vehicle, part))} for part in ("hull", "rudder")}
