"""Monte Carlo of ocean currents: sampling currents and initial disturbances, and a runner
with path-keeping statistics (first part of issue 5: no chunked storage, resume or CLI yet).

Each sample is a steady uniform current (speed, direction) and a disturbance of
(v_r, r, psi) around x0; the vehicle starts at the origin heading along the earth x axis
(the intended track) and the full 6-state system is integrated over the horizon with the
integrator of `remus_jax.simulate` (per-sample status), vmapped over (state, current),
saving only the positions and headings.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError
from .dynamics import Current
import diffrax

from .coefficients import reduced_coefficients
from .simulate import _integrate
from .stability import forward_speed
from .vehicle import Vehicle, check_single

__all__ = ["Distribution", "parse_distribution", "sample_currents", "sample_disturbances", "MonteCarloResult",
           "run_montecarlo"]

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


def sample_currents(key, n: int, speed: Distribution, direction: Distribution) -> Current:
    """A batch of `n` currents (a `Current` with leaves of shape (n,))."""
    ks, kd = jax.random.split(key)
    return Current(speed=speed.sample(ks, n), direction=direction.sample(kd, n))


#: Standard deviations of the default disturbance: v_r and r per unit U0 (r in 1/m), psi in degrees.
DEFAULT_DISTURBANCE = {"v": 0.02, "r": 0.02, "psi_deg": 2.0}


def sample_disturbances(key, n: int, U0: float, disturbance: str = "default"):
    """Initial disturbances (dv_r, dr, dpsi) of shape (n, 3): normal with the
    `DEFAULT_DISTURBANCE` standard deviations, or zeros for "none"."""
    if disturbance == "none":
        return jnp.zeros((n, 3))
    if disturbance != "default":
        raise ParameterError("disturbance", 'must be "default" or "none"', disturbance)
    s = jnp.array([DEFAULT_DISTURBANCE["v"] * U0, DEFAULT_DISTURBANCE["r"] * U0,
                   math.radians(DEFAULT_DISTURBANCE["psi_deg"])])
    return jax.random.normal(key, (n, 3), dtype=jnp.result_type(float)) * s


@dataclasses.dataclass(frozen=True)
class MonteCarloResult:
    """Per-sample statistics of a Monte Carlo run (arrays of shape (n,)) and their summary.

    `final_x`, `final_y` (m); `heading_change` (rad); `line_deviation` the largest
    distance (m) of the track from its best straight line (least squares); `cross_track`
    the largest |y| (m), the drift from the intended track (the earth x axis); both
    taken over the `n_times` save times of the run;
    `in_corridor` whether |y| stayed within the corridor half-width; `status`; and the
    samples `current_speed` (m/s), `current_direction` (rad); with `keep_tracks=K`,
    `tracks` (K, n_times, 2) the earth-frame positions of the first K samples on `ts`.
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
    ts: np.ndarray | None = None
    tracks: np.ndarray | None = None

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


def _track_stats(ts, xy, psi):
    # Best straight line through the track (total least squares), and the largest
    # distance of the track from it.
    centred = xy - jnp.mean(xy, axis=0)
    cov = centred.T @ centred
    _, vecs = jnp.linalg.eigh(cov)
    normal = vecs[:, 0]  # the direction of least spread
    return jnp.max(jnp.abs(centred @ normal)), jnp.max(jnp.abs(xy[:, 1])), psi[-1] - psi[0]


