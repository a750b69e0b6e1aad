"""The trade-off front (rj.design_front) and movable rudders (rj.movable_rudder), against
single designs and against scipy (brentq, fsolve, SLSQP) on the independent numpy model
of tests/reference.py."""

import math

import numpy as np
import pytest
import scipy.optimize

import remus_jax as rj
from reference import RUDDER, fin_rates, margin, scaled_totals, sway_yaw_matrix
from helpers import strict_json

L = 1.33
FULL = math.radians(13.6)  # the REMUS rudder's maximum deflection (rad)


# ---------------------------------------------------------------- the numpy reference


def _rudder(a, k):
    return dict(RUDDER, area=RUDDER["area"] * a, arm=RUDDER["arm"] * k)


def turn_rows(a, k, beta, rho, dr=FULL):
    """The sway and yaw rows of Eq. 10 with the deflected fin at (u, v, r) = (1, beta, rho/L)."""
    return fin_rates((1.0, beta, rho / L), scaled_totals("cfd", a, k), 0.0, dr, _rudder(a, k))[1:]


def turn_diameter(a, k, dr=FULL):
    """The steady turning diameter (body lengths) by fsolve from a port turn (dr > 0 turns to port)."""
    y = scipy.optimize.fsolve(lambda y: turn_rows(a, k, *y, dr=dr), [0.3, -0.6], xtol=1e-13)
    assert np.max(np.abs(turn_rows(a, k, *y, dr=dr))) < 1e-12
    return 2 * math.hypot(1.0, y[0]) / abs(y[1]), y


def shifted_rh(a, k, m):
    """(c1, c2): the Routh-Hurwitz pair of the per-length sway-yaw matrix shifted by the margin m."""
    A = sway_yaw_matrix(scaled_totals("cfd", a, k), L)
    t, d = np.trace(A), np.linalg.det(A)
    return np.array([-(t + 2 * m), d + m * t + m * m])


def slsqp(f, x0, constraints, bounds):
    res = scipy.optimize.minimize(f, x0, method="SLSQP", constraints=constraints, bounds=bounds,
                                  options=dict(ftol=1e-14, maxiter=500))
    assert res.success, res.message
    return res.x


def reference_fixed(m, max_diameter=None):
    """The least (a - 1)^2 + (k - 1)^2 with margin m (and diameter <= D) by SLSQP, in the
    full space (a, k, beta, rho) with the steady turn's rows as equality constraints."""
    _, y0 = turn_diameter(1.0, 1.0)
    cons = [{"type": "ineq", "fun": lambda w: shifted_rh(w[0], w[1], m)},
            {"type": "eq", "fun": lambda w: turn_rows(w[0], w[1], w[2], w[3])}]
    if max_diameter is not None:
        cons.append({"type": "ineq", "fun": lambda w: max_diameter - 2 * math.hypot(1.0, w[2]) / abs(w[3])})
    w = slsqp(lambda w: (w[0] - 1) ** 2 + (w[1] - 1) ** 2, [1.0, 1.0, *y0], cons,
              [(0.25, 4.0), (0.25, 4.0), (None, None), (None, None)])
    return w[:2]


def reference_movable(m, max_diameter, arm_bounds=(0.25, 4.0)):
    """The movable-rudder problem by SLSQP in the full space (a, k_c, k_m, beta, rho)."""
    _, y0 = turn_diameter(1.0, 1.0)
    cons = [{"type": "ineq", "fun": lambda w: shifted_rh(w[0], w[1], m)},
            {"type": "eq", "fun": lambda w: turn_rows(w[0], w[2], w[3], w[4])},
            {"type": "ineq", "fun": lambda w: max_diameter - 2 * math.hypot(1.0, w[3]) / abs(w[4])}]
    w = slsqp(lambda w: float(np.sum((np.asarray(w[:3]) - 1) ** 2)), [1.0, 1.0, 1.0, *y0], cons,
              [(0.25, 4.0), arm_bounds, arm_bounds, (None, None), (None, None)])
    return w[:3]


# ---------------------------------------------------------------- the front

MARGINS = np.array([0.0, 0.1, 0.25])


@pytest.fixture(scope="module")
def front(cfd):
    return rj.design_front(cfd, MARGINS)


