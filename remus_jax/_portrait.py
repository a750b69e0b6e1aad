"""Phase portraits (Fig. 11): the fate of many initial states, basin fractions, the
saddle's stable manifold Ws, and the save times to draw their trajectories.

The trajectories are integrated by an integration method given as a value
(`remus_jax.Lanes` by default, with linear tails), chunk by chunk, the chunks split
across devices, each trajectory with its own status: a failing trajectory is counted,
never hidden and never aborts the batch. In a current with Eq. 2's terms (one that varies
in time or space) the relative state alone is not closed: each trajectory is integrated
in the full state from a given position, heading and time (docs/currents.md, "Portraits
and manoeuvres in a current").
"""


import functools
from typing import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._current import AbstractCurrent, as_one_current
from ._equilibria import Equilibrium, find_equilibria
from ._errors import ParameterError
from ._fields import edge_status
from ._flows_io import check_time_span
from ._integrate._field import ModelField
from ._integrate._methods import AbstractBatchMethod, Lanes, check_method, kinks_as_save_times
from ._integrate._simulate import simulate
from ._integrate._tails import tails_of
from ._misc import pad_to_multiple
from ._validate import as_states, check, check_bounds_pair, check_count, check_devices, check_memory, check_positive_scalar, \
    check_scalar, check_single
from ._model import Model, compile_checked
from ._sharding import device_map, gather, put
from ._results import Record, result_field
from ._status import status_counts
from ._stability import jacobian_x0
from ._vehicle import Vehicle

__all__ = ["DEFAULT_BOX", "sample_box", "PhasePortrait", "phase_portrait", "stable_manifold", "equilibrium_label",
           "portrait_times"]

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
    check("box", b, "", None)
    for name, pair in zip("uvr", b):
        check_bounds_pair(f"box.{name}", pair, positive=False, strict=False)
    return b


#: Peak bytes per state (float64): sample_box's three coordinates and numpy's draw; the
#: portrait's padded, cast and gathered copies of initial and final states, statuses,
#: settling times and the classification's arrays.
SAMPLE_BYTES = 2 * 3 * 8
PORTRAIT_BYTES = 4 * 3 * 8 + 3 * 3 * 8 + 6 * 8


def sample_box(n: int, U0: float, box=DEFAULT_BOX, *, seed: int = 0, grid: bool = False) -> np.ndarray:
    """Initial relative states (u, v, r) in a box given per unit U0.

    Uniform random (numpy, `seed`), or with `grid=True` a regular grid of about `n`
    points (the largest k^3 <= n).

    **Arguments:** `n` the number of states (a whole number >= 1); `U0` the speed (m/s,
    > 0) the box is scaled by; `box` ((min, max) of u/U0, v/U0, r/U0 (1/m)), default
    `DEFAULT_BOX`; `seed` the numpy seed (default 0); `grid` a regular grid instead of
    random points (default False).

    **Returns:** a numpy array of shape (n, 3) (k^3 rows with `grid=True`), in m/s, m/s,
    rad/s.
    """
    n = check_count("n", n)
    # The states and a portrait of them: a box too large for the portrait is refused here,
    # before it is drawn.
    check_memory("n", n, SAMPLE_BYTES + PORTRAIT_BYTES, "initial states (and their portrait)")
    seed = check_count("seed", seed, None)
    check("U0", U0, "must be > 0 (m/s)", lambda v: v > 0)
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
    """A readable name for an equilibrium, as the portraits and their figures label it.

    **Arguments:** `e` an `Equilibrium`.

    **Returns:** "x0" (v = r = 0), "port turn" or "starboard turn" (a forward turning
    equilibrium), or else its state (3 significant digits) and kind.
    """
    if e.v == 0 and e.r == 0:
        return "x0"
    if e.turning_circle is not None and e.u > 0:
        return f"{e.turning_circle.direction} turn"
    return f"({e.u:.3g}, {e.v:.3g}, {e.r:.3g}) {e.kind}"


