"""The numpy 6-DOF reference (tests/sixdof_reference.py) checked against itself and against
the printed numbers: the mass matrix, three writings of tau, the lumped coefficients, the
reduction to the horizontal model (Eq. 11-12, docs/theory.md), planar invariance, the two
current formulations, the neutral roll offset and the vertical-plane critical speed.
numpy and scipy only."""

import math

import numpy as np
import pytest
import scipy.integrate

import reference as ref3
import sixdof_reference as ref

PRESETS = ("cfd", "prestero")
#: The integrators' rtol = atol for the trajectory comparisons at 1e-9: two DOP853 runs
#: of these unstable vehicles at 1e-12 differ by up to about 4e-9 in r after 10 s (their
#: step sequences differ), at 1e-13 by about 1e-10 in the plane.
TOL = 1e-13
#: The same for the full 3-D run (roll, pitch, yaw): at 1e-13 the relative and ground runs
#: differ by up to 4e-10 (in p) over 10 s, at 3e-14 (near DOP853's floor of 100 eps) by 1.3e-10.
TOL_ROLL = 3e-14



def planar_params(preset="cfd", **kw):
    """The vehicle whose horizontal plane is invariant: z_g = 0, K_prop = 0, W = B."""
    return ref.params(preset, neutral=True, z_g=0.0, K_prop=0.0, **kw)


def random_fin_params(rng, preset):
    """A preset with random fin scalings of both pairs, half of them with Prestero's gain 9.64."""
    return ref.params(preset, fin_gain=9.64 if rng.uniform() < 0.5 else None,
                      rudder_area=rng.uniform(0.5, 2.0), rudder_arm=rng.uniform(0.5, 2.0),
                      stern_area=rng.uniform(0.5, 2.0), stern_arm=rng.uniform(0.5, 2.0))


def test_mass_matrix_is_the_printed_S3():
    p = ref.params()
    # The printed numbers are exact decimal sums (30.5 + 0.93, 30.5 x 0.0196, ...): rounding only.
    np.testing.assert_allclose(ref.mass_matrix(p), ref.PRINTED_M, rtol=0, atol=1e-13)
    np.testing.assert_allclose(ref.mass_matrix_generic(p), ref.PRINTED_M, rtol=0, atol=1e-13)
    assert np.array_equal(ref.mass_matrix(p), ref.mass_matrix(p).T)


def test_kinematics_are_the_printed_S10_S11(rng):
    for _ in range(20):
        phi, theta, psi = rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi)
        sf, cf, st, ct, ss, cs = (math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta),
                                  math.sin(psi), math.cos(psi))
        printed = np.array([
            [cs * ct, cs * st * sf - ss * cf, ss * sf + cs * cf * st],
            [ss * ct, cs * cf + sf * st * ss, st * ss * cf - cs * sf],
            [-st, ct * sf, ct * cf],
        ])
        R = ref.rotation(phi, theta, psi)
        np.testing.assert_allclose(R, printed, rtol=0, atol=1e-15)
        np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-15)
        pqr = rng.uniform(-1, 1, 3)
        T = ref.euler_rates_matrix(phi, theta)
        np.testing.assert_allclose(T @ pqr, [
            pqr[0] + sf * math.tan(theta) * pqr[1] + cf * math.tan(theta) * pqr[2],
            cf * pqr[1] - sf * pqr[2],
            (sf * pqr[1] + cf * pqr[2]) / ct,
        ], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("preset", PRESETS)
def test_three_writings_of_tau_agree_at_random_states(preset, rng):
    for _ in range(50):
        p = random_fin_params(rng, preset)
        nu = rng.uniform([-0.5, -1, -1, -2, -1, -1], [2.5, 1, 1, 2, 1, 1])
        phi, theta = rng.uniform(-math.pi, math.pi), rng.uniform(-1.4, 1.4)
        dr, ds = rng.uniform(-0.24, 0.24, 2)
        a = ref.tau_scalar(nu, phi, theta, dr, ds, p)
        scale = np.abs(a).max()
        for form in (ref.tau_matrix, ref.tau_prestero):
            b = form(nu, phi, theta, dr, ds, p)
            np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-13 * scale, err_msg=form.__name__)