def test_front_points_are_the_single_designs_and_scipys(cfd, front):
    assert front.families == rj.tables.FRONT_FAMILIES and front.swept == "margin"
    assert front.area_scale.shape == (3, MARGINS.size) and bool(np.all(front.converged))
    for i, m in enumerate(MARGINS):
        a_ref = scipy.optimize.brentq(lambda a: margin(scaled_totals("cfd", a, 1.0)) - m, 1.0, 4.0, xtol=1e-14)
        k_ref = scipy.optimize.brentq(lambda k: margin(scaled_totals("cfd", 1.0, k)) - m, 1.0, 4.0, xtol=1e-14)
        both = reference_fixed(m)
        refs = {"area": (a_ref, 1.0), "arm": (1.0, k_ref), "combined": tuple(both)}
        for f, name in enumerate(front.families):
            x = np.array([float(front.area_scale[f, i]), float(front.arm_scale[f, i])])
            np.testing.assert_allclose(x, refs[name], atol=1e-6)
            # The diameter reported is that of the design, by an independent steady-turn solve.
            assert float(front.turning_diameter[f, i]) == pytest.approx(turn_diameter(*x)[0], rel=1e-9)
            assert float(front.change[f, i]) == pytest.approx(float(np.sum((x - 1) ** 2)), rel=1e-12)


def test_the_front_of_the_other_solver_is_the_same_front(cfd, front):
    # The augmented Lagrangian alone (a different method from the KKT Newton designs of
    # `front`) finds every point to 1e-10 in the factors, the agreement the module states.
    al = rj.design_front(cfd, MARGINS, solver=rj.AugmentedLagrangian())
    assert np.all(np.asarray(al.converged)) and all(np.all(np.asarray(d.method) == 1) for d in al.designs)
    assert all(np.all(np.asarray(d.method) == 0) for d in front.designs)
    np.testing.assert_allclose(np.asarray(al.area_scale), np.asarray(front.area_scale), atol=1e-10)
    np.testing.assert_allclose(np.asarray(al.arm_scale), np.asarray(front.arm_scale), atol=1e-10)
    # A point of a family is item i of its batch (`result[i]`), and prints as the batch holds it.
    point = front.family("combined")[1]
    assert np.ndim(point.area_scale) == 0 and point.to_dict()["area_scale"] == float(front.area_scale[2, 1])


def test_the_front_is_a_front_and_enlarging_turns_tighter_than_moving_aft(front):
    d, c, m = (np.asarray(x) for x in (front.turning_diameter, front.change, front.margin_achieved))
    # Along each family more margin costs more change and never a smaller diameter.
    assert np.all(np.diff(d, axis=1) > 0) and np.all(np.diff(c, axis=1) > 0)
    np.testing.assert_allclose(m, np.broadcast_to(MARGINS, m.shape), atol=1e-9)
    area, arm, both = (front.families.index(n) for n in ("area", "arm", "combined"))
    # At the same margin: the area alone turns tightest, the arm alone widest, both between.
    assert np.all(d[area] < d[both]) and np.all(d[both] < d[arm])
    # ... and the combined change is the least.
    assert np.all(c[both] < c[area]) and np.all(c[both] < c[arm])


def test_a_front_measures_change_by_its_objective(cfd):
    w = rj.objectives.Weighted(1.0, 3.0)
    f = rj.design_front(cfd, [0.1], families=("area", "combined"), objective=w)
    assert f.objective == "weighted" and f.to_dict()["objective"] == "weighted"
    single = rj.optimise_rudder(cfd, 0.1, objective=w)
    np.testing.assert_allclose([float(f.area_scale[1, 0]), float(f.arm_scale[1, 0])],
                               [float(single.area_scale), float(single.arm_scale)], rtol=1e-12)
    for i in range(2):  # every family's change by the one measure, written out here
        a, k = float(f.area_scale[i, 0]), float(f.arm_scale[i, 0])
        assert float(f.change[i, 0]) == pytest.approx((a - 1) ** 2 + 3 * (k - 1) ** 2, rel=1e-12)
    assert float(f.arm_scale[0, 0]) == 1.0


def test_a_front_over_turning_diameters_trades_change_for_turning(cfd):
    limits = np.array([4.3, 4.4, 4.5, 4.6, 5.0, 6.0])
    f = rj.design_front(cfd, max_turning_diameters=limits, margin=0.05, families=("combined",))
    d = f.family("combined")
    assert f.swept == "max_turning_diameter" and bool(np.all(d.converged))
    change = np.asarray(f.change[0])
    # A tighter limit costs more change, down to the unconstrained design's own turn (4.65 L).
    assert np.all(np.diff(change[:5]) < 0) and change[4] == pytest.approx(change[5], abs=1e-12)
    assert np.all(np.asarray(d.turning_diameter) <= limits * (1 + 1e-12))
    active = np.asarray(d.active)[:, rj.tables.DESIGN_CONSTRAINTS.index("turning_diameter")]
    assert active.tolist() == [True] * 4 + [False] * 2
    np.testing.assert_allclose([float(d.area_scale[0]), float(d.arm_scale[0])], reference_fixed(0.05, 4.3),
                               atol=1e-6)
    assert f.to_dict()["families"]["combined"][0]["active_constraints"] == ["margin", "turning_diameter"]


