"""Rudder design: critical scales, eigenvalue gradients, the optimiser against scipy SLSQP."""

import math

import jax
import numpy as np
import pytest
import scipy.optimize
from hypothesis import given
from hypothesis import strategies as st

import remus_jax as rj
from remus_jax._stability import margin_constraints
from reference import RUDDER, margin, scaled_totals, sway_yaw_matrix


def _det_numpy(name, which, k):
    p = scaled_totals(name, k, 1.0) if which == "area" else scaled_totals(name, 1.0, k)
    return np.linalg.det(sway_yaw_matrix(p))


@pytest.mark.parametrize("name", ["cfd", "prestero"])
@pytest.mark.parametrize("which", ["arm", "area"])
def test_critical_factor_matches_brentq_on_independent_numpy(name, which):
    k = rj.critical_scale(rj.preset(name), which)
    ref = scipy.optimize.brentq(lambda x: _det_numpy(name, which, x), 1.0, 4.0, xtol=1e-14, rtol=1e-15)
    assert k == pytest.approx(ref, abs=1e-10)
    v = rj.scale_rudder(rj.preset(name), **{f"{which}_scale": k})
    crit = rj.stability_criteria(v)
    assert abs(float(crit.GJ_minus_HI)) < 1e-10
    assert float(crit.G_plus_J) < 0  # so the crossing is the stability boundary


def test_cfd_thresholds_are_a_little_under_the_papers_about_2(cfd):
    # docs/theory.md: near 1.94 for the arm and 1.97 for the area; the paper says "about 2".
    assert rj.critical_scale(cfd, "arm") == pytest.approx(1.9448, abs=1e-4)
    assert rj.critical_scale(cfd, "area") == pytest.approx(1.9655, abs=1e-4)


def test_critical_scale_is_none_without_a_crossing(cfd):
    assert rj.critical_scale(cfd, "arm", bounds=(0.5, 1.5)) is None


def test_eigenvalue_gradients_match_finite_differences_and_closed_form(cfd):
    T = float(rj.thrust_for_speed(cfd, 1.5))
    g = np.asarray(rj.eigenvalue_gradients(cfd, T))
    assert g.shape == (2, 2)
    U0, L = 1.5, 1.33

    def eig_numpy(area, arm):
        p = scaled_totals("cfd", area / RUDDER["area"], arm / RUDDER["arm"])
        ev = np.linalg.eigvals(sway_yaw_matrix(p, L)) * U0 / L
        return np.sort(ev.real)[::-1]  # real and distinct at the nominal rudder

    S, x = RUDDER["area"], RUDDER["arm"]
    hS, hx = 1e-7, 1e-6
    fd_S = (eig_numpy(S + hS, x) - eig_numpy(S - hS, x)) / (2 * hS)
    fd_x = (eig_numpy(S, x + hx) - eig_numpy(S, x - hx)) / (2 * hx)
    np.testing.assert_allclose(g[:, 0].real, fd_S, rtol=1e-6)
    np.testing.assert_allclose(g[:, 1].real, fd_x, rtol=1e-6)
    np.testing.assert_allclose(g.imag, 0, atol=1e-12)

    # Closed form of Eq. 15: lambda = U0 (t +- sqrt(t^2 - 4 d))/2, t = G + J, d = GJ - HI;
    # derivatives of t and d by the complex step on the numpy closed form (exact to rounding).
    def t_d(area, arm):
        p = scaled_totals("cfd", 1.0, 1.0)
        lift0, lift = 1030 * 3.12 * S, 1030 * 3.12 * area
        p["Yuv"] = p["Yuv"] + lift0 - lift
        p["Yur"] = p["Yur"] + lift0 * x - lift * arm
        p["Nuv"] = p["Nuv"] + lift0 * x - lift * arm
        p["Nur"] = p["Nur"] + lift0 * x**2 - lift * arm**2
        m, mxg = p["m"], p["a26"]
        m22, i66 = m + p["a22"], p["Izz"] + p["a66"]
        # Sway-yaw matrix /U0 from Eq. 10, inverted by hand (complex-step safe).
        det_m = m22 * i66 - mxg**2
        f11, f12 = p["Yuv"], p["Yur"] - (m + p["a11"])
        f21, f22 = p["Nuv"] - (p["a22"] - p["a11"]), p["Nur"] - mxg
        a11 = (i66 * f11 - mxg * f21) / det_m
        a12 = (i66 * f12 - mxg * f22) / det_m
        a21 = (-mxg * f11 + m22 * f21) / det_m
        a22 = (-mxg * f12 + m22 * f22) / det_m
        return a11 + a22, a11 * a22 - a12 * a21

    h = 1e-30
    t, d = (float(np.real(q)) for q in t_d(S, x))
    dt_S, dd_S = (np.imag(q) / h for q in t_d(S + 1j * h, x))
    dt_x, dd_x = (np.imag(q) / h for q in t_d(S, x + 1j * h))
    root = math.sqrt(t * t - 4 * d)
    for col, (dt, dd) in enumerate(((dt_S, dd_S), (dt_x, dd_x))):
        dplus = U0 * (dt + (t * dt - 2 * dd) / root) / 2
        dminus = U0 * (dt - (t * dt - 2 * dd) / root) / 2
        np.testing.assert_allclose(g[:, col].real, [dplus, dminus], rtol=1e-10)


