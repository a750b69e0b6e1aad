"""The pieces of a manoeuvre's run and its time history: each piece integrated again from
its recorded start (docs/manoeuvres.md, "Manoeuvres by simulation")."""


from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import _aot
from .._actuator import RudderRamp
from .._current import CalmWater
from .._errors import ParameterError
from .._fields import vector_field
from .._integrate._status import SUCCESS
from .._validate import check_count
from .._results import Result, _map, _plain
from .._status import Status
from ._program import _SHORT_PIECES, Run
from ._setup import _seconds

__all__ = ["Pieces", "manoeuvre_history"]


class ManoeuvreResult(Result):
    """The base of `TurningTest` and `ZigZagTest`: `ok` whether each item's `status` code
    is `success` (0), `status_name` its `remus_jax.Status` name (a nested list for
    a batch)."""

    @property
    def ok(self):
        return self.status == SUCCESS

    @property
    def status_name(self):
        return _map(lambda c: Status(c).name, _plain(self.status))


class Pieces(eqx.Module):
    """The pieces of a batch of manoeuvres (for `manoeuvre_history` and `fit_nomoto`), per
    item (leading axes: the result's batch shape, none for one item): `model` the item's
    compiled model, `t` (..., S + 1) the start and end times of its pieces, `y` (..., S +
    1, 6) their start states, `rudder` (..., S + 1) their start angles and `rate` (...,
    S) their rates (NaN after its last piece)."""

    model: Any
    t: Any
    y: Any
    rudder: Any
    rate: Any

    @classmethod
    def of(cls, setup, idx, run: Run, n: int, shape: tuple) -> "Pieces":
        """The pieces of the first `n` lanes of `run`, lane k of design `idx[k]`, shaped
        `shape` (the result's batch shape)."""
        a = [np.asarray(x)[:n] for x in (run.piece_t, run.piece_y, run.piece_rudder, run.piece_rate)]
        model = jax.tree.map(lambda m: np.asarray(m)[idx], setup.model)
        return cls(*jax.tree.map(lambda x: x.reshape(shape + x.shape[1:]), (model, *a)))


def check_single_test(test, field: str = "test", what: str = "a TurningTest or ZigZagTest") -> None:
    """Refuse anything but one item (not a batch: index it, `result[i]`) of a manoeuvre
    result carrying its pieces."""
    if not isinstance(getattr(test, "pieces", None), Pieces):
        raise ParameterError(field, f"must be {what} from remus_jax.turning_test or remus_jax.zigzag_test",
                             type(test).__name__)
    if test.shape != ():
        raise ParameterError(field, f"must be one item, not a batch of shape {test.shape}: index it, test[i]",
                             test.shape)


# The most pieces a history has: a short program's, and one more past its end (t1).
_HISTORY_PIECES = _SHORT_PIECES + 1


# Samples per piece padded to a multiple of this (the padding saved at the piece's end and
# dropped): the history of `imo_criteria` (201 per piece) and the quadrature of
# `fit_nomoto` (200) share one compiled program.
_SAMPLES_MULTIPLE = 16


# The steps of each piece the exported history keeps (its dense output, Tsit5's stages per
# step): far more than a manoeuvre's piece takes (a few hundred); a piece that needs more
# is integrated again as diffrax saves at given times (`history_samples`).
_DENSE_STEPS = 4096


@eqx.filter_jit
def _pieces_history(model, piece_t, piece_y, piece_rudder, piece_rate, fractions, even, rtol, atol, dense_steps):
    # Each piece again, on its own, from its recorded start: a smooth problem (the rudder
    # linear in time), saved at the `fractions` (m,) of the piece in [0, 1]: with `even`,
    # evenly spaced, t0 (1 - f) + t1 f (as `jnp.linspace`), otherwise at t0 + (t1 - t0) f.
    # With `dense_steps` (at most that many steps) the solver's dense output is evaluated
    # at those times: the same steps and the same interpolation, so the same bits, as
    # `SaveAt(ts=...)` (`dense_steps` None, 100,000 steps), whose check of the times is a
    # host callback that an exported program cannot hold (remus_jax/_aot.py). **Returns:**
    # `(t, states, rudder, complete)`, complete (pieces,) where the piece's integration
    # reached its end.
    def one(t0, t1, y0, angle, rate):
        ok = jnp.isfinite(t0) & jnp.isfinite(t1) & (t1 > t0)
        t0 = jnp.where(ok, t0, 0.0)  # a piece that is not there: a short dummy, dropped
        t1s = jnp.where(ok, t1, 1.0)
        ts = jnp.where(even, t0 * (1 - fractions) + t1s * fractions, jnp.minimum(t0 + (t1s - t0) * fractions, t1s))
        ramp = RudderRamp(t0, angle, rate)
        dense = dense_steps is not None
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), diffrax.Tsit5(), t0, t1s, None, y0,
            args=(model, CalmWater(), ramp), saveat=diffrax.SaveAt(dense=True) if dense else diffrax.SaveAt(ts=ts),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            max_steps=dense_steps if dense else 100_000, throw=False)
        ys = jax.vmap(sol.evaluate)(ts) if dense else sol.ys
        return (jnp.where(ok, ts, jnp.nan), jnp.where(ok, ys.T, jnp.nan).T, jnp.where(ok, ramp(ts), jnp.nan),
                sol.result == diffrax.RESULTS.successful)

    return jax.vmap(one)(piece_t[:-1], piece_t[1:], jnp.nan_to_num(piece_y[:-1]), jnp.nan_to_num(piece_rudder[:-1]),
                         piece_rate)


