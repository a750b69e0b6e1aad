"""The spiral curve (steady turns against the rudder angle) and Fig. 14 (equilibria against
the rudder scale) by continuation, against independent scipy root finds on the numpy
Eq. 10 model with the rudder term (tests/reference.py), against `find_equilibria`, and
against the verdicts of docs/theory.md ("Rudder deflection"); bad input and statuses."""

import json

import numpy as np
import pytest
import scipy.optimize

import remus_jax as rj
from reference import RUDDER, eq10_rates, fin_jacobian, fin_rates, hermite_at, scaled_totals, sway_yaw_matrix

U0 = 1.5
DEG = np.pi / 180


def design(arm):
    """The CFD vehicle with its rudder arm scaled, and the same for the numpy model."""
    v = rj.scale_rudder(rj.preset("cfd"), arm_scale=arm)
    return v, scaled_totals("cfd", arm_scale=arm), dict(RUDDER, arm=RUDDER["arm"] * arm)


def crossings(curve, dr):
    """The states nu/U0 where a spiral curve crosses the rudder angle dr (every march)."""
    return sorted((x for m in curve.marches if m is not None for x in hermite_at(m, dr)), key=lambda x: x[2])


def scipy_equilibria(p, rudder, T, dr):
    """Every forward equilibrium of the numpy model that fsolve finds from a grid of starts."""
    found = []
    for start in np.stack(np.meshgrid([0.8, 1.4], [-0.2, 0.0, 0.2], [-0.35, -0.1, 0.1, 0.35]), -1).reshape(-1, 3):
        nu, _, ok, _ = scipy.optimize.fsolve(lambda n: fin_rates(n, p, T, dr, rudder) if n[0] > 0 else [1e3, 1e3, 1e3],
                                             start, xtol=1e-14, full_output=True)
        if ok == 1 and np.max(np.abs(fin_rates(nu, p, T, dr, rudder))) < 1e-11:
            if not any(np.max(np.abs(nu - f)) < 1e-8 for f in found):
                found.append(nu)
    return sorted((nu / U0 for nu in found), key=lambda x: x[2])


@pytest.fixture(scope="module")
def thrust():
    return float(rj.thrust_for_speed(rj.preset("cfd"), U0))


@pytest.fixture(scope="module")
def curves(thrust):
    """The nominal CFD vehicle's spiral curve and that with the rudders at twice the arm."""
    return {arm: rj.spiral_curve(design(arm)[0], thrust) for arm in (1.0, 2.0)}


@pytest.fixture(scope="module")
def fine(thrust):
    """The same with steps of at most 0.005, for interpolating between the points to 1e-8."""
    return {arm: rj.spiral_curve(design(arm)[0], thrust, ds_max=0.005) for arm in (1.0, 2.0)}


@pytest.fixture(scope="module")
def diagrams(thrust):
    v = rj.preset("cfd")
    return {which: rj.bifurcation_diagram(v, thrust, which, (0.5, 3.0)) for which in ("arm", "area")}


# --------------------------------------------------------------------------------------
# The verdicts of docs/theory.md, "Rudder deflection"


def test_the_nominal_cfd_curve_folds_near_5_degrees_and_three_turns_coexist_between(curves):
    c = curves[1.0]
    assert c.ok and c.status == (rj.Status.p_bound,) * 2 and c.status_name == ("p_bound", "p_bound")
    md = float(rj.preset("cfd").rudder.max_deflection)
    assert sorted((c.rudder[0], c.rudder[-1])) == [-md, md]  # the curve spans +-13.6 deg
    lo, hi = c.folds
    assert lo.converged and hi.converged
    assert 4.5 < hi.rudder_deg < 6.5  # "folds at a rudder angle of about 5 deg"
    # Mirror symmetry (v, r, dr) -> (-v, -r, -dr).
    assert abs(lo.rudder + hi.rudder) < 1e-12
    np.testing.assert_allclose(lo.state * [1, -1, -1], hi.state, atol=1e-12)
    assert c.loop_width_deg == pytest.approx(2 * hi.rudder_deg, abs=1e-12)
    stable, unstable, stable2 = c.branches()
    assert stable.stable and stable2.stable and not unstable.stable
    # The unstable part (saddles, x0 among them) spans the loop, between the folds.
    assert unstable.rudder.min() == lo.rudder and unstable.rudder.max() == hi.rudder
    assert np.min(np.max(np.abs(unstable.state - [U0, 0.0, 0.0]), axis=1)) < 1e-14
    # r increases along the curve; a positive rudder angle turns the vehicle to port.
    assert np.all(np.diff(c.r) > 0) and c.r[0] < 0 and c.rudder[0] == md


