"""One call that gathers the stability analysis of a vehicle: what `remus-jax analyse` prints."""


import math
from typing import ClassVar

import equinox as eqx
import jax
import numpy as np

from . import _aot
from ._current import Current
from ._validate import check_single, check_steady_current
from ._equilibria import Equilibrium, find_equilibria
from ._model import compile_checked
from ._results import Record, complex_pairs, derived, result_field
from ._stability import criteria_of, eigenvalues, jacobian_x0
from ._vehicle import Vehicle

__all__ = ["Analysis", "analyse"]


class Analysis(Record):
    """The stability analysis of one vehicle at one thrust (see `analyse`).

    `U0` (m/s) and `thrust` (N) of x0; `x0_eigenvalues` of Eq. 14 (1/s); `criteria`
    the two quantities of Eq. 15; `equilibria` every equilibrium found (x0 included);
    `current` the current the vehicle runs in (or None); the rudder geometry:
    `rudder_area` (m^2), `rudder_arm` (m), `tail` (m, the hull's tail, `Hull.tail`).
    """

    _DERIVED: ClassVar[tuple] = ("turning_radius", derived("rudder/aft_of_tail", lambda a: a.aft_of_tail),
                                 derived("current", lambda a: a._current_effects(), optional=True))
    _ORDER: ClassVar[tuple] = ("U0", "thrust", "x0_eigenvalues", "straight_line_stable", "criteria", "equilibria",
                               "turning_radius", "rudder", "current")

    U0: float
    thrust: float
    x0_eigenvalues: tuple[complex, ...] = result_field(("x0_eigenvalues", complex_pairs))
    straight_line_stable: bool
    G_plus_J: float = result_field("criteria/G_plus_J")
    GJ_minus_HI: float = result_field("criteria/GJ_minus_HI")
    equilibria: tuple[Equilibrium, ...]
    current: Current | None = result_field(None)
    rudder_area: float = result_field("rudder/area")
    rudder_arm: float = result_field("rudder/arm")
    tail: float = result_field("rudder/tail")

    @property
    def aft_of_tail(self) -> float:
        """How far aft of the tail the rudders sit (m, `tail - rudder_arm`); > 0 means on
        an extension beyond the hull."""
        return self.tail - self.rudder_arm

    @property
    def stable_turns(self) -> tuple[Equilibrium, ...]:
        return tuple(e for e in self.equilibria if e.stable and e.turning_circle is not None)

    @property
    def turning_radius(self) -> float | None:
        """Radius (m) of the stable turning circles (the mirror pair shares it), or None."""
        radii = [e.turning_circle.radius for e in self.stable_turns]
        return float(np.mean(radii)) if radii else None

    def _current_effects(self) -> dict | None:
        """What the current does to the paths (`to_dict`'s "current"), None without one."""
        if self.current is None:
            return None
        uc = float(self.current.speed)
        beta = float(self.current.direction)
        cur = {"speed": uc, "direction_deg": math.degrees(beta)}
        # Steady uniform current (Eq. 18): each stable turning circle drifts with the
        # water, by Uc times its period per turn.
        cur["drift_per_turn"] = [uc * e.turning_circle.period for e in self.stable_turns]
        if self.straight_line_stable:
            # Heading psi = 0: ground-referenced body velocity (U0 + Uc cos beta_c, Uc sin beta_c).
            u = self.U0 + uc * math.cos(beta)
            v = uc * math.sin(beta)
            cur["straight_run_at_heading_0"] = {
                "ground_speed": math.hypot(u, v),
                "crab_angle_deg": math.degrees(math.atan2(v, u)),
            }
        return cur


@eqx.filter_jit
def _x0_verdict(model):
    # Eq. 14's eigenvalues and Eq. 15 in one compiled program (not one per operation), as
    # a tuple of arrays (what an exported program returns: remus_jax._aot).
    crit = criteria_of(model.coefficients)
    return eigenvalues(jacobian_x0(model)), crit.G_plus_J, crit.GJ_minus_HI, crit.stable


def analyse(vehicle: Vehicle, thrust, *, current: Current | None = None, starts=None) -> Analysis:
    """The stability analysis of `vehicle` at `thrust` (N): Eq. 13-15, the equilibria and Eq. 17.

    The relative dynamics do not depend on a steady uniform current, so `current` only
    adds its consequences for the path (drift per turn, crab angle).

    **Arguments:** `vehicle` a single vehicle; `thrust` T (N); `current` a steady
    `Current` or None; `starts` the equilibrium search's starts (`find_equilibria`).

    **Returns:** an `Analysis` (`to_dict()` gives what `remus-jax analyse --json` prints,
    less the command's own keys).
    """
    check_single(vehicle, "analyse")
    check_steady_current(current)
    model = compile_checked(vehicle, thrust)
    ev, G_plus_J, GJ_minus_HI, stable = jax.device_get(_aot.call("x0_verdict", _x0_verdict, model))
    ev = tuple(sorted((complex(e) for e in ev), key=lambda e: (-e.real, -e.imag)))
    return Analysis(
        U0=float(model.U0),
        thrust=float(model.thrust),
        x0_eigenvalues=ev,
        straight_line_stable=bool(stable),
        G_plus_J=float(G_plus_J),
        GJ_minus_HI=float(GJ_minus_HI),
        equilibria=tuple(find_equilibria(model, starts=starts)),
        current=current,
        rudder_area=float(vehicle.rudder.area),
        rudder_arm=float(vehicle.rudder.arm),
        tail=float(vehicle.hull.tail),
    )
