"""Which manoeuvre identifies which coefficient (docs/identification.md, "Which manoeuvre
identifies which coefficient"): the logged run of a candidate manoeuvre (`manoeuvre_run`),
the Fisher information of runs for a fit's parameters (`information`) and a D-optimal
ranking of candidates and their combinations (`rank_designs`).

The information is that of the fit itself: F = J^T J of the fit's weighted residuals
(`remus_jax._identify._fit.residuals`, each divided by its channel's noise, so J^T J is
J^T W J of the raw ones), J by forward-mode AD through the integration at the
coefficients of the vehicle, each run one shooting segment whose initial state is a free
(nuisance) parameter, eliminated by its Schur complement. Runs add their information.
"""

import dataclasses
import itertools
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._current import as_current
from .._errors import ParameterError
from .._integrate import simulate
from .._model import compile_checked
from .._results import Record, result_field
from .._status import Status
from .._validate import check_count, check_deflection, check_positive_scalar, check_scalar, check_single, \
    check_steady_current
from .._vehicle import DEFAULT_SPEED, Vehicle
from ._data import MIN_ROWS, Run, as_runs
from ._fit import (BIAS_SCALE, CHANNELS, CURRENT_SCALE, _check_noise, _current_of, _measure, _scales, _segments,
                   _starts, prepare, residuals)

__all__ = ["Information", "Ranking", "information", "manoeuvre_run", "rank_designs", "FOUR"]

#: The fit's default coefficients, the sway-yaw four.
FOUR = ("Yuv", "Nuv", "Yur", "Nur")


class _Schedule(eqx.Module):
    """A logged rudder angle `dr` (rad) at the sample times `ts`, linear between them: the
    input the fit integrates (docs/identification.md, "Method"), as `rudder(t, y)`."""

    ts: Any
    dr: Any

    def __call__(self, t, y):
        return jnp.interp(t, self.ts, self.dr)