def test_with_twice_the_arm_the_curve_is_single_valued_and_stable(curves):
    c = curves[2.0]
    assert c.ok and not c.folds and c.loop_width_deg == 0.0
    assert np.all(np.diff(c.rudder) < 0) and c.stable.all()  # r increases as dr decreases: one turn per angle
    (part,) = c.branches()
    assert part.stable and len(part) == len(c)


# --------------------------------------------------------------------------------------
# Independent calculations


def test_the_reference_jacobian_is_the_derivative_of_the_reference_rates():
    _, p, rudder = design(1.0)
    T = 3.91 * U0**2
    nu, dr, h = np.array([1.2, -0.1, 0.2]), 0.07, 1e-6
    J = fin_jacobian(nu, p, T, dr, rudder)
    fd = np.column_stack([(fin_rates(nu + h * e, p, T, dr, rudder) - fin_rates(nu - h * e, p, T, dr, rudder)) / (2 * h)
                          for e in np.eye(3)])
    np.testing.assert_allclose(J, fd, atol=1e-8)


@pytest.mark.parametrize("arm", [1.0, 2.0])
def test_every_point_of_the_curve_is_an_equilibrium_of_the_independent_eq10_with_the_rudder_term(curves, thrust, arm):
    c = curves[arm]
    _, p, rudder = design(arm)
    worst = max(np.max(np.abs(fin_rates(s, p, thrust, dr, rudder))) for s, dr in zip(c.state, c.rudder))
    assert worst < 1e-10 * U0**2  # the continuation's tolerance, 1e-10 on Eq. 11 over U0^2
    # Stability: the eigenvalues of the hand-written Jacobian, where they are not ~ 0 (a fold).
    for s, dr, st in zip(c.state, c.rudder, c.stable):
        ev = np.linalg.eigvals(fin_jacobian(s, p, thrust, dr, rudder))
        if np.min(np.abs(ev.real)) > 1e-8:
            assert st == bool(np.all(ev.real < 0))
    # Eq. 17.
    with np.errstate(divide="ignore"):
        np.testing.assert_allclose(c.radius, np.hypot(c.u, c.v) / np.abs(c.r), rtol=1e-15)


def test_folds_are_the_roots_of_rates_and_det_jacobian_that_scipy_finds_to_1e10(curves, thrust):
    _, p, rudder = design(1.0)

    def system(z):
        nu, dr = z[:3], z[3]
        return [*fin_rates(nu, p, thrust, dr, rudder), np.linalg.det(fin_jacobian(nu, p, thrust, dr, rudder))]

    for f in curves[1.0].folds:
        z0 = np.append(f.state, f.rudder) * (1 + 1e-3)
        z = scipy.optimize.fsolve(system, z0, xtol=1e-14)
        assert np.max(np.abs(system(z))) < 1e-14
        assert abs(z[3] - f.rudder) < 1e-10
        np.testing.assert_allclose(z[:3], f.state, atol=1e-10, rtol=0)
        assert f.sigma_min < 1e-12 and f.residual < 1e-12


@pytest.mark.parametrize("arm", [1.0, 2.0])
def test_the_curve_passes_through_every_equilibrium_scipy_finds_on_a_grid_of_rudder_angles(fine, thrust, arm):
    c = fine[arm]
    _, p, rudder = design(arm)
    fold = max((abs(f.rudder) for f in c.folds), default=0.0)
    for dr in np.array([-13.5, -10, -7, -5.6, -5.2, -3, -1, 0.5, 2, 4, 5.0, 5.8, 9, 13.5]) * DEG:
        roots = scipy_equilibria(p, rudder, thrust, dr)
        assert len(roots) == (3 if abs(dr) < fold else 1)
        on_curve = crossings(c, dr)
        assert len(on_curve) == len(roots)
        np.testing.assert_allclose(on_curve, roots, atol=1e-8, rtol=0)


