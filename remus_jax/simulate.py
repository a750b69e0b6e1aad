"""Integration of the model with diffrax.

`simulate` integrates one initial state (3 relative states, or 6 with position and
heading) or a batch of them (leading axes) and reports a per-trajectory status instead
of raising, so one failing trajectory never aborts a batch.
"""

from __future__ import annotations

from typing import Any

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._errors import ParameterError
from .coefficients import reduced_coefficients
from .dynamics import Current, CurrentPath, eq11, full_rates_from_coefficients
from .vehicle import Vehicle, _check, check_single

__all__ = ["Trajectory", "simulate", "simulate_final", "LinearTails", "linear_tails", "METHODS", "STATUS_NAMES"]

#: Per-trajectory status codes.
STATUS_NAMES = {0: "success", 1: "max_steps_reached", 2: "non_finite", 3: "solver_failed", 4: "left_bounds"}

#: Ways of integrating a batch: see `simulate_final`.
METHODS = ("lanes", "one_system", "vmap")


class Trajectory(eqx.Module):
    """The result of `simulate`: times `ts` (n_t,), states `ys` (..., n_t, n_state)
    and an integer `status` (...) per trajectory (see `STATUS_NAMES`)."""

    ts: Any
    ys: Any
    status: Any

    @property
    def ok(self):
        return self.status == 0


def _field(t, y, args):
    coeffs, thrust, current = args
    if y.shape[-1] == 3:
        return eq11(y, coeffs, thrust)
    return full_rates_from_coefficients(y, coeffs, thrust, current, t)


def step_controller(rtol, atol, current=None, norm=None):
    """diffrax's PID controller at `rtol`, `atol` (RMS norm unless `norm`); for a
    `CurrentPath` it also steps exactly onto the path's nodes, where the linearly
    interpolated current has kinks (stepped across, a kink costs accuracy: about 1e-5 m
    in 60 s at rtol 1e-8 in tests/test_montecarlo.py, against 1e-7 stepping onto them)."""
    pid = diffrax.PIDController(rtol=rtol, atol=atol, **({} if norm is None else {"norm": norm}))
    if isinstance(current, CurrentPath):
        nodes = current.t0 + current.dt * jnp.arange(current.cx.shape[-1], dtype=jnp.result_type(current.dt))
        return diffrax.ClipStepSizeController(pid, step_ts=nodes)
    return pid


@eqx.filter_jit
def _integrate(y0, coeffs, thrust, current, ts, rtol, atol, max_steps, solver, save_fn):
    term = diffrax.ODETerm(_field)
    controller = step_controller(rtol, atol, current)

    def one(y):
        sol = diffrax.diffeqsolve(
            term,
            solver,
            t0=ts[0],
            t1=ts[-1],
            dt0=None,
            y0=y,
            args=(coeffs, thrust, current),
            saveat=diffrax.SaveAt(ts=ts) if save_fn is None else diffrax.SaveAt(ts=ts, fn=lambda t, y, a: save_fn(t, y)),
            stepsize_controller=controller,
            max_steps=max_steps,
            throw=False,
        )
        finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(leaf)) for leaf in jax.tree.leaves(sol.ys)]))
        status = jnp.where(
            sol.result == diffrax.RESULTS.successful,
            jnp.where(finite, 0, 2),
            jnp.where(sol.result == diffrax.RESULTS.max_steps_reached, 1, jnp.where(finite, 3, 2)),
        )
        return sol.ys, status

    flat = y0.reshape(-1, y0.shape[-1])
    ys, status = jax.vmap(one)(flat)
    lead = y0.shape[:-1]
    return jax.tree.map(lambda a: a.reshape(lead + a.shape[1:]), ys), status.reshape(lead)


