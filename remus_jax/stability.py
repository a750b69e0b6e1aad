"""Equilibria, Jacobians and straight-line stability (Eq. 13-15), turning circles (Eq. 17).

Every function here calls the one vector field of `remus_jax.dynamics` or the
coefficients of `remus_jax.coefficients`; none restates the equations of motion.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from ._errors import ParameterError
from .coefficients import reduced_coefficients
from .dynamics import relative_rates
from .vehicle import Vehicle, _check

__all__ = [
    "thrust_for_speed",
    "forward_speed",
    "straight_equilibrium",
    "jacobian",
    "jacobian_x0",
    "eigenvalues",
    "StabilityCriteria",
    "stability_criteria",
    "is_straight_line_stable",
    "sway_yaw_eigenvalues",
    "TurningCircle",
    "turning_circle",
    "Equilibrium",
    "find_equilibria",
    "find_equilibria_batch",
    "classify",
]


def _check_positive(name: str, value) -> None:
    _check(name, value, "must be > 0", lambda v: v > 0)


def thrust_for_speed(vehicle: Vehicle, speed):
    """The thrust T (N) whose straight-running equilibrium has surge speed `speed` (Eq. 13).

    T = -Xu|u| U0^2. `speed` must be > 0.
    """
    _check_positive("speed", speed)
    return -vehicle.Xuu * jnp.asarray(speed, dtype=jnp.result_type(float)) ** 2


def forward_speed(vehicle: Vehicle, thrust):
    """U0 = sqrt(-T / Xu|u|), the surge speed of the straight-running equilibrium (Eq. 13).

    `thrust` must be > 0 (and Xu|u| < 0, checked by the vehicle).
    """
    _check_positive("thrust", thrust)
    return _forward_speed(vehicle, jnp.asarray(thrust, dtype=jnp.result_type(float)))


@eqx.filter_jit
def _forward_speed(vehicle, thrust):  # jitted: eagerly, the total Xu|u| is several dispatches
    return jnp.sqrt(-thrust / vehicle.Xuu)


def straight_equilibrium(vehicle: Vehicle, thrust):
    """x0 = (U0, 0, 0), the straight-running equilibrium (Eq. 13)."""
    U0 = forward_speed(vehicle, thrust)
    z = jnp.zeros_like(U0)
    return jnp.stack([U0, z, z], axis=-1)


def jacobian(vehicle: Vehicle, thrust, nu=None):
    """The 3x3 Jacobian of the relative dynamics at `nu` (default x0), by `jax.jacfwd`."""
    if nu is None:
        nu = straight_equilibrium(vehicle, thrust)
    return jax.jacfwd(relative_rates)(nu, vehicle, thrust)


def jacobian_x0(vehicle: Vehicle, thrust):
    """Eq. 14: the Jacobian at x0 in closed form, [[2 alpha U0, 0, 0], [0, G U0, H U0], [0, I U0, J U0]]."""
    c = reduced_coefficients(vehicle)
    U0 = forward_speed(vehicle, thrust)
    z = jnp.zeros_like(U0)
    return jnp.stack(
        [
            jnp.stack([2 * c.alpha * U0, z, z], axis=-1),
            jnp.stack([z, c.G * U0, c.H * U0], axis=-1),
            jnp.stack([z, c.I * U0, c.J * U0], axis=-1),
        ],
        axis=-2,
    )


def eigenvalues(matrix):
    """Eigenvalues of a real square matrix (complex), by `jnp.linalg.eigvals`."""
    return jnp.linalg.eigvals(matrix)


class StabilityCriteria(eqx.Module):
    """The two quantities of Eq. 15: x0 is stable exactly when `G_plus_J < 0` and `GJ_minus_HI > 0`.

    They are the (non-dimensional, per unit U0) trace and determinant of the sway-yaw
    block of Eq. 14, so the verdict does not depend on the thrust.
    """

    G_plus_J: Any
    GJ_minus_HI: Any

    @property
    def stable(self):
        return (self.G_plus_J < 0) & (self.GJ_minus_HI > 0)


def stability_criteria(vehicle: Vehicle) -> StabilityCriteria:
    """Eq. 15 for a vehicle (any batch shape)."""
    c = reduced_coefficients(vehicle)
    return StabilityCriteria(G_plus_J=c.G + c.J, GJ_minus_HI=c.G * c.J - c.H * c.I)


def is_straight_line_stable(vehicle: Vehicle):
    """Whether x0 is asymptotically stable (Eq. 15); a boolean array for a batch."""
    return stability_criteria(vehicle).stable


def sway_yaw_eigenvalues(vehicle: Vehicle, thrust):
    """The two eigenvalues of the sway-yaw block of Eq. 14, in closed form (complex, 1/s).

    U0 times the roots of s^2 - (G + J) s + (G J - H I). The surge eigenvalue is
    2 alpha U0 < 0. Ordered so that the first has the larger real part.
    """
    crit = stability_criteria(vehicle)
    U0 = forward_speed(vehicle, thrust)
    tr = crit.G_plus_J + 0j
    disc = jnp.sqrt(tr**2 - 4 * crit.GJ_minus_HI)
    return jnp.stack([U0 * (tr + disc) / 2, U0 * (tr - disc) / 2], axis=-1)


@dataclasses.dataclass(frozen=True)
class TurningCircle:
    """The steady path of a turning equilibrium (Eq. 17).

    `radius` R = sqrt(us^2 + vs^2)/|rs| (m); `period` 2 pi/|rs| (s); `drift_angle`
    atan2(vs, us) (rad), the angle from the body x axis to the velocity through the
    water (positive to starboard); `direction` "starboard" for rs > 0, "port" for rs < 0.
    """

    radius: float
    period: float
    drift_angle: float
    direction: str

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def turning_circle(state) -> TurningCircle | None:
    """Eq. 17 for an equilibrium `state` = (us, vs, rs); None when rs = 0 (a straight path)."""
    u, v, r = (float(x) for x in np.asarray(state)[:3])
    if r == 0.0 or abs(r) < 1e-14 * max(1.0, math.hypot(u, v)):
        return None
    return TurningCircle(
        radius=math.hypot(u, v) / abs(r),
        period=2 * math.pi / abs(r),
        drift_angle=math.atan2(v, u),
        direction="starboard" if r > 0 else "port",
    )


def classify(eigs) -> tuple[str, bool]:
    """The kind of an equilibrium of a 3-state system from its eigenvalues, and whether it is stable.

    Kinds: "stable node", "stable focus" (a complex pair), "saddle", "saddle-focus",
    "unstable node", "unstable focus", "non-hyperbolic" (a real part within 1e-9 of
    the spectral radius of zero: linearisation decides nothing).
    """
    eigs = np.asarray(eigs, dtype=complex)
    scale = max(float(np.max(np.abs(eigs))), 1e-300)
    tol = 1e-9 * scale
    if np.any(np.abs(eigs.real) <= tol):
        return "non-hyperbolic", False
    complex_pair = bool(np.any(np.abs(eigs.imag) > tol))
    n_unstable = int(np.sum(eigs.real > 0))
    if n_unstable == 0:
        return ("stable focus" if complex_pair else "stable node"), True
    if n_unstable == eigs.size:
        return ("unstable focus" if complex_pair else "unstable node"), False
    return ("saddle-focus" if complex_pair else "saddle"), False


@dataclasses.dataclass(frozen=True)
class Equilibrium:
    """An equilibrium (u, v, r) of the relative dynamics, with its linearisation.

    `eigenvalues` of the Jacobian (complex, 1/s); `kind` and `stable` from
    `classify`; `turning_circle` (Eq. 17) when r != 0; `residual` the max-norm of
    the vector field there (m/s^2, rad/s^2).
    """

    u: float
    v: float
    r: float
    eigenvalues: tuple[complex, ...]
    kind: str
    stable: bool
    turning_circle: TurningCircle | None
    residual: float

    @property
    def state(self) -> np.ndarray:
        return np.array([self.u, self.v, self.r])

    def to_dict(self) -> dict:
        return {
            "u": self.u,
            "v": self.v,
            "r": self.r,
            "stable": self.stable,
            "kind": self.kind,
            "eigenvalues": [[float(e.real), float(e.imag)] for e in self.eigenvalues],
            "turning_circle": None if self.turning_circle is None else self.turning_circle.to_dict(),
            "residual": self.residual,
        }


def _scaled_rates(s, args):
    # Non-dimensional states s = nu / U0: Eq. 11 is homogeneous of degree 2 in (u, v, r)
    # and T, so the roots in s do not depend on the thrust and tolerances are relative.
    vehicle, thrust, U0 = args
    return relative_rates(s * U0, vehicle, thrust) / U0**2


def _solve_starts(starts, vehicle, thrust, rtol, atol, max_steps):
    """Newton from each start (nu/U0) for one vehicle: roots nu, success, residual, eigenvalues."""
    U0 = forward_speed(vehicle, thrust)
    solver = optx.Newton(rtol=rtol, atol=atol)

    def one(s0):
        sol = optx.root_find(
            _scaled_rates, solver, s0, args=(vehicle, thrust, U0), max_steps=max_steps, throw=False
        )
        s = sol.value
        nu = s * U0
        ok = (sol.result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(s))
        residual = jnp.max(jnp.abs(relative_rates(nu, vehicle, thrust)))
        jac = jax.jacfwd(relative_rates)(nu, vehicle, thrust)
        return nu, ok, residual, jnp.linalg.eigvals(jac)

    return jax.vmap(one)(starts)


_solve_from_starts = eqx.filter_jit(_solve_starts)


@eqx.filter_jit
def _solve_from_starts_batch(starts, vehicles, thrust, rtol, atol, max_steps):
    # One jitted call for a batch of vehicles (leaves with a leading axis).
    return jax.vmap(lambda v: _solve_starts(starts, v, thrust, rtol, atol, max_steps))(vehicles)


def default_starts(n_per_axis: int = 9) -> np.ndarray:
    """Starting points for the equilibrium search, non-dimensional (nu / U0).

    A grid over u/U0 in [-1.5, 1.5], v/U0 in [-1.5, 1.5], r/U0 in [-3, 3] (1/m) with
    `n_per_axis` points per axis, plus x0 itself.
    """
    if int(n_per_axis) < 2:
        raise ParameterError("n_per_axis", "must be >= 2", n_per_axis)
    g = np.linspace(-1.5, 1.5, n_per_axis)
    gr = np.linspace(-3.0, 3.0, n_per_axis)
    grid = np.stack(np.meshgrid(g, g, gr, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.concatenate([np.array([[1.0, 0.0, 0.0]]), grid])


def find_equilibria(
    vehicle: Vehicle,
    thrust,
    *,
    starts=None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    max_steps: int = 100,
    dedup_tol: float = 1e-7,
) -> list[Equilibrium]:
    """Every equilibrium of the 3-state relative dynamics reached from many starting points.

    Newton's method (`optimistix.Newton`) runs from each of `starts` (non-dimensional
    states nu/U0, shape (n, 3); default `default_starts`) as one vmapped, jitted
    solve. Converged roots are deduplicated (max-norm distance in nu/U0 below
    `dedup_tol`), linearised and classified. Sorted by r, so mirror pairs sit either side of x0.

    `vehicle` must be a single vehicle (no batch axis); `thrust` > 0.
    """
    forward_speed(vehicle, thrust)  # validates the thrust
    if any(np.ndim(leaf) != 0 for leaf in jax.tree.leaves(vehicle)):
        raise ParameterError("vehicle", "find_equilibria takes a single vehicle, not a batch")
    starts = _check_starts(starts)
    dtype = jnp.result_type(float)
    nu, ok, residual, eigs = _solve_from_starts(
        jnp.asarray(starts, dtype=dtype),
        vehicle,
        jnp.asarray(thrust, dtype=dtype),
        rtol,
        atol,
        max_steps,
    )
    return _collect(vehicle, thrust, *(np.asarray(a) for a in (nu, ok, residual, eigs)), dedup_tol=dedup_tol)


def _collect(vehicle, thrust, nu, ok, residual, eigs, *, dedup_tol) -> list[Equilibrium]:
    """Deduplicate and classify the roots found from many starts for one vehicle."""
    U0 = float(forward_speed(vehicle, thrust))
    # A root must make the vector field vanish relative to its size at rest, T/(m + a11).
    scale = float(np.asarray(thrust)) / float(vehicle.hull.m + vehicle.hull.a11)
    good = ok & (residual <= 1e-9 * max(scale, 1e-300))
    found: list[tuple[np.ndarray, float, np.ndarray]] = []
    nu, residual, eigs = nu[good], residual[good], eigs[good]
    left = np.ones(len(nu), dtype=bool)
    while np.any(left):  # the first root left stands for every root within dedup_tol of it
        i = int(np.argmax(left))
        found.append((nu[i], float(residual[i]), eigs[i]))
        left &= np.max(np.abs(nu - nu[i]), axis=1) / U0 >= dedup_tol
    result = []
    for state, res, ev in sorted(found, key=lambda f: (f[0][2], f[0][1], f[0][0])):
        ev = tuple(sorted((complex(e) for e in ev), key=lambda e: (-e.real, -e.imag)))
        kind, stable = classify(ev)
        # Exact zeros for v and r below rounding (x0 and its neighbours).
        clean = np.where(np.abs(state) < 1e-13 * U0, 0.0, state)
        result.append(
            Equilibrium(
                u=float(clean[0]),
                v=float(clean[1]),
                r=float(clean[2]),
                eigenvalues=ev,
                kind=kind,
                stable=stable,
                turning_circle=turning_circle(clean),
                residual=res,
            )
        )
    return result


def find_equilibria_batch(
    vehicles: Vehicle,
    thrust,
    *,
    starts=None,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    max_steps: int = 100,
    dedup_tol: float = 1e-7,
) -> list[list[Equilibrium]]:
    """`find_equilibria` for a batch of vehicles (leaves with one leading axis), in one jitted call.

    Returns one list of equilibria per vehicle.
    """
    forward_speed(vehicles, thrust)
    leaves = jax.tree.leaves(vehicles)
    if any(np.ndim(x) != 1 for x in leaves) or len({np.shape(x)[0] for x in leaves}) != 1:
        raise ParameterError("vehicles", "must be a batch: every leaf with the same single leading axis")
    starts = _check_starts(starts)
    dtype = jnp.result_type(float)
    arrays = _solve_from_starts_batch(
        jnp.asarray(starts, dtype=dtype), vehicles, jnp.asarray(thrust, dtype=dtype), rtol, atol, max_steps
    )
    arrays = [np.asarray(a) for a in arrays]
    n = np.shape(leaves[0])[0]
    out = []
    for i in range(n):
        v_i = jax.tree.map(lambda x: x[i], vehicles)
        out.append(_collect(v_i, thrust, *(a[i] for a in arrays), dedup_tol=dedup_tol))
    return out


def _check_starts(starts):
    starts = default_starts() if starts is None else np.asarray(starts, dtype=float)
    if starts.ndim != 2 or starts.shape[1] != 3 or starts.shape[0] < 1:
        raise ParameterError("starts", "must have shape (n, 3) with n >= 1", starts.shape)
    if not np.all(np.isfinite(starts)):
        raise ParameterError("starts", "must be finite")
    return starts