def test_the_curve_agrees_with_find_equilibria_at_fixed_rudder_angles(fine, thrust):
    c = fine[1.0]
    v = rj.preset("cfd")
    for dr in np.array([-7.0, -3.0, 2.0, 5.0, 11.0]) * DEG:
        found = [e for e in rj.find_equilibria(v, thrust, rudder=dr) if e.u > 0]
        on_curve = crossings(c, dr)
        assert len(found) == len(on_curve)
        np.testing.assert_allclose([e.state / U0 for e in found], on_curve, atol=1e-8, rtol=0)
        for e in found:  # the stability of the nearest point of the curve
            near = np.argmin(np.max(np.abs(c.state - e.state), axis=1) + np.abs(c.rudder - dr))
            assert e.stable == c.stable[near]


def test_a_batch_of_designs_gives_the_curves_of_separate_calls(curves, thrust):
    batch = rj.stack_vehicles([design(1.0)[0], design(2.0)[0]])
    both = rj.spiral_curve(batch, thrust)
    assert both.batched and both.shape == (2,) and len(both) == 2 and both.rudder.shape[0] == 2
    for c, one in zip(both, (curves[1.0], curves[2.0])):
        assert c.status == one.status and len(c) == len(one) and len(c.folds) == len(one.folds)
        np.testing.assert_allclose(c.state, one.state, atol=1e-12)
        np.testing.assert_allclose(c.rudder, one.rudder, atol=1e-12)
        for f, g in zip(c.folds, one.folds):
            assert abs(f.rudder - g.rudder) < 1e-12
    assert both[-1].status == both[1].status and both[1].to_dict() == both[1].to_dict()
    d = both.to_dict(points=True)  # the items' dicts stacked key by key, as for every batch
    assert list(d) == list(both[0].to_dict(points=True))
    for i in range(2):
        assert {k: v[i] for k, v in d.items() if not isinstance(v, dict)} == \
            {k: v for k, v in both[i].to_dict(points=True).items() if not isinstance(v, dict)}
    for bad in (lambda: both[2], lambda: both[0.5], lambda: both.ok, lambda: curves[1.0][0]):
        with pytest.raises(rj.ParameterError):
            bad()


# --------------------------------------------------------------------------------------
# Fig. 14


@pytest.mark.parametrize("which", ["arm", "area"])
def test_fig14_pitchfork_by_continuation_and_branch_switching(diagrams, thrust, which):
    d = diagrams[which]
    assert d.ok
    det = lambda k: np.linalg.det(sway_yaw_matrix(scaled_totals("cfd", **{f"{which}_scale": k})))  # noqa: E731
    k_ref = scipy.optimize.brentq(det, 1.0, 3.0, xtol=1e-15, rtol=1e-15)
    assert abs(d.critical - k_ref) < 1e-10
    assert abs(d.critical - rj.critical_scale(rj.preset("cfd"), which)) < 1e-10
    straight, *turns = d.branches
    assert straight.label == "straight" and sorted(b.label for b in turns) == ["port", "starboard"]
    np.testing.assert_allclose(straight.state, np.broadcast_to([U0, 0, 0], straight.state.shape), atol=1e-14)
    assert np.array_equal(straight.stable, straight.scale > d.critical)  # a saddle, then straight-line stable
    for b in d.branches:  # every point an equilibrium of the independent Eq. 10
        for s, k in zip(b.state, b.scale):
            assert np.max(np.abs(eq10_rates(s, scaled_totals("cfd", **{f"{which}_scale": k}), thrust))) < 1e-10 * U0**2
    ends = sorted((e.state for e in rj.find_equilibria(rj.scale_rudder(rj.preset("cfd"), **{f"{which}_scale": 0.5}),
                                                       thrust) if e.stable), key=lambda s: s[2])
    for b in turns:  # from the branch point down to the lower bound, stable turns
        assert b.scale[0] == d.critical and b.scale[-1] == 0.5 and b.stable[1:].all()
        assert np.all(b.scale[1:] < d.critical)
    np.testing.assert_allclose(sorted((b.state[-1] for b in turns), key=lambda s: s[2]), ends, atol=1e-9)


