"""The closed loop linearised at straight running: eigenvalues, the heading loop's gain
and phase margins, and gains tuned by pole placement or LQR (docs/control.md).

Everything here is the Jacobian of the closed-loop vector field itself
(`closed_loop_components`, by `jax.jacfwd`), so the linear analysis and the simulation
cannot disagree about the model; and everything is `jnp.linalg`, differentiable in the
vehicle and the gains (the co-design's constraints).

Straight running: u_r = U0, v_r = r = 0, the heading on its set value (a heading
autopilot) or on the path's course at the path (line of sight), the rudder, the
integrals at 0, calm water (a steady current changes only the kinematics, and
the LOS equilibrium's crab angle; docs/control.md). The surge (eigenvalue 2 alpha U0)
and the along-track position (0) decouple from the rest and are left out; so is the
cross-track position under a heading autopilot (it does not feed back: 0), and the LOS
integral of a plain LOS.
"""


from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._fields import rates
from .._misc import module_repr
from .._validate import check_single, concrete, float_array
from .._model import Model, compile_checked
from .._stability import straight_equilibrium
from .._vehicle import Vehicle
from ._controllers import (
    DEFAULT_ACTUATOR_TIME,
    DEFAULT_TRACKING_TIME,
    AbstractController,
    HeadingAutopilot,
    closed_loop_components,
    rudder_command,
)

__all__ = [
    "LinearClosedLoop",
    "closed_loop_linearisation",
    "closed_loop_eigenvalues",
    "HeadingMargins",
    "heading_loop_margins",
    "heading_design_model",
    "tune_heading_pole_placement",
    "tune_heading_lqr",
]

# The names of the closed loop's states in the frame of the straight run (the position as
# along-track s and cross-track e); the running costs never feed back and are left out.
_NAMES = ("u_r", "v_r", "r", "s", "e", "psi", "delta", "integral", "los_integral")


class LinearClosedLoop(eqx.Module):
    """The closed loop linearised at straight running (module docstring).

    `A` (k, k): the closed loop's matrix, x' = A x; `A_open` (k, k), `b` (k,), `k_gain`
    (k,): the same loop broken at the rudder command c, x' = A_open x + b c_in,
    c_out = k_gain . x (so A = A_open + b k_gain^T); `states` the names of the k states
    (from v_r, r, e, psi, delta, integral, los_integral).
    """

    A: Any
    A_open: Any
    b: Any
    k_gain: Any
    states: tuple = eqx.field(static=True)

    def __repr__(self):
        return module_repr(self)


def _straight_state(model: Model, controller: AbstractController):
    """The closed loop's components at straight running, and the rotation of (x, y)
    into (along, cross) of the run's direction."""
    px, py, psi = controller.intended_track()
    z = jnp.zeros_like(model.U0)
    y = controller.initial_state(jnp.stack([model.U0, z, z, px + z, py + z, psi + z]))
    return y, psi


def _field(model, controller, current, limit, rate, command=None):
    def f(y, c_in=None):
        comps = tuple(y[i] for i in range(controller.n_states))
        return jnp.stack(closed_loop_components(model, controller, 0.0, comps, current, limit, rate,
                                                command=c_in))

    return f


def linearise(model: Model, controller: AbstractController, limit, rate, plain: bool = False) -> LinearClosedLoop:
    """`closed_loop_linearisation` on a compiled model (traceable); `plain` (static) drops
    the LOS integral of a plain line of sight."""
    from .._current import CalmWater

    y_eq, psi = _straight_state(model, controller)
    f = _field(model, controller, CalmWater(), limit, rate)
    zero = jnp.zeros_like(model.U0)
    A_cl = jax.jacfwd(lambda y: f(y))(y_eq)
    A_open = jax.jacfwd(lambda y: f(y, zero))(y_eq)
    b = jax.jacfwd(lambda c: f(y_eq, c))(zero)
    k_gain = jax.grad(lambda y: rudder_command(controller, y))(y_eq)
    # (x, y) -> (s, e): along and across the run's direction (an orthogonal change).
    c, s = jnp.cos(psi), jnp.sin(psi)
    R = jnp.eye(controller.n_states).at[3, 3].set(c).at[3, 4].set(s).at[4, 3].set(-s).at[4, 4].set(c)
    A_cl, A_open = R @ A_cl @ R.T, R @ A_open @ R.T
    b, k_gain = R @ b, R @ k_gain
    keep = controller.linear_states(plain)
    idx = jnp.asarray(keep)
    return LinearClosedLoop(A=A_cl[idx][:, idx], A_open=A_open[idx][:, idx], b=b[idx], k_gain=k_gain[idx],
                            states=tuple(_NAMES[i] for i in keep))


