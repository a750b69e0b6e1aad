"""The stern-plane design and the whole tail (remus_jax.sixdof.optimise_planes,
optimise_tail; docs/sixdof.md, "Stern-plane design") against the independent scipy
calculation (tests/sixdof_reference.py: `minimal_plane_change` and `max_plane_margin`,
SLSQP on finite-difference Jacobians and numpy eigenvalues): the optimum, the active
constraint, a batch of margins from none to beyond reach (its infeasible problem's max
margin against the reference's), a nominal that already has the margin, bad input, and the
whole tail (`minimal_tail_change`, `max_tail_margin`): a design and a margin beyond reach.
One grid (4 speeds from 0.5 to 2 m/s) and one batch shape throughout: every problem here
runs the same compiled programs."""

import numpy as np
import pytest

import remus_jax as rj
from remus_jax import sixdof as s6

import sixdof_reference as ref

GRID = dict(max_speed=2.0, min_speed=0.5, n_speeds=4)
SPEEDS = np.linspace(0.5, 2.0, 4)
# SLSQP stops where the objective changes by less than ftol = 1e-12 between iterations:
# along the active constraint the objective is quadratic about the optimum, so its scales
# are good to about sqrt(1e-12) = 1e-6 (its gradients are differences of step 1e-6 of a
# constraint good to 1e-8: smaller). Ours are Newton's (1e-10). Compared at 1e-5.
SCALE_TOL = 1e-5
# The objective's error is second order in the scales' along the constraint: 1e-10, and
# first order across it (the constraint's 1e-8): compared at 1e-7 relative.
OBJECTIVE_RTOL = 1e-7
# The reference's eigenvalues come from a finite-difference Jacobian (step 1e-4 of a trim
# good to 1e-12): good to about 1e-7 of its largest entry; compared at 1e-6 1/s.
EIG_TOL = 1e-6
# The batch: the reference's bounds (0.2, 10) on both scales.
WIDE = dict(area_bounds=(0.2, 10.0), arm_bounds=(0.2, 10.0))
MARGINS = [0.0, 0.05, 0.1, 0.5, 5.0]


@pytest.fixture(scope="module")
def neutral():
    return rj.preset("cfd", dof=6, neutral=True)


@pytest.fixture(scope="module")
def p_neutral():
    return ref.params("cfd", neutral=True)


def test_minimal_plane_change_against_slsqp(neutral, p_neutral):
    reference = ref.minimal_plane_change(p_neutral, 0.05, 2.0, U_min=0.5, n=4)
    r = s6.optimise_planes(neutral, 0.05, **GRID)
    assert reference["success"]
    np.testing.assert_allclose([float(r.area_scale), float(r.arm_scale)], [reference["area"], reference["arm"]],
                               rtol=0, atol=SCALE_TOL)
    assert (round(reference["area"], 4), round(reference["arm"], 4)) == (1.2009, 1.235)
    np.testing.assert_allclose(float(r.objective), reference["objective"], rtol=OBJECTIVE_RTOL)
    assert rj.Status(int(r.status)) == rj.Status.success and bool(r.feasible)
    d = r.to_dict()
    assert d["status"] == "success" and d["max_margin"] != d["max_margin"]  # NaN: no max-margin solve needed
    # The margin binds at the top speed only; the largest real parts, recomputed from the
    # eigenvalues, are the reference's.
    np.testing.assert_allclose(d["max_real"], reference["max_real"], rtol=0, atol=EIG_TOL)
    assert d["active"] == [False, False, False, True]
    assert abs(float(r.margin_achieved) - 0.05) < 1e-9 and float(r.margin_achieved) >= 0.05 - 1e-12
    q = ref.scale_stern_planes(p_neutral, float(r.area_scale), float(r.arm_scale))
    assert ref.heave_pitch_max_real(q, 2.0) <= -0.05 + 1e-7
    assert float(r.area) == pytest.approx(float(neutral.planes.area) * float(r.area_scale), rel=1e-14)


def test_a_batch_of_margins_against_slsqp_and_the_max_margin(neutral, p_neutral):
    # Five margins for the neutral vehicle, and planes a little beyond the least change for
    # 0.05 (area x1.2009, arm x1.2350) that already have that margin.
    big = s6.scale_planes(neutral, 1.25, 1.28)
    r = s6.optimise_planes(rj.stack_vehicles([neutral] * len(MARGINS) + [big]), np.array(MARGINS + [0.05]),
                           **GRID, **WIDE)
    d = r.to_dict()
    assert d["status"][:3] == ["success"] * 3 and d["status"][4] == "infeasible"
    # The largest margin within the bounds, by the reference (SLSQP from the nominal planes;
    # from (4, 4), its other default start, it reaches the same maximum to 2e-7 1/s, below
    # EIG_TOL, in as long again: docs/performance.md, "Test files made cheaper without
    # changing their claims").
    top = ref.max_plane_margin(p_neutral, 2.0, U_min=0.5, n=4, bounds=WIDE["area_bounds"], starts=((1.0, 1.0),))
    for i, m in enumerate(MARGINS):
        reference = ref.minimal_plane_change(p_neutral, m, 2.0, U_min=0.5, n=4)
        if d["status"][i] == "success":
            # A design: it has the margin by the reference's own eigenvalues, and where SLSQP
            # finds one, it is SLSQP's.
            assert d["margin_achieved"][i] >= m - 1e-9 and d["feasible"][i]
            q = ref.scale_stern_planes(p_neutral, d["area_scale"][i], d["arm_scale"][i])
            assert max(ref.heave_pitch_max_real(q, U) for U in SPEEDS) <= -m + EIG_TOL
            if reference["success"]:
                np.testing.assert_allclose([d["area_scale"][i], d["arm_scale"][i]],
                                           [reference["area"], reference["arm"]], rtol=0, atol=SCALE_TOL,
                                           err_msg=f"margin {m}")
                np.testing.assert_allclose(d["objective"][i], reference["objective"], rtol=OBJECTIVE_RTOL)
        else:
            # No design, shown: SLSQP finds none either, and the max margin (ours, at the
            # planes returned) is the reference's, below the margin asked.
            assert d["status"][i] == "infeasible" and not reference["success"], m
            assert not d["feasible"][i] and np.isfinite(d["area_scale"][i])
            np.testing.assert_allclose(d["max_margin"][i], top["max_margin"], rtol=0, atol=EIG_TOL)
            np.testing.assert_allclose(d["max_margin"][i], d["margin_achieved"][i], rtol=0, atol=1e-9)
            assert d["max_margin"][i] < m and top["max_margin"] < m
    # The larger planes already have the margin: no change.
    assert d["status"][-1] == "success"
    assert (d["area_scale"][-1], d["arm_scale"][-1]) == (1.0, 1.0) and d["objective"][-1] == 0.0
    assert d["margin_achieved"][-1] >= 0.05