class PhasePortrait(Record):
    """The fates of a batch of initial states (see `phase_portrait`).

    `initial`, `final` (n, 3) relative states; `status` (n,) per trajectory
    (`remus_jax.Status`); `fate` (n,) the index into `equilibria` of the
    equilibrium reached, -1 for none within the horizon, -2 for a failed trajectory;
    `labels` the names of `equilibria`; `t1` the horizon (s); `t_settled` (n,) the time
    (s) at which a trajectory came close enough to its stable equilibrium for the linear
    tail to finish it (NaN where it did not: no linear tail, or not within the horizon).
    `states` says what was integrated: "relative" (the 3 states (u, v, r): calm water, or a
    current without Eq. 2's terms, which the relative dynamics do not feel) or "full" (the
    6 states (u_r, v_r, r, x, y, psi) in a current with Eq. 2's terms, from `start` at
    `t0`); `tails` whether the linear tails finished trajectories; `final_pose` (n, 3)
    the final (x, y, psi) (m, m, rad) of a "full" portrait (None for "relative").
    """

    initial: np.ndarray
    final: np.ndarray
    status: np.ndarray = result_field(status=True)
    fate: np.ndarray
    equilibria: tuple[Equilibrium, ...]
    labels: tuple[str, ...] = eqx.field(static=True)
    t1: float
    t_settled: np.ndarray | None = result_field(optional=True, default=None)
    states: str = eqx.field(static=True, default="relative")
    tails: bool = eqx.field(static=True, default=False)
    final_pose: np.ndarray | None = result_field(optional=True, default=None)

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
            "status_counts": status_counts(self.status),
            "settling_s": self.settling,
            "equilibria": [dict(label=lab, **e.to_dict()) for lab, e in zip(self.labels, self.equilibria)],
            "states": self.states,
            "linear_tails_used": self.tails,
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
    method: AbstractBatchMethod | str | None = None,
    devices=None,
    dtype=jnp.float64,
    tails: bool | None = None,
    current: AbstractCurrent | None = None,
    start=(0.0, 0.0, 0.0),
    t0: float = 0.0,
) -> PhasePortrait:
    """Integrate every initial relative state over `t1` s and classify its fate.

    **Arguments:**

    - `vehicle`, `thrust`: the model; `initial` (n, 3) relative states (`sample_box`).
    - `t1`: the horizon (s).
    - `tol`: a trajectory has reached an equilibrium when its final state is within `tol`
      (max norm, per unit U0) of it; every equilibrium found by
      `remus_jax.find_equilibria` is a candidate. `tol` must be > 0 and below half the
      smallest such distance between two equilibria (a ParameterError naming `tol`).
    - `method`: the integration method, a value (`remus_jax.Lanes()`, the default,
      `OneSystem()`, `Vmap()`, each with its tolerances; default rtol 1e-8, atol 1e-10)
      or its name.
    - `chunk`: the batch is integrated in equal chunks of at most `chunk` states (one
      compiled function; the last chunk is padded), split across `devices` (default: all
      devices; on a CPU one unless `jax_num_cpu_devices` is set, as `remus-jax portrait`
      does), each device integrating its chunks one after another
      (`remus_jax._sharding.device_map`); `progress(done, total)` is called after each
      round of one chunk per device. The result does not depend on the number of
      devices (bitwise for `OneSystem` and `Vmap`; to rounding for `Lanes`,
      whose compiled programs XLA may round differently).
    - `dtype`: a dtype value, `jnp.float64` (default) or `jnp.float32` (with `Lanes`
      only, rtol >= 1e-6), which integrates in single
      precision: enough to classify fates, not for results that need float64. The
      returned arrays are float64 either way.
    - `tails`, the linear tails (default: on with `Lanes`, which alone offers them): a trajectory that
      comes within `remus_jax.linear_tails`' radius of a stable equilibrium is finished
      in closed form by the linearisation there, within 1 % of the tolerance of the
      exact flow; `t_settled` records when. Off, every trajectory is stepped to `t1`.
    - `current`: a current (`remus_jax.currents`; default None, calm water). One without
      Eq. 2's terms (a steady uniform `remus_jax.Current`, a `CurrentPath` without `eq2`)
      enters the kinematics only, so the relative states, and the portrait, are calm
      water's: today's computation, bit for bit. One with Eq. 2's terms
      (`AbstractCurrent.eq2_terms`: a tide, a shear, a vortex, a gridded field) is
      integrated in the 6 states (u_r, v_r, r, x, y, psi) from `start` at time `t0`, in
      float64 and without linear tails (they are calm water's dynamics); the fate is
      classified from the final relative state as in calm water (docs/currents.md,
      "Portraits and manoeuvres in a current"). A trajectory that stops at a refusing
      grid's edge or on land has the status `left_grid` (19) or `land` (20), its fate
      -2 (failed).
    - `start`: (x0, y0, psi0) (m, m, rad), the position and heading every trajectory
      starts from in a current with Eq. 2's terms (default the origin, heading north).
    - `t0`: the start time (s) in the current's time (a gridded field's: seconds after
      its `time_origin`); the run spans [`t0`, `t0` + `t1`], which a refusing grid's time
      axis must hold (`remus_jax.currents.check_time_span`).

    **Returns:** a `PhasePortrait` (its `states` says whether the relative or the full
    state was integrated, `tails` whether linear tails were used).
    """
    check_single(vehicle, "phase_portrait")
    model = compile_checked(vehicle, thrust)
    initial = as_states(initial, "initial", (3,), batch=True)
    check_memory("initial", initial.shape[0], PORTRAIT_BYTES, "states")
    check("t1", t1, "must be > 0 (s)", lambda v: v > 0)
    chunk = check_count("chunk", chunk)
    dtype = _portrait_dtype(dtype)
    method = check_method(Lanes() if method is None else method, float32=dtype == np.float32)
    use_tails = method.supports_tails if tails is None else bool(tails)
    if use_tails and not method.supports_tails:
        raise ParameterError("tails", f"linear tails are offered by Lanes only, not {type(method).__name__}")
    if dtype == np.float32 and method.rtol < 1e-6:
        raise ParameterError("rtol", "must be >= 1e-6 in float32 (its rounding is about 6e-8)", method.rtol)
    devices = check_devices(devices)
    tol = check_positive_scalar("tol", tol, "must be a number > 0 (per unit U0)")
    eqs = tuple(find_equilibria(model))
    _check_tol(tol, eqs, float(model.U0))
    flow = _full_state_current(current, tails, dtype, start, t0, t1)
    if flow is not None:
        final, status, _ = _sharded_chunks(model, method, np.concatenate(
            [initial, np.broadcast_to(flow[1], (initial.shape[0], 3))], axis=1), int(chunk), float(t1), devices,
            progress, flow=(flow[0], flow[2]))
        return _classify(initial, final[:, :3], status, eqs, float(model.U0), tol, float(t1), states="full",
                         final_pose=final[:, 3:])
    tails = tails_of(model, eqs, rtol=method.rtol, atol=method.atol) if use_tails else None
    final, status, t_settled = _sharded_chunks(model, method, initial, int(chunk), float(t1), devices, progress,
                                               dtype, tails)
    return _classify(initial, final, status, eqs, float(model.U0), tol, float(t1), t_settled, tails=use_tails)