@given(a=st.floats(0.2, 4.0), k=st.floats(0.2, 4.0), m=st.floats(0.0, 0.5))
def test_routh_hurwitz_constraints_are_exactly_the_margin(cfd, a, k, m):
    v = rj.scale_rudder(cfd, area_scale=a, arm_scale=k)
    c = np.asarray(_constraints(v, m))
    mar = float(_margin(v))
    assert mar == pytest.approx(margin(scaled_totals("cfd", a, k)), abs=1e-11)
    if abs(mar - m) > 1e-9:
        assert bool(np.all(c > 0)) == (mar > m)


_constraints = jax.jit(margin_constraints)
_margin = jax.jit(rj.stability_margin)


def _slsqp(names, m, objective="relative", bounds=((0.25, 4.0), (0.25, 4.0))):
    """Reference: scipy SLSQP on the independent numpy model, constraints for every vehicle."""

    def f(x):
        if objective == "log":
            return math.log(x[0]) ** 2 + math.log(x[1]) ** 2
        return (x[0] - 1) ** 2 + (x[1] - 1) ** 2

    def cons(x):
        out = []
        for name in names:
            J = sway_yaw_matrix(scaled_totals(name, x[0], x[1]))
            t, d = np.trace(J), np.linalg.det(J)
            out += [-(t + 2 * m), d + m * t + m * m]
        return np.array(out)

    res = scipy.optimize.minimize(
        f, [1.0, 1.0], method="SLSQP", bounds=bounds, constraints=[{"type": "ineq", "fun": cons}],
        options=dict(ftol=1e-12, maxiter=500),
    )
    assert res.success
    return res.x


@pytest.mark.parametrize("name", ["cfd", "prestero"])
@pytest.mark.parametrize("m", [0.0, 0.05, 0.2])
def test_optimum_matches_scipy_slsqp(name, m):
    r = rj.optimise_rudder(rj.preset(name), m)
    ref = _slsqp([name], m)
    np.testing.assert_allclose([float(r.area_scale), float(r.arm_scale)], ref, atol=1e-4)
    assert bool(r.converged) and bool(r.feasible)
    # The constraint is checked on the returned design by the independent calculation.
    assert margin(scaled_totals(name, float(r.area_scale), float(r.arm_scale))) >= m
    assert float(r.margin_achieved) == pytest.approx(margin(scaled_totals(name, float(r.area_scale), float(r.arm_scale))), abs=1e-10)
    assert float(r.area) == pytest.approx(RUDDER["area"] * float(r.area_scale), rel=1e-14)
    assert float(r.arm) == pytest.approx(RUDDER["arm"] * float(r.arm_scale), rel=1e-14)