def simulate(
    vehicle: Vehicle,
    thrust,
    y0,
    ts,
    *,
    current: Current | None = None,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 100_000,
    solver=None,
    save_fn=None,
) -> Trajectory:
    """Integrate the relative dynamics (3 states) or the full system (6 states).

    **Arguments:**

    - `vehicle`, `thrust` (N, > 0): the model.
    - `y0`: initial state(s), shape (..., 3) = (u_r, v_r, r) or (..., 6) =
      (u_r, v_r, r, x, y, psi); leading axes form a batch.
    - `ts`: strictly monotonic save times (s), at least two; the integration runs from
      `ts[0]` to `ts[-1]` (backwards in time when they decrease).
    - `current`: a steady uniform `Current` (only the 6-state kinematics feel it).
    - `rtol`, `atol`, `max_steps`, `solver`: adaptive step control (default
      `diffrax.Tsit5()` at rtol 1e-8, atol 1e-10).
    - `save_fn(t, y)`: save this reduction of the state instead of the state (any
      pytree of arrays; for example the earth-frame position `y[..., 3:5]`), so memory
      holds only what is needed. `ys` then has its structure.

    **Returns:** a `Trajectory`.
    """
    check_single(vehicle, "simulate")
    _check("thrust", thrust, "must be > 0", lambda v: v > 0)
    y0 = np.asarray(y0, dtype=float)
    if y0.ndim < 1 or y0.shape[-1] not in (3, 6):
        raise ParameterError("y0", "last axis must have 3 or 6 components", y0.shape)
    if not np.all(np.isfinite(y0)):
        raise ParameterError("y0", "must be finite")
    ts = np.asarray(ts, dtype=float)
    if ts.ndim != 1 or ts.size < 2 or not np.all(np.isfinite(ts)):
        raise ParameterError("ts", "must be finite, with at least two times")
    if not (np.all(np.diff(ts) > 0) or np.all(np.diff(ts) < 0)):
        raise ParameterError("ts", "must be strictly increasing (or strictly decreasing, to integrate backwards)")
    if not (rtol > 0 and atol > 0):
        raise ParameterError("rtol, atol", "must be > 0", (rtol, atol))
    dtype = jnp.result_type(float)
    ys, status = _integrate(
        jnp.asarray(y0, dtype=dtype),
        reduced_coefficients(vehicle),
        jnp.asarray(thrust, dtype=dtype),
        current,
        jnp.asarray(ts, dtype=dtype),
        rtol,
        atol,
        int(max_steps),
        diffrax.Tsit5() if solver is None else solver,
        save_fn,
    )
    return Trajectory(ts=jnp.asarray(ts, dtype=dtype), ys=ys, status=status)


def _soa_field(t, y, args):
    coeffs, thrust, current, bound = args
    state = jnp.stack(y, axis=-1)
    if len(y) == 3:
        d = eq11(state, coeffs, thrust)
    else:
        d = full_rates_from_coefficients(state, coeffs, thrust, current, t)
    # A trajectory that leaves the velocity bound (or stops being finite) is frozen, so it
    # cannot drive the shared step size to zero; it is reported as status 4.
    nu = state[..., :3]
    outside = jnp.any(~jnp.isfinite(nu) | (jnp.abs(nu) > bound), axis=-1, keepdims=True)
    d = jnp.where(outside, 0.0, d)
    return tuple(d[..., i] for i in range(d.shape[-1]))


def _max_norm(y):
    return jnp.max(jnp.stack([jnp.max(jnp.abs(leaf)) for leaf in jax.tree.leaves(y)]))


def _one_system_solve(y0, coeffs, thrust, current, bound, t0, t1, rtol, atol, max_steps, solver):
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_soa_field),
        solver,
        t0=t0,
        t1=t1,
        dt0=None,
        y0=tuple(y0[:, i] for i in range(y0.shape[1])),
        args=(coeffs, thrust, current, bound),
        saveat=diffrax.SaveAt(t1=True),
        # One step size for the whole batch, set by the worst component of any trajectory
        # (max norm), so every trajectory meets the tolerance.
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, norm=_max_norm),
        max_steps=max_steps,
        throw=False,
    )
    return jnp.stack([leaf[-1] for leaf in sol.ys], axis=-1), sol.result == diffrax.RESULTS.successful


_one_system = eqx.filter_jit(_one_system_solve)