def _setup(vehicle, thrust, controller, where):
    check_single(vehicle, where)
    if not isinstance(controller, AbstractController):
        raise ParameterError("controller", "must be a remus_jax.HeadingAutopilot or remus_jax.LineOfSight",
                             type(controller).__name__)
    if any(np.ndim(x) != 0 for x in jax.tree.leaves(controller)):
        raise ParameterError("controller", f"{where} takes one controller, not a batch (jax.vmap it)")
    return compile_checked(vehicle, thrust)


def closed_loop_linearisation(vehicle: Vehicle, thrust, controller: AbstractController) -> LinearClosedLoop:
    """The closed loop of `vehicle` at thrust `thrust` (N) under `controller`, linearised
    at straight running: the Jacobian of the closed-loop vector field (module docstring).

    **Arguments:**

    - `vehicle`: one `remus_jax.Vehicle` (its rudder's limits are the actuator's).
    - `thrust`: the propeller thrust (N, > 0; `remus_jax.thrust_for_speed`).
    - `controller`: a `remus_jax.HeadingAutopilot` or `remus_jax.LineOfSight` (unbatched).

    **Returns:** a `LinearClosedLoop` (`A`, `A_open`, `b`, `k_gain`, `states`)."""
    model = _setup(vehicle, thrust, controller, "closed_loop_linearisation")
    return _linearise_jit(model, controller, vehicle.rudder.max_deflection, vehicle.rudder.rate_limit,
                          bool(controller.is_plain()))


_linearise_jit = eqx.filter_jit(linearise)


def closed_loop_eigenvalues(vehicle: Vehicle, thrust, controller: AbstractController):
    """The eigenvalues (1/s, complex) of the closed loop linearised at straight running:
    5 for a heading autopilot (sway, yaw, heading, rudder, integral), 7 for integral LOS
    (and cross-track, LOS integral), 6 for plain LOS; the one with the largest real part
    first. All real parts < 0: the controlled vehicle is stable at straight running,
    whatever its own (open-loop) stability. Differentiable (`jnp.linalg.eigvals`).

    **Arguments:**

    - `vehicle`: one `remus_jax.Vehicle` (its rudder's limits are the actuator's).
    - `thrust`: the propeller thrust (N, > 0; `remus_jax.thrust_for_speed`).
    - `controller`: a `remus_jax.HeadingAutopilot` or `remus_jax.LineOfSight` (unbatched).

    **Returns:** a complex jax array of shape (5,), (6,) or (7,), sorted by decreasing
    real part."""
    lin = closed_loop_linearisation(vehicle, thrust, controller)
    return _sorted_eigenvalues(lin.A)


@jax.jit
def _sorted_eigenvalues(A):
    ev = jnp.linalg.eigvals(A)
    return ev[jnp.argsort(-ev.real)]


# ======================================================================================
# Margins


def charpoly(A):
    """The characteristic polynomial det(s I - A), highest power first (Faddeev-LeVerrier:
    matrix products only, so exact in the coefficients' derivatives)."""
    n = A.shape[0]
    eye = jnp.eye(n, dtype=A.dtype)
    coeffs = [jnp.ones((), A.dtype)]
    M = jnp.zeros_like(A)
    for k in range(1, n + 1):
        M = A @ M + coeffs[-1] * eye
        coeffs.append(-jnp.trace(A @ M) / k)
    return jnp.stack(coeffs)


