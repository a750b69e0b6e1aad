"""The package's 6-DOF model (remus_jax.sixdof, docs/sixdof.md) checked against the
independent numpy/scipy implementation tests/sixdof_reference.py: the parameters of the
presets and their options, the forces, accelerations and 12 rates at random states (calm
water and a 3-D current), trajectories (stern-plane steps, turns, a 3-D current, fin angles
as functions of time and state, a batch through `Lanes`) and the stern-plane step's pitch.

The current's convention (docs/sixdof.md, "Current in 3-D"): the package's
`Current3D(speed=U, direction=b, vertical_angle=a)` is the earth-frame velocity
V_c = U (cos a cos b, cos a sin b, sin a) in (north, east, down): b is the horizontal
direction the water flows *towards*, measured from north towards east like the heading psi,
and a > 0 is water flowing *downward* (V_D > 0, the depth axis points down). The
reference's `current` is that vector (V_N, V_E, V_D) itself; `reference_current` below
writes the map from the angles once, without the package.

Trajectory tolerances. The package integrates with `Vmap(diffrax.Dopri8(), rtol = atol =
1e-13)` (`PACKAGE`): against the same at 1e-14 it moves by about 3e-11 (relative to
max(1, |x|), per component) over these runs. The reference integrates with scipy's DOP853 at
rtol = atol = 5e-14 (`REFERENCE`, near DOP853's floor of 100 eps): there its own runs at
neighbouring tolerances (1e-13 ... 1e-14) differ by up to about 1e-9, and at 1e-12 it is
3e-8 from the package's run (the vehicle is open-loop unstable in both planes,
docs/sixdof.md, "The Euler singularity", so every local error grows; the default preset's
stern-plane step is the most sensitive run). The gap
between the two, max |x_pkg - x_ref| / max(1, |x_ref|) over every component and save time,
is between 6e-12 and 2.3e-10 in the runs here, and it follows the reference's tolerance, not
the package's: it is the reference integrator's error. `TRAJ` = 1e-9 is that bound with a
margin of at least 4. The runs end at t <= 20 s, far from the Euler singularity (the stern-plane
steps, which reach 69 deg of pitch at 10 s with W = B and K_prop = 0, are compared up to
10 s, docs/sixdof.md, "The Euler singularity").
The batch through `Lanes` (Tsit5) is compared at a tolerance derived from its own rtol
(`LANES_RTOL`, `LANES_GAIN`).
"""

import math

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
import sixdof_reference as ref
from remus_jax import sixdof as s6

PRESETS = ("cfd", "prestero")
#: The package's integration for the trajectory comparisons (see the module docstring).
PACKAGE = rj.Vmap(solver=diffrax.Dopri8(), rtol=1e-13, atol=1e-13)
#: The reference's DOP853 tolerances (see the module docstring).
REFERENCE = dict(rtol=5e-14, atol=5e-14)
#: The trajectory tolerance: |x_pkg - x_ref| <= TRAJ max(1, |x_ref|) componentwise.
TRAJ = 1e-9
#: The forces, accelerations and rates: 1e-13 of each state's largest component.
FIELD = 1e-13
#: `Lanes`' tolerances in the batch comparison, and the bound on the gap in units of its
#: rtol: a global error of an unstable trajectory is its local tolerance times the growth of
#: errors along it, about 600 here (the gap is 6e-8 at rtol 1e-10 and 5e-10 at 1e-12: it
#: scales with rtol, so it is the integrator's); 5000 leaves a margin of 8.
LANES_RTOL = 1e-10
LANES_GAIN = 5000.0
#: 11 save times (one shape: one compiled program per kind of run).
N_SAVE = 11

#: The package's `Model6` fields by the reference's symbols (the hydro-only totals
#: "Xuu" ... "Kpp" are named "X_uu" ... "K_pp" there).
SYMBOLS = {"m": "m", "Ixx": "Ixx", "Iyy": "Iyy", "Izz": "Izz", "a11": "a11", "a22": "a22", "a33": "a33",
           "a44": "a44", "a55": "a55", "a66": "a66", "a26": "a26", "a35": "a35", "zg": "z_g", "W": "W", "B": "B",
           "K_prop": "K_prop", "Gr": "G_r", "xr": "x_r", "Gs": "G_s", "xs": "x_s", "thrust": "T"}