def test_front_json_is_plain(front):
    import json

    d = json.loads(json.dumps(front.to_dict()))
    pts = d["families"]["arm"]
    assert d["swept"] == "margin" and len(pts) == MARGINS.size and pts[0]["max_turning_diameter"] is None
    assert pts[2]["turning_status"] == "success" and pts[2]["method"] == "kkt_newton"
    assert pts[2]["arm_scale"] == pytest.approx(float(front.arm_scale[1, 2]))


@pytest.mark.parametrize("kwargs, field", [
    (dict(), "margins, max_turning_diameters"),
    (dict(margins=[0.1], max_turning_diameters=[4.0]), "margins, max_turning_diameters"),
    (dict(margins=[[0.1]]), "margins"),
    (dict(margins=[]), "margins"),
    (dict(margins=[0.1, np.nan]), "margins"),
    (dict(margins=[0.1], margin=0.2), "margin"),
    (dict(margins=[0.1], max_turning_diameter=[4.0, 5.0]), "max_turning_diameter"),
    (dict(max_turning_diameters=[4.0], max_turning_diameter=4.0), "max_turning_diameter"),
    (dict(margins=[0.1], families=("area", "hull")), "families"),
    (dict(margins=[0.1], families=()), "families"),
    (dict(margins=[0.1], objective=rj.objectives.Area()), "objective"),
    (dict(margins=[0.1], objective="relative"), "objective"),
    (dict(margins=[-0.1]), "margin"),
    (dict(margins=["0.1"]), "margins"),
    (dict(margins=[True, False]), "margins"),
    (dict(margins=[0.1], solver="kkt_newton"), "solver"),
])
def test_bad_front_input_is_refused(cfd, kwargs, field):
    with pytest.raises(rj.ParameterError) as e:
        rj.design_front(cfd, **kwargs)
    assert e.value.field == field


# ---------------------------------------------------------------- movable rudders


@pytest.mark.parametrize("m, dmax", [(0.05, 3.5), (0.05, 3.0)])
def test_movable_rudders_match_slsqp_and_each_mode_is_recomputed(cfd, m, dmax):
    r = rj.movable_rudder(cfd, m, max_turning_diameter=dmax)
    x = np.array([float(r.area_scale), float(r.cruise_arm_scale), float(r.manoeuvre_arm_scale)])
    np.testing.assert_allclose(x, reference_movable(m, dmax), atol=1e-6)
    assert bool(r.feasible) and bool(r.converged) and int(r.method) == 0
    # Cruise: stable with the margin; manoeuvre: turns within the diameter, and is not stable.
    assert margin(scaled_totals("cfd", x[0], x[1])) == pytest.approx(m, abs=1e-9)
    assert float(r.cruise_margin) >= m and float(r.manoeuvre_margin) < 0
    d = turn_diameter(x[0], x[2])[0]
    assert d == pytest.approx(dmax, rel=1e-9) and float(r.manoeuvre_turning_diameter) == pytest.approx(d, rel=1e-10)
    assert float(r.cruise_turning_diameter) == pytest.approx(turn_diameter(x[0], x[1])[0], rel=1e-9)
    out = r.to_dict()
    assert out["active_constraints"] == ["cruise_margin", "manoeuvre_turning_diameter"]
    assert out["cruise"]["straight_line_stable"] and not out["manoeuvre"]["straight_line_stable"]
    assert out["change"] == pytest.approx(float(np.sum((x - 1) ** 2)))
    # The augmented Lagrangian alone (then polished) finds the same design: the solver is a value.
    al = rj.movable_rudder(cfd, m, max_turning_diameter=dmax, solver=rj.AugmentedLagrangian())
    assert int(al.method) == 1 and bool(al.converged)
    np.testing.assert_allclose([float(al.area_scale), float(al.cruise_arm_scale), float(al.manoeuvre_arm_scale)], x,
                               atol=1e-8)


def test_a_wide_enough_limit_leaves_the_manoeuvring_arm_nominal(cfd):
    # The fixed design's own rudder then turns within the limit: movable = fixed, k_m = 1.
    r = rj.movable_rudder(cfd, 0.05, max_turning_diameter=4.0)
    fixed = rj.optimise_rudder(cfd, 0.05)
    assert float(r.area_scale) == pytest.approx(float(fixed.area_scale), abs=1e-10)
    assert float(r.cruise_arm_scale) == pytest.approx(float(fixed.arm_scale), abs=1e-10)
    assert float(r.manoeuvre_arm_scale) == pytest.approx(1.0, abs=1e-12)
    assert r.to_dict()["active_constraints"] == ["cruise_margin"]