def _mirror(p):
    """p(-s) from p(s) (highest power first)."""
    n = p.shape[0] - 1
    return p * jnp.asarray([(-1.0) ** (n - i) for i in range(n + 1)], p.dtype)


def _in_omega_squared(p):
    """An even polynomial in s given as q(x) with x = omega^2 at s = j omega (so s^2 =
    -x): its even-power coefficients with signs (-1)^k."""
    n = p.shape[0] - 1
    even = [(n - i) for i in range(n + 1) if (n - i) % 2 == 0]
    coeffs = [p[n - k] * (-1.0) ** (k // 2) for k in even]  # highest power first
    return jnp.stack(coeffs)


def _positive_real_roots(q, polish: int = 4):
    """The real roots x > 0 of the polynomial q (highest first), by the companion matrix's
    eigenvalues, polished by Newton steps whose last is taken from a stopped gradient (so
    the derivative is the implicit one, -dq/dc / q'(x)). **Returns:** `(x, valid)`, fixed
    size."""
    r = jnp.roots(q, strip_zeros=False)
    scale = jnp.maximum(1.0, jnp.abs(r))
    valid = (jnp.abs(r.imag) <= 1e-6 * scale) & (r.real > 0)
    x = jnp.where(valid, r.real, 1.0)
    dq = jnp.polyder(q)
    safe = lambda d: jnp.where(valid & (d != 0), d, 1.0)  # noqa: E731 - no NaN in a masked branch's gradient
    for _ in range(polish):
        x = x - jnp.polyval(q, x) / safe(jnp.polyval(dq, x))
    x = jax.lax.stop_gradient(jnp.where(valid, x, 1.0))
    x = jnp.where(valid, x - jnp.polyval(q, x) / safe(jnp.polyval(dq, x)), 1.0)
    valid = valid & (x > 0)
    return jnp.where(valid, x, 1.0), valid


class HeadingMargins(eqx.Module):
    """Gain and phase margins of the loop broken at the rudder command, at straight
    running (`heading_loop_margins`).

    - `gain_margin`: the factor by which the loop gain can grow before the closed loop
      turns unstable (inf: never); `gain_margin_db` the same in dB.
    - `lower_gain_margin`: the factor to which it can shrink (0: any reduction is
      stable; > 0 for a vehicle that is unstable on its own, which needs a minimum gain).
    - `phase_margin` (deg): the smallest 180 + arg L(j omega_c) over the gain crossovers
      omega_c, |L| = 1; `gain_crossover` (rad/s) that omega_c (NaN: none).
    - `phase_crossover` (rad/s): the frequency where the upper gain margin is set (NaN:
      none).
    - `stable`: whether the closed loop is stable (the margins mean something only then).
    """

    gain_margin: Any
    gain_margin_db: Any
    lower_gain_margin: Any
    phase_margin: Any
    gain_crossover: Any
    phase_crossover: Any
    stable: Any

    def __repr__(self):
        return module_repr(self)


def loop_transfer(lin: LinearClosedLoop):
    """(N, D): L(s) = N(s)/D(s) = -k^T (s I - A_open)^-1 b, the loop broken at the rudder
    command, as polynomials; D + N is the closed loop's characteristic polynomial."""
    D = charpoly(lin.A_open)
    N = charpoly(lin.A) - D  # det(sI - A_open - b k^T) = D (1 + L)
    return N[1:], D  # N has degree < n: L is strictly proper


def margins_of(lin: LinearClosedLoop) -> HeadingMargins:
    """`heading_loop_margins` of a linearisation (traceable)."""
    N, D = loop_transfer(lin)
    L = lambda w: jnp.polyval(N, 1j * w) / jnp.polyval(D, 1j * w)  # noqa: E731
    # Gain crossovers: |N(jw)|^2 = |D(jw)|^2, a polynomial in w^2.
    Nfull = jnp.concatenate([jnp.zeros((1,), N.dtype), N])
    gain_poly = jnp.polysub(jnp.polymul(Nfull, _mirror(Nfull)), jnp.polymul(D, _mirror(D)))
    x, ok = _positive_real_roots(_in_omega_squared(gain_poly))
    wc = jnp.sqrt(x)
    pm = jnp.degrees(jnp.angle(-L(wc)))  # 180 + arg L, wrapped into (-180, 180]
    pm_masked = jnp.where(ok, pm, jnp.inf)
    i = jnp.argmin(pm_masked)
    phase_margin = jnp.where(jnp.any(ok), pm_masked[i], jnp.inf)
    gain_crossover = jnp.where(jnp.any(ok), wc[i], jnp.nan)
    # Phase crossovers: Im N(jw) D(-jw) = 0 with w > 0, an odd polynomial w h(w^2); and w = 0.
    r = jnp.polymul(Nfull, _mirror(D))
    odd = 0.5 * (r - _mirror(r))
    h = odd[:-1]  # divided by s: even in s
    xp, okp = _positive_real_roots(_in_omega_squared(h))
    wp = jnp.sqrt(xp)
    re = L(wp).real
    k = -1.0 / jnp.where(okp & (re != 0), re, 1.0)  # the gain factor that puts a closed-loop root at j wp
    k0 = -jnp.polyval(D, 0.0) / jnp.polyval(N, 0.0)  # and the one that puts it at 0
    above = jnp.where(okp & (k > 1), k, jnp.inf)
    j = jnp.argmin(above)
    upper = jnp.minimum(above[j], jnp.where(k0 > 1, k0, jnp.inf))
    lower = jnp.maximum(jnp.max(jnp.where(okp & (k < 1), k, 0.0)), jnp.where((k0 < 1) & (k0 > 0), k0, 0.0))
    stable = jnp.all(jnp.linalg.eigvals(lin.A).real < 0)
    return HeadingMargins(gain_margin=upper, gain_margin_db=20 * jnp.log10(upper), lower_gain_margin=jnp.maximum(
        lower, 0.0), phase_margin=phase_margin, gain_crossover=gain_crossover,
        phase_crossover=jnp.where(jnp.isfinite(above[j]) & (above[j] <= upper), wp[j], jnp.nan), stable=stable)


def heading_loop_margins(vehicle: Vehicle, thrust, controller: AbstractController) -> HeadingMargins:
    """Gain and phase margins of the heading loop at straight running: the loop broken at
    the rudder command, L(s) = -k^T (s I - A_open)^-1 b (`LinearClosedLoop`), from the
    linearised sway-yaw model with the actuator and the controller (and, under LOS, the
    guidance: the margins are then those of the whole loop at the rudder).

    The crossovers are the positive real roots of |N(j w)|^2 - |D(j w)|^2 (gain) and of
    Im N(j w) D(-j w) (phase), L = N/D; the gain margins bound the interval of loop gains
    around 1 for which the closed loop stays stable (exact: a root crosses the imaginary
    axis only where L(j w) is real).

    **Arguments:**

    - `vehicle`: one `remus_jax.Vehicle` (its rudder's limits are the actuator's).
    - `thrust`: the propeller thrust (N, > 0; `remus_jax.thrust_for_speed`).
    - `controller`: a `remus_jax.HeadingAutopilot` or `remus_jax.LineOfSight` (unbatched).

    **Returns:** a `HeadingMargins` (gain margins, phase margin in degrees, crossover
    frequencies in rad/s, `stable`).
    """
    return _margins_jit(closed_loop_linearisation(vehicle, thrust, controller))


_margins_jit = eqx.filter_jit(margins_of)


# ======================================================================================
# Tuning


def design_model_of(model: Model):
    """The heading design model at straight running: x = (v_r, r, e, z), e the heading
    error, z its integral (z' = e), the rudder angle as the input (an ideal actuator):
    x' = A x + B dr. The sway-yaw rows are the Jacobian of the one vector field (`rates`)."""
    x0 = straight_equilibrium(model)
    J = jax.jacfwd(lambda nu: rates(model, nu, rudder=0.0))(x0)
    Bnu = jax.jacfwd(lambda d: rates(model, x0, rudder=d))(jnp.zeros_like(model.U0))
    z = jnp.zeros((), J.dtype)
    A = jnp.stack([
        jnp.stack([J[1, 1], J[1, 2], z, z]),
        jnp.stack([J[2, 1], J[2, 2], z, z]),
        jnp.stack([z, 1.0 + z, z, z]),
        jnp.stack([z, z, 1.0 + z, z]),
    ])
    B = jnp.stack([Bnu[1], Bnu[2], z, z])
    return A, B


def heading_design_model(vehicle: Vehicle, thrust):
    """The design model of the heading autopilot's tuning: x = (v_r, r, e, z) with e the
    heading error and z its integral, x' = A x + B dr, the rudder an ideal actuator
    (`design_model_of`).

    **Arguments:**

    - `vehicle`: one `remus_jax.Vehicle`.
    - `thrust`: the propeller thrust (N, > 0; `remus_jax.thrust_for_speed`).

    **Returns:** `(A, B)`, jax arrays of shapes (4, 4) and (4,)."""
    check_single(vehicle, "heading_design_model")
    return design_model_of(compile_checked(vehicle, thrust))


def _autopilot_of_gain(K, heading, actuator_time, tracking_time) -> HeadingAutopilot:
    # dr = -K x, x = (v, r, e, z): kv = -K1, kd = -K2, kp = -K3; integral = ki z: ki = -K4.
    return HeadingAutopilot(kp=-K[2], ki=-K[3], kd=-K[1], kv=-K[0], heading=heading, actuator_time=actuator_time,
                            tracking_time=tracking_time)


def _check_poles(poles):
    p = concrete(poles)
    if p is None:
        return jnp.asarray(poles)
    p = np.asarray(p, dtype=complex)
    if p.shape != (4,):
        raise ParameterError("poles", "must be 4 poles (1/s) for (v_r, r, heading error, its integral)", p.shape)
    if not np.all(np.isfinite(p)) or not np.all(p.real < 0):
        raise ParameterError("poles", "must be finite with negative real parts (1/s)", p.tolist())
    if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj()), rtol=1e-12, atol=0):
        raise ParameterError("poles", "complex poles must come in conjugate pairs", p.tolist())
    return jnp.asarray(p)