def test_log_objective_matches_slsqp(cfd):
    r = rj.optimise_rudder(cfd, 0.1, objective=rj.objectives.Log())
    np.testing.assert_allclose([float(r.area_scale), float(r.arm_scale)], _slsqp(["cfd"], 0.1, "log"), atol=1e-4)


@pytest.mark.parametrize("which", ["area", "arm"])
def test_single_factor_objective_is_the_critical_factor(cfd, which):
    r = rj.optimise_rudder(cfd, 0.0, objective=rj.tables.OBJECTIVES[which]())
    other = "arm" if which == "area" else "area"
    assert float(getattr(r, f"{other}_scale")) == 1.0
    assert float(getattr(r, f"{which}_scale")) == pytest.approx(rj.critical_scale(cfd, which), abs=1e-8)


def test_weighted_objective_moves_the_cheaper_factor_more(cfd):
    r = rj.optimise_rudder(cfd, 0.0, objective=rj.objectives.Weighted(10.0, 1.0))
    assert float(r.arm_scale) - 1 > 3 * (float(r.area_scale) - 1) > 0
    assert bool(r.feasible)
    assert float(r.objective) == pytest.approx(10 * (float(r.area_scale) - 1) ** 2 + (float(r.arm_scale) - 1) ** 2,
                                               rel=1e-14)


def test_objectives_are_values_with_their_formulas():
    # Each measure against its formula written out here (docs/design.md), by its name.
    a, k = 1.7, 0.6
    expected = {"relative": (a - 1) ** 2 + (k - 1) ** 2, "log": math.log(a) ** 2 + math.log(k) ** 2,
                "area": (a - 1) ** 2, "arm": (k - 1) ** 2, "weighted": 2.5 * (a - 1) ** 2 + 0.5 * (k - 1) ** 2}
    for name, cls in rj.tables.OBJECTIVES.items():
        objective = cls(2.5, 0.5) if name == "weighted" else cls()
        assert objective.name == name
        assert float(objective(np.array([a, k]))) == pytest.approx(expected[name], rel=1e-14)
    for w in [(-1.0, 1.0), (0.0, 0.0), (np.nan, 1.0), ("a", 1.0)]:
        with pytest.raises(rj.ParameterError, match="w_area"):
            rj.objectives.Weighted(*w)


@pytest.mark.parametrize("text, value", [("relative", "Relative()"), ("weighted", "Weighted(w_area, w_arm)"),
                                         ("cheapest", "Log()")])
def test_an_objective_given_as_text_names_the_value_to_use(cfd, text, value):
    with pytest.raises(rj.ParameterError, match="not a string") as e:
        rj.optimise_rudder(cfd, 0.0, objective=text)
    assert e.value.field == "objective" and value in str(e.value)


def test_infeasible_bounds_give_an_infeasible_result_with_the_best_margin(cfd):
    r = rj.optimise_rudder(cfd, 0.1, area_bounds=(0.5, 1.2), arm_bounds=(0.5, 1.2))
    assert not bool(r.feasible) and not bool(r.converged)
    achieved = margin(scaled_totals("cfd", float(r.area_scale), float(r.arm_scale)))
    assert achieved < 0.1 and float(r.margin_achieved) == pytest.approx(achieved, abs=1e-10)
    # The best a design in the box can do is its largest-rudder corner.
    assert achieved == pytest.approx(margin(scaled_totals("cfd", 1.2, 1.2)), abs=1e-6)