def _full_state_current(current, tails, dtype, start, t0, t1):
    """The portrait's current, checked: None where the relative state is closed (calm
    water, or a current without Eq. 2's terms), else `(current, start (3,), t0)` for the
    full-state integration, refusing what it cannot take (`phase_portrait`)."""
    if current is None:
        return None
    current = as_one_current(current, "a portrait")
    if not current.eq2_terms:
        return None
    name = type(current).__name__
    if tails:
        raise ParameterError("tails", f"{name} adds Eq. 2's terms to the relative dynamics, and the linear tails "
                             "are calm water's: leave tails None or False", name)
    if dtype == np.float32:
        raise ParameterError("dtype", f"a portrait in a current with Eq. 2's terms ({name}) is integrated in "
                             "float64 only", "float32")
    start = as_states(start, "start", (3,), batch=False)
    t0 = check_scalar("t0", t0, "must be a finite time (s)")
    check_time_span(current, t0, t0 + float(t1), field="t0")
    return current, start, t0


def _solve_chunk(consts, y0, *, method, t1, t0=0.0):
    """One chunk of initial states by `method.solve` of the model's field (`ModelField`,
    in the current of `consts` where it holds one, from `t0` to `t0 + t1`):
    `(final, status, t_settled)`, `t_settled` NaN where no linear tail finished one."""
    model, bound, tails = consts[:3]
    field = ModelField(model) if len(consts) == 3 else ModelField(model, consts[3])
    # A current's kinks inside the run (a gridded field's time nodes), for a method that
    # does not step onto them, as save times: it steps onto every save time.
    kinks = dict(ts=consts[4], components=(0,)) if len(consts) == 5 else {}
    sol = method.solve(field, y0, t0, t0 + t1, None, bound=bound, tails=tails, **kinks)
    status = sol.status
    if len(consts) > 3:  # a trajectory stopped at a grid's edge or on land: its own code
        status = edge_status(consts[3], t0 + t1, tuple(sol.final[:, i] for i in range(6)), status)
    return sol.final, status, jnp.full(y0.shape[:1], jnp.nan, y0.dtype) if sol.t_settled is None else \
        sol.t_settled


@functools.lru_cache(maxsize=None)
def _chunk_solver(method: AbstractBatchMethod, t1: float, t0: float = 0.0):
    return functools.partial(_solve_chunk, method=method, t1=t1, t0=t0)