def test_lumped_coefficients_are_section_3s_numbers():
    c = ref.lumped(ref.params())
    expected = dict(X_wq=-35.5, X_qq=-1.93, X_vr=35.5, X_rr=-1.93, Y_wp=35.5, Y_pq=1.93, Z_vp=-35.5,
                    Z_rp=1.93, M_vp=-1.93, M_rp=4.8096, M_uw=24.0, M_uq=-2.00, N_wp=-1.93, N_pq=-4.8096,
                    Z_uq=-5.22, Y_uudr=21.37044, Z_uuds=-21.37044, N_uudr=-13.63434072, M_uuds=-13.63434072)
    for k, v in expected.items():
        assert c[k] == pytest.approx(v, rel=1e-12, abs=1e-13), k


def test_params_options_and_the_fin_share_rule():
    p = ref.params()
    assert p["T"] == pytest.approx(3.91 * 1.5**2, rel=1e-15)
    assert ref.params("prestero")["T"] == pytest.approx(3.87 * 1.5**2, rel=1e-15)
    assert ref.params(neutral=True)["B"] == p["W"] == 299.0 and p["B"] == 306.0
    assert ref.params(Mqq=-9.40)["M_qq"] == -9.40
    g = ref.params(fin_gain=9.64)
    assert (g["G_r"], g["G_s"]) == (9.64, 9.64)
    # At the nominal fins the totals stay as tabulated (the share taken away and put back).
    for k in ("Y_uv", "Y_ur", "N_uv", "N_ur", "Z_uw", "Z_uq", "M_uw", "M_uq"):
        assert g[k] == pytest.approx(p[k], rel=1e-14, abs=1e-14), k
    with pytest.raises(KeyError):
        ref.params(zg=0.0)
    # Horizontal: the same rule as the 3-DOF reference's rudder split (tests/reference.py).
    for preset in PRESETS:
        for area, arm in ((1.0, 1.0), (1.7, 1.0), (1.0, 2.2), (0.6, 1.4)):
            q = ref.params(preset, rudder_area=area, rudder_arm=arm)
            t = ref3.scaled_totals(preset, area, arm)
            for k in ("Yuv", "Yur", "Nuv", "Nur"):
                assert q[k[0] + "_" + k[1:]] == pytest.approx(t[k], rel=1e-14, abs=1e-14), (preset, k)
            assert q["G_r"] == pytest.approx(1030 * 3.12 * 0.00665 * area, rel=1e-15)
            assert q["x_r"] == pytest.approx(-0.638 * arm, rel=1e-15)
    # Vertical: twice the area adds one more fin share (-G, +G x, +G x, -G x^2).
    G, x = 21.37044, -0.638
    v = ref.params(stern_area=2.0)
    for k, share in zip(("Z_uw", "Z_uq", "M_uw", "M_uq"), (-G, G * x, G * x, -G * x * x)):
        assert v[k] == pytest.approx(p[k] + share, rel=1e-13), k


@pytest.mark.parametrize("preset", PRESETS)
def test_constrained_rows_are_eq_11_12(preset, rng):
    for area, arm in ((1.0, 1.0), (1.5, 2.0)):
        p = ref.params(preset, rudder_area=area, rudder_arm=arm)
        for _ in range(20):
            u, v, r = rng.uniform(-0.5, 2.5), rng.uniform(-1, 1), rng.uniform(-1, 1)
            dr = rng.uniform(-0.24, 0.24)
            a, b = ref.reduced_3dof(u, v, r, dr, p), ref.eq12_rates(u, v, r, dr, p)
            np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13 * np.abs(a).max())