def manoeuvre_run(vehicle: Vehicle, rudder, heading=None, *, duration: float = 60.0, rate: float = 10.0, speed=None,
                  thrust=None, current=None, noise: dict | None = None, seed: int | None = None) -> Run:
    """The logged run of a candidate manoeuvre, simulated (docs/identification.md, "Which
    manoeuvre identifies which coefficient").

    From straight running at U0 (heading 0, at the origin) the rudder goes from 0 at the
    first sample to `rudder` at the second and, for a turning circle (`heading` None), is
    held there; for a zig-zag a digital controller reads the heading at every sample and,
    once it has passed `heading` to the side the rudder turns it to, reverses the rudder,
    which reaches the opposite angle at the next sample. The rudder is linear between the
    samples, as the fit takes it, and the run is integrated by `remus_jax.simulate`
    (Tsit5, rtol 1e-10, atol 1e-12).

    **Arguments:**

    - `vehicle`: one 3-DOF `Vehicle`, the truth.
    - `rudder`: the rudder angle (rad), nonzero, within the maximum deflection.
    - `heading`: the heading change (rad, in (0, 90 deg)) at which a zig-zag reverses the
      rudder; None (default): a turning circle.
    - `duration` (s, default 60), `rate` (samples per second, default 10).
    - `speed` (U0, m/s) or `thrust` (N), at most one; default the thrust of 1.5 m/s.
    - `current`: None (calm water) or a steady `remus_jax.Current`.
    - `noise`, `seed`: with a `seed` (an integer >= 0) Gaussian noise of `noise`'s standard
      deviations (a dict over `x`, `y`, `psi`, `u`, `v`, `r`, SI units; the channels not
      given keep `DEFAULT_NOISE`) is added to every channel; without one the run is exact.

    **Returns:** a `Run` with every channel logged (t, x, y, psi, u, v over ground, r and
    the rudder), its `source` naming the manoeuvre.
    """
    check_single(vehicle, "manoeuvre_run")
    if vehicle.six_dof:
        raise ParameterError("vehicle", "manoeuvre_run simulates the 3-DOF model: give a 3-DOF vehicle")
    rudder = check_scalar("rudder", rudder, "must be a nonzero rudder angle (rad)", lambda v: v != 0)
    check_deflection(rudder, vehicle, "rudder")
    if heading is not None:
        heading = check_scalar("heading", heading, "must be in (0, 90 deg) (rad)",
                               lambda v: (v > 0) & (v < math.pi / 2))
    duration = check_positive_scalar("duration", duration, "must be a number > 0 (s)")
    rate = check_positive_scalar("rate", rate, "must be a number > 0 (samples per second)")
    n = int(round(duration * rate)) + 1
    if n < MIN_ROWS:
        raise ParameterError("duration", f"gives {n} samples at {rate:g} per second: a run needs at least {MIN_ROWS}",
                             duration)
    if speed is not None and thrust is not None:
        raise ParameterError("thrust, speed", "give at most one of the two")
    check_steady_current(current)
    sigma = _check_noise(noise)
    if seed is not None:
        seed = check_count("seed", seed, 0)
    model = compile_checked(vehicle, thrust, speed=speed) if (speed, thrust) != (None, None) else \
        compile_checked(vehicle, speed=DEFAULT_SPEED)
    t = np.arange(n) / rate
    y0 = np.array([float(model.U0), 0.0, 0.0, 0.0, 0.0, 0.0])
    dr = np.full(n, rudder)
    dr[0] = 0.0
    q = float(model.coefficients.Q)  # the sign of the yaw acceleration per rudder angle
    target, last = rudder, 0
    while True:
        schedule = _Schedule(jnp.asarray(t), jnp.asarray(dr))
        traj = simulate(vehicle, model.thrust, y0, t, current=current, rudder=schedule, rtol=1e-10, atol=1e-12)
        if int(traj.status) != Status.success:
            raise ParameterError("vehicle", f"its manoeuvre could not be integrated ({Status(int(traj.status)).name})")
        ys = np.asarray(traj.ys)
        if heading is None:
            break
        passed = np.flatnonzero(math.copysign(1.0, q * target) * ys[last + 1:, 5] > heading)
        if not passed.size or last + 1 + passed[0] >= n - 1:
            break
        last += 1 + int(passed[0])
        target = -target
        dr[last + 1:] = target
    z = np.asarray(_measure(jnp.asarray(ys), jnp.asarray(t), as_current(current), 0.0))
    if seed is not None:
        z = z + np.random.default_rng(seed).standard_normal(z.shape) * np.array([sigma[c] for c in CHANNELS])
    deg = math.degrees(rudder)
    source = f"turning circle {deg:.3g} deg" if heading is None else \
        f"zig-zag {deg:.3g}/{math.degrees(heading):.3g}"
    cols = dict(zip(CHANNELS, z.T))
    return Run(t=t, x=cols["x"], y=cols["y"], psi=cols["psi"], u=cols["u"], v=cols["v"], r=cols["r"], rudder=dr,
               source=source)