def test_fig14_turns_pass_through_a_grid_of_fsolve_roots(diagrams, thrust):
    turn = next(b for b in diagrams["arm"].branches if b.label == "starboard")
    guess = turn.state[-1]
    for k in np.linspace(0.55, 1.9, 10):
        p = scaled_totals("cfd", arm_scale=k)
        nu = scipy.optimize.fsolve(lambda n: eq10_rates(n, p, thrust), guess, xtol=1e-13)
        assert np.max(np.abs(eq10_rates(nu, p, thrust))) < 1e-12
        guess = nu
        (x,) = hermite_at(turn.branch, k)
        np.testing.assert_allclose(x, nu / U0, atol=1e-8, rtol=0)


def test_fig14_turns_meet_x0_linearly_not_like_a_square_root(diagrams):
    # The drag terms are odd and quadratic (v|v|, r|r|), not cubic, so the turns meet x0
    # linearly: |r| grows like (kc - k), not like sqrt(kc - k) as in a smooth pitchfork.
    d = diagrams["arm"]
    port, starboard = (next(b for b in d.branches if b.label == side) for side in ("port", "starboard"))
    (far,), (near,) = (hermite_at(starboard.branch, d.critical - dk) for dk in (0.04, 0.01))
    assert far[2] / near[2] == pytest.approx(4.0, rel=0.02)
    (mirror,) = hermite_at(port.branch, d.critical - 0.04)  # the port turn mirrors it
    np.testing.assert_allclose(mirror[1:], -far[1:], atol=1e-8, rtol=0)
    np.testing.assert_allclose(mirror[0], far[0], atol=1e-8, rtol=0)


def test_fig14_without_the_pitchfork_in_the_bounds(thrust):
    v = rj.preset("cfd")
    below = rj.bifurcation_diagram(v, thrust, "arm", (0.6, 1.5))
    assert below.critical is None and below.ok
    assert [b.label for b in below.branches] == ["straight", "port", "starboard"]
    assert not below.branches[0].stable.any() and all(b.stable.all() for b in below.branches[1:])
    above = rj.bifurcation_diagram(v, thrust, "arm", (2.2, 3.0))
    assert above.critical is None and len(above.branches) == 1 and above.branches[0].stable.all()


# --------------------------------------------------------------------------------------
# Bad input and statuses


@pytest.mark.parametrize(
    "kwargs, field, rule",
    [
        (dict(rudder_bounds=(-0.3, 0.2)), "rudder_bounds", "maximum deflection"),
        (dict(rudder_bounds=(-0.1, 14 * DEG)), "rudder_bounds", "maximum deflection"),
        (dict(rudder_bounds=(0.05, 0.2)), "rudder_bounds", "lo <= 0 <= hi"),
        (dict(rudder_bounds=(0.0, 0.0)), "rudder_bounds", "lo < hi"),
        (dict(rudder_bounds=(float("nan"), 0.1)), "rudder_bounds", "finite"),
        (dict(rudder_bounds=0.2), "rudder_bounds", "pair"),
        (dict(thrust=-1.0), "thrust", "must be > 0"),
        (dict(ds_max=0.0), "ds_max", "must be in [1e-6, 1]"),
        (dict(max_points=1), "max_points", ">= 2"),
    ],
)
def test_bad_spiral_input_is_refused_naming_the_field(thrust, kwargs, field, rule):
    kwargs = dict(kwargs)
    T = kwargs.pop("thrust", thrust)
    with pytest.raises(rj.ParameterError) as e:
        rj.spiral_curve(rj.preset("cfd"), T, **kwargs)
    assert e.value.field == field and rule in str(e.value)