def test_movable_rudders_on_a_bound_and_infeasible_are_reported(cfd):
    # The forward arm limit is reached: the augmented Lagrangian, polished on that bound.
    r = rj.movable_rudder(cfd, 0.05, max_turning_diameter=3.0, arm_bounds=(0.5, 4.0))
    x = [float(r.area_scale), float(r.cruise_arm_scale), float(r.manoeuvre_arm_scale)]
    np.testing.assert_allclose(x, reference_movable(0.05, 3.0, (0.5, 4.0)), atol=1e-6)
    assert bool(r.converged) and rj.tables.DESIGN_METHODS[int(r.method)] == "augmented_lagrangian"
    assert "manoeuvre_arm_lower" in r.to_dict()["active_constraints"] and x[2] == 0.5
    # Below the smallest diameter any rudder in the bounds reaches with a stable cruise: infeasible.
    bad = rj.movable_rudder(cfd, 0.05, max_turning_diameter=2.5)
    assert not bool(bad.feasible) and not bool(bad.converged)
    assert float(bad.manoeuvre_turning_diameter) > 2.5 or float(bad.cruise_margin) < 0.05
    # No area and arm in the bounds turns within 2.5 L (the smallest diameter is at the smallest of both).
    grid = np.linspace(0.25, 4.0, 6)
    assert min(turn_diameter(a, k)[0] for a in grid for k in grid) == pytest.approx(turn_diameter(0.25, 0.25)[0])
    assert turn_diameter(0.25, 0.25)[0] > 2.5


@pytest.mark.parametrize("kwargs, field", [
    (dict(max_turning_diameter=None), "max_turning_diameter"),
    (dict(max_turning_diameter=[3.0, 4.0]), "max_turning_diameter"),
    (dict(max_turning_diameter=-1.0), "max_turning_diameter"),
    (dict(max_turning_diameter=3.5, margin=-0.1), "margin"),
    (dict(max_turning_diameter=3.5, turning_rudder=1.0), "turning_rudder"),
    (dict(max_turning_diameter=3.5, arm_bounds=(2.0, 1.0)), "arm_bounds"),
    (dict(max_turning_diameter=3.5, solver="augmented_lagrangian"), "solver"),
])
def test_bad_movable_input_is_refused(cfd, kwargs, field):
    with pytest.raises(rj.ParameterError) as e:
        rj.movable_rudder(cfd, **kwargs)
    assert e.value.field == field


# ---------------------------------------------------------------- figures


def _legend(ax):
    return [t.get_text() for t in ax.get_legend().get_texts()]


def test_the_front_figure_marks_each_family_and_colours_by_change(front):
    import matplotlib

    matplotlib.use("Agg")
    from remus_jax import plotting

    fig = plotting.plot_design_front(front, nominal_diameter=3.35, nominal_margin=-1.5)
    ax = fig.axes[0]
    texts = _legend(ax)
    assert [t.split(" ")[0] for t in texts[:3]] == ["area", "arm", "area"] and texts[3].startswith("nominal rudder")
    points = [c for c in ax.collections if c.get_offsets().shape[0] == MARGINS.size]
    assert len(points) == 3  # one scatter per family, coloured by the change on one scale
    for f, c in enumerate(points):
        np.testing.assert_allclose(c.get_array(), np.asarray(front.change[f]))
        np.testing.assert_allclose(c.get_offsets()[:, 0], np.asarray(front.turning_diameter[f]))
    assert len({c.norm.vmin for c in points}) == 1 and len(fig.axes) == 2  # the colour bar
    assert "body lengths" in ax.get_xlabel() and "margin" in ax.get_ylabel()
    plotting._plt().close(fig)