def test_batch_of_design_problems_equals_one_at_a_time(cfd, prestero):
    batch = rj.optimise_rudder(rj.stack_vehicles([cfd, prestero]), 0.05)
    assert np.shape(batch.area_scale) == (2,)
    for i, v in enumerate((cfd, prestero)):
        one = rj.optimise_rudder(v, 0.05)
        assert batch[i].to_dict() == one.to_dict()  # a batch of two equals one at a time
        assert float(batch.area_scale[i]) == pytest.approx(float(one.area_scale), abs=1e-8)
        assert float(batch.arm_scale[i]) == pytest.approx(float(one.arm_scale), abs=1e-8)
    assert np.all(np.asarray(batch.feasible))
    # The batch itself has a shape, is indexed within it, and writes its items' JSON stacked
    # key by key (as every batch result does).
    assert batch.shape == (2,) and batch[1:].shape == (1,)
    d = batch.to_dict()
    assert d["area_scale"] == [batch[0].to_dict()["area_scale"], batch[1].to_dict()["area_scale"]]
    assert d["active_constraints"] == [batch[i].to_dict()["active_constraints"] for i in range(2)]
    with pytest.raises(rj.ParameterError, match="index"):
        batch[2]


@pytest.mark.parametrize("name", ["cfd", "prestero"])
@pytest.mark.parametrize("objective, m", [("relative", 0.0), ("relative", 0.2), ("log", 0.1), ("area", 0.05),
                                          ("arm", 0.3)])
def test_kkt_newton_and_augmented_lagrangian_agree(name, objective, m):
    v = rj.preset(name)
    a = rj.optimise_rudder(v, m, objective=rj.tables.OBJECTIVES[objective]())
    b = rj.optimise_rudder(v, m, objective=rj.tables.OBJECTIVES[objective](), solver=rj.AugmentedLagrangian())
    assert int(a.method) == 0 and int(b.method) == 1  # the Newton design was verified
    np.testing.assert_allclose([float(a.area_scale), float(a.arm_scale)], [float(b.area_scale), float(b.arm_scale)],
                               atol=1e-10)
    assert bool(a.converged) and float(a.margin_achieved) >= m
    assert a.to_dict()["method"] == "kkt_newton" and b.to_dict()["method"] == "augmented_lagrangian"


def test_an_optimum_on_a_bound_falls_back_to_the_augmented_lagrangian(cfd):
    # With the arm capped at 1.2 the optimum sits on that bound: no KKT point of the
    # constraints alone is inside the box, so the general solver answers, and SLSQP agrees.
    r = rj.optimise_rudder(cfd, 0.0, arm_bounds=(0.5, 1.2))
    assert int(r.method) == 1 and bool(r.converged)
    assert float(r.arm_scale) == pytest.approx(1.2, abs=1e-6)
    np.testing.assert_allclose([float(r.area_scale), float(r.arm_scale)],
                               _slsqp(["cfd"], 0.0, bounds=((0.25, 4.0), (0.5, 1.2))), atol=1e-4)


def test_a_batch_mixing_newton_and_fallback_designs_equals_one_at_a_time(cfd, prestero):
    # At margin 0.3 the CFD optimum needs the arm at 1.470, Prestero's at 1.400: a cap of 1.45
    # puts the CFD optimum on the bound (the fallback) and leaves Prestero's to Newton. (A
    # batch of the two presets, as in the other batch tests: one compiled Newton batch.)
    vs = rj.stack_vehicles([cfd, prestero])
    batch = rj.optimise_rudder(vs, 0.3, arm_bounds=(0.25, 1.45))
    for i, v in enumerate((cfd, prestero)):
        one = rj.optimise_rudder(v, 0.3, arm_bounds=(0.25, 1.45))
        assert int(batch.method[i]) == int(one.method)
        assert float(batch.area_scale[i]) == pytest.approx(float(one.area_scale), abs=1e-8)
        assert float(batch.arm_scale[i]) == pytest.approx(float(one.arm_scale), abs=1e-8)
    assert set(np.asarray(batch.method).tolist()) == {0, 1}