@pytest.mark.parametrize("preset", PRESETS)
def test_unconstrained_planar_vehicle_is_eq_11_12(preset, rng):
    p = planar_params(preset)
    for _ in range(20):
        u, v, r = rng.uniform(-0.5, 2.5), rng.uniform(-1, 1), rng.uniform(-1, 1)
        dr = rng.uniform(-0.24, 0.24)
        a = ref.accel([u, v, 0, 0, 0, r], 0.0, 0.0, dr, 0.0, p)
        np.testing.assert_array_equal(a[2:5], 0.0)
        np.testing.assert_allclose(a[[0, 1, 5]], ref.eq12_rates(u, v, r, dr, p), rtol=1e-13,
                                   atol=1e-13 * np.abs(a).max())


def test_planar_vehicle_stays_planar_and_runs_the_3dof_track():
    p = planar_params()
    x0 = np.zeros(12)
    x0[[0, 1, 5, 11]] = 1.4, 0.1, 0.05, 0.3
    ts = np.linspace(0.0, 10.0, 21)
    dr = lambda t, x: 0.1 * math.sin(0.5 * t)  # noqa: E731
    sol = ref.simulate(x0, 10.0, p, dr, 0.0, t_eval=ts, rtol=TOL, atol=TOL)
    assert sol.success
    np.testing.assert_array_equal(sol.y[[2, 3, 4, 8, 9, 10]], 0.0)

    def three(t, y):
        u, v, r, _, _, psi = y
        du, dv, dr_ = ref.eq12_rates(u, v, r, dr(t, None), p)
        return [du, dv, dr_, u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi), r]

    s3 = scipy.integrate.solve_ivp(three, (0, 10.0), x0[[0, 1, 5, 6, 7, 11]], method="DOP853", t_eval=ts,
                                   rtol=TOL, atol=TOL)
    np.testing.assert_allclose(sol.y[[0, 1, 5, 6, 7, 11]], s3.y, rtol=0, atol=1e-9)


def test_planar_vehicle_in_a_current_runs_the_3dof_reference_track():
    # dr = 0 and a horizontal current: tests/reference.py's full_rates (Eq. 10, Eq. 16 with a current).
    p = planar_params()
    uc, beta = 0.4, 2.0
    x0 = np.zeros(12)
    x0[[0, 1, 5, 11]] = 1.3, -0.1, 0.08, -0.5
    ts = np.linspace(0.0, 10.0, 11)
    sol = ref.simulate(x0, 10.0, p, current=(uc * math.cos(beta), uc * math.sin(beta), 0.0), t_eval=ts,
                       rtol=TOL, atol=TOL)
    s3 = scipy.integrate.solve_ivp(lambda t, y: ref3.full_rates(y, ref3.totals("cfd"), p["T"], uc, beta),
                                   (0, 10.0), x0[[0, 1, 5, 6, 7, 11]], method="DOP853", t_eval=ts,
                                   rtol=TOL, atol=TOL)
    np.testing.assert_array_equal(sol.y[[2, 3, 4, 8, 9, 10]], 0.0)
    np.testing.assert_allclose(sol.y[[0, 1, 5, 6, 7, 11]], s3.y, rtol=0, atol=1e-9)


@pytest.mark.parametrize("preset", PRESETS)
def test_relative_and_ground_forms_give_the_same_track_in_a_3d_current(preset):
    p = ref.params(preset)
    current = (0.3, -0.4, 0.05)
    x0 = np.zeros(12)
    x0[:6] = 1.5, 0.05, -0.02, 0.1, 0.02, -0.05
    x0[9:12] = 0.05, 0.1, 0.7
    ts = np.linspace(0.0, 10.0, 11)
    dr = lambda t, x: 0.08 * math.cos(0.7 * t)  # noqa: E731  (a function of t: the same in both forms)
    rel = ref.simulate(x0, 10.0, p, dr, -0.02, current, t_eval=ts, rtol=TOL_ROLL, atol=TOL_ROLL)
    gnd = ref.simulate(ref.ground_state(x0, current), 10.0, p, dr, -0.02, current, t_eval=ts, ground=True,
                       rtol=TOL_ROLL, atol=TOL_ROLL)
    assert rel.success and gnd.success
    back = np.array([ref.ground_state(x, current) for x in rel.y.T]).T
    # The track (position, attitude) and the ground velocities.
    np.testing.assert_allclose(gnd.y, back, rtol=0, atol=1e-9)
    # (and the current is not invisible: without it the track differs by metres)
    calm = ref.simulate(x0, 10.0, p, dr, -0.02, t_eval=ts)
    assert np.abs(calm.y[6:9, -1] - rel.y[6:9, -1]).max() > 1.0


