"""Numbers the docstrings state that no other test checks, checked here to the digits
they are stated to (half a unit in their last digit)."""

import numpy as np
import pytest

import remus_jax as rj
from remus_jax._stability import sway_yaw_eigenvalues


def test_the_default_autopilot_poles_are_those_the_controllers_module_states(cfd, cfd_thrust):
    # remus_jax/_control/_controllers.py (and docs/control.md, "Defaults"): the nominal CFD
    # vehicle has a sway-yaw eigenvalue of +1.70 /s at 1.5 m/s; under the default heading
    # autopilot its closed loop has eigenvalues about -3.8 +- 3.3j, -2.0 +- 1.9j, -0.10 /s.
    autopilot = rj.HeadingAutopilot()
    assert (float(autopilot.kp), float(autopilot.ki), float(autopilot.kd)) == (2.0, 0.2, 1.5)
    assert float(np.max(np.asarray(sway_yaw_eigenvalues(cfd, cfd_thrust)).real)) == pytest.approx(1.70, abs=0.005)
    ev = np.sort_complex(np.asarray(rj.closed_loop_eigenvalues(cfd, cfd_thrust, autopilot)))
    stated = np.array([-3.8 - 3.3j, -3.8 + 3.3j, -2.0 - 1.9j, -2.0 + 1.9j])
    assert ev.shape == (5,)
    np.testing.assert_allclose(ev[:4].real, stated.real, rtol=0, atol=0.05)
    np.testing.assert_allclose(ev[:4].imag, stated.imag, rtol=0, atol=0.05)
    assert ev[4].imag == 0 and ev[4].real == pytest.approx(-0.10, abs=0.005)


def test_from_totals_gives_back_the_totals_to_rounding(cfd):
    # remus_jax/_vehicle.py, `Vehicle.from_totals`: "the totals of the returned vehicle
    # equal `values` exactly (to rounding)". The hull share is one subtraction and the
    # total one addition, each rounded once: within 2 ulp of the larger of the value and
    # the rudder share; the fields without a rudder share are the values themselves.
    values = rj.tables.paper_table_values("cfd")
    rudder = rj.scale_rudder(cfd, area_scale=1.37, arm_scale=2.11).rudder
    v = rj.Vehicle.from_totals(rudder=rudder, **values)
    share = {k: float(s) for k, s in rudder.share().items()}
    totals = v.totals()
    assert set(share) < set(totals) < set(values)
    for k, total in totals.items():
        s = share.get(k, 0.0)
        bound = 2 * np.spacing(max(abs(values[k]), abs(s))) if s else 0.0
        assert abs(float(total) - values[k]) <= bound, k
    for k in set(values) - set(totals):  # the inertia fields: as given
        assert float(getattr(v.hull, k)) == values[k], k