@pytest.mark.parametrize("kwargs, field", [
    (dict(margin=-0.1), "margin"),
    (dict(max_speed=0.4), "max_speed"),
    (dict(min_speed=0.0), "min_speed"),
    (dict(n_speeds=0), "n_speeds"),
    (dict(area_bounds=(2.0, 1.0)), "area_bounds"),
    (dict(hold_speed="yes"), "hold_speed"),
])
def test_bad_input_names_the_field(neutral, kwargs, field):
    args = dict(GRID, margin=0.05) | kwargs
    margin = args.pop("margin")
    with pytest.raises(rj.ParameterError) as e:
        s6.optimise_planes(neutral, margin, **args)
    assert e.value.field == field


def test_a_three_dof_vehicle_is_refused():
    with pytest.raises(rj.ParameterError) as e:
        s6.optimise_planes(rj.preset("cfd"), 0.05, **GRID)
    assert "vertical" in e.value.field or "planes" in e.value.field


def test_the_whole_tail_against_slsqp_and_its_max_margin(neutral):
    # Two problems in one batch: the rudders' margin 0.05 with the vertical margin 0.05 (a
    # design) and 5 1/s (beyond what the planes can reach within the bounds).
    t = s6.optimise_tail(rj.stack_vehicles([neutral, neutral]), 0.05, np.array([0.05, 5.0]), **GRID)
    d = t.to_dict()
    assert d["status"] == ["success", "infeasible"] and d["feasible"] == [True, False]
    assert d["shared_arm"] == [True, True] and d["rudder_arm_scale"] == d["plane_arm_scale"]
    ours = [d["rudder_area_scale"][0], d["plane_area_scale"][0], d["plane_arm_scale"][0]]
    reference = ref.minimal_tail_change(0.05, 0.05, 2.0, U_min=0.5, n=4)
    assert reference["success"]
    np.testing.assert_allclose(ours, reference["z"], rtol=0, atol=SCALE_TOL)
    np.testing.assert_allclose(d["objective"][0], reference["objective"], rtol=OBJECTIVE_RTOL)
    assert d["max_margin"][0] != d["max_margin"][0]  # NaN: a design verified, no max-margin solve
    # Recomputed independently: the horizontal margin by the 3-DOF library call and by the
    # reference's Eq. 12, the vertical by the reference's eigenvalues.
    v3 = rj.scale_rudder(rj.preset("cfd"), area_scale=d["rudder_area_scale"][0], arm_scale=d["rudder_arm_scale"][0])
    assert float(rj.stability_margin(v3)) >= 0.05 - 1e-9
    p = ref.params("cfd", neutral=True, rudder_area=ours[0], rudder_arm=ours[2])
    assert ref.horizontal_margin(p) >= 0.05 - 1e-9
    q = ref.scale_stern_planes(p, ours[1], ours[2])
    assert max(ref.heave_pitch_max_real(q, U) for U in SPEEDS) <= -0.05 + 1e-7
    # At least one of the margins binds (the least change sits on the constraints).
    assert abs(d["horizontal_margin_achieved"][0] - 0.05) < 1e-7 or abs(d["margin_achieved"][0] - 0.05) < 1e-7
    # No design for 5 1/s, shown: the largest vertical margin with the rudders' margin met
    # (ours, at the tail returned) is the reference's SLSQP maximum, far below 5.
    top = ref.max_tail_margin(0.05, 2.0, U_min=0.5, n=4, starts=((1.0, 1.0, 1.0),))
    assert top["success"] and top["max_margin"] < 5.0
    np.testing.assert_allclose(d["max_margin"][1], top["max_margin"], rtol=0, atol=EIG_TOL)
    np.testing.assert_allclose(d["max_margin"][1], d["margin_achieved"][1], rtol=0, atol=1e-9)
    z = [d["rudder_area_scale"][1], d["plane_area_scale"][1], d["plane_arm_scale"][1]]
    p = ref.params("cfd", neutral=True, rudder_area=z[0], rudder_arm=z[2], stern_area=z[1], stern_arm=z[2])
    assert ref.horizontal_margin(p) >= 0.05 - 1e-7
    np.testing.assert_allclose(-max(ref.heave_pitch_max_real(p, U) for U in SPEEDS), d["max_margin"][1], rtol=0,
                               atol=EIG_TOL)