def history_samples(test, fractions, even: bool, rtol: float, atol: float, t1=None):
    """A test's pieces integrated again (`_pieces_history`) and saved at `fractions` of each
    piece (numpy (m,), non-decreasing in [0, 1]; `even`: see `_pieces_history`), to `t1`.
    **Returns:** `(t, states, rudder)` of shapes (pieces, m), (pieces, m, 6), (pieces, m),
    NaN for the pieces that are not there."""
    m = len(fractions)
    padded = np.concatenate([fractions, np.ones((-m) % _SAMPLES_MULTIPLE)])
    args = (*_padded_pieces(test, t1), padded, np.asarray(even), float(rtol), float(atol))
    # Exported ahead of time where the cache is on (remus_jax/_aot.py): a warm run traces none of it.
    # With XLA's default compile options: the quicker ones round its interpolation differently.
    ts, ys, drs, complete = _aot.call("history", _pieces_history, *args, _DENSE_STEPS, quick=False)
    if not np.asarray(complete).all():  # a piece past _DENSE_STEPS steps (or failed): saved as diffrax saves at times
        ts, ys, drs, _ = _pieces_history(*args, None)
    return np.asarray(ts)[:, :m], np.asarray(ys)[:, :m], np.asarray(drs)[:, :m]


def manoeuvre_history(test, n_per_piece: int = 200, *, t1=None, rtol: float = 1e-10, atol: float = 1e-12):
    """The time history of a turning circle or zig-zag test: each piece of the run
    integrated again from its recorded start (diffrax Tsit5, the rudder linear in time
    on a piece, a `RudderRamp`) and saved at `n_per_piece` evenly spaced times.

    **Arguments:**

    - `test`: one `TurningTest` or `ZigZagTest` (`turning_test`, `zigzag_test`; of a
      batch, one item `result[i]`). A turning circle's run is recorded up to 180 deg of
      heading change.
    - `n_per_piece`: samples per piece (>= 2; default 200).
    - `t1`: the end time (s, > 0); default the end of the run. Beyond it the history
      goes on with the rudder held at its last angle.
    - `rtol`, `atol`: the tolerances of the re-integration (defaults 1e-10, 1e-12).

    **Returns:** `(t, states, rudder)`, numpy arrays in time order: `t` (m,) s,
    `states` (m, 6) (u, v, r, x, y, psi) in m/s, m/s, rad/s, m, m, rad, `rudder` (m,)
    rad. A time where the rudder steps appears twice, before and after.

    **Raises:** `remus_jax.ParameterError` naming the field (`test`, `n_per_piece`, `t1`).
    """
    check_single_test(test)
    n_per_piece = check_count("n_per_piece", n_per_piece, 2)
    n = int(n_per_piece)
    # Evenly spaced: the fractions k / (n - 1) of `jnp.linspace`, its end exactly 1.
    ts, ys, drs = history_samples(test, np.append(np.arange(n - 1) / (n - 1), 1.0), True, rtol, atol, t1)
    ts, ys, drs = (a.reshape(-1, *a.shape[2:]) for a in (ts, ys, drs))
    keep = np.isfinite(ts)
    return ts[keep], ys[keep], drs[keep]


def _padded_pieces(test, t1=None):
    """(model, piece times, start states, start angles, rates) of a test's run, extended
    to `t1` (the rudder held) and padded to `_HISTORY_PIECES` pieces."""
    p = test.pieces
    pt, py, pr, prate = (np.array(a, dtype=float) for a in (p.t, p.y, p.rudder, p.rate))
    if t1 is not None:
        t1 = _seconds("t1", t1, None)
        end = int(np.max(np.nonzero(np.isfinite(pt))[0]))
        if t1 > pt[end]:  # beyond the run: one more piece from its end, the rudder held where it was
            if end == pt.size - 1:
                pt, py, pr = (np.concatenate([a, np.full_like(a[:1], np.nan)]) for a in (pt, py, pr))
                prate = np.append(prate, 0.0)
            pt[end + 1], prate[end] = t1, 0.0
        pt = np.where(pt > t1, t1, pt)
    # Every history padded to the same number of pieces: one compiled function for all.
    extra = _HISTORY_PIECES + 1 - pt.size
    pt, py, pr = (np.concatenate([a, np.full((extra,) + a.shape[1:], np.nan)]) for a in (pt, py, pr))
    prate = np.concatenate([prate, np.zeros(extra)])
    return p.model, pt, py, pr, prate
