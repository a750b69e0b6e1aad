"""The 6-DOF fit (docs/identification.md, "The vertical plane (6-DOF)"): what the
multiple-shooting fit of `_fit.py` needs to identify a 6-DOF vehicle's coefficients,
the vertical-plane totals and the stern planes' gain among them.

The fit itself (Levenberg-Marquardt on the scaled parameters, the Jacobian by segments,
the covariance, the warnings) is `_fit.py`'s; it dispatches here, on `vehicle.six_dof`,
for what differs: the coefficients' names, the 12 measured channels and the 12-state
segments, integrated with the one 6-DOF vector field (`remus_jax.sixdof.SixDofField`,
docs/sixdof.md, "Equations of motion") with the logged rudder and stern-plane angles as
inputs (piecewise linear between the samples), by the fit's fixed Tsit5 steps.
"""

import dataclasses
import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._current import as_current3, earth_velocity3
from .._errors import ParameterError
from .._sixdof._field import N_STATES, SixDofField, _kinematics, _sincos
from .._sixdof._model import compile_model6
from .._validate import check_deflection
from .._vehicle import VERTICAL_HYDRO_FIELDS, Vehicle
from ._data import TURNED_DEG, Run

__all__ = ["PLANE_GAIN", "VERTICAL_FITTABLE", "CHANNELS6", "DEFAULT_NOISE6", "STATE_CHANNELS6", "plane_gain",
           "with_vertical_totals", "check_runs", "measured", "start_states", "fins", "segment_terms", "model_of",
           "fixed_current"]

#: The stern planes' gain: Zuuds = -rho cLa Sfin, the heave force per u|u| ds (kg/m per
#: rad; Muuds = -Zuuds xfin follows with the arm; docs/sixdof.md, "Control fins").
PLANE_GAIN = "Zuuds"
#: The 6-DOF coefficients a fit may name besides the horizontal ones: the vertical-plane
#: and roll totals (docs/sixdof.md, "Data") and the stern planes' gain.
VERTICAL_FITTABLE = VERTICAL_HYDRO_FIELDS + (PLANE_GAIN,)
#: The measured channels of a 6-DOF fit, in the order of its residuals: position (m,
#: z the depth, positive down), attitude (rad), body-frame velocity over ground (m/s),
#: body rates (rad/s).
CHANNELS6 = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
#: The 12-state (u_r, v_r, w_r, p, q, r, x, y, z, phi, theta, psi) component by
#: component: the channel whose noise scales it.
STATE_CHANNELS6 = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
#: The 6-DOF channels' noise (one standard deviation, SI units) besides the horizontal
#: ones (`DEFAULT_NOISE`): depth 0.05 m (a pressure sensor), roll and pitch 0.2 deg, the
#: DVL's heave velocity 0.01 m/s, roll and pitch rates 0.2 deg/s.
DEFAULT_NOISE6 = dict(z=0.05, phi=math.radians(0.2), theta=math.radians(0.2), w=0.01, p=math.radians(0.2),
                      q=math.radians(0.2))


def plane_gain(vehicle: Vehicle):
    """The stern planes' gain `Zuuds` = -rho cLa Sfin of a 6-DOF `vehicle` (kg/m)."""
    planes = vehicle.planes
    return -planes.rho * planes.cl_alpha * planes.area


def with_vertical_totals(vehicle: Vehicle, names, totals):
    """`vehicle` with the vertical totals among `names` set to theirs in `totals`: each
    `VerticalHull` share changed by the change of its total, the planes kept; the gain
    `Zuuds` among them sets the planes' lift slope cLa, the totals kept (the hull's shares
    take the change of the planes' share). **Returns:** `(vehicle, the other names, their
    totals)`, for the horizontal ones (`_fit.with_totals`)."""
    pairs = list(zip(names, totals))
    if PLANE_GAIN in names:
        gain = dict(pairs)[PLANE_GAIN]
        planes = vehicle.planes
        new_planes = eqx.tree_at(lambda r: r.cl_alpha, planes, -gain / (planes.rho * planes.area))
        old, new = planes.plane_share(), new_planes.plane_share()
        vehicle = eqx.tree_at(lambda v: [v.planes] + [getattr(v.vertical, k) for k in old], vehicle,
                              [new_planes] + [getattr(vehicle.vertical, k) + old[k] - new[k] for k in old])
    vertical = [(k, t) for k, t in pairs if k in VERTICAL_HYDRO_FIELDS]
    if vertical:
        shares = [getattr(vehicle.vertical, k) + (t - getattr(vehicle, k)) for k, t in vertical]
        vehicle = eqx.tree_at(lambda v: [getattr(v.vertical, k) for k, _ in vertical], vehicle, shares)
    rest = [(k, t) for k, t in pairs if k not in VERTICAL_FITTABLE]
    return vehicle, [k for k, _ in rest], [t for _, t in rest]


def check_runs(runs: list[Run], vehicle: Vehicle) -> list[Run]:
    """The runs of a 6-DOF fit checked: each logs the depth `z` and the pitch `theta`
    (else a `ParameterError` naming the column); one without `plane_deg` is taken with
    the planes at 0 (a note says so) unless its pitch spans more than `TURNED_DEG`, when
    the planes moved and are the model's missing input (refused); the planes' angles
    within their maximum deflection."""
    out = []
    for run in runs:
        for c, what in (("z", "the depth z (m, positive down)"), ("theta", "the pitch theta (rad)")):
            if getattr(run, c) is None:
                raise ParameterError(c, f"missing in {run.source}: a 6-DOF fit needs {what} logged")
        if run.planes is None:
            span = float(np.degrees(np.max(run.theta) - np.min(run.theta)))
            if span > TURNED_DEG:
                raise ParameterError("plane_deg", f"missing in {run.source}: the pitch spans {span:.3g} deg, so the "
                                     "stern planes moved, and their angle is the 6-DOF model's input")
            run = dataclasses.replace(run, planes=np.zeros_like(run.t), notes=run.notes + (
                f"{run.source}: no plane_deg column; the pitch stays within {TURNED_DEG:g} deg, planes taken as 0",))
        check_deflection(run.planes, vehicle, "plane_deg", "planes")
        out.append(run)
    return out