class Information(Record):
    """The Fisher information of runs for a fit's parameters (`information`;
    docs/identification.md, "Which manoeuvre identifies which coefficient").

    **Arguments** (its fields): `fit` the coefficients (their names); `parameters` the
    coefficients, then the nuisance parameters (`current_x`, `current_y`, `heading_bias`)
    where they are fitted too; `matrix` (p, p) the information F = J^T W J over the scaled
    `parameters` (a coefficient as a fraction of its value, the current in 0.1 m/s, the
    bias in deg), each run's initial state eliminated; `scale` (p,) those units (SI);
    `value` (n_fit,) the coefficients at which it is evaluated; `n_measurements`; `runs`
    the runs' names; `status` a `remus_jax.Status` code (`success`, or the worst
    integration's).

    Runs add: `a + b` is the information of both (the same parameters at the same values).
    What it says about the coefficients, the nuisance parameters eliminated (a Schur
    complement, `reduced`): `log_det` (D-optimality's criterion, in the scaled units),
    `relative_std` and `std` (sqrt(diag F^-1): the Cramer-Rao bound, the fit's predicted
    standard errors at unit noise scale), `condition_number` (of the weighted Jacobian:
    the square root of F's), `least_identifiable` (the least determined combination) and
    `least_std` (its standard error, scaled). `subset(names)` is the information for fewer
    coefficients, the others known.
    """

    fit: tuple = result_field(None, static=True)
    parameters: tuple = result_field(None, static=True)
    matrix: Any = result_field(None)
    scale: Any = result_field(None)
    value: Any = result_field(None)
    n_measurements: Any = result_field(None)
    runs: tuple = result_field(None, static=True)
    status: Any = result_field(None)

    def __add__(self, other: "Information") -> "Information":
        if not isinstance(other, Information):
            return NotImplemented
        if other.parameters != self.parameters or not np.allclose(other.value, self.value, rtol=1e-12, atol=0.0):
            raise ParameterError("other", "must be the information of the same parameters at the same values",
                                 list(other.parameters))
        worst = max(int(self.status), int(other.status), key=lambda c: c != Status.success)
        return Information(fit=self.fit, parameters=self.parameters, matrix=np.asarray(self.matrix) + other.matrix,
                           scale=self.scale, value=self.value,
                           n_measurements=self.n_measurements + other.n_measurements, runs=self.runs + other.runs,
                           status=np.asarray(worst))

    def subset(self, names) -> "Information":
        """The information for the coefficients `names` alone (a subset of `fit`), the
        others known: F's rows and columns of them and of the nuisance parameters."""
        names = _check_names(names, self.fit)
        keep = [self.parameters.index(k) for k in names] + list(range(len(self.fit), len(self.parameters)))
        m = np.asarray(self.matrix)[np.ix_(keep, keep)]
        return dataclasses.replace(self, fit=names, parameters=tuple(self.parameters[i] for i in keep), matrix=m,
                                   scale=np.asarray(self.scale)[keep],
                                   value=np.asarray(self.value)[[self.fit.index(k) for k in names]])

    def reduced(self) -> np.ndarray:
        """F of the coefficients (n_fit, n_fit), the nuisance parameters eliminated (their
        Schur complement), in the scaled units."""
        return _eliminate(np.asarray(self.matrix, dtype=float), len(self.fit))

    @property
    def log_det(self) -> float:
        """log det of `reduced()` (-inf where it is singular)."""
        sign, logdet = np.linalg.slogdet(self.reduced())
        return float(logdet) if sign > 0 else -math.inf

    @property
    def relative_std(self) -> np.ndarray:
        """sqrt(diag F^-1) of the coefficients, each as a fraction of its value."""
        lam, vec = self._eig()
        with np.errstate(divide="ignore"):
            return np.sqrt((vec**2) @ np.where(lam > 0, 1.0 / lam, np.inf))

    @property
    def std(self) -> np.ndarray:
        """The predicted standard errors of the coefficients (their units, Table 5/6)."""
        return self.relative_std * np.asarray(self.scale)[:len(self.fit)]

    @property
    def condition_number(self) -> float:
        """sqrt(largest / smallest eigenvalue of `reduced()`): the condition number of the
        weighted Jacobian in the scaled coefficients."""
        lam, _ = self._eig()
        return float(np.sqrt(lam[-1] / lam[0])) if lam[0] > 0 else math.inf

    @property
    def least_std(self) -> float:
        """The standard error of the least determined combination (scaled: a fraction)."""
        lam, _ = self._eig()
        return float(1.0 / np.sqrt(lam[0])) if lam[0] > 0 else math.inf

    @property
    def least_identifiable(self) -> dict:
        """The least determined combination of the scaled coefficients, `{name:
        component}`, its largest component 1 (the eigenvector of `reduced()`'s smallest
        eigenvalue)."""
        _, vec = self._eig()
        v = vec[:, 0] / vec[np.argmax(np.abs(vec[:, 0])), 0]
        return {k: float(c) for k, c in zip(self.fit, v)}

    def _eig(self):
        return np.linalg.eigh(self.reduced())

    def to_dict(self) -> dict:
        """JSON-ready Python: `coefficients` (`{name: {value, std, relative_std}}`),
        `log_det`, `condition_number`, `least_identifiable`, `least_std`, `parameters`,
        `matrix`, `n_measurements`, `runs`, `status` (its name)."""
        return {"coefficients": {k: {"value": float(v), "std": float(s), "relative_std": float(r)}
                                 for k, v, s, r in zip(self.fit, self.value, self.std, self.relative_std)},
                "log_det": self.log_det, "condition_number": self.condition_number,
                "least_identifiable": self.least_identifiable, "least_std": self.least_std,
                "parameters": list(self.parameters), "matrix": np.asarray(self.matrix, dtype=float).tolist(),
                "n_measurements": int(self.n_measurements), "runs": list(self.runs),
                "status": Status(int(self.status)).name}


def _eliminate(f: np.ndarray, n: int) -> np.ndarray:
    """The Schur complement of `f`'s trailing block: the information of its first `n`
    parameters with the others free."""
    a, b, c = f[:n, :n], f[:n, n:], f[n:, n:]
    if c.size == 0:
        return a
    return a - b @ np.linalg.solve(c, b.T)


