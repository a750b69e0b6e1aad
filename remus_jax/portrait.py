"""Phase portraits (Fig. 11): the fate of many initial states, basin fractions, and the
saddle's stable manifold Ws.

The trajectories are integrated by `remus_jax.simulate` (one vmapped, jitted diffrax
solve per chunk, with a per-trajectory status), so a failing trajectory is counted, never
hidden and never aborts the batch.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable

import diffrax
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError
from .coefficients import reduced_coefficients
from .sharding import device_map, gather, put
from .simulate import _final_status, _lanes_solve, _one_system_solve, linear_tails, simulate, simulate_final
from .stability import Equilibrium, find_equilibria, forward_speed, jacobian_x0
from .vehicle import Vehicle

__all__ = ["DEFAULT_BOX", "sample_box", "PhasePortrait", "phase_portrait", "stable_manifold", "equilibrium_label"]

#: The default box of initial states, non-dimensional (nu / U0): u/U0, v/U0, r/U0 (1/m);
#: symmetric in v and r.
DEFAULT_BOX = ((0.1, 1.5), (-0.5, 0.5), (-0.5, 0.5))


def _check_box(box):
    try:
        b = np.asarray(box, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError("box", "must be three (min, max) pairs for u, v, r") from None
    if b.shape != (3, 2):
        raise ParameterError("box", "must be three (min, max) pairs for u, v, r", b.shape)
    if not np.all(np.isfinite(b)):
        raise ParameterError("box", "must be finite")
    for name, (lo, hi) in zip("uvr", b):
        if lo > hi:
            raise ParameterError(f"box.{name}", "min must be <= max", (float(lo), float(hi)))
    return b


def sample_box(n: int, U0: float, box=DEFAULT_BOX, *, seed: int = 0, grid: bool = False) -> np.ndarray:
    """`n` initial relative states (u, v, r) in `box` (given per unit U0), shape (n, 3).

    Uniform random (numpy, `seed`), or with `grid=True` a regular grid of about `n`
    points (the largest k^3 <= n).
    """
    if int(n) < 1:
        raise ParameterError("n", "must be >= 1", n)
    if not (np.isfinite(U0) and U0 > 0):
        raise ParameterError("U0", "must be > 0", U0)
    b = _check_box(box) * U0
    if grid:
        k = max(1, int(round(int(n) ** (1 / 3))))
        while k**3 > int(n) and k > 1:
            k -= 1
        axes = [np.linspace(lo, hi, k) for lo, hi in b]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    rng = np.random.default_rng(seed)
    return rng.uniform(b[:, 0], b[:, 1], size=(int(n), 3))


def equilibrium_label(e: Equilibrium) -> str:
    """A readable name: "x0", "port turn", "starboard turn", or the state and kind."""
    if e.v == 0 and e.r == 0:
        return "x0"
    if e.turning_circle is not None and e.u > 0:
        return f"{e.turning_circle.direction} turn"
    return f"({e.u:.3g}, {e.v:.3g}, {e.r:.3g}) {e.kind}"


@dataclasses.dataclass(frozen=True)
class PhasePortrait:
    """The fates of a batch of initial states (see `phase_portrait`).

    `initial`, `final` (n, 3) relative states; `status` (n,) per trajectory
    (`remus_jax.STATUS_NAMES`); `fate` (n,) the index into `equilibria` of the
    equilibrium reached, -1 for none within the horizon, -2 for a failed trajectory;
    `labels` the names of `equilibria`; `t1` the horizon (s); `t_settled` (n,) the time
    (s) at which a trajectory came close enough to its stable equilibrium for the linear
    tail to finish it (NaN where it did not: no linear tail, or not within the horizon).
    """

    initial: np.ndarray
    final: np.ndarray
    status: np.ndarray
    fate: np.ndarray
    equilibria: tuple[Equilibrium, ...]
    labels: tuple[str, ...]
    t1: float
    t_settled: np.ndarray | None = None

    @property
    def failed(self) -> int:
        return int(np.sum(self.status != 0))

    @property
    def basin_fractions(self) -> dict[str, float]:
        """Fraction of the initial states that reach each equilibrium, "none" and "failed"."""
        n = len(self.fate)
        out = {label: float(np.sum(self.fate == i)) / n for i, label in enumerate(self.labels)}
        out["none"] = float(np.sum(self.fate == -1)) / n
        out["failed"] = float(np.sum(self.fate == -2)) / n
        return out

    @property
    def settling(self) -> dict[str, dict | None]:
        """Per equilibrium label: the median, 90th percentile and largest `t_settled` (s) of
        the trajectories that reached it, None where none settled (or no linear tail)."""
        out = {}
        for i, label in enumerate(self.labels):
            t = np.array([]) if self.t_settled is None else self.t_settled[(self.fate == i) & np.isfinite(self.t_settled)]
            out[label] = None if t.size == 0 else {
                "median": float(np.median(t)), "p90": float(np.percentile(t, 90)), "max": float(np.max(t)),
                "count": int(t.size),
            }
        return out

    def summary(self) -> dict:
        return {
            "n": int(len(self.fate)),
            "t1": self.t1,
            "basin_fractions": self.basin_fractions,
            "failed": self.failed,
            "settling_s": self.settling,
            "equilibria": [dict(label=lab, **e.to_dict()) for lab, e in zip(self.labels, self.equilibria)],
        }


def phase_portrait(
    vehicle: Vehicle,
    thrust,
    initial,
    *,
    t1: float = 100.0,
    tol: float = 1e-4,
    chunk: int = 8192,
    progress: Callable[[int, int], None] | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 100_000,
    method: str = "lanes",
    devices=None,
    dtype: str = "float64",
    linear_tail: bool | None = None,
) -> PhasePortrait:
    """Integrate every initial relative state over `t1` s and classify its fate.

    A trajectory has reached an equilibrium when its final state is within `tol` (max
    norm, per unit U0) of it; every equilibrium found by `remus_jax.find_equilibria`
    is a candidate. The batch is integrated as `remus_jax.simulate_final` does
    (`method` "lanes", the default, "one_system" or "vmap") in equal chunks of at most
    `chunk` states (one compiled function; the last chunk is padded), calling
    `progress(done, total)` after each.

    With "lanes" and "one_system" the chunks are split across `devices` (default: all
    devices; on a CPU one unless `jax_num_cpu_devices` is set, as `remus-jax portrait`
    does), each device integrating its chunks one after another
    (`remus_jax.sharding.device_map`): the result does not depend on the number of
    devices (bitwise for "one_system"; to rounding, 1e-11 here, for "lanes", whose
    compiled programs XLA may round differently). Progress is reported per round of
    one chunk per device.

    `dtype="float32"` (with "lanes" only) integrates in single precision: about 1.5 times
    faster here without the linear tails, about as fast with them; final states within
    about 2e-6 of float64's at rtol 1e-6 without the tails, 1.2e-8 with them (and no
    tolerance below about 1e-6 is meaningful in float32); enough to classify fates, not
    for results that need float64. The returned arrays are float64 either way.

    `linear_tail` (default: on with "lanes", which alone offers it): a trajectory that
    comes within `remus_jax.linear_tails`' radius of a stable equilibrium is finished in
    closed form by the linearisation there, within 1 % of the tolerance of the exact flow
    (`remus_jax.simulate_final`); `t_settled` records when. Off, every trajectory is
    stepped to `t1`.
    """
    initial = np.asarray(initial, dtype=float)
    if initial.ndim != 2 or initial.shape[1] != 3 or initial.shape[0] < 1:
        raise ParameterError("initial", "must have shape (n, 3) with n >= 1", initial.shape)
    if not np.all(np.isfinite(initial)):
        raise ParameterError("initial", "must be finite")
    if not (np.isfinite(t1) and t1 > 0):
        raise ParameterError("t1", "must be > 0 (s)", t1)
    if int(chunk) < 1:
        raise ParameterError("chunk", "must be >= 1", chunk)
    if dtype not in ("float64", "float32"):
        raise ParameterError("dtype", 'must be "float64" or "float32"', dtype)
    if dtype == "float32" and method != "lanes":
        raise ParameterError("dtype", 'float32 is offered with method="lanes" only', method)
    if dtype == "float32" and rtol < 1e-6:
        raise ParameterError("rtol", "must be >= 1e-6 in float32 (its rounding is about 6e-8)", rtol)
    if linear_tail is None:
        linear_tail = method == "lanes"
    if linear_tail and method != "lanes":
        raise ParameterError("linear_tail", 'is offered with method="lanes" only', method)
    U0 = float(forward_speed(vehicle, thrust))
    eqs = tuple(find_equilibria(vehicle, thrust))
    tails = linear_tails(vehicle, thrust, eqs, rtol=rtol, atol=atol) if linear_tail else None
    n = initial.shape[0]
    n_chunks = -(-n // int(chunk))
    size = -(-n // n_chunks)  # equal chunks, so the padding is less than one per chunk
    finals, statuses = [], []
    devices = tuple(jax.devices() if devices is None else devices)
    if method in ("lanes", "one_system"):
        final, status, t_settled = _sharded_chunks(vehicle, thrust, initial, size, float(t1), rtol, atol,
                                                   int(max_steps), devices, progress, U0, method, dtype, tails)
        return _classify(initial, final, status, eqs, U0, tol, float(t1), t_settled)
    for start in range(0, n, size):
        block = initial[start : start + size]
        pad = size - block.shape[0]
        if pad:
            block = np.concatenate([block, np.repeat(block[-1:], pad, axis=0)])
        final, status = simulate_final(
            vehicle, thrust, block, float(t1), rtol=rtol, atol=atol, max_steps=max_steps, method=method
        )
        finals.append(final[: size - pad])
        statuses.append(status[: size - pad])
        if progress is not None:
            progress(min(start + size, n), n)
    return _classify(initial, np.concatenate(finals), np.concatenate(statuses), eqs, U0, tol, float(t1))


@functools.lru_cache(maxsize=None)
def _chunk_solver(t1: float, rtol: float, atol: float, max_steps: int, method: str):
    return functools.partial(_solve_chunk, t1=t1, rtol=rtol, atol=atol, max_steps=max_steps, method=method)


def _solve_chunk(consts, y0, *, t1, rtol, atol, max_steps, method):
    coeffs, thrust, bound, tails = consts
    if method == "lanes":
        final, status, which, t_settled = _lanes_solve(y0, coeffs, thrust, None, bound, 0.0, t1, rtol, atol,
                                                       max_steps, tails)
        return final, status, jnp.where(which >= 0, t_settled, jnp.nan)
    return _one_system_solve(y0, coeffs, thrust, None, bound, 0.0, t1, rtol, atol, max_steps, diffrax.Tsit5())


def _sharded_chunks(vehicle, thrust, initial, size, t1, rtol, atol, max_steps, devices, progress, U0, method,
                    dtype="float64", tails=None):
    """The one-system chunks split across devices, `len(devices)` chunks per round."""
    n = initial.shape[0]
    k = len(devices)
    n_chunks = -(-n // size)
    rounds = -(-n_chunks // k)
    padded = np.concatenate([initial, np.repeat(initial[-1:], rounds * k * size - n, axis=0)])
    dtype = jnp.float32 if dtype == "float32" else jnp.result_type(float)
    blocks = padded.reshape(rounds, k, size, 3).astype(dtype)
    bound = 100.0 * U0
    coeffs = jax.tree.map(lambda x: jnp.asarray(x, dtype=dtype), reduced_coefficients(vehicle))
    consts = (coeffs, jnp.asarray(thrust, dtype=dtype), jnp.asarray(bound, dtype=dtype),
              None if tails is None else tails.astuple(dtype))
    solve, mesh = device_map(_chunk_solver(t1, float(rtol), float(atol), max_steps, method), devices)
    consts = put(consts, mesh, split=False)
    finals, statuses, settled = [], [], []
    for i in range(rounds):
        out = gather(solve(consts, put(blocks[i], mesh, split=True)))
        final, second = out[0], out[1]
        if method == "lanes":  # a status per trajectory, no shared solve to redo
            finals.append(final.reshape(-1, 3).astype(np.float64))
            statuses.append(second.reshape(-1))
            settled.append(out[2].reshape(-1).astype(np.float64))
            if progress is not None:
                progress(min((i + 1) * k * size, n), n)
            continue
        ok = second
        status = np.stack([_final_status(f, bound) for f in final])
        for j in np.flatnonzero(~ok):  # a failed shared solve: every trajectory on its own
            final[j], status[j] = simulate_final(vehicle, thrust, blocks[i, j], t1, rtol=rtol, atol=atol,
                                                 max_steps=max_steps, method="vmap")
        finals.append(final.reshape(-1, 3))
        statuses.append(status.reshape(-1))
        if progress is not None:
            progress(min((i + 1) * k * size, n), n)
    t_settled = np.concatenate(settled)[:n] if settled else None
    return np.concatenate(finals)[:n], np.concatenate(statuses)[:n], t_settled


def _classify(initial, final, status, eqs, U0, tol, t1, t_settled=None):
    n = initial.shape[0]
    fate = np.full(n, -1, dtype=int)
    for i, e in enumerate(eqs):
        near = np.max(np.abs(final - e.state), axis=1) / U0 < tol
        fate[near & (status == 0)] = i
    fate[status != 0] = -2
    return PhasePortrait(
        initial=initial,
        final=final,
        status=status,
        fate=fate,
        equilibria=eqs,
        labels=tuple(equilibrium_label(e) for e in eqs),
        t1=t1,
        t_settled=t_settled,
    )


def stable_manifold(vehicle: Vehicle, thrust, *, n: int = 64, radius: float = 1e-4, t_back: float = 4.0,
                    n_times: int = 200, box=None):
    """The stable manifold Ws of the saddle x0 (2-D here), by backward integration.

    Starts on a circle of `radius` (per unit U0) around x0 in its stable eigenspace (the
    span of the eigenvectors of Eq. 14 with negative eigenvalues) and integrates `t_back`
    s backwards in time, saving `n_times` states each. Backwards, the surge drag makes u
    blow up in finite time, so trajectories that fail are kept up to their last finite
    state; with `box` ((min, max) per u, v, r, in m/s and rad/s) only points inside it are kept.

    **Returns:** `(points, trajectories)`: points on Ws (m, 3) and the raw trajectories
    (n, n_times, 3), NaN after a trajectory stops.
    """
    if int(n) < 3:
        raise ParameterError("n", "must be >= 3", n)
    if not (np.isfinite(radius) and radius > 0):
        raise ParameterError("radius", "must be > 0", radius)
    if not (np.isfinite(t_back) and t_back > 0):
        raise ParameterError("t_back", "must be > 0 (s)", t_back)
    U0 = float(forward_speed(vehicle, thrust))
    jac = np.asarray(jacobian_x0(vehicle, thrust))
    w, vecs = np.linalg.eig(jac)
    stable = np.nonzero(w.real < 0)[0]
    if stable.size != 2 or np.any(np.abs(w.imag) > 0) or np.sum(w.real > 0) != 1:
        raise ParameterError("vehicle", "x0 must be a saddle with a 2-D stable manifold (one unstable eigenvalue)")
    e1, e2 = (np.real(vecs[:, i]) / np.linalg.norm(vecs[:, i]) for i in stable)
    theta = np.linspace(0.0, 2 * np.pi, int(n), endpoint=False)
    x0 = np.array([U0, 0.0, 0.0])
    starts = x0 + radius * U0 * (np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2)
    ts = np.linspace(0.0, -float(t_back), int(n_times))
    traj = simulate(vehicle, thrust, starts, ts, max_steps=20_000)
    ys = np.array(traj.ys)
    ys[~np.isfinite(ys).all(axis=-1)] = np.nan
    pts = ys.reshape(-1, 3)
    keep = np.isfinite(pts).all(axis=1)
    if box is not None:
        b = _check_box(box)
        keep &= np.all((pts >= b[:, 0]) & (pts <= b[:, 1]), axis=1)
    return pts[keep], ys