def _column(run: Run, name: str) -> np.ndarray:
    """Run `run`'s channel `name`, NaN throughout where it is not logged."""
    value = getattr(run, name)
    return np.full(run.t.size, np.nan) if value is None else value


def measured(run: Run) -> np.ndarray:
    """(n, 12) the measurements of `run` in `CHANNELS6` order (NaN where not logged)."""
    return np.stack([_column(run, c) for c in CHANNELS6], axis=-1)


def fins(run: Run) -> np.ndarray:
    """(n, 2) the logged rudder and stern-plane angles (rad)."""
    return np.stack([run.rudder, run.planes], axis=-1)


def _logged_or(value, fallback):
    return fallback if value is None else np.where(np.isfinite(value), value, fallback)


def start_states(run: Run, ground_uv, current) -> np.ndarray:
    """Start states (n, 12) at every sample: the velocity over ground (`ground_uv`, the
    horizontal (u, v) of `_fit._ground_velocity`, and the logged w, else the depth's rate
    turned into the body frame) less the start current `current` (cx, cy) in the body
    frame (the heading's rotation), the logged rates (else the angles' derivatives), the
    logged position and attitude (roll 0 where not logged)."""
    t = run.t
    phi = _logged_or(run.phi, np.zeros_like(t))
    theta, psi = run.theta, run.psi
    u, v = ground_uv
    w = _logged_or(run.w, (np.gradient(run.z, t) + np.sin(theta) * u) / np.cos(theta))
    c, s = np.cos(psi), np.sin(psi)
    uc, vc = current[0] * c + current[1] * s, -current[0] * s + current[1] * c
    rates = [_logged_or(getattr(run, k), np.gradient(a, t)) for k, a in (("p", phi), ("q", theta), ("r", psi))]
    return np.stack([u - uc, v - vc, w, *rates, run.x, run.y, run.z, phi, theta, psi], axis=-1)


def fixed_current(current):
    """A 6-DOF fit's known current: None, a steady `Current` or a `Current3D`
    (`as_current3`'s rule)."""
    return as_current3(current)


def model_of(setup, totals):
    """The `Model6` of the setup's vehicle with the fitted `totals` (by `setup.fit`), at
    the setup's thrust."""
    from ._fit import with_totals

    return compile_model6(with_totals(setup.vehicle, setup.fit, totals), setup.thrust)


def _current(setup, current_xy):
    """The current the 6-DOF model integrates in: the fitted (cx, cy) (`_fit._FittedCurrent`,
    the 3-DOF fit's representation), or the fixed one given (`Current3D`, `Current` or calm
    water)."""
    from ._fit import _FittedCurrent

    if current_xy is not None:
        return _FittedCurrent(cx=current_xy[0], cy=current_xy[1])
    return as_current3(setup.current)


def _interval_field(model, current, ta, tb, da, db):
    """The 6-DOF vector field with the rudder and the planes linear from `da` (2,) at `ta`
    to `db` at `tb` (the logged inputs between two samples)."""
    slope = (db - da) / (tb - ta)
    field = SixDofField(model, current, lambda t, y: da[0] + slope[0] * (t - ta),
                        lambda t, y: da[1] + slope[1] * (t - ta))
    return lambda t, y: field(t, y)


def _measure(ys, ts, current, bias):
    """The measurements (..., 12) in `CHANNELS6` order predicted from 12-states (..., 12)
    at times `ts` (...): the body-frame velocity over ground is the relative one plus
    R^T V_c (docs/sixdof.md, "Current in 3-D"), R the rotation of the kinematics S10
    (`remus_jax._sixdof._field._kinematics`, the one writing of it): component i of R^T V_c
    is (R e_i) . V_c, R e_i the earth-frame rate of a unit body velocity in calm water."""
    u, v, w, p, q, r, x, y, z, phi, theta, psi = (ys[..., i] for i in range(N_STATES))
    cN, cE, cD = earth_velocity3(current, ts)
    trig = _sincos(phi, theta, psi)
    one, zero = jnp.ones_like(u), jnp.zeros_like(u)

    def body(i):  # (R e_i) . V_c
        nu = tuple(one if j == i else zero for j in range(3)) + (zero, zero, zero)
        e = _kinematics(nu, trig, None, ts)[:3]
        return e[0] * cN + e[1] * cE + e[2] * cD

    uc, vc, wc = (body(i) for i in range(3))
    return jnp.stack([x, y, z, phi, theta, psi + bias, u + uc, v + vc, w + wc, p, q, r], axis=-1)


def segment_terms(setup, data, g, dz, ts, dr, z, w, s0, end):
    """`_fit._segment_terms` of a 6-DOF fit: one segment integrated from its state with
    the logged rudder and planes `dr` (W, 2), its weighted residuals (W * 12,) and end
    state (12,), and its predicted measurements (W, 12) and integration status."""
    from ._fit import _fixed_segment, _identified

    coeffs, current_xy, bias = _identified(g, setup, data)
    current = _current(setup, current_xy)
    model = model_of(setup, coeffs)
    ys, status = _fixed_segment(setup.substeps, model, current, s0 + data.state_noise * dz, ts, dr, _interval_field)
    pred = _measure(ys, ts, current, bias)
    return (((pred - z) * w).reshape(-1), ys[end]), (pred, status)
