"""Identification of a 6-DOF vehicle (docs/identification.md, "The vertical plane
(6-DOF)"): `read_run`'s 6-DOF columns and `identify` of the vertical-plane totals against
a synthetic pitch zig-zag made by the independent numpy 6-DOF reference
(tests/sixdof_reference.py, integrated by scipy from sample to sample), not by remus_jax.

The fits share one compiled program (the vertical four Zuw, Muw, Zuq, Muq fitted to one
30 s run at 5 Hz), and one more for the ill-posed case.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import remus_jax as rj
from remus_jax import identification
from remus_jax._identify import _fit6
import sixdof_reference as sr

VERTICAL4 = ("Zuw", "Muw", "Zuq", "Muq")
#: The truth's vertical totals over the preset's (as the reference names them).
CHANGES = {"Z_uw": 1.15, "M_uw": 0.88, "Z_uq": 1.12, "M_uq": 0.85}
#: The noise of the seeded run: the defaults (SI units), by the run's column names.
NOISE = {**identification.DEFAULT_NOISE, **_fit6.DEFAULT_NOISE6}
#: The steady current of the runs (north, east, down; m/s): horizontal, as the fit takes it.
CURRENT = (0.15, -0.1, 0.0)


def pitch_zigzag(p, *, duration=30.0, rate=5.0, amplitude_deg=10.0, switch_deg=5.0, rudder_deg=3.0,
                 current=CURRENT):
    """The true samples of a digital pitch zig-zag of the 6-DOF reference: at each sample
    the controller reads the pitch and picks the stern planes' target (+-amplitude,
    switched where the pitch passes +-switch; a positive plane pitches the nose down), the
    planes move linearly to the next sample's angle, the rudder held at `rudder_deg`; from
    straight running at 1.5 m/s with the roll offset, in the steady `current`.
    **Returns:** a dict of the columns (t, x, y, z, phi, theta, psi, u, v, w (over
    ground, body frame), p, q, r, rudder_deg, plane_deg)."""
    dt = 1.0 / rate
    n = int(round(duration * rate)) + 1
    t = np.arange(n) * dt
    amp, switch = math.radians(amplitude_deg), math.radians(switch_deg)
    dr = math.radians(rudder_deg)
    x = sr.straight_state(p)
    xs, ds = [x], [0.0]
    target = amp
    for k in range(n - 1):
        if target * x[10] < 0 and abs(x[10]) > switch:  # the pitch passed the switch the planes push it to
            target = -target
        d0, d1 = ds[-1], target
        plane = lambda s, y, d0=d0, d1=d1, t0=t[k]: d0 + (d1 - d0) * (s - t0) / dt  # noqa: E731
        sol = solve_ivp(sr.rhs, (t[k], t[k + 1]), x, method="DOP853", rtol=1e-12, atol=1e-12,
                        args=(p, dr, plane, current))
        x = sol.y[:, -1]
        xs.append(x)
        ds.append(d1)
    xs = np.array([sr.ground_state(x, current) for x in xs])
    names = ("u", "v", "w", "p", "q", "r", "x", "y", "z", "phi", "theta", "psi")
    run = {k: xs[:, i] for i, k in enumerate(names)}
    return dict(t=t, **run, rudder_deg=np.full(n, rudder_deg), plane_deg=np.degrees(np.array(ds)))


def noisy(run, seed):
    """`run` with seeded Gaussian noise of `NOISE` on every measured channel."""
    rng = np.random.default_rng(seed)
    return {k: a + NOISE[k] * rng.standard_normal(a.shape) if k in NOISE else a for k, a in run.items()}


@pytest.fixture(scope="module")
def truth():
    p = sr.params("cfd")
    for k, f in CHANGES.items():
        p[k] *= f
    return p


@pytest.fixture(scope="module")
def vehicle6():
    return rj.preset("cfd", dof=6)


@pytest.fixture(scope="module")
def clean_run(truth):
    return pitch_zigzag(truth)


@pytest.fixture(scope="module")
def noisy_run(clean_run):
    return noisy(clean_run, seed=5)


def fit6(vehicle, run):
    """The one fit of this file (one compiled program): the vertical four and the current,
    at the default fixed step (0.1 s)."""
    return rj.identify(vehicle, run, VERTICAL4, current=True)


@pytest.fixture(scope="module")
def clean_fit(vehicle6, clean_run):
    return fit6(vehicle6, clean_run)


@pytest.fixture(scope="module")
def noisy_fit(vehicle6, noisy_run):
    return fit6(vehicle6, noisy_run)


def true_values(truth):
    return np.array([truth["Z_uw"], truth["M_uw"], truth["Z_uq"], truth["M_uq"]])


def test_the_noiseless_run_gives_the_truth(clean_fit, noisy_fit, truth):
    """What remains is the fixed step's error: at 0.1 s about 1 % of a standard error
    (docs/identification.md, "Method"), here of the noisy run's; and the solver's
    tolerance (1e-6 of the scaled parameters)."""
    fit = clean_fit
    assert fit.converged, fit.status
    assert fit.channels == _fit6.CHANNELS6 and fit.states.shape == (3, 12) and fit.measured.shape[-1] == 12
    assert np.all(np.abs(fit.value - true_values(truth)) < 0.01 * noisy_fit.std)
    np.testing.assert_allclose(fit.value, true_values(truth), rtol=1e-4)
    np.testing.assert_allclose(fit.current_velocity, CURRENT[:2], atol=0.01 * np.sqrt(
        np.diagonal(noisy_fit.current_covariance)).max())
    assert fit.warnings == ()
    # the fitted vehicle carries the fitted totals (the hull's shares changed, the planes kept)
    for name, value in zip(VERTICAL4, fit.value):
        assert float(getattr(fit.vehicle, name)) == pytest.approx(value, rel=1e-12)
    assert float(fit.vehicle.planes.cl_alpha) == float(rj.preset("cfd", dof=6).planes.cl_alpha)


def test_the_noisy_run_is_inside_its_standard_errors(noisy_fit, truth):
    fit = noisy_fit
    assert fit.converged, fit.status
    z = (fit.value - true_values(truth)) / fit.std
    assert np.all(np.abs(z) < 3), z
    c = (np.asarray(fit.current_velocity) - CURRENT[:2]) / np.sqrt(np.diagonal(fit.current_covariance))
    assert np.all(np.abs(c) < 3), c
    assert 0.8 < fit.noise_scale < 1.2  # the noise as stated
    assert fit.warnings == ()
    d = fit.to_dict()
    assert set(d["residual_rms"]) == set(_fit6.CHANNELS6)
    assert d["residual_rms"]["theta"] == pytest.approx(NOISE["theta"], rel=0.2)


def test_a_run_that_excites_nothing_is_flagged():
    """The neutral vehicle in a level turn with the stern planes held at 0 (the rudder at
    3 deg from straight running): only the turn's roll coupling moves the pitch (about 5 deg)
    and w, q, so the vertical four are seen in nearly one combination: the fit converges
    to the noise and names them as not identifiable instead of answering with confidence.
    (Straight running with the rudder at 0 is no such case: the horizontal saddle makes
    every segment's open-loop start diverge, and the fit does not converge.)"""
    p = sr.params("cfd", neutral=True)
    run = noisy(pitch_zigzag(p, amplitude_deg=0.0), seed=6)
    assert np.ptp(run["plane_deg"]) == 0 and np.ptp(run["theta"]) < math.radians(8)
    fit = fit6(rj.preset("cfd", dof=6, neutral=True), run)
    assert fit.converged and 0.8 < fit.noise_scale < 1.2, (fit.status, fit.noise_scale)
    flagged = [w for w in fit.warnings if w.startswith("not identifiable")]
    assert flagged and all(name in flagged[0] for name in VERTICAL4), fit.warnings
    assert np.max(fit.std / np.abs(fit.value)) > 0.1


def test_6dof_data_are_checked(vehicle6, clean_run):
    run = dict(clean_run)
    for column, bad in (("theta", np.degrees(run["theta"])), ("phi", np.degrees(run["phi"]) * 20),
                        ("plane_deg", run["plane_deg"] * 10)):
        with pytest.raises(rj.ParameterError) as e:
            rj.read_run({**run, column: bad})
        assert e.value.field == column
    # a NaN depth drops its row, counted; a NaN heave velocity leaves the sample out
    z, w = run["z"].copy(), run["w"].copy()
    z[3], w[7] = np.nan, np.nan
    r = rj.read_run({**run, "z": z, "w": w})
    assert r.dropped == 1 and r.t.size == run["t"].size - 1 and np.isnan(r.w).sum() == 1
    for missing in ("z", "theta", "plane_deg"):
        with pytest.raises(rj.ParameterError) as e:
            rj.identify(vehicle6, {k: a for k, a in run.items() if k != missing}, VERTICAL4)
        assert e.value.field == missing
    with pytest.raises(rj.ParameterError) as e:
        rj.identify(vehicle6, run, VERTICAL4, step=None)
    assert e.value.field == "step"
    with pytest.raises(rj.ParameterError) as e:
        rj.identify(rj.preset("cfd"), run, VERTICAL4)
    assert e.value.field == "fit"
    with pytest.raises(rj.ParameterError) as e:
        rj.identify(vehicle6, run, VERTICAL4, noise={"depth": 0.1})
    assert e.value.field == "noise"


# --- the command -----------------------------------------------------------------------


def _csv(path, run):
    cols = list(run)
    rows = zip(*(np.round(np.asarray(run[c]), 12) for c in cols))
    path.write_text(",".join(cols) + "\n" + "".join(",".join(repr(float(v)) for v in row) + "\n" for row in rows))
    return path


def test_the_command_fits_a_6dof_csv_and_writes_a_6dof_vehicle(capsys, tmp_path, noisy_run, noisy_fit):
    from helpers import run_cli, strict_json

    csv_path = _csv(tmp_path / "pitch.csv", noisy_run)
    rc, out, err = run_cli(capsys, "identify", str(csv_path), "--preset", "cfd", "--dof", "6", "--fit",
                           ",".join(VERTICAL4), "--current", "--out", str(tmp_path / "fit"), "--json")
    assert rc == 0, err
    d = strict_json(out)
    assert d["converged"] is True and d["runs"] == [str(csv_path)]
    assert {"coefficients", "current", "residual_rms", "condition_number", "warnings", "converged"} <= set(d)
    assert set(d["residual_rms"]) == set(_fit6.CHANNELS6)
    for k, value, std in zip(VERTICAL4, noisy_fit.value, noisy_fit.std):  # the library's answer, to the solver's tol
        assert set(d["coefficients"][k]) == {"value", "std", "start"}
        assert abs(d["coefficients"][k]["value"] - value) < 0.01 * std
    fitted = rj.load_vehicle(tmp_path / "fit" / "vehicle.toml")
    assert fitted.six_dof
    np.testing.assert_allclose([float(getattr(fitted, k)) for k in VERTICAL4],
                               [d["coefficients"][k]["value"] for k in VERTICAL4], rtol=1e-12)
    assert (tmp_path / "fit" / "fit.png").stat().st_size > 10_000


def test_the_command_refuses_6dof_mistakes_in_one_line(capsys, tmp_path, clean_run):
    from helpers import assert_one_line_error, run_cli

    path = _csv(tmp_path / "flat.csv", {k: a for k, a in clean_run.items() if k != "z"})
    rc, _, err = run_cli(capsys, "identify", str(path), "--dof", "6", "--fit", "Zuw")
    assert_one_line_error(rc, err, "z: missing in")
    rc, _, err = run_cli(capsys, "identify", str(path), "--noise", "q=0.01")
    assert_one_line_error(rc, err, "--noise: expected CHANNEL=SIGMA")
    rc, _, err = run_cli(capsys, "identify", str(path), "--fit", "Zuw")
    assert_one_line_error(rc, err, "--fit: must name coefficients among")


def test_the_measured_ground_velocity_is_the_relative_one_plus_the_rotated_current():
    """`_fit6._measure`'s body-frame velocity over ground, nu + R^T V_c (the rotation taken
    from the kinematics S10), against the rotation matrix Rz(psi) Ry(theta) Rx(phi) written
    here in numpy, at random attitudes; a heading bias moves only psi."""
    import jax.numpy as jnp

    from remus_jax._identify._fit import _FittedCurrent

    rng = np.random.default_rng(3)
    ys = rng.standard_normal((7, 12))
    ys[:, 9:12] = rng.uniform(-1.2, 1.2, (7, 3))
    cx, cy = 0.2, -0.15
    got = np.asarray(_fit6._measure(jnp.asarray(ys), jnp.zeros(7), _FittedCurrent(cx=jnp.asarray(cx),
                                                                                  cy=jnp.asarray(cy)), 0.01))
    for y, g in zip(ys, got):
        phi, th, psi = y[9:12]
        rx = np.array([[1, 0, 0], [0, np.cos(phi), -np.sin(phi)], [0, np.sin(phi), np.cos(phi)]])
        ry = np.array([[np.cos(th), 0, np.sin(th)], [0, 1, 0], [-np.sin(th), 0, np.cos(th)]])
        rz = np.array([[np.cos(psi), -np.sin(psi), 0], [np.sin(psi), np.cos(psi), 0], [0, 0, 1]])
        body = y[:3] + (rz @ ry @ rx).T @ np.array([cx, cy, 0.0])
        np.testing.assert_allclose(g[6:9], body, rtol=0, atol=1e-14)  # a few roundings of O(1) terms
        np.testing.assert_array_equal(g[[0, 1, 2, 3, 4, 9, 10, 11]], y[[6, 7, 8, 9, 10, 3, 4, 5]])
        assert g[5] == y[11] + 0.01
