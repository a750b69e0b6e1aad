"""The trade-off front between straight-line stability and turning: the least rudder
change over a grid of margins (or of turning-diameter limits), for three design
families on the same grid, each family one vmapped batch (`optimise_rudder` of a grid).

## What is swept, and why that is the front

A design has three numbers a designer weighs: its margin (stability), its steady
turning diameter at full rudder (manoeuvrability) and its change from the nominal rudder
(cost). More margin and a smaller diameter pull against each other: the rudder's yaw
damping, which gives the margin, also resists the turn.

- **Margins swept** (`margins=`, the default way): each point is the least change that
  has the margin m (and, with `max_turning_diameter`, turns within it); its turning
  diameter is the outcome. Read along a family, margin against diameter is the price in
  turning of each step in stability when the rudder is changed as little as possible.
  For the minimal designs of the REMUS presets the diameter does not decrease as the
  margin increases (tested): a front, not a scatter.
- **Diameters swept** (`max_turning_diameters=`, at one `margin`): each point is the
  least change that has the margin and turns within the diameter D. As D shrinks the
  least change cannot decrease (a smaller D only removes designs), so change against D
  is the front of cost against turning at that margin; below the smallest diameter a
  family can reach at that margin the point is infeasible (`feasible` False, the design
  `optimise_rudder`'s answer to an infeasible problem).

## The families

`"area"` scales the rudder area only (the arm kept), `"arm"` the arm only (the paper's
kappa), `"combined"` both, with the measure `objective` (default
`remus_jax.objectives.Relative()`, (a - 1)^2 + (k - 1)^2). `change` is that one measure at every family's design, so the
colours of a figure compare like with like (for one free factor the least change is the
same design under any of the measures).

The front does not depend on the thrust: the margin is per body length travelled and the
diameter comes from the ratios v/u and r L/u (`remus_jax._turning`), so there is no
`thrust` argument.
"""


import math
from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._validate import check_scalar, check_single, number_array
from .._vehicle import Vehicle
from ._optimiser import AugmentedLagrangian, KKTNewton
from ._objective import AbstractObjective, Area, Arm, Relative, check_objective
from ._rudder import DesignResult, _prepare, optimise_rudder
from .._results import Record, derived, result_field

__all__ = ["FRONT_FAMILIES", "DesignFront", "design_front"]

#: The design families of a front: the area alone, the arm alone, both.
FRONT_FAMILIES = ("area", "arm", "combined")
_SWEPT = ("margin", "max_turning_diameter")
# The measures of the combined family (the single-factor families are "area" and "arm").
_COMBINED_OBJECTIVES = ("relative", "log", "weighted")
# What `DesignFront.to_dict` writes of each point, in this order.
_POINT_KEYS = ("margin", "max_turning_diameter", "area_scale", "arm_scale", "change", "margin_achieved",
               "turning_diameter", "turning_status", "feasible", "converged", "method", "active_constraints")


class DesignFront(Record):
    """The least-change designs of `design_front` on one grid, per family.

    `designs` one batched `DesignResult` per family (`families`, in that order), each
    with the grid's leading axis; `swept` "margin" or "max_turning_diameter" (which
    input is the grid); `objective` the name of the measure of `change`. The arrays below stack the
    families: shape (n_families, n_points).

    - `margin` (n,) the required margins; `max_turning_diameter` (n,) the diameter limits
      (body lengths; inf where the diameter was not constrained).
    - `area_scale`, `arm_scale`, `change` (the measure `objective` at each design),
      `margin_achieved` (recomputed from the eigenvalues), `turning_diameter` (steady, at
      `turning_rudder`, body lengths, recomputed; meaningful where `turning_status` is
      0), `feasible`, `converged`.
    """

    _DERIVED: ClassVar[tuple] = (
        derived("turning_rudder_deg", lambda f: math.degrees(float(np.reshape(np.asarray(f.turning_rudder), (-1,))[0]))),
        derived("families", lambda f: f._points()),
    )

    designs: tuple = result_field(None)
    change: Any = result_field(None)
    families: tuple = result_field(None, static=True)
    swept: str = eqx.field(static=True)
    objective: str = eqx.field(static=True)

    def family(self, name: str) -> DesignResult:
        """The batched `DesignResult` of family `name`."""
        if name not in self.families:
            raise ParameterError("name", f"must be one of this front's families {', '.join(self.families)}", name)
        return self.designs[self.families.index(name)]

    def _stack(self, field):
        return jnp.stack([getattr(d, field) for d in self.designs])

    margin = property(lambda self: self.designs[0].margin)
    max_turning_diameter = property(lambda self: self.designs[0].max_turning_diameter)
    turning_rudder = property(lambda self: self.designs[0].turning_rudder)
    area_scale = property(lambda self: self._stack("area_scale"))
    arm_scale = property(lambda self: self._stack("arm_scale"))
    margin_achieved = property(lambda self: self._stack("margin_achieved"))
    turning_diameter = property(lambda self: self._stack("turning_diameter"))
    turning_status = property(lambda self: self._stack("turning_status"))
    feasible = property(lambda self: self._stack("feasible"))
    converged = property(lambda self: self._stack("converged"))

    def _points(self) -> dict:
        """`to_dict`'s "families": per family, one entry per point, the keys of `_POINT_KEYS`
        as `DesignResult.to_dict` writes them (a diameter whose steady turn was not solved,
        or an unconstrained limit, null) and the front's `change`."""
        out = {}
        for name, d, change in zip(self.families, jax.device_get(self.designs), np.asarray(self.change)):
            points = []
            for i in range(change.shape[0]):
                p = dict(d[i].to_dict(), change=float(change[i]))
                points.append({k: p[k] for k in _POINT_KEYS})
            out[name] = points
        return out