def run_montecarlo(
    vehicle: Vehicle,
    thrust,
    samples: int,
    *,
    speed: Distribution | str = "rayleigh:0.5",
    direction: Distribution | str = "uniform:0,360",
    disturbance: str = "default",
    horizon: float = 300.0,
    corridor: float = 10.0,
    seed: int = 0,
    n_times: int = 301,
    chunk: int = 4096,
    progress=None,
    keep_tracks: int = 0,
) -> MonteCarloResult:
    """Integrate `samples` vehicles in sampled currents and measure how they keep the track.

    Every sample starts at x0 (relative state (U0, 0, 0)) plus its disturbance, at the
    origin, heading 0 (the intended track is the earth x axis). The same `seed` gives
    the same samples and results.
    """
    check_single(vehicle, "run_montecarlo")
    if int(samples) < 1:
        raise ParameterError("samples", "must be >= 1", samples)
    if not (math.isfinite(horizon) and horizon > 0):
        raise ParameterError("horizon", "must be > 0 (s)", horizon)
    if not (math.isfinite(corridor) and corridor > 0):
        raise ParameterError("corridor", "half-width must be > 0 (m)", corridor)
    if int(n_times) < 3:
        raise ParameterError("n_times", "must be >= 3", n_times)
    if int(keep_tracks) < 0:
        raise ParameterError("keep_tracks", "must be >= 0", keep_tracks)
    speed = parse_distribution(speed, "speed") if isinstance(speed, str) else speed
    direction = parse_distribution(direction, "direction") if isinstance(direction, str) else direction
    U0 = float(forward_speed(vehicle, thrust))
    n = int(samples)
    k_cur, k_dist = jax.random.split(jax.random.key(int(seed)))
    currents = sample_currents(k_cur, n, speed, direction)
    dist = np.asarray(sample_disturbances(k_dist, n, U0, disturbance))
    y0 = np.zeros((n, 6))
    y0[:, 0] = U0
    y0[:, 1] = dist[:, 0]
    y0[:, 2] = dist[:, 1]
    y0[:, 5] = dist[:, 2]
    ts = np.linspace(0.0, float(horizon), int(n_times))
    cs, cd = np.asarray(currents.speed), np.asarray(currents.direction)
    stats = {k: [] for k in ("fx", "fy", "dpsi", "dev", "xt", "status")}
    tracks = []
    size = min(int(chunk), n)
    for start in range(0, n, size):
        stop = min(start + size, n)
        # One current per sample: the chunk is vmapped over (initial state, current).
        xy, psi, status = _batched(vehicle, jnp.asarray(thrust, dtype=jnp.result_type(float)), jnp.asarray(y0[start:stop]),
                                   jnp.asarray(ts), jnp.asarray(cs[start:stop]), jnp.asarray(cd[start:stop]))
        dev, xt, dpsi = jax.vmap(lambda a, b: _track_stats(ts, a, b))(xy, psi)
        stats["fx"].append(np.asarray(xy[:, -1, 0]))
        stats["fy"].append(np.asarray(xy[:, -1, 1]))
        stats["dpsi"].append(np.asarray(dpsi))
        stats["dev"].append(np.asarray(dev))
        stats["xt"].append(np.asarray(xt))
        stats["status"].append(np.asarray(status))
        if start < int(keep_tracks):
            tracks.append(np.asarray(xy[: int(keep_tracks) - start]))
        if progress is not None:
            progress(stop, n)
    cat = {k: np.concatenate(v) for k, v in stats.items()}
    return MonteCarloResult(
        final_x=cat["fx"], final_y=cat["fy"], heading_change=cat["dpsi"], line_deviation=cat["dev"],
        cross_track=cat["xt"], in_corridor=cat["xt"] <= corridor, status=cat["status"],
        current_speed=cs, current_direction=cd, corridor=float(corridor), horizon=float(horizon),
        ts=ts, tracks=np.concatenate(tracks) if tracks else None,
    )


@jax.jit
def _batched(vehicle, thrust, y0, ts, speeds, directions):
    coeffs = reduced_coefficients(vehicle)

    def one(y, s, d):
        ys, status = _integrate(y[None], coeffs, thrust, Current(speed=s, direction=d), ts, 1e-8, 1e-10, 100_000,
                                diffrax.Tsit5(), lambda t, yy: (yy[3:5], yy[5]))
        return ys[0][0], ys[1][0], status[0]

    return jax.vmap(one)(y0, speeds, directions)
