"""Path-keeping statistics of a Monte Carlo run: per-sample reductions of the saved
track (computed inside the compiled run) and the run's summary with confidence intervals."""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

from .._integrate._status import LEFT_BOUNDS, NON_FINITE, STATUS_NAMES, SUCCESS

__all__ = ["MonteCarloResult", "track_statistics", "FIELDS"]

#: The per-sample arrays of a run (and of its store).
FIELDS = ("final_x", "final_y", "heading_change", "line_deviation", "cross_track", "status", "current_speed",
          "current_direction", "disturbance", "profile_xy")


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


def track_statistics(ts, x, y, psi, final, bound, profile_idx, keep):
    """Per-sample statistics from the saved positions x, y and headings psi (G, n_t)."""
    xy = jnp.stack([x, y], axis=-1)
    centred = xy - jnp.mean(xy, axis=1, keepdims=True)
    cov = jnp.einsum("gti,gtj->gij", centred, centred)
    _, vecs = jnp.linalg.eigh(cov)
    normal = vecs[:, :, 0]  # the direction of least spread: normal to the best straight line
    line_dev = jnp.max(jnp.abs(jnp.einsum("gti,gi->gt", centred, normal)), axis=1)
    finite = jnp.all(jnp.isfinite(final), axis=1) & jnp.all(jnp.isfinite(xy), axis=(1, 2))
    outside = jnp.any(jnp.abs(final[:, :3]) > bound, axis=1)
    status = jnp.where(finite, jnp.where(outside, LEFT_BOUNDS, SUCCESS), NON_FINITE).astype(jnp.int32)
    return {
        "final_x": x[:, -1], "final_y": y[:, -1], "heading_change": psi[:, -1] - psi[:, 0],
        "line_deviation": line_dev, "cross_track": jnp.max(jnp.abs(y), axis=1), "status": status,
        "profile_xy": xy[:, profile_idx], "tracks": xy[:keep],
    }