# Tsit5's Butcher tableau, from diffrax (the coefficients are the library's, not copied).
_TSIT5 = diffrax.Tsit5.tableau
_A = tuple(tuple(float(x) for x in row) for row in _TSIT5.a_lower)
_B_ERR = tuple(float(x) for x in _TSIT5.b_error)
_C = tuple(float(x) for x in _TSIT5.c)


def _lanes_solve(y0, coeffs, thrust, current, bound, t0, t1, rtol, atol, max_steps, attractors=None):
    """Final states of a batch, each trajectory with its *own* adaptive step (Tsit5, the
    I-controller of `diffrax.PIDController`: safety 0.9, factors clipped to [0.2, 10],
    the RMS norm of the error estimate over the trajectory's components), all trajectories
    advanced together in a structure-of-arrays layout ("lanes").

    Written here rather than taken from diffrax because it was measured to serve this
    batch shape better (docs/performance.md, 5,000 states of the portrait benchmark, one
    CPU device): a vmapped `diffrax.diffeqsolve` (per-trajectory steps) ran about 3,800
    trajectories/s, and the batch as one diffrax system (one shared step, set by the
    hardest trajectory at every instant, so about 500 shared steps against 285 per
    trajectory) about 17,000/s; this loop about 54,000/s. The tableau is diffrax's, and
    the tests compare the results with diffrax and scipy.

    With `attractors` (see `linear_tails`; forward integration of the 3 relative states
    only), a trajectory that comes within an attractor's radius of a stable equilibrium
    stops there, and the rest of its way to `t1` is the linearisation's, in closed form
    (exact to far below the tolerance inside that radius).

    Returns (final (n, n_state), status (n,), which (n,), t_settled (n,)): status 0
    success, 1 max steps, 2 non-finite, 3 step size underflow, 4 left the velocity bound
    (frozen, as with "one_system"); which the index of the attractor whose tail finished
    the trajectory, -1 for none; t_settled the time that happened (t1 for none).
    """
    # Lanes in multiples of 8 (copies of the last state, dropped at the end): with an
    # odd count XLA's CPU code for the loop ran 2-3 times slower per lane (7,693 lanes:
    # 21,000 trajectories/s against 67,000/s for 7,696; docs/performance.md).
    n_in = y0.shape[0]
    if n_in % 8:
        y0 = jnp.concatenate([y0, jnp.repeat(y0[-1:], 8 - n_in % 8, axis=0)])
    n_state = y0.shape[1]
    dtype = y0.dtype
    direction = 1.0 if t1 >= t0 else -1.0  # t0, t1 are static (Python floats)
    span = abs(t1 - t0)

    def field(s, y):  # s = time elapsed along the direction of integration
        state = jnp.stack(y, axis=-1)
        if n_state == 3:
            d = eq11(state, coeffs, thrust)
        else:
            d = full_rates_from_coefficients(state, coeffs, thrust, current, t0 + direction * s)
        return tuple(d[..., i] if direction > 0 else -d[..., i] for i in range(n_state))

    y = tuple(y0[:, i] for i in range(n_state))
    k1 = field(jnp.zeros(y0.shape[0], dtype), y)
    # The starting step of Hairer, Norsett and Wanner (as diffrax's dt0=None, first part).
    scale = [atol + rtol * jnp.abs(c) for c in y]
    d0 = jnp.sqrt(sum((c / sc) ** 2 for c, sc in zip(y, scale)) / n_state)
    d1 = jnp.sqrt(sum((k / sc) ** 2 for k, sc in zip(k1, scale)) / n_state)
    h = jnp.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / jnp.maximum(d1, 1e-300))
    h = jnp.minimum(h, span)
    s = jnp.zeros(y0.shape[0], dtype)
    span = jnp.asarray(span, dtype)
    status = jnp.zeros(y0.shape[0], jnp.int32)

    def running(s, status, which):
        return (s < span) & (status == 0) & (which < 0)

    def cond(carry):
        s, _, _, _, status, _, which = carry
        return jnp.any(running(s, status, which))

    def body(carry):
        s, h, y, k1, status, steps, which = carry
        active = running(s, status, which)
        h = jnp.minimum(h, span - s)
        ks = [k1]
        for i in range(6):
            yi = tuple(y[d] + h * sum(_A[i][j] * ks[j][d] for j in range(i + 1)) for d in range(n_state))
            ks.append(field(s + _C[i] * h, yi))
        # FSAL: the last stage is evaluated at the new state (a_lower[5] are the weights).
        y_new = tuple(y[d] + h * sum(_A[5][j] * ks[j][d] for j in range(6)) for d in range(n_state))
        y_err = tuple(h * sum(_B_ERR[j] * ks[j][d] for j in range(7)) for d in range(n_state))
        scale = [atol + rtol * jnp.maximum(jnp.abs(y[d]), jnp.abs(y_new[d])) for d in range(n_state)]
        err = jnp.sqrt(sum((y_err[d] / scale[d]) ** 2 for d in range(n_state)) / n_state)
        finite = jnp.isfinite(err)
        accept = active & finite & (err <= 1.0)
        factor = jnp.clip(0.9 * jnp.where(err > 0, err, 1e-10) ** (-1.0 / 5.0), 0.2, 10.0)
        factor = jnp.where(finite, jnp.where(err <= 1.0, factor, jnp.minimum(factor, 1.0)), 0.2)
        s = jnp.where(accept, s + h, s)
        y = tuple(jnp.where(accept, y_new[d], y[d]) for d in range(n_state))
        k1 = tuple(jnp.where(accept, ks[6][d], k1[d]) for d in range(n_state))
        h = jnp.where(active, h * factor, h)
        # A trajectory that leaves the velocity bound stops there (status 4); its lane
        # keeps being evaluated but never updated.
        outside = (jnp.abs(y[0]) > bound) | (jnp.abs(y[1]) > bound) | (jnp.abs(y[2]) > bound)
        underflow = active & ~accept & (h < 1e-14 * jnp.maximum(span, 1.0))
        steps = steps + active  # steps tried (accepted or rejected), per trajectory, as diffrax counts
        exhausted = active & (steps >= max_steps) & (s < span)
        status = jnp.where(active & outside, 4, jnp.where(underflow, 3, jnp.where(exhausted, 1, status)))
        if attractors is not None:  # the first attractor whose ball the new state is in
            centre, rho_max, rho0, decay = attractors[:4]
            for k in range(centre.shape[0] - 1, -1, -1):
                dist2 = sum((y[d] - centre[k, d]) ** 2 for d in range(n_state))
                ball = _ball(rho_max[k], rho0[k], decay[k], span - s)
                which = jnp.where(accept & (status == 0) & (dist2 <= ball**2), k, which)
        return s, h, y, k1, status, steps, which

    steps = jnp.zeros(y0.shape[0], jnp.int32)
    which = jnp.full(y0.shape[0], -1, jnp.int32)
    s, h, y, k1, status, steps, which = jax.lax.while_loop(cond, body, (s, h, y, k1, status, steps, which))
    final = jnp.stack(y, axis=-1)
    if attractors is not None:
        final = jnp.where((which >= 0)[:, None], _linear_tail(attractors, which, final, span - s), final)
    status = jnp.where(jnp.all(jnp.isfinite(final), axis=-1), status, 2)
    t_settled = jnp.where(which >= 0, t0 + direction * s, t1)
    return final[:n_in], status.astype(jnp.int32)[:n_in], which[:n_in], t_settled[:n_in]