def test_neutral_roll_offset_is_an_equilibrium():
    p = ref.params(neutral=True)
    x = ref.straight_state(p, psi=0.4)
    assert math.degrees(x[9]) == pytest.approx(-5.316411, abs=5e-7)
    f = ref.rhs(0.0, x, p, 0.0, 0.0)
    np.testing.assert_allclose(f[:6], 0.0, atol=1e-12)
    np.testing.assert_allclose(f[8:], 0.0, atol=1e-12)  # depth and attitude held
    np.testing.assert_allclose(f[6:8], [1.5 * math.cos(0.4), 1.5 * math.sin(0.4)], rtol=1e-14)
    for form in ("matrix", "prestero"):
        np.testing.assert_allclose(ref.accel(x[:6], x[9], x[10], 0.0, 0.0, p, form=form), 0.0, atol=1e-12)
    # Level (phi = 0) it rolls: K_prop is unbalanced; and with B = 306 N it is no equilibrium.
    level = x.copy()
    level[9] = 0.0
    assert ref.rhs(0.0, level, p, 0.0, 0.0)[3] < -1.0
    assert abs(ref.rhs(0.0, x, ref.params(), 0.0, 0.0)[2]) > 0.05


def test_vertical_linear_model_is_section_6():
    p = ref.params(neutral=True)
    A, b, eig = ref.vertical_linear(p, 1.0)
    Mv = np.array([[66.0, 1.93], [1.93, 8.33]])
    F = np.array([[-28.6, 25.28, 0.0], [24.0, -2.00, -5.8604]])
    np.testing.assert_allclose(Mv @ A[:2], F, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(A[2], [0.0, 1.0, 0.0])
    np.testing.assert_allclose(Mv @ b[:2], [-21.37044, -13.63434072], rtol=1e-12)
    # The linearisation is the full model's: central differences of accel's Z and M rows
    # at straight level running with K_prop = 0 and u held (u' = 0 by the constraint).
    q = ref.params(neutral=True, K_prop=0.0)
    # w|w|, q|q| have a kink at 0: a central difference of step h gives Z_ww h there, which
    # 2 D(h) - D(2 h) removes exactly (the smooth terms keep an O(h^2) error).
    h = 1e-5
    rows = [2, 4]
    M = ref.mass_matrix(q)[np.ix_(rows, rows)]

    def zm(w, qq, theta):
        return np.linalg.solve(M, ref.tau_scalar([1.0, 0, w, 0, qq, 0], 0.0, theta, 0.0, 0.0, q)[rows])

    def central(e, step):
        return (zm(*(step * e)) - zm(*(-step * e))) / (2 * step)

    J = np.array([2 * central(e, h) - central(e, 2 * h) for e in np.eye(3)]).T
    np.testing.assert_allclose(J, A[:2], rtol=1e-7, atol=1e-7)


def test_critical_pitch_speed_is_about_0_59():
    p = ref.params(neutral=True)
    U = ref.critical_pitch_speed(p)
    assert U == pytest.approx(0.5882, abs=1e-4)
    below, above = ref.vertical_linear(p, 0.98 * U)[2], ref.vertical_linear(p, 1.02 * U)[2]
    assert below.real.max() < 0 < above.real.max()
    # a complex pair crosses the imaginary axis
    crossing = ref.vertical_linear(p, U)[2]
    k = np.argmax(crossing.real)
    assert abs(crossing[k].imag) > 0.1 and abs(crossing[k].real) < 1e-10


# --- trim, linearisation, vertical-plane stability and the stern-plane design ---------------

#: trim's residual bound: hybr at xtol 1e-14 ends at a few eps of the largest force (about 9 N).
TRIM_TOL = 1e-12


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("hold_speed", (False, True))
def test_trim_is_an_equilibrium_at_constant_depth(preset, hold_speed):
    p = ref.params(preset)  # W = 299 N, B = 306 N, K_prop = -0.543 N m
    tr = ref.trim(p, 1.5, hold_speed=hold_speed)
    assert tr["residual"] < TRIM_TOL
    f = ref.rhs(0.0, tr["x"], dict(p, T=tr["T"]), tr["dr"], tr["ds"])
    np.testing.assert_allclose(np.delete(f, [6, 7]), 0.0, atol=TRIM_TOL)  # nu', depth, attitude held
    u, v, w, phi, theta = (tr[k] for k in ("u", "v", "w", "phi", "theta"))
    # The X row at p = q = r = 0 is X_uu u|u| + T - (W - B) sin(theta) (S4-S9), the K row
    # K_prop - z_g W cos(theta) sin(phi) (a22 = a33: S5's K_A vanishes), z_D' = 0 is S10's third row.
    assert p["X_uu"] * u * abs(u) + tr["T"] - (p["W"] - p["B"]) * math.sin(theta) == pytest.approx(0.0, abs=TRIM_TOL)
    assert math.sin(phi) == pytest.approx(p["K_prop"] / (p["z_g"] * p["W"] * math.cos(theta)), rel=1e-12)
    assert -math.sin(theta) * u + math.cos(theta) * (math.sin(phi) * v + math.cos(phi) * w) == pytest.approx(
        0.0, abs=TRIM_TOL)
    ground = ref.rotation(phi, theta, 0.0) @ np.array([u, v, w])
    assert tr["speed"] == pytest.approx(math.hypot(ground[0], ground[1]), rel=1e-15)
    if hold_speed:
        assert tr["speed"] == pytest.approx(1.5, rel=1e-12)
    else:
        assert tr["T"] == -p["X_uu"] * 1.5**2
    # (and a trim is not trivially met: the level state with the planes at 0 is no equilibrium)
    assert np.abs(ref.rhs(0.0, ref.straight_state(p), p, 0.0, 0.0)[:6]).max() > 0.05


def test_neutral_trim_is_level_with_the_planes_at_zero():
    for kw, phi0 in ((dict(K_prop=0.0), 0.0), (dict(), math.asin(-0.543 / (0.0196 * 299.0)))):
        p = ref.params(neutral=True, **kw)
        for hold_speed in (False, True):
            tr = ref.trim(p, 1.5, hold_speed=hold_speed)
            for k in ("v", "w", "theta", "ds", "dr"):
                assert abs(tr[k]) < 1e-13, (kw, k)
            assert tr["phi"] == pytest.approx(phi0, abs=1e-13)
            assert tr["u"] == pytest.approx(1.5, rel=1e-14) and tr["T"] == pytest.approx(3.91 * 2.25, rel=1e-14)


def test_a_buoyant_vehicle_trims_nose_down():
    p = ref.params()  # B - W = 7 N
    tr = ref.trim(p, 1.5)
    # B > W: the vehicle holds its depth nose down (theta < 0, S1) with the planes at ds < 0,
    # which by S1's convention is the nose-up deflection: the planes' force pushes the tail
    # down (Z_f > 0, adding to the hull's downward lift, together 7 N) and their moment
    # (M_f > 0) balances the nose-down Munk moment (a33 - a11) u w of the attitude.
    assert math.degrees(tr["theta"]) == pytest.approx(-2.6935, abs=1e-3)
    assert math.degrees(tr["ds"]) == pytest.approx(-4.2369, abs=1e-3)
    assert tr["w"] == pytest.approx(-0.06919, abs=1e-4)
    u, w, ds = tr["u"], tr["w"], tr["ds"]
    Z_f, M_f = -p["G_s"] * u * u * ds, p["G_s"] * p["x_s"] * u * u * ds
    munk = (p["a33"] - p["a11"]) * u * w
    assert Z_f > 0 and M_f > 0 and munk < 0
    # W > B by the same 7 N mirrors it (the trim equations are odd in (v, w, theta, dr, ds, W - B)).
    heavy = ref.trim(ref.params(B=292.0), 1.5)
    for k in ("v", "w", "theta", "ds", "dr"):
        assert heavy[k] == pytest.approx(-tr[k], rel=1e-10), k
    assert heavy["u"] == pytest.approx(tr["u"], rel=1e-13) and heavy["phi"] == pytest.approx(tr["phi"], rel=1e-12)


def test_max_buoyancy_is_where_the_planes_saturate_or_the_branch_folds():
    p = ref.params()
    held = ref.max_buoyancy(p, 1.5)
    assert held["up"] == pytest.approx(19.300, abs=1e-3) and held["down"] == pytest.approx(held["up"], rel=1e-10)
    assert held["limit_up"] == held["limit_down"] == "planes"
    assert held["ds_up"] == pytest.approx(-ref.DS_MAX, abs=1e-12)
    assert held["ds_down"] == pytest.approx(ref.DS_MAX, abs=1e-12)
    edge = ref.trim(ref.params(B=299.0 + held["up"]), 1.5, ds_max=None)
    assert edge["ds"] == pytest.approx(-ref.DS_MAX, rel=1e-9)
    assert edge["theta"] == pytest.approx(held["theta_up"], rel=1e-9)
    assert abs(ref.trim(ref.params(B=299.0 + 0.99 * held["up"]), 1.5)["ds"]) < ref.DS_MAX
    with pytest.raises(ref.NoTrim, match="planes need") as err:
        ref.trim(ref.params(B=299.0 + 1.01 * held["up"]), 1.5)  # a trim, but beyond 13.6 deg
    assert err.value.max_buoyancy["up"] == pytest.approx(held["up"], rel=1e-12)
    # At 1.0 m/s and the fixed thrust the branch folds (theta about -14 deg) before the planes
    # saturate: a little more buoyancy and there is no trim at any deflection.
    slow = ref.max_buoyancy(p, 1.0)
    assert slow["limit_up"] == "fold" and abs(slow["ds_up"]) < ref.DS_MAX
    assert slow["up"] == pytest.approx(9.0500, abs=1e-3)
    near = ref.trim(ref.params(B=299.0 + 0.99 * slow["up"]), 1.0)
    assert abs(near["ds"]) < ref.DS_MAX and abs(near["theta"]) < abs(slow["theta_up"])
    with pytest.raises(ref.NoTrim, match="did not converge"):
        ref.trim(ref.params(B=299.0 + 1.01 * slow["up"]), 1.0)
    # The planes' force goes as U^2: at 0.5 m/s they hold under 2 N, so B - W = 7 N has no trim.
    assert ref.max_buoyancy(p, 0.5)["up"] < 2.0
    with pytest.raises(ref.NoTrim):
        ref.trim(p, 0.5)


@pytest.mark.parametrize("preset", PRESETS)
def test_fd_jacobian_is_the_hand_linearisation(preset):
    for U, psi, kw in ((1.5, 0.6, dict(neutral=True, K_prop=0.0)),
                       (0.8, -2.0, dict(stern_area=1.6, rudder_arm=0.7, Mqq=-9.40))):
        p = ref.params(preset, **kw)
        x = np.zeros(12)
        x[0], x[11] = U, psi  # straight level running: the velocity states at the |.| kinks
        J = ref.jacobian_fd(p, x, 0.0, 0.0)
        scale = np.abs(J).max()
        np.testing.assert_allclose(J, ref.jacobian_analytic(p, U, psi), rtol=0, atol=1e-8 * scale)
        # Its vertical rows are section 6's model (`vertical_linear`, u held) times the mass block:
        # d tau / d(w, q, theta) of the Z and M rows.
        A = ref.vertical_linear(p, U)[0]
        Mv = ref.mass_matrix(p)[np.ix_((2, 4), (2, 4))]
        MJ = ref.mass_matrix(p) @ J[:6]
        np.testing.assert_allclose(Mv @ A[:2], MJ[np.ix_((2, 4), ref.HEAVE_PITCH)], rtol=0, atol=1e-8 * scale)
    # At a trim (v, w, theta, dr, ds away from 0; p = q = r = 0 at the kinks of K_pp, M_qq,
    # N_rr, ...) against the other kink-exact combination 2 D(h) - D(2 h) of step 1e-6 (its
    # error: h^2 times a third derivative, about 1e-12, plus rounding eps |f| / h, about 1e-9).
    p = ref.params(preset)
    tr = ref.trim(p, 1.5)
    J = ref.jacobian_fd(p, tr["x"], tr["dr"], tr["ds"])

    def central(e, h):
        f = [ref.rhs(0, tr["x"] + k * h * e, p, tr["dr"], tr["ds"]) for k in (1, -1)]
        return (f[0] - f[1]) / (2 * h)

    other = np.array([2 * central(e, 1e-6) - central(e, 2e-6) for e in np.eye(12)]).T
    np.testing.assert_allclose(J, other, rtol=0, atol=1e-7 * np.abs(J).max())


def test_routh_hurwitz_verdict_is_the_eigenvalue_verdict(rng):
    cases = [(ref.params(neutral=True), 0.1, 3.0), (ref.params(), 1.2, 3.0),
             (ref.params(neutral=True, stern_area=1.5), 0.1, 3.0)]
    verdicts = set()
    for p, lo, hi in cases:
        for U in rng.uniform(lo, hi, 6):
            vm = ref.vertical_modes(p, U)
            rh, block = vm["rh"], vm["block"]
            np.testing.assert_allclose([1.0, rh["a2"], rh["a1"], rh["a0"]], np.poly(block), rtol=1e-12, atol=1e-12)
            assert rh["stable"] == (vm["block_eigenvalues"].real.max() < 0), U
            assert vm["rh_held"]["stable"] == (vm["held_eigenvalues"].real.max() < 0), U
            assert np.abs(vm["eigenvalues"]).min() < 1e-12  # z_D: a pure integrator
            verdicts.add(rh["stable"])
    assert verdicts == {True, False}


def test_hopf_speed_matches_critical_pitch_speed():
    p = ref.params(neutral=True, K_prop=0.0)
    # The u-held cubic at W = B, K_prop = 0 is section 6's model: the same crossing.
    vm = ref.vertical_modes(p, 1.5)
    np.testing.assert_allclose(vm["held"], ref.vertical_linear(p, 1.5)[0], rtol=0, atol=1e-9)
    assert ref.hopf_speed(p, cubic="held") == pytest.approx(ref.critical_pitch_speed(p), abs=1e-10)
    # The full Jacobian's (w, q, theta) block lets u move through M's m z_g: a little lower.
    U = ref.hopf_speed(ref.params(neutral=True))
    assert U == pytest.approx(0.5871, abs=1e-4)
    assert abs(ref.heave_pitch_max_real(ref.params(neutral=True), U)) < 1e-9


def test_critical_plane_scales_put_the_heave_pitch_mode_on_the_axis():
    p = ref.params(neutral=True)
    c = ref.critical_plane_scales(p, 1.5)
    assert c["area"] == pytest.approx(1.4643, abs=1e-4) and c["arm"] == pytest.approx(1.3542, abs=1e-4)
    for area, arm in ((c["area"], 1.0), (1.0, c["arm"])):
        assert abs(ref.heave_pitch_max_real(ref.scale_stern_planes(p, area, arm), 1.5)) < 1e-9
    assert ref.heave_pitch_max_real(ref.scale_stern_planes(p, 1.02 * c["area"], 1.0), 1.5) < 0
    assert ref.heave_pitch_max_real(ref.scale_stern_planes(p, 0.98 * c["area"], 1.0), 1.5) > 0
    # scale_stern_planes is params' own fin rule
    a, b = ref.scale_stern_planes(ref.params(), 1.7, 1.3), ref.params(stern_area=1.7, stern_arm=1.3)
    assert all(a[k] == pytest.approx(b[k], rel=1e-14, abs=1e-15) for k in b)
    # Planes that are large enough are stable over the whole range: no crossing, said so.
    assert ref.critical_plane_scales(ref.scale_stern_planes(p, 3.0, 1.0), 1.5)["area"] is None


def test_critical_speed_grows_with_the_plane_area():
    p = ref.params(neutral=True)
    U = ref.critical_speed_vs_scale(p, [0.5, 1.0, 1.3, 1.45, 2.0])
    assert math.isnan(U[0]) and U[-1] == math.inf  # unstable at every speed / stable at every speed
    assert U[1] == pytest.approx(ref.hopf_speed(p), rel=1e-12)
    assert np.all(np.diff(U[1:4]) > 0)
    for s, u in zip((1.3, 1.45), U[2:4]):
        assert abs(ref.heave_pitch_max_real(ref.scale_stern_planes(p, s, 1.0), u)) < 1e-9


def test_minimal_plane_change_meets_the_margin_and_is_minimal():
    p = ref.params(neutral=True)
    margin = 0.05
    r = ref.minimal_plane_change(p, margin, 2.0, n=4)
    assert r["success"]
    assert r["area"] > 1 and r["arm"] > 1
    assert r["max_real"].max() == pytest.approx(-margin, abs=1e-7)  # the constraint is active
    # Every change that is 1 % smaller (in the objective's norm) misses the margin somewhere.
    rad = 0.99 * math.sqrt(r["objective"])
    for ang in np.linspace(0.0, 2 * math.pi, 8, endpoint=False):
        q = ref.scale_stern_planes(p, 1 + rad * math.cos(ang), 1 + rad * math.sin(ang))
        assert max(ref.heave_pitch_max_real(q, U) for U in r["speeds"]) > -margin, ang


def test_heave_pitch_gradient_is_the_eigenvalue_perturbation_formula():
    # At W = B, K_prop = 0 the trim is straight running for every plane size, and
    # `jacobian_analytic` is affine in the area scale and quadratic in the arm scale (S8's
    # shares G, G x, G x^2): its exact derivative dA, with the left and right eigenvectors
    # y, x of the heave-pitch block, gives d lambda = y^H dA x / (y^H x).
    p = ref.params(neutral=True, K_prop=0.0)
    U, hp = 1.5, np.ix_(ref.HEAVE_PITCH, ref.HEAVE_PITCH)
    g = ref.heave_pitch_gradient(p, U)
    A = ref.jacobian_analytic(p, U)[hp]
    ev, X = np.linalg.eig(A)
    k = np.argmin(np.abs(ev - g["eigenvalue"]))
    assert abs(ev[k] - g["eigenvalue"]) < 1e-9
    evl, Y = np.linalg.eig(A.T)
    y, x = Y[:, np.argmin(np.abs(evl - ev[k]))], X[:, k]
    for key, (da, db) in (("d_area", (1.0, 0.0)), ("d_arm", (0.0, 1.0))):
        dA = (ref.jacobian_analytic(ref.scale_stern_planes(p, 1 + da, 1 + db), U)[hp]
              - ref.jacobian_analytic(ref.scale_stern_planes(p, 1 - da, 1 - db), U)[hp]) / 2.0
        expected = (y @ dA @ x) / (y @ x)
        assert abs(g[key] - expected) < 1e-6 * abs(expected), key
    # Both enlargements stabilise the unstable pair.
    assert g["eigenvalue"].real > 0 and g["d_area"].real < 0 and g["d_arm"].real < 0