def pole_placement_gain(A, B, poles):
    """Ackermann's formula: K with eig(A - B K) = poles (single input; differentiable)."""
    n = A.shape[0]
    C = jnp.stack([jnp.linalg.matrix_power(A, i) @ B for i in range(n)], axis=1)
    coeffs = jnp.real(jnp.poly(poles))  # the desired characteristic polynomial
    phi = sum(coeffs[i] * jnp.linalg.matrix_power(A, n - i) for i in range(n + 1))
    e_last = jnp.zeros((n,), A.dtype).at[-1].set(1.0)
    return jnp.linalg.solve(C.T, e_last) @ phi


def tune_heading_pole_placement(vehicle: Vehicle, thrust, poles, *, heading=0.0,
                                actuator_time=DEFAULT_ACTUATOR_TIME,
                                tracking_time=DEFAULT_TRACKING_TIME) -> HeadingAutopilot:
    """A heading autopilot whose design model (`heading_design_model`: sway, yaw,
    heading error and its integral, an ideal actuator) has the closed-loop `poles` (4,
    1/s, negative real parts, complex ones in conjugate pairs), by Ackermann's formula.
    Four poles need four gains: kp, ki, kd and the sway feedback kv. The actuator lag
    moves them a little (`closed_loop_eigenvalues` tells by how much).

    **Arguments:**

    - `vehicle`: one `remus_jax.Vehicle`.
    - `thrust`: the propeller thrust (N, > 0; `remus_jax.thrust_for_speed`).
    - `poles`: the four closed-loop poles (1/s).
    - the remaining keywords as for `remus_jax.HeadingAutopilot` (set heading, actuator
      and anti-windup time constants).

    **Returns:** a `HeadingAutopilot`."""
    check_single(vehicle, "tune_heading_pole_placement")
    p = _check_poles(poles)
    return _autopilot_of_gain(_placed(compile_checked(vehicle, thrust), p), heading, actuator_time, tracking_time)