class LinearTails(eqx.Module):
    """The stable equilibria of the relative dynamics as attractors for `simulate_final`'s
    linear tails (build with `linear_tails`). Leading axis: attractors.

    `state` (K, 3) the equilibria. A trajectory is finished by the linearisation once it
    is within `radius(t1 - t) = min(radius, radius0 exp(decay (t1 - t) / 2))` (2-norm,
    m/s and rad/s) of one of them, t1 - t being the time left. `eigenvalues` (K, 3),
    `eigenvectors` (K, 3, 3) and their `inverse` (K, 3, 3): of the Jacobian there
    (complex); `decay` (K,) = -max Re(eigenvalues).
    """

    state: Any
    radius: Any
    radius0: Any
    decay: Any
    eigenvalues: Any
    eigenvectors: Any
    inverse: Any

    def ball(self, time_left):
        """The radius (K,) for `time_left` (s) to go."""
        return np.asarray(_ball(jnp.asarray(self.radius), jnp.asarray(self.radius0), jnp.asarray(self.decay),
                                jnp.asarray(time_left, dtype=jnp.result_type(float))))

    def astuple(self, dtype):
        cdtype = jnp.complex64 if jnp.dtype(dtype) == jnp.float32 else jnp.complex128
        real = [jnp.asarray(x, dtype) for x in (self.state, self.radius, self.radius0, self.decay)]
        return tuple(real) + tuple(jnp.asarray(x, cdtype) for x in (self.eigenvalues, self.eigenvectors, self.inverse))


