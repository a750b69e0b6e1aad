"""Pseudo-arclength continuation: normal forms, independent scipy root finds, the REMUS
pitchfork of Fig. 14 (arm and area scale), bad input, statuses, jit and vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import remus_jax as rj
from remus_jax._continuation import (
    Branch,
    BranchPoint,
    continuation,
    PseudoArclength,
    switch_branch,
)
from reference import eq10_rates, hermite_at, scaled_totals, sway_yaw_matrix

# --------------------------------------------------------------------------------------
# Residuals. One compiled march serves every 1-D normal form: F is a polynomial
# sum_ij c[i, j] x^i p^j whose coefficients are `args`.

TRACES = {"poly": 0}


def poly(x, p, c):
    TRACES["poly"] += 1  # counts traces, not calls: a compiled march does not trace again
    xs = jnp.stack([jnp.ones_like(x[0]), x[0], x[0] ** 2, x[0] ** 3])  # not x ** arange: d(x^0)/dx is nan at 0
    ps = jnp.stack([jnp.ones_like(p), p, p**2])
    return (xs @ c @ ps)[None]


def coeffs(**terms):
    """c[i, j] from terms named like x2p0=-1 (the coefficient of x^2 p^0)."""
    c = np.zeros((4, 3))
    for name, value in terms.items():
        c[int(name[1]), int(name[3])] = value
    return jnp.asarray(c)


FOLD = coeffs(x0p1=1.0, x2p0=-1.0)  # x' = p - x^2
PITCHFORK = coeffs(x1p1=1.0, x3p0=-1.0)  # x' = p x - x^3
TRANSCRITICAL = coeffs(x1p1=1.0, x2p0=-1.0)  # x' = p x - x^2
CIRCLE = coeffs(x2p0=1.0, x0p2=1.0, x0p0=-1.0)  # x^2 + p^2 = 1


def s_curve(x, p, args):
    # x' = p + x - x^3/3, y' = -y: two folds at (x, p) = (1, -2/3) and (-1, 2/3).
    return jnp.stack([p + x[0] - x[0] ** 3 / 3, -x[1]])


def s_curve_numpy(x, p):
    return p + x - x**3 / 3


U0 = 1.5
ARM, AREA = jnp.asarray(True), jnp.asarray(False)  # arrays, not Python bools: one compiled march for both


def remus(x, k, args):
    """Eq. 11 in x = nu/U0, divided by U0^2, with the rudder arm (or area) scaled by k."""
    vehicle, thrust, on_arm = args
    scaled = rj.scale_rudder(vehicle, area_scale=jnp.where(on_arm, 1.0, k), arm_scale=jnp.where(on_arm, k, 1.0))
    return rj.rates(rj.compile_model(scaled, thrust), x * U0) / U0**2


# --------------------------------------------------------------------------------------
# Fixtures: every march of a residual shares one compiled function.

P1 = dict(p_bounds=(-1.0, 1.0), solver=PseudoArclength(ds_max=0.05))


@pytest.fixture(scope="module")
def fold_branch():
    return continuation(poly, [1.0], 1.0, FOLD, direction=-1, **P1)


@pytest.fixture(scope="module")
def trivial_pitchfork():
    return continuation(poly, [0.0], -1.0, PITCHFORK, **P1)


@pytest.fixture(scope="module")
def parabola():
    return continuation(poly, [1.0], 1.0, PITCHFORK, direction=-1, **P1)


@pytest.fixture(scope="module")
def s_branch():
    return continuation(s_curve, [2.3, 0.0], 2.0, p_bounds=(-2.0, 2.0), direction=-1,
                        solver=PseudoArclength(ds_max=0.02, max_points=600))


@pytest.fixture(scope="module")
def cfd_problem():
    v = rj.preset("cfd")
    T = rj.thrust_for_speed(v, U0)
    turns = [e for e in rj.find_equilibria(v, T) if e.stable and e.r > 0]
    assert len(turns) == 1
    return v, T, turns[0].state / U0


R_OPTS = dict(p_bounds=(1.0, 3.0), solver=PseudoArclength(ds_max=0.02))


@pytest.fixture(scope="module")
def remus_turn(cfd_problem):
    """The stable starboard turn at k = 1, continued in the arm scale up to 3."""
    v, T, x1 = cfd_problem
    return continuation(remus, x1, 1.0, (v, T, ARM), **R_OPTS)


@pytest.fixture(scope="module")
def remus_x0(cfd_problem):
    """x0 = (U0, 0, 0) at k = 1, continued in the arm scale up to 3."""
    v, T, _ = cfd_problem
    return continuation(remus, [1.0, 0.0, 0.0], 1.0, (v, T, ARM), **R_OPTS)


@pytest.fixture(scope="module")
def k_arm_numpy():
    """The critical arm scale from the independent numpy model: det of the sway-yaw block = 0."""
    f = lambda k: np.linalg.det(sway_yaw_matrix(scaled_totals("cfd", arm_scale=k)))  # noqa: E731
    return scipy.optimize.brentq(f, 1.0, 3.0, xtol=1e-15, rtol=1e-15)


# --------------------------------------------------------------------------------------
# 1. Normal forms


def test_fold_of_p_minus_x2_is_located_at_the_origin_to_1e10(fold_branch):
    b = fold_branch
    assert b.status_name == "p_bound" and b.p[0] == 1.0 and b.p[-1] == 1.0 and not b.branch_points
    assert len(b.folds) == 1
    f = b.folds[0]
    assert f.converged and abs(f.p) < 1e-10 and abs(f.x[0]) < 1e-10 and f.sigma_min < 1e-10
    # The march went down the stable half x > 0 and back up the unstable half x < 0.
    np.testing.assert_allclose(b.x[:, 0] ** 2, b.p, atol=1e-10)
    away = np.abs(b.x[:, 0]) > 1e-6
    assert np.array_equal(b.stable[away], b.x[away, 0] > 0)
    assert b.x[0, 0] == pytest.approx(1.0) and b.x[-1, 0] == pytest.approx(-1.0)


def test_pitchfork_branch_point_at_the_origin_and_switching_finds_x_equal_pm_sqrt_p(trivial_pitchfork):
    b = trivial_pitchfork
    assert b.status_name == "p_bound" and not b.folds and len(b.branch_points) == 1
    np.testing.assert_array_equal(b.x, 0.0)
    bp = b.branch_points[0]
    assert bp.kind == "simple" and bp.converged and abs(bp.p) < 1e-10 and abs(bp.x[0]) < 1e-10
    np.testing.assert_allclose(np.abs(bp.direction), [1.0, 0.0], atol=1e-10)  # the new branch is vertical
    assert np.array_equal(b.stable, b.p < 0)  # x = 0 loses stability at the pitchfork
    plus, minus = switch_branch(poly, bp, PITCHFORK, **P1)
    signs = set()
    for side in (plus, minus):
        assert side.status_name == "p_bound" and side.p[-1] == 1.0
        np.testing.assert_allclose(side.x[:, 0] ** 2, side.p, atol=1e-10)
        assert side.stable.all()  # supercritical: both new branches are stable
        signs.add(float(np.sign(side.x[-1, 0])))
        assert side.x[-1, 0] ** 2 == pytest.approx(1.0, abs=1e-10)
    assert signs == {1.0, -1.0}


def test_the_parabola_of_the_pitchfork_passes_its_branch_point_and_is_not_reported_as_a_fold(parabola):
    b = parabola
    assert b.status_name == "p_bound" and not b.folds and len(b.branch_points) == 1
    assert abs(b.branch_points[0].p) < 1e-10 and abs(b.branch_points[0].x[0]) < 1e-10
    assert b.x[-1, 0] == pytest.approx(-1.0)  # through (0, 0) to the other half
    np.testing.assert_allclose(b.x[:, 0] ** 2, b.p, atol=1e-10)


def test_transcritical_exchange_of_stability_and_switching_finds_x_equal_p():
    b = continuation(poly, [0.0], -1.0, TRANSCRITICAL, **P1)
    (bp,) = b.branch_points
    assert abs(bp.p) < 1e-10
    assert np.array_equal(b.stable, b.p < 0)
    plus, minus = switch_branch(poly, bp, TRANSCRITICAL, **P1)
    for side in (plus, minus):
        np.testing.assert_allclose(side.x[:, 0], side.p, atol=1e-10)
        assert np.array_equal(side.stable, side.p > 0)
    assert {plus.p[-1], minus.p[-1]} == {-1.0, 1.0}


def test_a_circle_is_followed_round_to_its_start_with_two_folds():
    b = continuation(poly, [1.0], 0.0, CIRCLE, p_bounds=(-2.0, 2.0), solver=PseudoArclength(ds_max=0.05))
    assert b.status_name == "closed"
    assert b.x[-1, 0] == b.x[0, 0] and b.p[-1] == b.p[0]  # the first point, stored again
    np.testing.assert_allclose(b.x[:, 0] ** 2 + b.p**2, 1.0, atol=1e-10)
    assert sorted(round(f.p, 12) for f in b.folds) == [-1.0, 1.0]
    assert all(abs(f.x[0]) < 1e-10 for f in b.folds)


def test_s_curve_two_folds_to_1e10_and_hysteresis(s_branch):
    b = s_branch
    assert b.status_name == "p_bound" and b.p[0] == 2.0 and b.p[-1] == -2.0 and not b.branch_points
    assert len(b.folds) == 2
    lower, upper = b.folds  # in the order of the march: first the fold at x = 1
    assert lower.p == pytest.approx(-2 / 3, abs=1e-10) and lower.x == pytest.approx([1.0, 0.0], abs=1e-10)
    assert upper.p == pytest.approx(2 / 3, abs=1e-10) and upper.x == pytest.approx([-1.0, 0.0], abs=1e-10)
    np.testing.assert_array_equal(b.x[:, 1], 0.0)
    # Stable exactly on the outer pieces |x| > 1; the middle piece, between the folds, is not.
    away = np.abs(np.abs(b.x[:, 0]) - 1) > 1e-6
    assert np.array_equal(b.stable[away], np.abs(b.x[away, 0]) > 1)
    # Hysteresis: between the folds three equilibria coexist, two of them stable.
    for p in (-0.5, 0.0, 0.5):
        assert len(hermite_at(b, p)) == 3
    for p in (-1.0, 1.0):
        assert len(hermite_at(b, p)) == 1


# --------------------------------------------------------------------------------------
# 2. Against independent scipy root finds


def test_every_s_curve_point_is_a_root_that_brentq_finds_at_the_same_p(s_branch):
    b = s_branch
    for x, p in zip(b.x[:, 0], b.p):
        root = scipy.optimize.brentq(s_curve_numpy, x - 1e-3, x + 1e-3, args=(p,), xtol=1e-15, rtol=1e-15)
        assert abs(root - x) < 1e-10


def test_the_s_curve_passes_through_a_grid_of_brentq_roots_to_1e8(s_branch):
    for p in np.linspace(-1.9, 1.9, 39):
        brackets = [(-3.0, -1.0), (-1.0, 1.0), (1.0, 3.0)]
        roots = sorted(
            scipy.optimize.brentq(s_curve_numpy, lo, hi, args=(p,), xtol=1e-15, rtol=1e-15)
            for lo, hi in brackets
            if s_curve_numpy(lo, p) * s_curve_numpy(hi, p) < 0
        )
        on_branch = sorted(x[0] for x in hermite_at(s_branch, p))
        assert len(on_branch) == len(roots)
        np.testing.assert_allclose(on_branch, roots, atol=1e-8, rtol=0)


# --------------------------------------------------------------------------------------
# 3. The REMUS pitchfork of Fig. 14


def test_cfd_turn_continued_in_the_arm_meets_x0_at_the_critical_factor_and_goes_on_along_x0(
    remus_turn, k_arm_numpy
):
    b = remus_turn
    assert b.status_name == "p_bound" and b.p[0] == 1.0 and b.p[-1] == 3.0 and not b.folds
    # The turn shrinks into x0 and the march turns the corner onto x0's branch there.
    (corner,) = b.branch_points
    assert corner.kind == "corner"
    assert abs(corner.p - k_arm_numpy) < 1e-8
    assert abs(corner.p - rj.critical_scale(rj.preset("cfd"), "arm")) < 1e-8
    np.testing.assert_allclose(corner.x, [1.0, 0.0, 0.0], atol=1e-8)
    assert corner.sigma_min < 1e-8  # [F_x | F_p] has rank n - 1 there: a genuine branch point
    after = b.p > corner.p
    np.testing.assert_allclose(b.x[after], np.broadcast_to([1.0, 0.0, 0.0], b.x[after].shape), atol=1e-10)
    assert np.all(b.x[~after, 2] > 0)  # before it, the starboard turn
    assert b.stable.all()  # the stable turn, then the straight run, stable beyond k_c


def test_near_the_critical_factor_the_turn_shrinks_linearly_in_kc_minus_k_not_as_a_square_root(
    remus_turn, k_arm_numpy
):
    # v|v| drag makes F only once differentiable at v = r = 0: the branches meet x0 along
    # straight lines, with slope ratios constant as k -> k_c (a smooth pitchfork would give
    # sqrt(k_c - k)).
    b = remus_turn
    near = (b.p < k_arm_numpy) & (k_arm_numpy - b.p < 3e-2) & (k_arm_numpy - b.p > 1e-6)
    assert near.sum() >= 5
    slope = b.x[near, 2] / (k_arm_numpy - b.p[near])
    assert np.ptp(slope) / np.mean(slope) < 0.05
    ratio = b.x[near, 1] / b.x[near, 2]
    assert np.ptp(ratio) < 1e-2 * abs(np.mean(ratio))


def test_x0_branch_has_a_simple_branch_point_at_the_critical_arm_factor_to_1e10(remus_x0, k_arm_numpy):
    b = remus_x0
    assert b.status_name == "p_bound" and not b.folds
    np.testing.assert_allclose(b.x, np.broadcast_to([1.0, 0.0, 0.0], b.x.shape), atol=1e-14)
    (bp,) = b.branch_points
    assert bp.kind == "simple" and bp.converged and abs(bp.p - k_arm_numpy) < 1e-10
    assert np.array_equal(b.stable, b.p > bp.p)  # a saddle below k_c, straight-line stable above


def test_switching_at_the_arm_pitchfork_gives_the_two_mirror_turns_of_find_equilibria(cfd_problem, remus_x0):
    v, T, _ = cfd_problem
    (bp,) = remus_x0.branch_points
    plus, minus = switch_branch(remus, bp, (v, T, ARM), **R_OPTS)
    for side in (plus, minus):
        assert side.status_name == "p_bound" and side.p[-1] == 1.0 and side.stable.all() and not side.folds
        assert np.all(side.p < bp.p)  # the turns exist only below the critical scale
    np.testing.assert_allclose(plus.x[:, 1:], -minus.x[:, 1:], atol=1e-12)  # mirror pairs (v, r) -> -(v, r)
    np.testing.assert_allclose(plus.x[:, 0], minus.x[:, 0], atol=1e-12)
    turns = sorted((e.state / U0 for e in rj.find_equilibria(v, T) if e.stable), key=lambda s: s[2])
    ends = sorted((plus.x[-1], minus.x[-1]), key=lambda s: s[2])
    np.testing.assert_allclose(ends, turns, atol=1e-9)


def test_remus_turning_branch_points_are_roots_of_the_independent_eq10_found_by_fsolve(remus_turn):
    b = remus_turn
    T = 3.91 * U0**2
    for x, k in zip(b.x[::3], b.p[::3]):
        p = scaled_totals("cfd", arm_scale=k)
        nu = scipy.optimize.fsolve(lambda nu: eq10_rates(nu, p, T), x * U0 * (1 + 1e-4), xtol=1e-13)
        assert np.max(np.abs(eq10_rates(nu, p, T))) < 1e-12
        assert np.max(np.abs(nu / U0 - x)) < 1e-8


def test_remus_turning_branch_passes_through_a_grid_of_fsolve_roots_to_1e8(remus_turn, cfd_problem):
    _, T, x1 = cfd_problem
    guess = x1 * U0
    for k in np.linspace(1.05, 1.9, 18):
        p = scaled_totals("cfd", arm_scale=k)
        nu = scipy.optimize.fsolve(lambda nu: eq10_rates(nu, p, float(T)), guess, xtol=1e-13)
        assert np.max(np.abs(eq10_rates(nu, p, float(T)))) < 1e-12
        guess = nu  # a grid of root finds, each from the last (a natural-parameter sweep)
        (x,) = hermite_at(remus_turn, k)
        np.testing.assert_allclose(x, nu / U0, atol=1e-8, rtol=0)


def test_area_factor_branch_point_of_x0_is_at_critical_scale_area(cfd_problem):
    v, T, _ = cfd_problem
    b = continuation(remus, [1.0, 0.0, 0.0], 1.0, (v, T, AREA), **R_OPTS)
    (bp,) = b.branch_points
    f = lambda k: np.linalg.det(sway_yaw_matrix(scaled_totals("cfd", area_scale=k)))  # noqa: E731
    k_ref = scipy.optimize.brentq(f, 1.0, 3.0, xtol=1e-15, rtol=1e-15)
    assert abs(bp.p - k_ref) < 1e-10 and abs(bp.p - rj.critical_scale(v, "area")) < 1e-10


# --------------------------------------------------------------------------------------
# 4. Bad input, statuses, float32


@pytest.mark.parametrize(
    "change, field",
    [
        (dict(x0=[[[1.0]]]), "x0"),
        (dict(x0=[np.nan]), "x0"),
        (dict(x0=[1.0, 2.0]), "F"),  # F returns shape (1,) for x of shape (2,)
        (dict(p0=np.inf), "p0"),
        (dict(p0=5.0), "p0"),
        (dict(p_bounds=(1.0, -1.0)), "p_bounds"),
        (dict(p_bounds=(0.0,)), "p_bounds"),
        (dict(p_bounds=(-np.inf, 1.0)), "p_bounds"),
        (dict(p_bounds=(np.float32(-1.0), 1.0)), "p_bounds"),  # float32 has lost digits: the one bounds rule
        (dict(p_bounds=("-1", "1")), "p_bounds"),
        (dict(p_bounds=(True, 2.0)), "p_bounds"),
        (dict(ds=0.0), "ds"),
        (dict(ds=-0.1), "ds"),
        (dict(ds_min=1.0), "ds_min"),
        (dict(ds_max=1e-3), "ds_max"),
        (dict(max_points=1), "max_points"),
        (dict(max_points=2.5), "max_points"),
        (dict(fast_steps=0), "fast_steps"),
        (dict(solver="pseudo-arclength"), "solver"),
        (dict(max_steps=3), "max_steps"),
        (dict(direction=0), "direction"),
        (dict(tol=0.0), "tol"),
        (dict(max_angle=2.0), "max_angle"),
        (dict(corrector_steps=1), "corrector_steps"),
        (dict(max_events=0), "max_events"),
        (dict(x_bounds=(1.0, -1.0)), "x_bounds"),
        (dict(x_bounds=(0.0, np.nan)), "x_bounds"),
        (dict(x_bounds=(np.float32(0.0), 2.0)), "x_bounds"),
        (dict(x_bounds=([0.0, 0.0], 2.0)), "x_bounds"),  # a box of two components for x of one
        (dict(x_bounds=("0", 2.0)), "x_bounds"),
        (dict(x_bounds=(2.0, 3.0)), "x0"),  # x0 = 1 outside the box
        (dict(F=lambda x, p, a: x[0]), "F"),  # a scalar, not an array like x
        (dict(F=lambda x, p, a: x.astype(jnp.int32)), "F"),
        (dict(F=lambda x, p, a: undefined_name), "F"),  # noqa: F821
        (dict(F="poly"), "F"),
    ],
)
def test_bad_input_is_refused_before_tracing_naming_the_field(change, field):
    # The method's settings are refused when the PseudoArclength value is built.
    call = dict(F=poly, x0=[1.0], p0=1.0, args=FOLD, p_bounds=(-1.0, 1.0))
    settings = {k: v for k, v in change.items() if k in SOLVER_SETTINGS}
    call.update({k: v for k, v in change.items() if k not in SOLVER_SETTINGS})
    with pytest.raises(rj.ParameterError) as e:
        call.setdefault("solver", PseudoArclength(**{"ds": 0.01, **settings}))
        continuation(**call)
    assert e.value.field == field


SOLVER_SETTINGS = ("ds", "ds_min", "ds_max", "max_points", "max_steps", "tol", "max_angle", "corrector_steps",
                   "fast_steps", "max_events")


def test_counts_are_whole_numbers_as_everywhere_else():
    # The shared check_count: a float with no fraction is a count, a fraction or a bool is not.
    s = PseudoArclength(max_points=1e3, max_steps=2e4, corrector_steps=12.0)
    assert (s.max_points, s.max_steps, s.corrector_steps) == (1000, 20000, 12)
    assert isinstance(s.max_points, int)
    for bad in (True, 400.5, "400"):
        with pytest.raises(rj.ParameterError) as e:
            PseudoArclength(max_points=bad)
        assert e.value.field == "max_points"


def test_switch_branch_and_batch_refuse_bad_input(trivial_pitchfork):
    bp = trivial_pitchfork.branch_points[0]
    with pytest.raises(rj.ParameterError, match="bp"):
        switch_branch(poly, "not a branch point", PITCHFORK, p_bounds=(-1, 1))
    with pytest.raises(rj.ParameterError) as e:
        switch_branch(poly, bp, PITCHFORK, p_bounds=(0.5, 1.0))
    assert e.value.field == "p_bounds"
    with pytest.raises(rj.ParameterError) as e:
        switch_branch(poly, bp, PITCHFORK, p_bounds=(-1, 1), eps=0.0)
    assert e.value.field == "eps"
    with pytest.raises(rj.ParameterError) as e:
        continuation(poly, [[1.0], [1.0]], 1.0, jnp.stack([FOLD] * 3), p_bounds=(-1, 1))
    assert e.value.field == "args"
    with pytest.raises(rj.ParameterError) as e:
        continuation(poly, [[1.0], [np.nan]], 1.0, jnp.stack([FOLD] * 2), p_bounds=(-1, 1))
    assert e.value.field == "x0"


def test_a_start_without_an_equilibrium_is_status_start_failed_not_an_exception():
    b = continuation(poly, [0.5], -0.5, FOLD, **P1)  # p - x^2 = 0 has no real root at p < 0
    assert b.status_name == "start_failed" and len(b) == 0 and not b.ok


def test_a_march_that_leaves_its_box_stops_inside_with_status_x_bound(fold_branch):
    b = continuation(poly, [1.0], 1.0, FOLD, direction=-1, x_bounds=(0.25, 2.0), **P1)
    assert b.status_name == "x_bound" and not b.ok
    assert np.all(b.x >= 0.25) and b.x[-1, 0] < 0.3
    np.testing.assert_allclose(b.x, fold_branch.x[: len(b)])  # the same march, cut short


def test_a_minimum_step_too_large_for_the_fold_is_status_step_too_small():
    # Near the fold of p = x^2 (curvature 2) a step of 0.4 turns the tangent by more than
    # max_angle = 0.3 rad, and the step may not shrink.
    b = continuation(poly, [1.0], 1.0, FOLD, direction=-1, p_bounds=(-1.0, 1.0),
                     solver=PseudoArclength(ds=0.4, ds_min=0.4, ds_max=0.4))
    assert b.status_name == "step_too_small" and not b.ok and not b.branch_points
    assert 0 < b.x[-1, 0] < 1


def test_a_full_buffer_is_status_max_points(s_branch):
    # The S-curve's march again (same compiled code, 600 points), with steps too short to
    # reach p = -2.
    b = continuation(
        s_curve, [2.3, 0.0], 2.0, p_bounds=(-2.0, 2.0), direction=-1,
        solver=PseudoArclength(ds=0.005, ds_max=0.005, max_points=600),
    )
    assert b.status_name == "max_points" and len(b) == 600 and b.ok and b.p[-1] > -2.0
    np.testing.assert_allclose(b.x[:, 0] ** 3 / 3 - b.x[:, 0], b.p, atol=1e-10)


def test_a_march_out_of_attempts_is_status_max_steps_reached():
    # The fold's march at ds = 0.4 takes 20 attempts (4 rejected near the fold) to reach
    # p = -1; 16 attempts end it first, with 12 points stored and a buffer not yet full.
    b = continuation(poly, [1.0], 1.0, FOLD, direction=-1, p_bounds=(-1.0, 1.0),
                     solver=PseudoArclength(ds=0.4, ds_max=0.4, max_points=16, max_steps=16))
    assert b.status == rj.Status.max_steps_reached and b.status_name == "max_steps_reached" and not b.ok
    assert b.n_attempts == 16 and len(b) < 16


def test_every_end_of_a_march_is_a_status_code(fold_branch, s_branch):
    # The branch's name and code are one Status member, for the ends met in this file.
    ends = [fold_branch, s_branch, continuation(poly, [0.5], -0.5, FOLD, **P1),
            continuation(poly, [1.0], 1.0, FOLD, direction=-1, x_bounds=(0.25, 2.0), **P1)]
    assert [b.status_name for b in ends] == ["p_bound", "p_bound", "start_failed", "x_bound"]
    for b in ends:
        assert type(b.status) is int and rj.Status(b.status).name == b.status_name  # a code, as every result


def test_float32_is_refused_naming_jax_enable_x64():
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(rj.ParameterError) as e:
            continuation(poly, [1.0], 1.0, FOLD, p_bounds=(-1.0, 1.0))
    finally:
        jax.config.update("jax_enable_x64", True)
    assert e.value.field == "jax_enable_x64"


def test_results_print_their_numbers(fold_branch, trivial_pitchfork):
    text = repr(fold_branch)
    assert "status='p_bound'" in text and "Fold(p=" in text and "points=" in text
    assert "BranchPoint(kind='simple', p=" in repr(trivial_pitchfork)


# --------------------------------------------------------------------------------------
# 5. jit and vmap


def test_the_march_is_compiled_once_and_reused(fold_branch):
    before = TRACES["poly"]
    b = continuation(poly, [0.7], 0.49, FOLD * 2.0, direction=1, p_bounds=(-0.5, 0.9),
                     solver=PseudoArclength(ds=0.02, ds_max=0.05))
    assert TRACES["poly"] == before  # new numbers, bounds and steps: no new trace
    assert b.status_name == "p_bound" and b.p[-1] == 0.9


def test_a_vmapped_batch_equals_separate_runs(fold_branch, parabola):
    # Two parameter sets with different events (a fold; a branch point) in one call.
    batch = continuation(poly, [[1.0], [1.0]], 1.0, jnp.stack([FOLD, PITCHFORK]), direction=-1, **P1)
    for got, want in zip(batch, [fold_branch, parabola]):
        assert isinstance(got, Branch) and got.status == want.status and len(got) == len(want)
        np.testing.assert_allclose(got.x, want.x, atol=1e-13, rtol=0)
        np.testing.assert_allclose(got.p, want.p, atol=1e-13, rtol=0)
        assert [f.p for f in got.folds] == pytest.approx([f.p for f in want.folds], abs=1e-13)
        assert [b.p for b in got.branch_points] == pytest.approx([b.p for b in want.branch_points], abs=1e-13)
    assert len(batch[0].folds) == 1 and isinstance(batch[1].branch_points[0], BranchPoint)


# --------------------------------------------------------------------------------------
# 6. The documentation's example runs as written


def test_the_docs_example_runs_as_written():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "continuation.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) == 1
    ns: dict = {}
    exec(compile(blocks[0], "docs/continuation.md", "exec"), ns)  # noqa: S102 - our own documentation
    assert ns["turn"].branch_points[0].kind == "corner" and ns["turn"].stable.all()