def _check_names(names, among, field: str = "names") -> tuple:
    if isinstance(names, str):
        names = tuple(s.strip() for s in names.split(","))
    try:
        names = tuple(names)
    except TypeError:
        raise ParameterError(field, "must be names of coefficients", type(names).__name__) from None
    if not names or any(k not in among for k in names) or len(set(names)) != len(names):
        raise ParameterError(field, f"must name coefficients among {', '.join(among)}, each once", list(names))
    return names


@eqx.filter_jit
def _information(setup, data):
    """J^T J of the fit's weighted residuals over all its scaled parameters (the
    coefficients, any current and bias, then the segments' states) at zero (the start),
    and each segment's integration status."""
    n = len(setup.fit) + 2 * setup.fit_current + setup.fit_bias
    z0 = jnp.zeros(n + 6 * data.s0.shape[0], data.s0.dtype)
    jac = jax.jacfwd(residuals)(z0, (setup, data))
    _, status = _segments(setup, data, _starts(setup), _current_of(setup, data.current0 if setup.fit_current else None),
                          data.s0)
    return jac.T @ jac, status


def information(vehicle: Vehicle, runs, fit=FOUR, *, current=False, heading_bias: bool = False,
                noise: dict | None = None, speed=None, thrust=None, rtol: float = 1e-8, atol: float = 1e-10,
                max_steps: int = 100_000) -> Information:
    """The Fisher information of runs for the coefficients `fit` of `vehicle`
    (docs/identification.md, "Which manoeuvre identifies which coefficient").

    F = J^T W J, J the sensitivities of the runs' measured channels (x, y, psi, u, v, r at
    their samples) to the scaled parameters and W the inverse noise variances: the fit's
    own weighted residuals (`remus_jax.identify`, docs/identification.md, "Method")
    differentiated by forward-mode AD through diffrax at the coefficients of `vehicle`,
    along the trajectory each run's logged rudder and initial state give. Each run is
    one shooting segment with a free initial state, eliminated (its Schur complement): F
    is what `identify`'s covariance inverts, at unit noise scale. J does not depend on
    the logged channels but through the start, each run's state at its first sample as
    the fit reads it (exact for a noise-free run in calm water, `manoeuvre_run`), only on
    the rudder and the sample times.

    **Arguments:**

    - `vehicle`: one 3-DOF `Vehicle`: the coefficients at which F is evaluated.
    - `runs`: one run or a list of them (`Run`, `manoeuvre_run`, or what
      `remus_jax.read_run` reads); their information is summed.
    - `fit`: the coefficients (the names `remus_jax.identify` takes; default the sway-yaw
      four).
    - `current`: False (default: calm water, known), True (a steady current, unknown: a
      nuisance parameter at calm water) or a known `remus_jax.Current`.
    - `heading_bias`: a heading offset as a nuisance parameter (default False).
    - `noise`: the channels' standard deviations, as for `identify` (default its
      `DEFAULT_NOISE`: 0.05 m, 0.2 deg, 0.01 m/s, 0.2 deg/s).
    - `speed`, `thrust`, `rtol`, `atol`, `max_steps`: as for `identify`.

    **Returns:** an `Information` (its `log_det`, `std`, `relative_std`,
    `condition_number`, `least_identifiable`; `+` another run's).
    """
    runs = as_runs(runs)
    segment = 2.0 * max(run.duration for run in runs)  # one shooting segment per run
    setup, data, runs = prepare(vehicle, runs, fit, current=False if current is True else current,
                                heading_bias=heading_bias, noise=noise, segment=segment, speed=speed, thrust=thrust,
                                rtol=rtol, atol=atol, max_steps=max_steps, step=None)
    setup = dataclasses.replace(setup, fit_current=current is True)
    full, status = jax.device_get(_information(setup, data))
    status = np.asarray(status)
    worst = int(status[status != Status.success][0]) if np.any(status != Status.success) else Status.success
    params = setup.fit + (("current_x", "current_y") if setup.fit_current else ()) + \
        (("heading_bias",) if setup.fit_bias else ())
    scale = np.concatenate([np.asarray(_scales(setup)), np.full(2 * setup.fit_current, CURRENT_SCALE),
                            np.full(int(setup.fit_bias), BIAS_SCALE)])
    return Information(fit=setup.fit, parameters=params, matrix=_eliminate(np.asarray(full), len(params)), scale=scale,
                       value=np.asarray(_starts(setup)), n_measurements=np.asarray(int(np.sum(np.asarray(data.w) > 0))),
                       runs=tuple(run.source for run in runs), status=np.asarray(worst))