def _grid(name, values):
    g = number_array(name, values)  # the shared check: text, bools and float32 are refused
    if g.ndim != 1 or g.size < 1:
        raise ParameterError(name, "must be a 1-D array of at least one number (the grid)", np.shape(g))
    if not np.all(np.isfinite(g)):
        raise ParameterError(name, "must be finite", g.tolist())
    return g


def design_front(vehicle: Vehicle, margins=None, *, max_turning_diameters=None, margin=None,
                 max_turning_diameter=None, turning_rudder=None, families=FRONT_FAMILIES,
                 objective: AbstractObjective = Relative(), area_bounds=(0.25, 4.0), arm_bounds=(0.25, 4.0),
                 max_boom=None, solver: KKTNewton | AugmentedLagrangian = KKTNewton()) -> DesignFront:
    """The trade-off front of stability against turning: the least rudder change at each
    point of a grid, for the area alone, the arm alone and both (the module docstring
    says what is swept and why it is a front). Each family is one
    `optimise_rudder` call over the grid (one vmapped, jitted call; the families
    share its compiled program).

    **Arguments:**

    - `vehicle`: one vehicle; its rudder is the nominal design.
    - `margins`: the grid of required margins (1-D, each >= 0); or
    - `max_turning_diameters`: the grid of steady-turning-diameter limits (body lengths,
      1-D, each > 0), with `margin` (one number >= 0; default 0) required at every point.
      Give exactly one of the two grids.
    - `max_turning_diameter`: with `margins`, one limit for every point (default: the
      diameter is only reported).
    - `turning_rudder` (rad): the rudder angle of the turn; default the maximum deflection.
    - `families`: a non-empty subset of `FRONT_FAMILIES` ("area", "arm", "combined").
    - `objective` (`remus_jax.objectives.Relative()`, `Log()` or `Weighted(w_area, w_arm)`):
      the measure of change of the combined family, and of `change` for every family.
    - `area_bounds`, `arm_bounds`, `max_boom`, `solver`: as for `optimise_rudder`.

    **Returns:** a `DesignFront`.
    """
    check_single(vehicle, "design_front")
    if (margins is None) == (max_turning_diameters is None):
        raise ParameterError("margins, max_turning_diameters", "give exactly one of the two grids")
    try:
        fams = tuple(families)
    except TypeError:
        raise ParameterError("families", f"must be a sequence of {', '.join(FRONT_FAMILIES)}", families) from None
    if not fams or len(set(fams)) != len(fams) or any(f not in FRONT_FAMILIES for f in fams):
        raise ParameterError("families", f"must be distinct names among {', '.join(FRONT_FAMILIES)}, at least one",
                             families)
    objective = check_objective(objective, _COMBINED_OBJECTIVES)  # the combined family's measure
    for name, value in (("margin", margin), ("max_turning_diameter", max_turning_diameter),
                        ("turning_rudder", turning_rudder)):
        if value is not None:
            check_scalar(name, value, "must be one number here (the other input is the grid)")
    if margins is not None:
        if margin is not None:
            raise ParameterError("margin", "is the grid `margins` here (margin goes with max_turning_diameters)")
        swept, grid = "margin", _grid("margins", margins)
        problem = dict(margin=grid, max_turning_diameter=max_turning_diameter)
    else:
        if max_turning_diameter is not None:
            raise ParameterError("max_turning_diameter", "is the grid `max_turning_diameters` here")
        swept, grid = "max_turning_diameter", _grid("max_turning_diameters", max_turning_diameters)
        problem = dict(margin=0.0 if margin is None else margin, max_turning_diameter=grid)
    # The problem, checked as optimise_rudder checks it (with the measure's fixed factors).
    _prepare(problem["margin"], objective, area_bounds, arm_bounds)
    common = dict(turning_rudder=turning_rudder, area_bounds=area_bounds, arm_bounds=arm_bounds, max_boom=max_boom,
                  solver=solver, **problem)
    designs = []
    for f in fams:
        family = {"area": Area(), "arm": Arm(), "combined": objective}[f]
        designs.append(optimise_rudder(vehicle, objective=family, **common))
    measure = jax.vmap(objective)
    change = jnp.stack([measure(jnp.stack([d.area_scale, d.arm_scale], axis=-1)) for d in designs])
    return DesignFront(designs=tuple(designs), change=change, families=fams, swept=swept, objective=objective.name)