@eqx.filter_jit
def _placed(model, poles):
    A, B = design_model_of(model)
    return pole_placement_gain(A, B, poles)


def care(A, B, Q, R, iterations: int = 60):
    """The stabilising solution P of the continuous algebraic Riccati equation
    A^T P + P A - P B R^-1 B^T P + Q = 0, by the matrix sign function of the Hamiltonian
    (Newton's iteration with determinant scaling; Byers 1987). Matrix products and
    inverses only: differentiable. `B` (n, m), `R` (m, m)."""
    n = A.shape[0]
    G = B @ jnp.linalg.solve(R, B.T)
    H = jnp.block([[A, -G], [-Q, -A.T]])
    def newton(_, Z):
        c = jnp.abs(jnp.linalg.det(Z)) ** (-1.0 / (2 * n))
        return 0.5 * (c * Z + jnp.linalg.inv(c * Z))

    Z = jax.lax.fori_loop(0, iterations, newton, H)
    W11, W12, W21, W22 = Z[:n, :n], Z[:n, n:], Z[n:, :n], Z[n:, n:]
    eye = jnp.eye(n, dtype=A.dtype)
    M = jnp.concatenate([W12, W22 + eye], axis=0)
    rhs = -jnp.concatenate([W11 + eye, W21], axis=0)
    P = jnp.linalg.solve(M.T @ M, M.T @ rhs)
    return 0.5 * (P + P.T)