def _ball(rho_max, rho0, decay, time_left):
    """The tail's radius with `time_left` to go: min(rho_max, rho0 exp(decay time_left / 2))."""
    return jnp.minimum(rho_max, rho0 * jnp.exp(0.5 * decay * time_left))


#: The linear tail's error budget, as a fraction of the smallest component of the error
#: scale atol + rtol |y*| at the equilibrium.
TAIL_FRACTION = 0.01

#: How much the nonlinearity may slow the decay inside the ball (a fraction of sigma).
_SLOWING = 0.1

# The eight sign patterns: the Hessian of Eq. 11 is constant where u, v, r keep their signs.
_SIGNS = np.array([[a, b, c] for a in (1.0, -1.0) for b in (1.0, -1.0) for c in (1.0, -1.0)])


@jax.jit
def _derivatives(points, coeffs, thrust):
    """Jacobians and Hessians of Eq. 11 at each of `points` (m, 3)."""
    one = lambda y: (jax.jacfwd(eq11)(y, coeffs, thrust), jax.hessian(eq11)(y, coeffs, thrust))  # noqa: E731
    return jax.vmap(one)(points)


def linear_tails(vehicle: Vehicle, thrust, equilibria, *, rtol: float, atol: float,
                 fraction: float = TAIL_FRACTION) -> LinearTails | None:
    """Attractors for linear tails: every stable equilibrium of `equilibria` (from
    `remus_jax.find_equilibria`) with the ball inside which the rest of a trajectory is
    its linearisation's to within `fraction` of the error scale `atol + rtol |y*|`
    (smallest component) at the end of the horizon.

    The bound. Write y = y* + delta, delta' = J delta + g(delta). Eq. 11 is quadratic
    wherever u, v and r keep their signs, so there g(delta) is exactly the quadratic form
    of its (constant) Hessians: |g(delta)| <= C |delta|^2 with C = sqrt(sum_i |H_i|^2) / 2,
    H_i taken in each of the eight sign patterns around y* (which covers the kinks of the
    |v| v and |r| r terms at an x0 attractor, where v = r = 0), as long as the ball does
    not reach a plane where a non-zero component of y* changes sign. With |exp(J t)| <=
    kappa exp(-a t) (kappa the condition number of the eigenvectors, a = -max Re lambda
    > 0), a state with |delta| <= rho decays at a rate of at least (1 - 0.1) a when
    kappa^2 C rho <= 0.1 a, and the variation-of-constants formula bounds the gap between
    the true and the linearised trajectory, a time tau later, by
    kappa^3 C rho^2 exp(-a tau) / ((1 - 0.2) a). So a trajectory with tau left to go
    is finished inside

        rho(tau) = min(rho_max, rho_0 exp(a tau / 2)),
        rho_0 = sqrt(fraction * scale * a / (2 kappa^3 C)),
        rho_max = min(0.1 a / (kappa^2 C), d / (2 kappa)),

    d the distance from y* to the nearest such sign-change plane; the factor 2 in rho_0
    covers the 1 / (1 - 0.2). Equilibria that are not stable or whose eigenvectors are
    degenerate are left out. Returns None when none is left.
    """
    from .stability import Equilibrium, forward_speed

    check_single(vehicle, "linear_tails")
    for name, value in (("rtol", rtol), ("atol", atol)):
        if not (np.isfinite(value) and value > 0):
            raise ParameterError(name, "must be > 0", value)
    if not (np.isfinite(fraction) and 0 < fraction <= 1):
        raise ParameterError("fraction", "must be in (0, 1]", fraction)
    equilibria = tuple(equilibria)
    if not all(isinstance(e, Equilibrium) for e in equilibria):
        raise ParameterError("equilibria", "must be Equilibrium objects (remus_jax.find_equilibria)")
    coeffs = reduced_coefficients(vehicle)
    T = jnp.asarray(thrust, dtype=jnp.result_type(float))
    U0 = float(forward_speed(vehicle, thrust))
    rows = []
    for e in equilibria:
        y = np.asarray(e.state, dtype=float)
        probes = np.concatenate([y[None], y + 1e-9 * U0 * _SIGNS])
        J, H = _derivatives(jnp.asarray(probes), coeffs, T)
        J, H = np.asarray(J)[0], np.asarray(H)[1:]  # H: (pattern, i, j, k)
        lam, V = np.linalg.eig(J)
        a = -float(np.max(lam.real))
        if not a > 0:
            continue
        V = V / np.linalg.norm(V, axis=0)
        kappa = float(np.linalg.cond(V))
        if not (np.isfinite(kappa) and kappa < 1e8):
            continue
        C = 0.5 * np.sqrt(np.sum(np.max(np.linalg.norm(H, ord=2, axis=(2, 3)), axis=0) ** 2))
        if not (np.isfinite(C) and C > 0):
            continue
        nonzero = np.abs(y)[np.abs(y) > 1e-12 * U0]
        d = float(np.min(nonzero)) if nonzero.size else np.inf
        scale = float(np.min(atol + rtol * np.abs(y)))
        rho0 = np.sqrt(fraction * scale * a / (2.0 * kappa**3 * C))
        rho_max = min(_SLOWING * a / (kappa**2 * C), d / (2.0 * kappa))
        rows.append((y, rho_max, min(rho0, rho_max), a, lam, V, np.linalg.inv(V)))
    if not rows:
        return None
    return LinearTails(*(np.stack([r[i] for r in rows]) for i in range(7)))