def test_the_movable_figure_draws_both_modes(cfd):
    import matplotlib

    matplotlib.use("Agg")
    from remus_jax import plotting

    r = rj.movable_rudder(cfd, 0.05, max_turning_diameter=3.5)
    T = float(rj.thrust_for_speed(cfd, 1.5))
    curves, circles = [], []
    for v in r.vehicles(cfd):
        curves.append(rj.spiral_curve(v, T))
        test = rj.turning_test(v, T, float(r.turning_rudder))
        circles.append((test, rj.manoeuvre_history(test, t1=2.2 * test.time_180)))
    # The cruise position's spiral curve is single-valued, the manoeuvring one has a loop.
    assert curves[0].loop_width_deg == 0 and curves[1].loop_width_deg > 0
    # The simulated steady turn of the manoeuvring position is the designed one.
    assert circles[1][0].steady_diameter_L == pytest.approx(float(r.manoeuvre_turning_diameter), rel=1e-5)
    fig = plotting.plot_movable_rudder(r, curves, circles)
    left, right = fig.axes
    texts = _legend(left)
    assert texts[0].startswith("cruise: arm x1.432") and "straight-line stable" in texts[0]
    assert texts[1].startswith("manoeuvre: arm x0.876") and "unstable" in texts[1]
    assert [t.split(":")[0] for t in _legend(right)[:2]] == ["cruise", "manoeuvre"]
    # The tracks close the circle: each spans its steady diameter across (body lengths).
    for line, (test, _) in zip(right.get_lines()[::2], circles):
        assert np.ptp(line.get_xdata()) == pytest.approx(test.steady_diameter_L, rel=0.05)
    plotting._plt().close(fig)


# ---------------------------------------------------------------- remus-jax design --pareto / --movable


def _cli(capsys, *argv):
    from remus_jax.cli import main

    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_pareto_prints_the_front_and_draws_it(capsys, tmp_path, front):
    import json

    rc, out, err = _cli(capsys, "design", "--preset", "cfd", "--pareto", "--margins", "0,0.1,0.25", "--json",
                        "--out", str(tmp_path))
    assert rc == 0 and "trade-off front over 3 margins" in err
    d = strict_json(out)
    assert d["mode"] == "pareto" and d["front"] == json.loads(json.dumps(front.to_dict()))
    assert d["nominal"]["turning_diameter"] == pytest.approx(turn_diameter(1.0, 1.0)[0], rel=1e-9)
    assert d["nominal"]["margin"] < 0 and (tmp_path / "front.png").stat().st_size > 10_000
    rc, out, _ = _cli(capsys, "design", "--preset", "cfd", "--pareto", "--margins", "0:0.25:2")
    assert rc == 0 and out.count("\narea ") == 2 and "infeasible" not in out


def test_cli_movable_reports_both_modes(capsys, tmp_path):

    rc, out, _ = _cli(capsys, "design", "--preset", "cfd", "--movable", "--margin", "0.05",
                      "--max-turning-diameter", "3.5", "--json", "--out", str(tmp_path))
    assert rc == 0
    d = strict_json(out)["movable"]
    assert d["feasible"] and d["cruise"]["margin"] >= 0.05 and d["manoeuvre"]["turning_diameter"] <= 3.5
    assert d["cruise"]["spiral"]["loop_width_deg"] == 0 and d["manoeuvre"]["spiral"]["loop_width_deg"] > 0
    assert d["manoeuvre"]["turning_circle"]["steady_diameter_L"] == pytest.approx(3.5, rel=1e-5)
    assert (tmp_path / "movable.png").stat().st_size > 10_000
    rc, out, _ = _cli(capsys, "design", "--preset", "cfd", "--movable", "--margin", "0.05",
                      "--max-turning-diameter", "3.5")
    assert rc == 0 and "manoeuvre   arm x0.875891" in out and "(unstable)" in out


@pytest.mark.parametrize("argv, needle", [
    (["--pareto", "--margins", "0:1"], "--margins: expected A:B:N"),
    (["--pareto", "--margins", "0.3:0:4"], "--margins: A:B:N needs A < B"),
    (["--pareto", "--margins", "0,-0.1"], "margin: must be >= 0"),
    (["--pareto", "--margins", "0,0.1", "--max-turning-diameters", "4,5"], "give one of the two grids"),
    (["--pareto", "--objective", "arm"], "objective: must be one of relative, log, weighted"),
    (["--pareto", "--movable"], "--pareto, --movable: give one of the two"),
    (["--pareto", "--robust", "presets"], "--robust: is for the plain design"),
    (["--movable", "--margin", "0.05"], "--max-turning-diameter: required with --movable"),
    (["--movable", "--max-turning-diameter", "0"], "--max-turning-diameter: must be > 0"),
    (["--movable", "--max-turning-diameter", "3.5", "--rudder", "20"],
     "--rudder: must be > 0 and at most the maximum deflection 13.6 deg"),
    (["--movable", "--max-turning-diameter", "3.5", "--objective", "log"], "--objective: movable rudders"),
])
def test_cli_bad_front_or_movable_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = _cli(capsys, "design", "--preset", "cfd", *argv)
    assert rc == 2 and err.startswith("remus-jax: error: ") and err.count("\n") == 1, err
    assert needle in err and "Traceback" not in err
