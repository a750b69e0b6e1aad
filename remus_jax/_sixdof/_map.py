"""The vertical stability map: the heave-pitch margin at the level trim over a grid of
speeds and stern-plane scales, in one vmapped program (docs/sixdof.md, "Linearisation and
vertical stability", "Figures").

Each cell is what `hopf_speed` and `critical_speed_vs_scale` bracket their crossings on:
the trim at speed U with the thrust -Xu|u| U^2 (or the speed held), the planes'
deflection unlimited, the vehicle's stern planes scaled (`scaled_planes`), and the
smallest Routh-Hurwitz term of the heave-pitch block there (`heave_pitch_margin`, the one
writing of the margin). Its zero contour is the Hopf curve.
"""

from __future__ import annotations

from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._results import Record, result_field
from .._status import Status
from .._validate import check, check_single, number_array
from .._vehicle import Vehicle
from ._model import check_six_dof
from ._stability import _model_at, _modes_one, heave_pitch_margin, scaled_planes

__all__ = ["VerticalStabilityMap", "vertical_stability_map"]


class VerticalStabilityMap(Record):
    """The heave-pitch margin over speeds x stern-plane scales (`vertical_stability_map`;
    docs/sixdof.md, "Figures"), numpy arrays.

    **Arguments** (its fields): `speeds` (m,) U (m/s); `area_scales`, `arm_scales` (n,)
    the pairs of factors on the planes' area and arm; `margin` (n, m) the smallest
    Routh-Hurwitz term min(a2, a0, a2 a1 - a0) of the heave-pitch cubic at the level trim
    (> 0: stable; row i the scales i, column j the speed j; NaN where no trim converged);
    `status` (n, m) the trim's `remus_jax.Status` code (`not_converged` where there is no
    level trim, whatever the deflection). `stable` is margin > 0.
    """

    speeds: Any
    area_scales: Any
    arm_scales: Any
    margin: Any
    status: Any = result_field(status=True)

    _DERIVED = ("stable",)

    @property
    def stable(self):
        """Whether the heave-pitch block is stable at each cell (margin > 0; False where NaN)."""
        return np.asarray(self.margin) > 0


def _cell(vehicle: Vehicle, U, area, arm, hold: bool):
    """The margin and the trim's status of one cell: the planes scaled, the trim at U."""
    full, status, J = _modes_one(_model_at(scaled_planes(vehicle, area, arm), U), U, jnp.inf, hold)
    return jnp.where(status == Status.success, heave_pitch_margin(J), jnp.nan), status


@eqx.filter_jit
def _map_program(vehicle: Vehicle, speeds, area, arm, hold: bool):
    over_speeds = jax.vmap(lambda U, a, k: _cell(vehicle, U, a, k, hold), in_axes=(0, None, None))
    return jax.vmap(over_speeds, in_axes=(None, 0, 0))(speeds, area, arm)


def _vector(field: str, value, rule: str, ok) -> np.ndarray:
    """A number or a 1-D array of them, finite, `ok` throughout, as a float (n,) array."""
    check(field, value, rule, ok)
    a = np.atleast_1d(number_array(field, value))
    if a.ndim != 1 or a.dtype.kind == "c":
        raise ParameterError(field, rule + ", a number or a 1-D array", np.shape(value))
    return a


def vertical_stability_map(vehicle: Vehicle, speeds, area_scales, arm_scales=None, *,
                           hold_speed: bool = False) -> VerticalStabilityMap:
    """The heave-pitch margin at the level trim over a grid of speeds and stern-plane
    scales (docs/sixdof.md, "Linearisation and vertical stability", "Figures"), every cell
    in one vmapped, compiled program: at each speed U the thrust -Xu|u| U^2 (or the speed
    held, `hold_speed`), the planes' deflection unlimited (as `hopf_speed` and
    `critical_speed_vs_scale`, whose crossings are the map's zero contour), the planes
    scaled as `scale_planes` scales them.

    **Arguments:** `vehicle` a single 6-DOF vehicle; `speeds` (m,) U (m/s, > 0);
    `area_scales` (n,) factors on the planes' area (>= 0); `arm_scales` (n,) factors on
    their arm (> 0; default 1), paired with `area_scales`; `hold_speed` as `trim`.

    **Returns:** a `VerticalStabilityMap` with `margin` and `status` of shape (n, m).
    """
    check_six_dof(vehicle, "vertical_stability_map")
    check_single(vehicle, "vertical_stability_map")
    U = _vector("speeds", speeds, "must be > 0 (m/s)", lambda v: v > 0)
    a = _vector("area_scales", area_scales, "must be >= 0", lambda v: v >= 0)
    k = np.ones_like(a) if arm_scales is None else _vector("arm_scales", arm_scales, "must be > 0", lambda v: v > 0)
    if k.shape != a.shape:
        raise ParameterError("arm_scales", "must have the shape of area_scales", k.shape)
    if not isinstance(hold_speed, (bool, np.bool_)):
        raise ParameterError("hold_speed", "must be True or False", hold_speed)
    f64 = jnp.result_type(float)
    margin, status = _map_program(vehicle, jnp.asarray(U, f64), jnp.asarray(a, f64), jnp.asarray(k, f64),
                                  bool(hold_speed))
    return VerticalStabilityMap(speeds=U, area_scales=a, arm_scales=k, margin=np.asarray(margin),
                                status=np.asarray(status).astype(int))