def test_robust_design_satisfies_every_vehicle_and_matches_slsqp(cfd, prestero):
    r = rj.optimise_rudder(rj.stack_vehicles([cfd, prestero]), 0.05, robust=True)
    np.testing.assert_allclose([float(r.area_scale), float(r.arm_scale)], _slsqp(["cfd", "prestero"], 0.05), atol=1e-4)
    for name in ("cfd", "prestero"):
        assert margin(scaled_totals(name, float(r.area_scale), float(r.arm_scale))) >= 0.05
    assert bool(r.feasible)


def test_perturbed_vehicles_stay_within_the_percentages(cfd):
    b = rj.perturbed_vehicles(cfd, jax.random.key(3), 200, percent=10.0)
    ratio = np.asarray(b.hull.Yvv) / float(cfd.hull.Yvv)
    assert ratio.shape == (200,) and np.all(np.abs(ratio - 1) <= 0.1) and np.std(ratio) > 0.03
    np.testing.assert_array_equal(np.asarray(b.hull.m), 30.5)
    np.testing.assert_array_equal(np.asarray(b.rudder.area), RUDDER["area"])


def test_stability_map_matches_numpy(cfd):
    a, k = np.array([1.0, 2.0, 3.0]), np.array([1.0, 2.5])
    grid = rj.stability_map(cfd, a, k)
    assert grid.shape == (2, 3)
    for i, kk in enumerate(k):
        for j, aa in enumerate(a):
            assert grid[i, j] == pytest.approx(margin(scaled_totals("cfd", aa, kk)), abs=1e-10)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(margin=float("nan")), "margin"),
        (dict(margin=float("inf")), "margin"),
        (dict(margin=-0.1), "margin"),
        (dict(area_bounds=(2.0, 1.0)), "area_bounds"),
        (dict(arm_bounds=(1.0, 1.0)), "arm_bounds"),
        (dict(arm_bounds=(0.0, 2.0)), "arm_bounds"),
        (dict(area_bounds=(-1.0, 2.0)), "area_bounds"),
        (dict(area_bounds=(1.0, float("inf"))), "area_bounds"),
        (dict(objective="cheapest"), "objective"),
        (dict(objective=rj.KKTNewton()), "objective"),
        (dict(objective=rj.objectives.Area(), arm_bounds=(1.5, 2.0)), "arm_bounds"),
        (dict(solver="kkt_newton"), "solver"),
        (dict(solver=rj.KKTNewton(), robust="yes"), "robust"),
        (dict(robust=True), "vehicles"),  # one vehicle: a robust design needs a batch
        (dict(margin=[[0.0, 0.1]]), "margin"),
    ],
)
def test_bad_design_input_is_refused(cfd, kwargs, field):
    with pytest.raises(rj.ParameterError) as e:
        rj.optimise_rudder(cfd, **kwargs)
    assert e.value.field == field



def test_sweeps_and_maps_refuse_a_batch_of_vehicles(cfd, prestero):
    batch = rj.stack_vehicles([cfd, prestero])
    for call in (lambda: rj.critical_scale(batch, "arm"),
                 lambda: rj.stability_map(batch, [1.0, 2.0], [1.0, 2.0])):
        with pytest.raises(rj.ParameterError, match="single vehicle"):
            call()


@pytest.mark.parametrize("call", [lambda v: rj.optimise_rudder(v, 8.8, margin=0.05),
                                  lambda v: rj.optimise_rudder(v, 8.8, 0.05)])
def test_a_thrust_given_to_the_design_is_refused_saying_how_to_call_it(cfd, call):
    # The design is independent of the speed: a thrust after the vehicle (a habit from
    # analyse or turning_test) was Python's bare TypeError about `margin`.
    with pytest.raises(rj.ParameterError) as e:
        call(cfd)
    assert e.value.field == "thrust" and "optimise_rudder(vehicles, margin, ...)" in str(e.value)
    import inspect

    assert list(inspect.signature(rj.optimise_rudder).parameters)[:2] == ["vehicles", "margin"]