def _portrait_dtype(dtype) -> np.dtype:
    """`phase_portrait`'s dtype: a value, float64 or float32 (`jnp.float32`, `np.float32`);
    text is the command line's form (`--float32`), anything else a ParameterError."""
    rule = "must be jnp.float64 or jnp.float32 (a dtype value"
    if isinstance(dtype, str):
        raise ParameterError("dtype", rule + f"; text such as {dtype!r} is the command line's form: --float32)", dtype)
    try:
        if dtype is None:  # (np.dtype(None) would be float64)
            raise TypeError
        dt = np.dtype(dtype)
    except TypeError:
        raise ParameterError("dtype", rule + ")", type(dtype).__name__) from None
    if dt not in (np.float64, np.float32):
        raise ParameterError("dtype", rule + ")", dt.name)
    return dt


def _sharded_chunks(model: Model, method, initial, chunk, t1, devices, progress, dtype=np.dtype(np.float64),
                    tails=None, flow=None):
    """The chunks of `initial` (n, k) split across `devices`, `len(devices)` chunks per
    round; `flow` = (current, t0) integrates the full states in that current from `t0`."""
    n, k_states = initial.shape
    n_chunks = -(-n // chunk)
    size = -(-n // n_chunks)  # equal chunks, so the padding is less than one per chunk
    k = len(devices)
    rounds = -(-n_chunks // k)
    dt = jnp.float32 if dtype == np.float32 else jnp.result_type(float)
    padded = pad_to_multiple(initial, rounds * k * size)
    blocks = padded.reshape(rounds, k, size, k_states).astype(dt)
    cast = lambda x: jnp.asarray(x, dtype=dt)  # noqa: E731
    consts = (jax.tree.map(cast, model), cast(100.0 * model.U0), None if tails is None else tails.astuple(dt))
    if flow is not None:
        consts = consts + (flow[0],)  # the current's own leaves as they are (a grid's land mask is boolean)
        nodes = kinks_as_save_times(method, flow[0], flow[1], flow[1] + t1)
        consts = consts + (() if nodes is None else (nodes,))
    solve, mesh = device_map(_chunk_solver(method, t1, 0.0 if flow is None else float(flow[1])), devices)
    consts = put(consts, mesh, split=False)
    finals, statuses, settled = [], [], []
    for i in range(rounds):
        final, status, t_settled = gather(solve(consts, put(blocks[i], mesh, split=True)))
        finals.append(final.reshape(-1, k_states).astype(np.float64))
        statuses.append(status.reshape(-1))
        settled.append(t_settled.reshape(-1).astype(np.float64))
        if progress is not None:
            progress(min((i + 1) * k * size, n), n)
    return np.concatenate(finals)[:n], np.concatenate(statuses)[:n], np.concatenate(settled)[:n]


def _check_tol(tol: float, eqs, U0: float) -> None:
    """The classification's rule for `tol`: below half the smallest distance (max norm,
    per unit U0) between two of the equilibria `eqs`, or a final state could be near two
    of them (a ParameterError naming `tol`)."""
    states = [np.asarray(e.state, float) for e in eqs]
    gaps = [float(np.max(np.abs(a - b))) / U0 for i, a in enumerate(states) for b in states[i + 1:]]
    if gaps and not tol < 0.5 * min(gaps):
        raise ParameterError("tol", f"must be below half the smallest distance between the equilibria, "
                             f"{0.5 * min(gaps):.4g} (per unit U0), or a state could be near two of them", tol)


def _classify(initial, final, status, eqs, U0, tol, t1, t_settled=None, **what):
    """The fates of the final relative states (n, 3): a `PhasePortrait` (`what`: its
    `states`, `tails` and `final_pose`)."""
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
        **what,
    )


def portrait_times(t1: float, n: int = 600) -> np.ndarray:
    """Save times for drawing trajectories of a portrait over [0, t1].

    Geometric from 0.01 s (the fast sway-yaw transients last about a second) merged with a
    uniform grid (the slow spirals into the turning equilibria), about `n` times in all.

    **Arguments:** `t1` the horizon (s, > 0); `n` about how many times (>= 4; default 600).

    **Returns:** a numpy array of times (s), strictly increasing from 0 to `t1`.
    """
    if not (np.isfinite(t1) and t1 > 0):
        raise ParameterError("t1", "must be > 0 (s)", t1)
    if int(n) < 4:
        raise ParameterError("n", "must be >= 4", n)
    early = np.geomspace(min(0.01, t1 / 10), t1, int(n) // 2)
    return np.unique(np.concatenate([[0.0], early, np.linspace(0.0, t1, int(n) - int(n) // 2)]))


def stable_manifold(vehicle: Vehicle, thrust, box=None, *, seeds: int = 31, eps: float = 1e-5, t_back: float = 8.0,
                    n_s: int = 48) -> np.ndarray:
    """Points spread over the stable manifold Ws of the saddle x0 (2-D here) inside `box`,
    by backward integration, to draw it as a surface.

    Ws holds the straight-running line v = r = 0 (every straight run settles to U0), and
    along that line its tangent is the fast stable eigenvector e1 of x0 (the sway-yaw
    block of the Jacobian at (u, 0, 0) is u/U0 times that of Eq. 14, so it has the same
    eigenvectors). Starting at (U0 + d, 0, 0) +- `eps` e1 for `seeds` offsets d in
    [-0.2, 0.19] U0 and integrating `t_back` s backwards (`remus_jax.simulate`, which
    contracts any error across Ws) traces Ws over the box: starting on a small circle
    around x0 instead would cover only a strip near u = U0, the backward flow stretching
    far more along e1 than along the slow surge direction. Each path, until it first
    leaves the box, is resampled at `n_s` even steps of its distance along e1.

    **Arguments:**

    - `vehicle`, `thrust`: one vehicle and T (N); x0 must be a saddle with a 2-D stable
      manifold (one unstable eigenvalue, real eigenvalues).
    - `box`: ((min, max) of u, v, r, in m/s and rad/s); default `DEFAULT_BOX` times U0.
    - `seeds`: starting offsets along the straight-running line (>= 2); `eps`: the
      distance (m/s) from the line along e1 (> 0); `t_back`: how far back in time (s,
      > 0); `n_s`: resampled points per path (>= 2).

    **Returns:** the points (m, 3) on Ws inside `box` (m/s, m/s, rad/s).

    **Raises:** `remus_jax.ParameterError` naming the field (`vehicle`, `box`, `seeds`,
    `eps`, `t_back`, `n_s`).
    """
    seeds = check_count("seeds", seeds, 2)
    n_s = check_count("n_s", n_s, 2)
    if not (np.isfinite(eps) and eps > 0):
        raise ParameterError("eps", "must be > 0 (m/s)", eps)
    if not (np.isfinite(t_back) and t_back > 0):
        raise ParameterError("t_back", "must be > 0 (s)", t_back)
    check_single(vehicle, "stable_manifold")
    model = compile_checked(vehicle, thrust)
    U0 = float(model.U0)
    b = _check_box(DEFAULT_BOX) * U0 if box is None else _check_box(box)
    w, vecs = np.linalg.eig(np.asarray(jacobian_x0(model)))
    if np.sum(w.real > 0) != 1 or np.sum(w.real < 0) != 2 or np.any(np.abs(w.imag) > 0):
        raise ParameterError("vehicle", "x0 must be a saddle with a 2-D stable manifold (one unstable eigenvalue)")
    e1 = np.real(vecs[:, int(np.argmin(w.real))])
    e1 = e1 / np.linalg.norm(e1)
    d = np.linspace(-0.2, 0.19, int(seeds)) * U0
    axis = np.stack([U0 + d, np.zeros_like(d), np.zeros_like(d)], axis=1)
    starts = np.concatenate([axis + eps * e1, axis - eps * e1])
    ts = np.linspace(0.0, -float(t_back), 400)
    ys = np.array(simulate(vehicle, thrust, starts, ts, max_steps=4096).ys)
    inside = np.isfinite(ys).all(axis=-1) & np.all((ys >= b[:, 0]) & (ys <= b[:, 1]), axis=-1)
    sign = np.repeat([1.0, -1.0], len(d))
    along = np.einsum("ktj,j->kt", ys[..., 1:], e1[1:]) / np.dot(e1[1:], e1[1:]) * sign[:, None]
    reach = float(np.min(np.abs(b[1:]).max(axis=1) / np.maximum(np.abs(e1[1:]), 1e-12)))  # leaves the box there
    grid = np.linspace(0.0, reach, int(n_s))
    points = []
    for k in range(len(starts)):
        # The path until it first leaves the box, where its distance along e1 grows.
        stop = np.argmin(inside[k]) if not inside[k].all() else len(ts)
        s, y = along[k, :stop], ys[k, :stop]
        if len(s) < 2:
            continue
        keep = np.r_[True, np.diff(np.maximum.accumulate(s)) > 0]
        s, y = s[keep], y[keep]
        g = grid[(grid >= s[0]) & (grid <= s[-1])]
        points.append(np.stack([np.interp(g, s, y[:, i]) for i in range(3)], axis=1))
    return np.concatenate(points) if points else np.zeros((0, 3))