def _linear_tail(attractors, which, y, tau):
    """y* + V exp(Lambda tau) V^-1 (y - y*), per lane, for the attractor `which`."""
    centre, _, _, _, lam, vec, vinv = attractors
    k = jnp.maximum(which, 0)
    delta = (y - centre[k]).astype(vec.dtype)
    modal = jnp.einsum("nij,nj->ni", vinv[k], delta) * jnp.exp(lam[k] * tau[:, None].astype(lam.dtype))
    return centre[k] + jnp.real(jnp.einsum("nij,nj->ni", vec[k], modal)).astype(y.dtype)


_lanes = eqx.filter_jit(_lanes_solve)


def _final_status(final, bound):
    """Status codes of one-system final states: 2 non-finite, 4 beyond the velocity bound."""
    final = np.asarray(final)
    status = np.zeros(final.shape[0], dtype=np.int32)
    status[~np.all(np.isfinite(final), axis=1)] = 2
    status[(status == 0) & np.any(np.abs(final[:, :3]) > bound, axis=1)] = 4
    return status


def simulate_final(
    vehicle: Vehicle,
    thrust,
    y0,
    t1: float,
    *,
    t0: float = 0.0,
    current: Current | None = None,
    method: str = "lanes",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    max_steps: int = 1_000_000,
    solver=None,
    bound: float | None = None,
    tails: LinearTails | None = None,
):
    """The final states of a batch of trajectories, `y0` (n, 3) or (n, 6), from `t0` to `t1`.

    `method="lanes"` (default) advances every trajectory with its own adaptive Tsit5
    step (diffrax's tableau and step-size rule), all of them together in a
    structure-of-arrays layout, and gives each its own status; about 2.5 times the speed of
    "one_system" and 15-20 times a vmapped diffrax solve here (docs/performance.md). It
    supports Tsit5 only (`solver` must be None).

    `tails` (a `LinearTails` from `linear_tails`; "lanes", 3 relative states, forward in
    time): a trajectory that enters the ball `tails.ball(t1 - t)` around one of its
    stable equilibria is finished there in closed form, y* + V exp(Lambda (t1 - t))
    V^-1 (y - y*), within 1 % of the tolerance of the exact flow (the bound is
    `linear_tails`'). Besides the time saved (a portrait's trajectories settle after a
    median 18 s of a 100 s horizon), this is *more* accurate than stepping on: near the turning
    equilibria an eigenvalue of -9 1/s holds an explicit method at its stability limit,
    where the step-size controller keeps the error near the tolerance (about 1e-6 at
    rtol 1e-6) instead of letting the state settle (docs/portraits.md).

    `method="one_system"` integrates the batch as **one** diffrax system in a
    structure-of-arrays layout, with one step size set by the max norm over every
    trajectory's components: no per-trajectory control flow, about 4-5 times the speed of
    a vmapped solver here (docs/performance.md). Trajectories that leave `bound` (default
    100 U0, on the velocities) or stop being finite are frozen and get status 4 or 2; if
    the shared solve fails (for example too many steps), the batch is integrated again
    with `method="vmap"`, which gives each trajectory its own step control and status.

    **Returns:** `(final, status)`: (n, n_state) states at `t1` and (n,) status codes
    (`STATUS_NAMES`).
    """
    from .stability import forward_speed

    check_single(vehicle, "simulate_final")
    if method not in METHODS:
        raise ParameterError("method", f"must be one of {', '.join(METHODS)}", method)
    _check("thrust", thrust, "must be > 0", lambda v: v > 0)
    y0 = np.asarray(y0, dtype=float)
    if y0.ndim != 2 or y0.shape[1] not in (3, 6) or y0.shape[0] < 1:
        raise ParameterError("y0", "must have shape (n, 3) or (n, 6) with n >= 1", y0.shape)
    if not np.all(np.isfinite(y0)):
        raise ParameterError("y0", "must be finite")
    if not (np.isfinite(t0) and np.isfinite(t1)) or t1 == t0:
        raise ParameterError("t1", "must be finite and differ from t0", (t0, t1))
    if not (rtol > 0 and atol > 0):
        raise ParameterError("rtol, atol", "must be > 0", (rtol, atol))
    if tails is not None:
        if not isinstance(tails, LinearTails):
            raise ParameterError("tails", "must be a LinearTails (remus_jax.linear_tails) or None", type(tails).__name__)
        if method != "lanes" or y0.shape[1] != 3 or t1 < t0:
            raise ParameterError("tails", 'apply to method="lanes", 3 relative states and forward time only')
    if method == "lanes":
        if solver is not None:
            raise ParameterError("solver", 'method="lanes" integrates with Tsit5 only; use method="vmap" for another solver')
        U0 = float(forward_speed(vehicle, thrust))
        b = 100.0 * U0 if bound is None else float(bound)
        dtype = jnp.result_type(float)
        final, status, _, _ = _lanes(
            jnp.asarray(y0, dtype=dtype), reduced_coefficients(vehicle), jnp.asarray(thrust, dtype=dtype), current,
            jnp.asarray(b, dtype=dtype), float(t0), float(t1), rtol, atol, int(max_steps),
            None if tails is None else tails.astuple(dtype),
        )
        return np.asarray(final), np.asarray(status)
    if method == "one_system":
        U0 = float(forward_speed(vehicle, thrust))
        b = 100.0 * U0 if bound is None else float(bound)
        dtype = jnp.result_type(float)
        final, ok = _one_system(
            jnp.asarray(y0, dtype=dtype),
            reduced_coefficients(vehicle),
            jnp.asarray(thrust, dtype=dtype),
            current,
            jnp.asarray(b, dtype=dtype),
            float(t0),
            float(t1),
            rtol,
            atol,
            int(max_steps),
            diffrax.Tsit5() if solver is None else solver,
        )
        if bool(ok):
            return np.asarray(final), _final_status(final, b)
    traj = simulate(
        vehicle, thrust, y0, [float(t0), float(t1)], current=current, rtol=rtol, atol=atol,
        max_steps=min(int(max_steps), 100_000), solver=solver,
    )
    return np.asarray(traj.ys[:, -1]), np.asarray(traj.status)
