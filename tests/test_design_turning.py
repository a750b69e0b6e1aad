"""Design for stability and turning: the steady turning diameter at a rudder angle (and its
derivatives by the implicit function theorem) against scipy's fsolve on the independent
numpy model of Eq. 10; the turning-constrained design against scipy SLSQP on that model."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import remus_jax as rj
from reference import RUDDER, fin_jacobian, fin_rates, margin, scale_params, sway_yaw_matrix, totals

L = 1.33
FULL = math.radians(13.6)  # the REMUS rudder's maximum deflection (Prestero)


def _rudder(a, k):
    return dict(RUDDER, area=RUDDER["area"] * a, arm=RUDDER["arm"] * k)


def reference_turn(name, a, k, dr=FULL, U0=1.5):
    """The steady turn with the rudder at dr of the preset with the rudder scaled by (a, k):
    fsolve on Eq. 10 with the fin force (tests/reference.py), from a port turn (the side a
    positive rudder angle turns stern rudders to). Returns (state, diameter / L, stable)."""
    p, rud = scale_params(totals(name), a, k), _rudder(a, k)
    T = -p["Xuu"] * U0**2
    # full_output: fsolve's "no further improvement" at this xtol is success to rounding, checked next.
    nu = scipy.optimize.fsolve(lambda y: fin_rates(y, p, T, dr, rud), [0.6 * U0, 0.15 * U0, -0.25 * U0], xtol=1e-14,
                               full_output=True)[0]
    assert np.max(np.abs(fin_rates(nu, p, T, dr, rud))) < 1e-13 and nu[0] > 0 and nu[2] < 0
    stable = bool(np.all(np.linalg.eigvals(fin_jacobian(nu, p, T, dr, rud)).real < 0))
    return nu, 2 * math.hypot(nu[0], nu[1]) / abs(nu[2]) / L, stable


def reference_diameter(name, a, k, dr=FULL):
    return reference_turn(name, a, k, dr)[1]


# --------------------------------------------------------------------------------------
# The steady turn


@pytest.fixture(scope="module")
def turns(cfd):
    """One compiled call: the nominal CFD vehicle, the arm x2 and x2.2, the area x2, at full rudder."""
    designs = [(1.0, 1.0), (1.0, 2.0), (1.0, 2.2), (2.0, 1.0)]
    batch = rj.stack_vehicles([rj.scale_rudder(cfd, area_scale=a, arm_scale=k) for a, k in designs])
    return designs, rj.steady_turning_diameter(batch)


def test_steady_turn_matches_fsolve_on_the_independent_model(turns):
    designs, t = turns
    assert np.all(np.asarray(t.status) == 0)
    for i, (a, k) in enumerate(designs):
        nu, d, stable = reference_turn("cfd", a, k)
        assert stable
        np.testing.assert_allclose(np.asarray(t.state[i]), nu, rtol=1e-10, atol=1e-12)
        assert float(t.diameter_over_length[i]) == pytest.approx(d, rel=1e-10)
        assert float(t.diameter[i]) == pytest.approx(d * L, rel=1e-10)


def test_stability_costs_turning_more_by_the_arm_than_by_the_area(turns):
    # The issue: "about 3.4 L nominal, about 6 L with the rudders at twice the arm". With the
    # model of docs/theory.md the nominal 3.35 L holds; 6 L is the arm x2.2 (the stable design
    # of docs/manoeuvres.md, "Turning circle"), x2 gives 5.37 L. Doubling the area costs 0.9 L.
    _, t = turns
    d = np.asarray(t.diameter_over_length)
    assert d[0] == pytest.approx(3.35, abs=0.005)
    assert d[1] == pytest.approx(5.37, abs=0.005)
    assert d[2] == pytest.approx(6.01, abs=0.005)
    assert d[3] == pytest.approx(4.22, abs=0.005)


def test_the_turn_taken_is_the_one_with_the_rudder_where_three_coexist(cfd):
    # At 3 deg the nominal (straight-line-unstable) vehicle has three forward steady turns:
    # two to starboard (against the rudder: a saddle and a stable turn) and one to port.
    dr = math.radians(3.0)
    T = float(rj.thrust_for_speed(cfd, 1.5))
    forward = [e for e in rj.find_equilibria(cfd, T, rudder=dr) if e.u > 0]
    assert sorted(e.r < 0 for e in forward) == [False, False, True]
    port = [e for e in forward if e.r < 0][0]
    t = rj.steady_turning_diameter(cfd, dr, thrust=T)
    assert t.to_dict()["status"] == "success" and port.stable
    np.testing.assert_allclose(np.asarray(t.state), port.state, rtol=1e-10)
    # The mirror rudder gives the mirror turn, of the same diameter.
    m = rj.steady_turning_diameter(cfd, -dr, thrust=T)
    np.testing.assert_allclose(np.asarray(m.state), port.state * [1, -1, -1], rtol=1e-10)
    assert float(m.diameter) == pytest.approx(2 * port.turning_circle.radius, rel=1e-10)


def test_the_diameter_does_not_depend_on_the_thrust(cfd):
    T = float(rj.thrust_for_speed(cfd, 1.5))
    a, b = rj.steady_turning_diameter(cfd, thrust=T), rj.steady_turning_diameter(cfd, thrust=4 * T)
    assert float(b.diameter) == pytest.approx(float(a.diameter), rel=1e-12)
    np.testing.assert_allclose(np.asarray(b.state), 2 * np.asarray(a.state), rtol=1e-12)


def test_diameter_gradient_matches_finite_differences_and_fsolve(cfd):
    def diameter(x):
        v = rj.scale_rudder(cfd, area_scale=x[0], arm_scale=x[1])
        return rj.steady_turning_diameter(v).diameter_over_length

    x = jnp.array([1.3, 1.6])
    g = np.asarray(jax.grad(diameter)(x))
    h = 1e-5
    fd = [(float(diameter(x + h * e)) - float(diameter(x - h * e))) / (2 * h) for e in jnp.eye(2)]
    ref = [(reference_diameter("cfd", 1.3 + h, 1.6) - reference_diameter("cfd", 1.3 - h, 1.6)) / (2 * h),
           (reference_diameter("cfd", 1.3, 1.6 + h) - reference_diameter("cfd", 1.3, 1.6 - h)) / (2 * h)]
    np.testing.assert_allclose(g, fd, rtol=1e-7)
    np.testing.assert_allclose(g, ref, rtol=1e-7)
    assert g[0] > 0 and g[1] > g[0]  # either factor widens the turn, the arm the more


def test_a_rudder_without_authority_is_reported_not_raised(cfd):
    t = rj.steady_turning_diameter(rj.stack_vehicles([cfd, rj.scale_rudder(cfd, area_scale=0.0)]))
    assert [rj.Status(s) for s in np.asarray(t.status)] == [rj.Status.success, rj.Status.not_with_rudder]
    assert not np.any(np.isnan(np.asarray(t.diameter)))


@pytest.mark.parametrize("rudder, rule", [(0.0, "nonzero"), (0.3, "maximum deflection"),
                                          (float("nan"), "finite"), (13.6, "maximum deflection")])
def test_bad_rudder_angles_are_refused(cfd, rudder, rule):
    with pytest.raises(rj.ParameterError, match=rule) as e:
        rj.steady_turning_diameter(cfd, rudder)
    assert e.value.field == "rudder"


# --------------------------------------------------------------------------------------
# The turning-constrained design against SLSQP


def _central(fun, x, h=1e-6):
    return np.array([(fun(x + h * e) - fun(x - h * e)) / (2 * h) for e in np.eye(2)]).T


def _slsqp(names, m, D, dr=FULL, bounds=((0.25, 4.0), (0.25, 4.0))):
    """scipy SLSQP on the numpy model: the margin's shifted Routh-Hurwitz pair and
    D - diameter (fsolve) for every vehicle, Jacobians by central differences."""

    def cons(x):
        out = []
        for name in names:
            J = sway_yaw_matrix(scale_params(totals(name), x[0], x[1]))
            t, d = np.trace(J), np.linalg.det(J)
            out += [-(t + 2 * m), d + m * t + m * m, D - reference_diameter(name, x[0], x[1], dr)]
        return np.array(out)

    res = scipy.optimize.minimize(
        lambda x: (x[0] - 1) ** 2 + (x[1] - 1) ** 2, [1.0, 1.0], jac=lambda x: 2 * (x - 1), method="SLSQP",
        bounds=bounds, constraints=[{"type": "ineq", "fun": cons, "jac": lambda x: _central(cons, x)}],
        options=dict(ftol=1e-14, maxiter=500))
    assert res.success, res.message
    return res.x


# (margin, D, rudder): the diameter active with the margin, inactive (D = 5 L at full rudder:
# the margin-only design turns in 4.65 L), and at 10 deg of rudder (where it turns in 5.31 L).
_CASES = [(0.0, 4.5, FULL), (0.05, 4.5, FULL), (0.2, 4.5, FULL), (0.05, 4.0, FULL), (0.05, 5.0, FULL),
          (0.05, 5.0, math.radians(10.0))]


@pytest.fixture(scope="module")
def grid(cfd):
    """The cases as one batch of problems of one vehicle (arrays of margins, diameters, rudders)."""
    m, D, dr = (np.array(c) for c in zip(*_CASES))
    return rj.optimise_rudder(cfd, m, max_turning_diameter=D, turning_rudder=dr)


@pytest.mark.parametrize("i", range(len(_CASES)))
def test_turning_constrained_design_matches_slsqp(grid, i):
    m, D, dr = _CASES[i]
    x = np.array([float(grid.area_scale[i]), float(grid.arm_scale[i])])
    np.testing.assert_allclose(x, _slsqp(["cfd"], m, D, dr), atol=1e-6)
    assert bool(grid.converged[i]) and int(grid.method[i]) == 0  # the Newton design, verified
    # The returned design's margin and diameter, recomputed, against the independent model.
    assert float(grid.margin_achieved[i]) == pytest.approx(margin(scale_params(totals("cfd"), *x)), abs=1e-10)
    assert float(grid.turning_diameter[i]) == pytest.approx(reference_diameter("cfd", *x, dr), rel=1e-9)
    assert float(grid.turning_diameter[i]) <= D and float(grid.margin_achieved[i]) >= m


def test_active_constraints_say_what_binds(grid):
    names = [[c for c, a in zip(rj.tables.DESIGN_CONSTRAINTS, row) if a] for row in np.asarray(grid.active)]
    assert names[:4] + names[5:] == [["margin", "turning_diameter"]] * 5
    assert names[4] == ["margin"]  # D = 5 L: the margin-only design turns in 4.65 L
    one = rj.optimise_rudder(rj.preset("cfd"), 0.05, max_turning_diameter=4.5).to_dict()
    assert one["active_constraints"] == ["margin", "turning_diameter"] and one["violated_constraints"] == []
    assert one["turning_diameter"] == pytest.approx(4.5, abs=1e-9) and one["max_turning_diameter"] == 4.5
    assert one["turning_rudder_deg"] == pytest.approx(13.6)


def test_the_turning_constraint_trades_arm_for_area(grid):
    # At margin 0.05 the stability-only design (area x1.41, arm x1.41; the D = 5 L case, where
    # the diameter is not active) turns in 4.65 L; asked for 4.5 L the design moves from the
    # arm to the area, and for 4 L further still.
    free = (float(grid.area_scale[4]), float(grid.arm_scale[4]))
    np.testing.assert_allclose(free, _slsqp(["cfd"], 0.05, 1e3), atol=1e-6)  # the margin alone
    assert float(grid.turning_diameter[4]) == pytest.approx(4.6487, abs=1e-4)
    assert float(grid.arm_scale[1]) < free[1] < free[0] < float(grid.area_scale[1])
    assert float(grid.arm_scale[3]) < 1.0 < 2.5 < float(grid.area_scale[3])


def test_augmented_lagrangian_agrees_with_the_newton_designs(grid, cfd):
    m, D, dr = (np.array(c) for c in zip(*_CASES))
    al = rj.optimise_rudder(cfd, m, max_turning_diameter=D, turning_rudder=dr, solver=rj.AugmentedLagrangian())
    assert np.all(np.asarray(al.method) == 1) and np.all(np.asarray(al.converged))
    np.testing.assert_allclose(np.asarray(al.area_scale), np.asarray(grid.area_scale), atol=1e-8)
    np.testing.assert_allclose(np.asarray(al.arm_scale), np.asarray(grid.arm_scale), atol=1e-8)


def test_robust_turning_design_matches_slsqp_over_both_presets(cfd, prestero):
    r = rj.optimise_rudder(rj.stack_vehicles([cfd, prestero]), 0.05, max_turning_diameter=4.5, robust=True)
    x = np.array([float(r.area_scale), float(r.arm_scale)])
    np.testing.assert_allclose(x, _slsqp(["cfd", "prestero"], 0.05, 4.5), atol=1e-6)
    worst = max(reference_diameter(n, *x) for n in ("cfd", "prestero"))
    assert bool(r.feasible) and float(r.turning_diameter) == pytest.approx(worst, rel=1e-9) and worst <= 4.5
    assert min(margin(scale_params(totals(n), *x)) for n in ("cfd", "prestero")) >= 0.05


def test_a_boom_bound_with_the_turning_constraint_is_reported(cfd):
    # The rudders on the hull (no extension): the arm at most tail / xfin = 1.127. At margin
    # 0.2 within 4.5 L the design wants the arm at 1.17: the bound holds it at 1.127, the
    # area makes up the margin, and the turn is then 4.45 L, within the limit.
    d = rj.optimise_rudder(cfd, 0.2, max_turning_diameter=4.5, max_boom=0.0).to_dict()
    upper = rj.tables.REMUS_TAIL / RUDDER["arm"]
    assert d["arm_scale_upper"] == pytest.approx(upper, rel=1e-14) and d["max_boom"] == 0.0
    assert d["arm_scale"] == pytest.approx(upper, abs=1e-9) and d["aft_of_tail"] == pytest.approx(0.0, abs=1e-9)
    assert d["active_constraints"] == ["margin", "arm_upper"] and d["converged"]
    assert d["turning_diameter"] == pytest.approx(reference_diameter("cfd", d["area_scale"], d["arm_scale"]), rel=1e-9)
    assert d["turning_diameter"] < 4.5
    ref = _slsqp(["cfd"], 0.2, 4.5, bounds=((0.25, 4.0), (0.25, upper)))
    np.testing.assert_allclose([d["area_scale"], d["arm_scale"]], ref, atol=1e-6)


# --------------------------------------------------------------------------------------
# Infeasible problems


def test_margin_0p3_within_3_body_lengths_is_infeasible(cfd):
    r = rj.optimise_rudder(cfd, 0.3, max_turning_diameter=3.0)
    d = r.to_dict()
    assert not d["feasible"] and not d["converged"] and d["method"] == "max_margin"
    assert d["violated_constraints"] == ["margin"]  # it turns within 3 L, but cannot have the margin
    x = (d["area_scale"], d["arm_scale"])
    assert reference_diameter("cfd", *x) <= 3.0 * (1 + 1e-9)
    assert d["margin_achieved"] == pytest.approx(margin(scale_params(totals("cfd"), *x)), abs=1e-10)
    # No grid design that turns within 3 L has a larger margin (an independent search).
    best = max(margin(scale_params(totals("cfd"), a, k)) for a in np.linspace(0.25, 4.0, 16)
               for k in np.linspace(0.25, 4.0, 16) if reference_diameter("cfd", a, k) <= 3.0)
    assert d["margin_achieved"] >= best - 1e-12


def test_a_diameter_no_design_reaches_gives_the_tightest_turn(cfd):
    r = rj.optimise_rudder(cfd, 0.05, max_turning_diameter=2.0).to_dict()
    assert not r["feasible"] and set(r["violated_constraints"]) == {"margin", "turning_diameter"}
    tightest = min(reference_diameter("cfd", a, k) for a in np.linspace(0.25, 4.0, 16)
                   for k in np.linspace(0.25, 4.0, 16))
    assert 2.0 < r["turning_diameter"] <= tightest + 1e-12


@pytest.mark.parametrize(
    "kwargs, field, rule",
    [
        (dict(max_turning_diameter=0.0), "max_turning_diameter", "> 0"),
        (dict(max_turning_diameter=-1.0), "max_turning_diameter", "> 0"),
        (dict(max_turning_diameter=float("nan")), "max_turning_diameter", "finite"),
        (dict(max_turning_diameter="wide"), "max_turning_diameter", "number"),
        (dict(max_turning_diameter=4.0, turning_rudder=0.0), "turning_rudder", "> 0"),
        (dict(max_turning_diameter=4.0, turning_rudder=-0.1), "turning_rudder", "> 0"),
        (dict(max_turning_diameter=4.0, turning_rudder=13.6), "turning_rudder", "rad, not degrees"),
        (dict(max_turning_diameter=[[4.0, 5.0]]), "max_turning_diameter", "one number"),
    ],
)
def test_bad_turning_input_is_refused(cfd, kwargs, field, rule):
    with pytest.raises(rj.ParameterError, match=rule) as e:
        rj.optimise_rudder(cfd, 0.05, **kwargs)
    assert e.value.field == field


def test_a_batch_refuses_arrays_of_different_lengths(cfd):
    with pytest.raises(rj.ParameterError, match="agree on the number of problems"):
        rj.optimise_rudder(cfd, [0.0, 0.1], max_turning_diameter=[4.0, 4.5, 5.0])
