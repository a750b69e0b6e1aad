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

# S3 as printed.
PRINTED_M = np.array([
    [31.43, 0, 0, 0, 0.5978, 0],
    [0, 66.0, 0, -0.5978, 0, -1.93],
    [0, 0, 66.0, 0, 1.93, 0],
    [0, -0.5978, 0, 0.2474, 0, 0],
    [0.5978, 0, 1.93, 0, 8.33, 0],
    [0, -1.93, 0, 0, 0, 8.33],
])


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
    np.testing.assert_allclose(ref.mass_matrix(p), PRINTED_M, rtol=0, atol=1e-13)
    np.testing.assert_allclose(ref.mass_matrix_generic(p), PRINTED_M, rtol=0, atol=1e-13)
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
    assert all(g[k] == p[k] for k in ("Y_uv", "Y_ur", "N_uv", "N_ur", "Z_uw", "Z_uq", "M_uw", "M_uq"))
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