class Ranking(Record):
    """Candidate experiments ranked by D-optimality (`rank_designs`; docs/identification.md,
    "Which manoeuvre identifies which coefficient"), best first.

    **Arguments** (its fields): `fit` the coefficients; `designs` the experiments, each a
    tuple of candidate names (one manoeuvre, or several whose information adds);
    `log_det` (m,) log det of each one's information (the nuisance parameters
    eliminated; scaled units); `relative_std` (m, n_fit) the predicted standard errors as
    fractions of the values; `condition_number` (m,); `least_std` (m,) the standard error
    of the least determined combination and `least` (m, n_fit) that combination (largest
    component 1). `rows()` gives them as dicts.
    """

    fit: tuple = result_field(None, static=True)
    designs: tuple = result_field(None, static=True)
    log_det: Any = result_field(None)
    relative_std: Any = result_field(None)
    condition_number: Any = result_field(None)
    least_std: Any = result_field(None)
    least: Any = result_field(None)

    def rows(self) -> list[dict]:
        """One dict per experiment, best first: `design` (the names), `log_det`,
        `relative_std` (`{name: fraction}`), `condition_number`, `least_std`,
        `least_identifiable` (`{name: component}`)."""
        return [{"design": list(d), "log_det": float(ld),
                 "relative_std": {k: float(s) for k, s in zip(self.fit, sd)},
                 "condition_number": float(c), "least_std": float(ls),
                 "least_identifiable": {k: float(x) for k, x in zip(self.fit, v)}}
                for d, ld, sd, c, ls, v in zip(self.designs, self.log_det, self.relative_std, self.condition_number,
                                               self.least_std, self.least)]

    def to_dict(self) -> dict:
        """JSON-ready Python: `fit` and `designs`, the `rows()`."""
        return {"fit": list(self.fit), "designs": self.rows()}


def rank_designs(candidates: dict, *, size: int = 2, fit=None) -> Ranking:
    """Rank candidate manoeuvres and their combinations by D-optimality: the largest log
    det of the coefficients' information first (docs/identification.md, "Which manoeuvre
    identifies which coefficient").

    **Arguments:**

    - `candidates`: `{name: Information}` of single runs (`information`), all of the same
      parameters at the same values.
    - `size`: the most candidates combined into one experiment (default 2: every single
      one and every pair of different ones; their information adds).
    - `fit`: rank by these coefficients only, the others known (`Information.subset`);
      default all of them.

    **Returns:** a `Ranking`, best first (a singular information, log det -inf, last).
    """
    if not isinstance(candidates, dict) or not candidates:
        raise ParameterError("candidates", "must be a non-empty dict of name: Information",
                             type(candidates).__name__)
    bad = [k for k, v in candidates.items() if not isinstance(v, Information)]
    if bad:
        raise ParameterError("candidates", f"must map names to Information (remus_jax.identification.information); "
                             f"not {', '.join(map(str, bad))}")
    size = check_count("size", size, 1)
    if size > len(candidates):
        raise ParameterError("size", f"must be at most the number of candidates ({len(candidates)})", size)
    if fit is not None:
        fit = _check_names(fit, next(iter(candidates.values())).fit, "fit")
        candidates = {k: v.subset(fit) for k, v in candidates.items()}
    names = list(candidates)
    designs = [d for k in range(1, size + 1) for d in itertools.combinations(names, k)]
    infos = [sum((candidates[k] for k in d[1:]), candidates[d[0]]) for d in designs]
    log_det = np.array([i.log_det for i in infos])
    order = sorted(range(len(designs)), key=lambda j: (-log_det[j], j))
    pick = lambda f: np.array([f(infos[j]) for j in order])  # noqa: E731
    first = infos[0]
    return Ranking(fit=first.fit, designs=tuple(designs[j] for j in order), log_det=log_det[order],
                   relative_std=pick(lambda i: i.relative_std), condition_number=pick(lambda i: i.condition_number),
                   least_std=pick(lambda i: i.least_std),
                   least=pick(lambda i: np.array(list(i.least_identifiable.values()))))