def tune_heading_lqr(vehicle: Vehicle, thrust, *, sway_weight=0.0, yaw_weight=0.0, heading_weight=1.0,
                     integral_weight=0.1, rudder_weight=4.0, heading=0.0, actuator_time=DEFAULT_ACTUATOR_TIME,
                     tracking_time=DEFAULT_TRACKING_TIME) -> HeadingAutopilot:
    """A heading autopilot by LQR on the design model (`heading_design_model`): the gain
    that minimises the integral of x^T Q x + rudder_weight dr^2, Q = diag(sway_weight,
    yaw_weight, heading_weight, integral_weight) on x = (v_r (m/s), r (rad/s), e (rad),
    z (rad s)); the Riccati equation solved by `care` (differentiable). The gains are
    kp, ki, kd and the sway feedback kv.

    **Arguments:**

    - `vehicle`: one `remus_jax.Vehicle`.
    - `thrust`: the propeller thrust (N, > 0; `remus_jax.thrust_for_speed`).
    - `sway_weight`, `yaw_weight`, `heading_weight`, `integral_weight`: the diagonal of Q
      (>= 0), in the units of x above.
    - `rudder_weight`: the weight of dr^2 (> 0, per rad^2).
    - the remaining keywords as for `remus_jax.HeadingAutopilot`.

    **Returns:** a `HeadingAutopilot`."""
    check_single(vehicle, "tune_heading_lqr")
    weights = [sway_weight, yaw_weight, heading_weight, integral_weight]
    for name, w in zip(("sway_weight", "yaw_weight", "heading_weight", "integral_weight"), weights):
        v = concrete(w)
        if v is not None and not (np.isfinite(v) and v >= 0):
            raise ParameterError(name, "must be >= 0 and finite", float(v))
    v = concrete(rudder_weight)
    if v is not None and not (np.isfinite(v) and v > 0):
        raise ParameterError("rudder_weight", "must be > 0 and finite", float(v))
    hw, iw = concrete(heading_weight), concrete(integral_weight)
    if hw is not None and iw is not None and not (hw > 0 and iw > 0):
        raise ParameterError("heading_weight, integral_weight", "must both be > 0 (the heading and its integral "
                             "are observed through them only; LQR needs them)", (float(hw), float(iw)))
    K = _lqr(compile_checked(vehicle, thrust), jnp.stack([float_array(w) for w in weights]), float_array(rudder_weight))
    return _autopilot_of_gain(K, heading, actuator_time, tracking_time)


@eqx.filter_jit
def _lqr(model, q, r):
    A, B = design_model_of(model)
    R = jnp.reshape(r, (1, 1))
    P = care(A, B[:, None], jnp.diag(q), R)
    return jnp.linalg.solve(R, B[None, :] @ P)[0]