TOTALS = ("Xuu", "Yvv", "Yrr", "Yuv", "Yur", "Nvv", "Nrr", "Nuv", "Nur", "Zww", "Zqq", "Zuw", "Zuq", "Mww", "Mqq",
          "Muw", "Muq", "Kpp")
SYMBOLS.update({name: f"{name[0]}_{name[1:]}" for name in TOTALS})

#: The scales of the scaled-fin case: rudder area, rudder arm, stern-plane area and arm.
SCALES = dict(rudder_area=1.7, rudder_arm=0.8, stern_area=1.3, stern_arm=1.2)


def scaled(vehicle, rudder_area=1.0, rudder_arm=1.0, stern_area=1.0, stern_arm=1.0):
    """The package's vehicle with its fins scaled (docs/sixdof.md, "Control fins"): the
    rudders by `rj.scale_rudder`, the stern planes by their `Rudder`'s area and arm (the
    totals then follow from the hull's share plus `Rudder.plane_share`)."""
    v = rj.scale_rudder(vehicle, rudder_area, rudder_arm)
    return eqx.tree_at(lambda x: (x.planes.area, x.planes.arm), v,
                       (v.planes.area * stern_area, v.planes.arm * stern_arm))


def planar_step_vehicle(name="cfd"):
    """W = B and K_prop = 0 (zg kept): the vehicle of the 40 deg stern-plane step."""
    v = rj.preset(name, dof=6, neutral=True)
    return eqx.tree_at(lambda x: x.vertical.K_prop, v, jnp.asarray(0.0))


def reference_current(speed, direction, vertical_angle):
    """V_c = (V_N, V_E, V_D) of a current of `speed` (m/s) flowing towards the horizontal
    direction `direction` (rad, from north towards east) at `vertical_angle` (rad) below the
    horizontal (docs/sixdof.md, "Current in 3-D")."""
    horizontal = speed * math.cos(vertical_angle)
    return (horizontal * math.cos(direction), horizontal * math.sin(direction), speed * math.sin(vertical_angle))


#: The vehicle cases: (the package's vehicle, the reference's params), both presets, the
#: three preset options and scaled fins.
CASES = {
    "cfd": (lambda: rj.preset("cfd", dof=6), lambda: ref.params("cfd")),
    "prestero": (lambda: rj.preset("prestero", dof=6), lambda: ref.params("prestero")),
    "cfd-neutral": (lambda: rj.preset("cfd", dof=6, neutral=True), lambda: ref.params("cfd", neutral=True)),
    "prestero-Mqq": (lambda: rj.preset("prestero", dof=6, Mqq=-9.40), lambda: ref.params("prestero", Mqq=-9.40)),
    "cfd-gain": (lambda: rj.preset("cfd", dof=6, fin_gain=9.64), lambda: ref.params("cfd", fin_gain=9.64)),
    "prestero-scaled": (lambda: scaled(rj.preset("prestero", dof=6), **SCALES),
                        lambda: ref.params("prestero", **SCALES)),
}


@pytest.fixture(scope="module")
def models():
    """Each case's compiled `Model6` (at U0 = 1.5 m/s) and reference params."""
    return {key: (s6.compile_model6(make()), params()) for key, (make, params) in CASES.items()}


def model_numbers(model):
    """The package's numbers by the reference's symbols, and its mass matrix."""
    return {sym: float(getattr(model, name)) for name, sym in SYMBOLS.items()}, np.asarray(model.M)