def test_bad_batch_and_diagram_input_is_refused_naming_the_field(thrust):
    v = rj.preset("cfd")
    cases = [
        (lambda: rj.spiral_curve(rj.stack_vehicles([rj.stack_vehicles([v, v])] * 2), thrust), "vehicle"),
        (lambda: rj.spiral_curve("cfd", thrust), "vehicle"),
        (lambda: rj.spiral_curve(rj.stack_vehicles([v, v]), [1.0, 2.0, 3.0]), "thrust"),
        (lambda: rj.spiral_curve(rj.stack_vehicles([v, v]), thrust, rudder_bounds=(-1.0, 1.0)), "rudder_bounds"),
        (lambda: rj.bifurcation_diagram(v, thrust, "tail"), "which"),
        (lambda: rj.bifurcation_diagram(v, thrust, "arm", (0.0, 2.0)), "bounds"),
        (lambda: rj.bifurcation_diagram(v, thrust, "arm", (2.0, 1.0)), "bounds"),
        (lambda: rj.bifurcation_diagram(v, 0.0), "thrust"),
    ]
    for call, field in cases:
        with pytest.raises(rj.ParameterError) as e:
            call()
        assert e.value.field == field


def test_a_curve_that_does_not_reach_its_bounds_is_a_status_not_an_exception(thrust):
    # Steps of at most 1e-3 fill the 400 points of each march before a rudder bound.
    c = rj.spiral_curve(rj.preset("cfd"), thrust, ds_max=1e-3)
    assert c.status_name[:2] == ("max_points", "max_points") and not c.ok
    assert np.abs(c.rudder[c.piece == 0]).max() < float(rj.preset("cfd").rudder.max_deflection)


def test_narrow_bounds_keep_every_steady_turn_within_them(thrust):
    # Within +-3 deg the nominal curve falls into three pieces: the saddles through x0
    # and the two stable turns, which leave the bounds past the folds and come back.
    v = rj.preset("cfd")
    c = rj.spiral_curve(v, thrust, rudder_bounds=(-3 * DEG, 3 * DEG))
    assert c.ok and len(c.status) == 4 and not c.folds
    assert c.loop_width_deg == pytest.approx(6.0, abs=1e-12)  # the two stable turns coexist throughout
    assert sorted(set(c.piece.tolist())) == [0, 1, 2]
    assert not c.stable[c.piece == 0].any() and c.stable[c.piece > 0].all()
    assert [b.stable for b in c.branches()] == [False, True, True]
    for dr in np.array([-2.5, 0.7, 2.9]) * DEG:
        found = [e.state / U0 for e in rj.find_equilibria(v, thrust, rudder=dr) if e.u > 0]
        on_curve = crossings(c, dr)
        assert len(found) == len(on_curve) == 3
        np.testing.assert_allclose(on_curve, found, atol=1e-6, rtol=0)  # ds_max 0.02: Hermite to ~1e-7
    # A bound at 0: one march from x0 (it folds back to dr = 0), the port turns from the other bound.
    half = rj.spiral_curve(v, thrust, rudder_bounds=(0.0, 0.2))
    assert half.status[:2] == (rj.Status.p_bound, None) and half.status_name[:2] == ("p_bound", "skipped")
    assert half.ok and len(half.status) == 3 and half.to_dict()["status"][:2] == ["p_bound", "skipped"]
    assert half.rudder.min() == 0.0 and half.rudder.max() == 0.2 and len(half.folds) == 1
    for dr in (0.02, 0.15):
        assert len(crossings(half, dr)) == (3 if dr < half.folds[0].rudder else 1)


def test_json_shape(curves):
    d = curves[1.0].to_dict()
    assert set(d) >= {"folds", "loop_width_deg", "status", "ok"}
    assert [set(f) >= {"rudder_deg", "r"} for f in d["folds"]] == [True, True]
    assert "curve" in curves[2.0].to_dict(points=True)
    json.dumps(curves[2.0].to_dict(points=True))  # plain numbers only
    # Results hold codes; the JSON writes their names, as before.
    assert d["status"] == ["p_bound", "p_bound"] and all(type(c) is int for c in curves[1.0].status)
    diagram = rj.bifurcation_diagram(rj.preset("cfd"), 8.7975, "arm", (2.2, 3.0))
    dd = json.loads(json.dumps(diagram.to_dict()))
    assert [b["status"] for b in dd["branches"]] == [b.status_name for b in diagram.branches]
    assert all(type(b.status) is int and b.branch.status == b.status for b in diagram.branches)