@pytest.mark.parametrize("key", sorted(CASES))
def test_every_coefficient_and_the_mass_matrix_are_the_references(models, key):
    model, p = models[key]
    numbers, M = model_numbers(model)
    for sym, value in numbers.items():
        assert value == pytest.approx(p[sym], rel=1e-14, abs=1e-14), sym
    np.testing.assert_allclose(M, ref.mass_matrix(p), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(M, ref.mass_matrix_generic(p), rtol=1e-15, atol=1e-15)
    assert float(model.U0) == pytest.approx(ref.U0_DEFAULT, rel=1e-15)


def test_a_fin_gain_with_scaled_fins_is_one_fin_model():
    # docs/sixdof.md, "The fin gain": fin_gain sets G through c_La, one fin model for the
    # deflection and the angle of attack (docs/sixdof.md, "Control fins"), so a scaled
    # fin's share in the totals is the 9.64-based one, as its deflection gain: the
    # reference's params with c_La = 9.64 / (rho S_fin), and its fin_gain option, which
    # reads the option the same way.
    v = scaled(rj.preset("cfd", dof=6, fin_gain=9.64), **SCALES)
    numbers, M = model_numbers(s6.compile_model6(v))
    p = ref.params("cfd", c_La=9.64 / (1030.0 * 0.00665), **SCALES)
    for sym, value in numbers.items():
        assert value == pytest.approx(p[sym], rel=1e-13, abs=1e-13), sym
    np.testing.assert_allclose(M, ref.mass_matrix(p), rtol=1e-15, atol=1e-15)
    q = ref.params("cfd", fin_gain=9.64, **SCALES)
    for sym, value in numbers.items():
        assert value == pytest.approx(q[sym], rel=1e-13, abs=1e-13), sym
    # at the nominal fins: Prestero's tabulated totals: Prestero's tabulated totals
    nominal = model_numbers(s6.compile_model6(rj.preset("cfd", dof=6, fin_gain=9.64)))[0]
    gained = ref.params("cfd", fin_gain=9.64)
    assert all(nominal[s] == pytest.approx(gained[s], rel=1e-14, abs=1e-14) for s in nominal)


def random_states(n, seed):
    """`n` random full states (12,) and fin angles (rad): speeds about 1.5 m/s, every
    velocity and rate nonzero, |phi|, |theta| up to 1.2 rad, any heading, any position."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 12))
    x[:, :6] = rng.normal(size=(n, 6)) * [0.5, 0.3, 0.3, 0.4, 0.3, 0.3] + [1.5, 0, 0, 0, 0, 0]
    x[:, 6:9] = rng.normal(size=(n, 3)) * 20.0
    x[:, 9:11] = rng.uniform(-1.2, 1.2, size=(n, 2))
    x[:, 11] = rng.uniform(-math.pi, math.pi, size=n)
    fins = rng.uniform(-0.24, 0.24, size=(n, 2))
    return x, fins


def close_per_state(got, want, tol=FIELD):
    """|got - want| <= tol max |want| of each state (row)."""
    scale = np.max(np.abs(want), axis=1, keepdims=True)
    worst = np.max(np.abs(got - want) / scale)
    assert worst <= tol, worst


@pytest.mark.parametrize("key", sorted(CASES))
def test_forces_accelerations_and_rates_are_the_references(models, key):
    model, p = models[key]
    x, fins = random_states(50, seed=sorted(CASES).index(key))
    comps = tuple(jnp.asarray(x.T))
    dr, ds = jnp.asarray(fins[:, 0]), jnp.asarray(fins[:, 1])
    tau = np.stack(s6.forces(model, comps[:6], comps[9], comps[10], dr, ds), axis=-1)
    acc = np.stack(s6.accelerations(model, tuple(tau.T)), axis=-1)
    calm = np.stack(s6.rates6(model, 0.0, comps, None, dr, ds), axis=-1)
    current = s6.Current3D(speed=0.45, direction=2.3, vertical_angle=-0.35)  # flowing upward
    wet = np.stack(s6.rates6(model, 0.0, comps, current, dr, ds), axis=-1)
    V_c = reference_current(0.45, 2.3, -0.35)
    want_tau, want_acc, want_calm, want_wet = (np.array(a) for a in zip(*[
        (ref.tau_scalar(xi[:6], xi[9], xi[10], f[0], f[1], p), ref.accel(xi[:6], xi[9], xi[10], f[0], f[1], p),
         ref.rhs(0.0, xi, p, f[0], f[1]), ref.rhs(0.0, xi, p, f[0], f[1], V_c)) for xi, f in zip(x, fins)]))
    close_per_state(tau, want_tau)
    close_per_state(acc, want_acc)
    close_per_state(calm, want_calm)
    close_per_state(wet, want_wet)
    # the current is seen (only in the position rates, S12), and its vertical part too
    assert np.array_equal(wet[:, :6], calm[:, :6]) and np.all(np.abs(wet[:, 8] - calm[:, 8]) > 0.1)
    assert np.min(wet[:, 8] - calm[:, 8]) == pytest.approx(V_c[2], rel=1e-12)


def test_a_current_given_in_degrees_is_the_references_vector(models):
    model, p = models["cfd"]
    x, fins = random_states(5, seed=11)
    current = s6.Current3D.from_degrees(0.3, 135.0, 30.0)  # towards south-east, 30 deg downward
    V_c = reference_current(0.3, math.radians(135.0), math.radians(30.0))
    assert V_c[0] < 0 < V_c[1] and V_c[2] == pytest.approx(0.15, rel=1e-14)
    got = np.stack([np.asarray(s6.rates6(model, 0.0, tuple(xi), current, f[0], f[1])) for xi, f in zip(x, fins)])
    want = np.stack([ref.rhs(0.0, xi, p, f[0], f[1], V_c) for xi, f in zip(x, fins)])
    close_per_state(got, want)


def straight(U0=1.5):
    """The start of the trajectories: u = U0, everything else 0 (`initial_state`)."""
    x = np.zeros(12)
    x[0] = U0
    return x


def run_both(make, params, t1, x0, dr, ds, current=None, V_c=(0.0, 0.0, 0.0)):
    """The package's `simulate6` (`PACKAGE`) and the reference's `simulate` (`REFERENCE`)
    from `x0` to `t1`, saved at `N_SAVE` times: (package (N_SAVE, 12), reference (N_SAVE, 12))."""
    ts = np.linspace(0.0, t1, N_SAVE)
    run = s6.simulate6(make(), t1, x0, rudder=dr, planes=ds, current=current, ts=ts, method=PACKAGE)
    assert run.status == rj.Status.success
    sol = ref.simulate(x0, t1, params, dr, ds, V_c, t_eval=ts, **REFERENCE)
    assert sol.success
    return run.ys, sol.y.T


def assert_same_track(got, want, tol=TRAJ):
    """|got - want| <= tol max(1, |want|), every component, every save time."""
    gap = np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want)))
    assert gap <= tol, gap


@pytest.fixture(scope="module")
def stern_steps():
    """The -5 deg stern-plane step for 10 s from straight running at 1.5 m/s: the default
    6-DOF preset, and the vehicle with W = B, K_prop = 0 (package, reference)."""
    ds = math.radians(-5.0)
    return {
        "default": run_both(lambda: rj.preset("cfd", dof=6), ref.params("cfd"), 10.0, straight(), 0.0, ds),
        "planar": run_both(planar_step_vehicle, ref.params("cfd", neutral=True, K_prop=0.0), 10.0, straight(),
                           0.0, ds),
    }


@pytest.mark.parametrize("which", ["default", "planar"])
def test_the_stern_plane_step_is_the_references(stern_steps, which):
    got, want = stern_steps[which]
    assert_same_track(got, want)
    assert np.all(got[1:6, 10] > 0) and got[-1, 8] < -0.5  # nose up through 5 s, the vehicle rises


def test_the_stern_plane_steps_pitch_at_5_s(stern_steps):
    # docs/sixdof.md, "The Euler singularity": with W = B and K_prop = 0 about 40 deg in
    # 5 s; the default preset (B - W = 7 N, zg W = 5.86 N m, K_prop) pitches far less.
    # Save time 5 of 11 over 10 s is t = 5 s.
    pitch = {k: (math.degrees(g[5, 10]), math.degrees(w[5, 10])) for k, (g, w) in stern_steps.items()}
    for got, want in pitch.values():
        assert abs(got - want) <= math.degrees(TRAJ)
    assert 38.0 < pitch["planar"][0] < 45.0
    assert 10.0 < pitch["default"][0] < 20.0


@pytest.mark.parametrize("name", PRESETS)
def test_the_13_6_deg_turn_is_the_references(name):
    dr = math.radians(13.6)
    got, want = run_both(lambda: rj.preset(name, dof=6), ref.params(name), 20.0, straight(), dr, 0.0)
    assert_same_track(got, want)
    # a turn to port that rolls and changes depth (the m zg couplings, docs/sixdof.md, "Reduction to
    # the horizontal model")
    assert got[-1, 11] < -1.0 and np.abs(got[:, 9]).max() > 1e-3 and abs(got[-1, 8]) > 1e-3


def test_a_run_in_a_3d_current_is_the_references():
    x0 = np.zeros(12)
    x0[:6] = 1.5, 0.05, -0.02, 0.1, 0.02, -0.05
    x0[9:12] = 0.05, 0.1, 0.7
    a, b = math.radians(20.0), math.radians(60.0)
    current = s6.Current3D.from_degrees(0.4, 60.0, 20.0)
    got, want = run_both(lambda: rj.preset("cfd", dof=6), ref.params("cfd"), 10.0, x0, 0.1, -0.03, current,
                         reference_current(0.4, b, a))
    assert_same_track(got, want)
    calm, _ = run_both(lambda: rj.preset("cfd", dof=6), ref.params("cfd"), 10.0, x0, 0.1, -0.03)
    # the current carries the track 10 s x V_c, the vertical part down
    np.testing.assert_allclose(got[-1, 6:9] - calm[-1, 6:9], 10.0 * np.array(reference_current(0.4, b, a)),
                               rtol=0, atol=2 * TRAJ * np.abs(got[-1, 6:9]).max())


def test_fin_angles_as_functions_of_time_and_state_are_the_references():
    # a rudder ramp with heading feedback (dr > 0 turns to port, psi' < 0) and a stern-plane
    # ramp with pitch feedback, as the one calling convention (t, y) of one trajectory's
    # (12,) state; both within 13.6 deg
    rudder = lambda t, y: 0.02 * t + 0.1 * y[11]  # noqa: E731
    planes = lambda t, y: -0.002 * t - 0.01 * y[10]  # noqa: E731
    got, want = run_both(lambda: rj.preset("prestero", dof=6), ref.params("prestero"), 10.0, straight(), rudder,
                         planes)
    assert_same_track(got, want)
    t = np.linspace(0.0, 10.0, N_SAVE)
    assert np.all(np.abs(0.02 * t + 0.1 * got[:, 11]) < math.radians(13.6))
    assert np.all(np.abs(-0.002 * t - 0.01 * got[:, 10]) < math.radians(13.6))
    assert got[-1, 11] < -0.5  # it turns


def test_a_lanes_batch_is_the_reference_loop():
    rng = np.random.default_rng(7)
    x0 = np.zeros((8, 12))
    x0[:, :6] = rng.normal(size=(8, 6)) * [0.2, 0.1, 0.1, 0.1, 0.05, 0.05] + [1.5, 0, 0, 0, 0, 0]
    x0[:, 9:12] = rng.uniform(-0.3, 0.3, size=(8, 3))
    ts = np.linspace(0.0, 10.0, N_SAVE)
    lanes = rj.Lanes(rtol=LANES_RTOL, atol=LANES_RTOL)
    run = s6.simulate6(rj.preset("cfd", dof=6), 10.0, x0, rudder=0.1, planes=-0.05, ts=ts, method=lanes)
    assert np.all(run.status == rj.Status.success)
    p = ref.params("cfd")
    for i in range(8):
        sol = ref.simulate(x0[i], 10.0, p, 0.1, -0.05, t_eval=ts, **REFERENCE)
        assert_same_track(run.ys[i], sol.y.T, LANES_GAIN * LANES_RTOL)
