"""Identification from logged runs (docs/identification.md): `read_run`'s checks, and
`identify` against synthetic zig-zags made by an independent scipy integration of Eq. 10
(tests/identify_reference.py, from tests/reference.py's `fin_rates`), not by remus_jax.

The fits are few and share their compiled programs (one configuration: the sway-yaw four
and a current; one more for the ill-posed case): each costs tens of seconds on two cores.
"""

import json
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax._identify import _fit
from remus_jax._identify._data import MIN_ROWS
import identify_reference as ir

FOUR = ("Yuv", "Nuv", "Yur", "Nur")


@pytest.fixture(scope="module")
def truth():
    return ir.true_params()


@pytest.fixture(scope="module")
def clean_run(truth):
    """The true samples of a 60 s, 10 Hz zig-zag at 13.6 deg switched at +-20 deg."""
    return ir.zigzag(truth)


@pytest.fixture(scope="module")
def clean_fit(cfd, clean_run):
    """The noiseless run fitted with adaptive steps (rtol 1e-8): what remains is the
    solver's tolerance."""
    return rj.identify(cfd, rj.read_run(clean_run), FOUR, current=True, step=None)


@pytest.fixture(scope="module")
def noisy_fit(cfd, clean_run):
    return rj.identify(cfd, rj.read_run(ir.noisy(clean_run, seed=1)), FOUR, current=True)


def _true(truth, names):
    return np.array([truth[k] for k in names])


# --- the fit -------------------------------------------------------------------------


def test_noiseless_run_recovers_the_coefficients_exactly(clean_fit, truth):
    # Exact data: what remains is the integrators' error (rtol 1e-8 here, 1e-12 in the
    # reference) and the solver's tolerance, far below 1e-6 of each coefficient.
    assert clean_fit.converged, clean_fit.to_dict()
    np.testing.assert_allclose(clean_fit.value, _true(truth, FOUR), rtol=1e-6)
    assert clean_fit.current["speed"] < 1e-6
    assert np.all(np.asarray(clean_fit.residual_rms) < 1e-6)


def test_fixed_steps_move_the_fit_by_a_small_fraction_of_a_standard_error(cfd, clean_run, clean_fit, noisy_fit):
    """The default integration (`STEP`: one fixed Tsit5 step per 0.1 s sample interval)
    against the adaptive one (rtol 1e-8) on the same noiseless run: the fits differ by
    the fixed steps' integration error carried into the estimate, measured at about 1.5 %
    of a standard error (the noisy fit's, the errors a run at the stated noise has) for
    the coefficients and 1 % for the current; 5 % is the bound (the integration error is
    the method's, the same on any CPU; the margin covers the solver's stopping within
    `tol`)."""
    fixed = rj.identify(cfd, rj.read_run(clean_run), FOUR, current=True)
    assert fixed.converged and _fit.substeps_for(_fit.prepare(
        cfd, clean_run, FOUR, current=True, heading_bias=False, noise=None, segment=10.0, speed=None, thrust=None,
        rtol=1e-8, atol=1e-10, max_steps=10, step=_fit.STEP)[1], _fit.STEP) == 1
    shift = (fixed.value - clean_fit.value) / noisy_fit.std
    assert np.all(np.abs(shift) < 0.05), shift
    cov = np.asarray(noisy_fit.current_covariance)
    dc = np.asarray(fixed.current_velocity) - np.asarray(clean_fit.current_velocity)
    assert np.all(np.abs(dc) < 0.05 * np.sqrt(np.diag(cov))), dc / np.sqrt(np.diag(cov))


def test_noisy_run_within_5_percent_and_3_standard_errors(noisy_fit, truth):
    fit = noisy_fit
    assert fit.converged
    err = fit.value - _true(truth, FOUR)
    assert np.all(np.abs(err) < 0.05 * np.abs(_true(truth, FOUR))), err / _true(truth, FOUR)
    assert np.all(np.abs(err) < 3 * fit.std), err / fit.std
    # the standard errors are what one 60 s zig-zag gives: a few percent at most
    assert np.all(fit.std < 0.05 * np.abs(fit.value)), fit.std / fit.value
    # the residuals are the noise put in: RMS per channel near its standard deviation
    # (3606 samples: the RMS of unit noise is 1 +- 0.03; the fit absorbs a few dof)
    for c, rms in zip(("x", "y", "psi", "u", "v", "r"), fit.residual_rms):
        assert abs(rms / ir.NOISE[c] - 1) < 0.15, (c, rms)
    assert abs(float(fit.noise_scale) - 1) < 0.05
    assert fit.current["speed"] < 5 * fit.current["speed_std"] + 1e-3
    assert fit.warnings == ()


def test_an_unknown_current_is_recovered(cfd, truth):
    current = (0.3 * math.cos(math.radians(60)), 0.3 * math.sin(math.radians(60)))
    run = ir.noisy(ir.zigzag(truth, current=current), seed=2)
    fit = rj.identify(cfd, run, FOUR, current=True)
    assert fit.converged
    err = fit.value - _true(truth, FOUR)
    assert np.all(np.abs(err) < 0.05 * np.abs(_true(truth, FOUR)))
    assert np.all(np.abs(err) < 3 * fit.std), err / fit.std
    c = fit.current
    assert abs(c["speed"] - 0.3) < 3 * c["speed_std"] and c["speed_std"] < 0.01
    assert abs(c["direction_deg"] - 60.0) < 3 * c["direction_std_deg"] + 1e-9


def test_a_heading_bias_is_recovered(cfd, truth, clean_run):
    """A compass offset of 0.5 deg on the logged heading: the track (and the DVL's body
    velocities) say where the vehicle points, so the offset is separated from the heading."""
    run = ir.noisy(clean_run, seed=4)
    run["psi"] = run["psi"] + math.radians(0.5)
    fit = rj.identify(cfd, run, FOUR, heading_bias=True)
    assert fit.converged
    bias = float(fit.heading_bias)
    assert abs(bias - math.radians(0.5)) < 3 * float(fit.heading_bias_std), (bias, fit.heading_bias_std)
    assert float(fit.heading_bias_std) < math.radians(0.1)
    assert np.all(np.abs(fit.value - _true(truth, FOUR)) < 3 * fit.std)
    d = fit.to_dict()
    assert d["heading_bias_deg"] == pytest.approx(math.degrees(bias)) and "current" not in d


def test_the_ill_posed_case_is_flagged(cfd, truth):
    """Yv|v| with the four from a gentle zig-zag (3 deg, switched at +-3 deg, 30 s): the
    sway velocity stays small, v|v| hardly acts, and the five are not separable; the fit
    says so (naming them) and its stated errors cover the truth instead of answering with
    false confidence. The same five from a full-rudder zig-zag of the same length are
    identified, without a warning."""
    names = FOUR + ("Yvv",)
    gentle = rj.identify(cfd, ir.noisy(ir.zigzag(truth, amplitude_deg=3.0, switch_deg=3.0, duration=30.0), seed=3),
                         names)
    flagged = [w for w in gentle.warnings if "not identifiable" in w]
    assert len(flagged) == 1 and "Yvv" in flagged[0], gentle.warnings
    assert np.all(np.abs(gentle.value - _true(truth, names)) < 3 * gentle.std)
    full = rj.identify(cfd, ir.noisy(ir.zigzag(truth, duration=30.0), seed=3), names)
    assert full.converged and full.warnings == (), full.warnings
    assert np.all(np.abs(full.value - _true(truth, names)) < 3 * full.std)
    assert full.condition_number < gentle.condition_number
    assert np.all(full.std / np.abs(full.value) < 0.05)


def test_the_fitted_vehicle_holds_the_fitted_totals(noisy_fit, cfd):
    v = noisy_fit.vehicle
    for k, value in zip(noisy_fit.fit, noisy_fit.value):
        assert float(getattr(v, k)) == pytest.approx(float(value), rel=1e-14)
        # the change went to the hull's share; the rudder is the start's
        assert float(getattr(v.hull, k) - getattr(cfd.hull, k)) == pytest.approx(float(value - getattr(cfd, k)),
                                                                                 rel=1e-12)
    assert all(float(getattr(v.rudder, f)) == float(getattr(cfd.rudder, f)) for f in ("area", "arm", "cl_alpha"))
    again = rj.Vehicle.from_toml(v.to_toml())
    np.testing.assert_allclose([float(getattr(again, k)) for k in FOUR], noisy_fit.value, rtol=1e-12)


def test_the_json_has_the_issues_keys(noisy_fit):
    d = json.loads(json.dumps(noisy_fit.to_dict()))
    assert set(d["coefficients"]) == set(FOUR)
    assert set(d["coefficients"]["Yuv"]) == {"value", "std", "start"}
    assert set(d["current"]) >= {"speed", "direction_deg", "speed_std"}
    assert set(d["residual_rms"]) == {"x", "y", "psi", "u", "v", "r"}
    assert d["converged"] is True and d["status"] == "success" and d["warnings"] == []
    assert d["condition_number"] == pytest.approx(max(d["singular_values"]) / min(d["singular_values"]))
    assert d["correlation"]["parameters"] == list(FOUR) + ["current_x", "current_y"]
    m = np.array(d["correlation"]["matrix"])
    np.testing.assert_allclose(np.diag(m), 1.0, rtol=1e-12)
    np.testing.assert_allclose(m, m.T, atol=1e-12)


def test_the_standard_errors_are_the_gauss_newton_covariance(clean_fit, truth, clean_run):
    """The stated errors against an independent calculation: the sensitivities S of the
    noiseless measurements (each divided by its channel's noise) to the four coefficients,
    the current's two components and the run's initial state, by forward differences of
    the scipy reference (step 1e-5, relative for a coefficient; rtol 1e-12, so the
    integration's error is 1e-6 of a difference) with the logged rudder played back.
    sqrt(diag((S^T S)^-1)) of the four is what the fit states per unit residual scale. The
    fit's segments are joined by a penalty (to 1/1000 of the noise), which widens its errors
    by about 0.2 % here, and the differences err by about 0.03 %: 1 % is the margin."""
    chans = ("x", "y", "psi", "u", "v", "r")
    y0 = np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])

    def meas(p, current=(0.0, 0.0), start=y0):
        run = ir.zigzag(p, current=current, rudder_deg=clean_run["rudder_deg"], y0=start)
        return np.concatenate([run[c] / ir.NOISE[c] for c in chans])

    h = 1e-5
    base = meas(truth)
    cols = [(meas({**truth, k: truth[k] * (1 + h)}) - base) / (h * truth[k]) for k in FOUR]
    cols += [(meas(truth, current=tuple(e)) - base) / h for e in np.eye(2) * h]
    cols += [(meas(truth, start=y0 + e) - base) / h for e in np.eye(6) * h]
    S = np.stack(cols, axis=1)
    expected = np.sqrt(np.diag(np.linalg.inv(S.T @ S)))[:4]
    np.testing.assert_allclose(clean_fit.std / float(clean_fit.noise_scale), expected, rtol=0.01)


@pytest.mark.parametrize("step", [None, _fit.STEP], ids=["adaptive", "fixed"])
def test_the_block_jacobian_is_the_dense_one(cfd, truth, step):
    """`residuals_and_jacobian` carries each segment's own tangents (the identified
    parameters and its state) and assembles the Jacobian from the blocks; `jax.jacfwd` of
    `residuals` carries every parameter's tangent through every segment. The same
    integration differentiated two ways: equal to rounding (1e-9 of the largest entry),
    here on a 12 s run of three segments with a current and a heading bias, away from the
    start, with adaptive and with fixed steps. A batch's padding (a segment and samples
    more) adds only zero residuals and the padding segment's own rows."""
    run = ir.noisy(ir.zigzag(truth, duration=12.0), seed=5)
    setup, data, _ = _fit.prepare(cfd, run, FOUR, current=True, heading_bias=True, noise=None, segment=4.0,
                                  speed=None, thrust=None, rtol=1e-8, atol=1e-10, max_steps=100_000, step=step)
    K, W = data.ts.shape
    n = _fit.n_identified(setup)
    z = 0.05 * np.random.default_rng(0).standard_normal(n + 6 * K)
    both = eqx.filter_jit(_fit.residuals_and_jacobian)
    r, jac, _, status = both(z, (setup, data))
    dense = eqx.filter_jit(jax.jacfwd(_fit.residuals))(z, (setup, data))
    assert np.all(np.asarray(status) == rj.Status.success)
    np.testing.assert_allclose(jac, dense, rtol=0, atol=1e-9 * float(np.max(np.abs(dense))))
    np.testing.assert_allclose(r, eqx.filter_jit(_fit.residuals)(z, (setup, data)), rtol=0,
                               atol=1e-12 * float(np.max(np.abs(r))))

    padded = _fit._padded(data, K + 1, W + 3, live=True)
    r_p, jac_p, _, _ = both(np.concatenate([z, np.zeros(6)]), (setup, padded))
    m, m_p = K * W * 6, (K + 1) * (W + 3) * 6
    meas = lambda a, k, w: a[: k * w * 6].reshape((k, w, 6) + a.shape[1:])  # noqa: E731
    np.testing.assert_allclose(meas(r_p, K + 1, W + 3)[:K, :W], meas(r, K, W), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(meas(r_p, K + 1, W + 3)[K], 0.0)
    cols = np.r_[0:n + 6 * K]
    np.testing.assert_allclose(meas(jac_p[:, cols], K + 1, W + 3)[:K, :W], meas(jac, K, W), rtol=0,
                               atol=1e-9 * float(np.max(np.abs(dense))))
    gaps = slice(m_p, m_p + 6 * (K - 1))
    np.testing.assert_allclose(jac_p[gaps][:, cols], jac[m:], rtol=0, atol=1e-9 * float(np.max(np.abs(dense))))
    np.testing.assert_array_equal(jac_p[gaps][:, n + 6 * K:], 0.0)
    own = jac_p[m_p + 6 * K:]  # the padding segment's rows: its state step, unit weight
    np.testing.assert_array_equal(own[6 * K:, n + 6 * K:], np.eye(6))
    np.testing.assert_array_equal(own[:6 * K], 0.0)


def test_a_batch_of_fits_is_the_fits_one_by_one(cfd, clean_run, noisy_fit, monkeypatch):
    """Two noise seeds of the zig-zag fitted in one batched call (one compiled, vmapped
    program, here for 3 iterations: `BATCH_ITERATIONS` lowered so that both fits go on
    alone from there, by the single fit's program) and one by one: the same optimum.
    Levenberg-Marquardt stops where a step is below `tol` (scaled parameters: fractions of
    the start value), so two runs of it on the same data differ by a few steps of that
    size: 10 `tol` of each start is the margin; the standard errors, from the Jacobian
    there, agree as closely."""
    second = ir.noisy(clean_run, seed=6)
    monkeypatch.setattr(_fit, "BATCH_ITERATIONS", 3)
    batch = rj.identify(cfd, [rj.read_run(ir.noisy(clean_run, seed=1)), second], FOUR, current=True, batch=True)
    assert batch.shape == (2,) and len(batch) == 2
    assert np.all(np.asarray(batch.iterations) > 3)
    np.testing.assert_array_equal(batch.converged, [True, True])
    tol = rj.identify.__kwdefaults__["tol"]
    for item, one in zip(batch, [noisy_fit, rj.identify(cfd, second, FOUR, current=True)]):
        assert one.converged and item.converged
        assert np.all(np.abs(item.value - one.value) <= 10 * tol * np.abs(one.start)), item.value - one.value
        np.testing.assert_allclose(item.std, one.std, rtol=10 * tol)
        np.testing.assert_allclose(item.current_velocity, one.current_velocity, rtol=0, atol=10 * tol * 0.1)
        assert item.warnings == one.warnings and int(item.n_segments) == int(one.n_segments)
    d = batch.to_dict()
    assert d["coefficients"]["Yuv"]["value"] == [batch[i].coefficients["Yuv"]["value"] for i in range(2)]
    assert d["converged"] == [True, True]
    with pytest.raises(rj.ParameterError, match="take one item first"):
        batch.coefficients



# --- the data in -----------------------------------------------------------------------


def _write(path, cols, rows):
    path.write_text(", ".join(cols) + "\n" + "\n".join(", ".join(str(v) for v in r) for r in rows) + "\n")
    return path


def _columns(n=40, turn=0.0):
    t = np.arange(n) * 0.1
    return dict(t=t, x=1.5 * t, y=0 * t, psi=turn * t, rudder_deg=np.zeros(n))


def test_a_csv_run_reads_back_its_columns(tmp_path):
    c = _columns()
    c["u"] = np.full(40, 1.5)
    path = _write(tmp_path / "run.csv", list(c), zip(*c.values()))
    run = rj.read_run(path)
    np.testing.assert_allclose(run.t, c["t"])
    np.testing.assert_allclose(run.u, c["u"])
    assert run.v is None and run.r is None and run.dropped == 0
    np.testing.assert_array_equal(run.rudder, 0.0)


def test_nan_rows_are_dropped_and_counted(tmp_path):
    c = _columns()
    rows = [list(r) for r in zip(*c.values())]
    rows[5][1] = "nan"
    rows[7][3] = ""
    run = rj.read_run(_write(tmp_path / "run.csv", list(c), rows))
    assert run.dropped == 2 and run.t.size == 38
    assert any("2 row(s) with NaN" in n for n in run.notes)


def test_degrees_are_told_from_a_long_turn_by_the_yaw_rate():
    # A 60 s turn at 0.37 rad/s spans 22 rad (beyond the 6 pi of the rule without r): with
    # its r column it is radians; the same heading in degrees is 57.3 times r: refused.
    c = _columns(n=600, turn=0.37)
    c["r"] = np.full(600, 0.37)
    c["rudder_deg"] = np.full(600, 10.0)
    assert rj.read_run(c).t.size == 600
    with pytest.raises(rj.ParameterError, match="psi.*57.3 times the yaw rate r"):
        rj.read_run(dict(c, psi=np.degrees(c["psi"])))
    with pytest.raises(rj.ParameterError, match="psi.*no r column"):
        rj.read_run({k: v for k, v in c.items() if k != "r"})


@pytest.mark.parametrize("case, field, words", [
    ("unsorted", "t", "unsorted"),
    ("repeated", "t", "repeated"),
    ("missing", "psi", "missing"),
    ("degrees", "psi", "degrees"),
    ("no rudder", "rudder_deg", "turned"),
    ("short", "t", f"at least {MIN_ROWS}"),
    ("rudder range", "rudder_deg", "90 deg"),
])
def test_bad_data_is_refused_naming_the_column(case, field, words):
    c = _columns(turn=0.0)
    if case == "unsorted":
        c["t"][[3, 4]] = c["t"][[4, 3]]
    elif case == "repeated":
        c["t"][4] = c["t"][3]
    elif case == "missing":
        del c["psi"]
    elif case == "degrees":
        c["psi"] = np.linspace(-170.0, 170.0, 40)
    elif case == "no rudder":
        c["psi"] = np.linspace(0.0, 0.5, 40)
        del c["rudder_deg"]
    elif case == "short":
        c = {k: v[:MIN_ROWS - 1] for k, v in c.items()}
    elif case == "rudder range":
        c["rudder_deg"][3] = 120.0
    with pytest.raises(rj.ParameterError, match=words) as e:
        rj.read_run(c)
    assert field in e.value.field


def test_a_straight_run_without_a_rudder_column_is_taken_at_zero_rudder():
    c = _columns()
    del c["rudder_deg"]
    run = rj.read_run(c)
    np.testing.assert_array_equal(run.rudder, 0.0)
    assert any("rudder taken as 0" in n for n in run.notes)


def test_an_xarray_dataset_reads_as_its_variables(tmp_path):
    xarray = pytest.importorskip("xarray")
    c = _columns(turn=0.01)
    ds = xarray.Dataset({k: ("t", v) for k, v in c.items() if k != "t"}, coords={"t": c["t"]})
    run = rj.read_run(ds)
    np.testing.assert_allclose(run.psi, c["psi"])
    ds.to_netcdf(tmp_path / "run.nc")
    np.testing.assert_allclose(rj.read_run(tmp_path / "run.nc").x, c["x"])


def test_heading_wrapped_at_pi_is_unwrapped():
    c = _columns()
    c["psi"] = np.angle(np.exp(1j * (math.pi - 0.05 + 0.01 * np.arange(40))))
    c["rudder_deg"][:] = -5.0
    run = rj.read_run(c)
    np.testing.assert_allclose(np.diff(run.psi), 0.01, atol=1e-12)


def test_identify_refuses_bad_arguments(cfd):
    run = rj.read_run(_columns())
    with pytest.raises(rj.ParameterError, match="fit"):
        rj.identify(cfd, run, ("Yuv", "Zww"))
    with pytest.raises(rj.ParameterError, match="noise"):
        rj.identify(cfd, run, noise={"q": 1.0})
    with pytest.raises(rj.ParameterError, match="segment"):
        rj.identify(cfd, run, segment=-1.0)
    with pytest.raises(rj.ParameterError, match="z: missing"):  # a 6-DOF fit needs a 6-DOF log (test_identify6)
        rj.identify(rj.preset("cfd", dof=6), run)
    big = _columns()
    big["rudder_deg"][:] = 20.0
    with pytest.raises(rj.ParameterError, match="rudder_deg"):
        rj.identify(cfd, rj.read_run(big))
    assert jnp.result_type(float) == jnp.float64


# --- the command -----------------------------------------------------------------------


def _csv(path, run):
    cols = list(run)
    _write(path, cols, zip(*(np.asarray(run[c]) for c in cols)))
    return path


def test_the_command_fits_a_csv_and_writes_a_loadable_vehicle(capsys, tmp_path, clean_run, truth):
    from helpers import run_cli, strict_json

    csv_path = _csv(tmp_path / "zigzag.csv", {k: np.round(v, 12) for k, v in ir.noisy(clean_run, seed=1).items()})
    rc, out, err = run_cli(capsys, "identify", str(csv_path), "--preset", "cfd", "--fit", "Yuv,Nuv,Yur,Nur",
                           "--current", "--out", str(tmp_path / "fit"), "--json")
    assert rc == 0, err
    d = strict_json(out)
    assert d["converged"] is True and d["runs"] == [str(csv_path)]
    for k in FOUR:
        c = d["coefficients"][k]
        assert set(c) == {"value", "std", "start"} and abs(c["value"] - truth[k]) < 3 * c["std"]
    assert {"speed", "direction_deg", "speed_std"} <= set(d["current"])
    assert {"residual_rms", "condition_number", "warnings"} <= set(d)
    fitted = rj.load_vehicle(tmp_path / "fit" / "vehicle.toml")
    np.testing.assert_allclose([float(getattr(fitted, k)) for k in FOUR], [d["coefficients"][k]["value"] for k in FOUR],
                               rtol=1e-12)
    assert strict_json((tmp_path / "fit" / "identification.json").read_text())["coefficients"] == d["coefficients"]
    assert (tmp_path / "fit" / "fit.png").stat().st_size > 10_000 and "fit.png" in " ".join(d["figures"])
    rc, out, _ = run_cli(capsys, "analyse", "--vehicle", str(tmp_path / "fit" / "vehicle.toml"), "--json")
    assert rc == 0 and "x0_eigenvalues" in strict_json(out)


@pytest.mark.parametrize("argv, needle", [
    (["--fit", "Yuv,Zqq"], "--fit: must name coefficients among"),
    (["--fit", "Yuv;Nuv"], "--fit: expected coefficient names"),
    (["--noise", "q=1"], "--noise: expected CHANNEL=SIGMA"),
    (["--noise", "x=-1"], "--noise"),
    (["--segment", "0"], "--segment"),
])
def test_the_command_refuses_bad_flags_in_one_line(capsys, tmp_path, argv, needle):
    from helpers import assert_one_line_error, run_cli

    path = _csv(tmp_path / "run.csv", _columns())
    rc, _, err = run_cli(capsys, "identify", str(path), *argv)
    assert_one_line_error(rc, err, needle)


def test_the_command_refuses_bad_data_in_one_line(capsys, tmp_path):
    from helpers import assert_one_line_error, run_cli

    c = _columns()
    c["psi"] = np.linspace(-170.0, 170.0, 40)
    rc, _, err = run_cli(capsys, "identify", str(_csv(tmp_path / "deg.csv", c)))
    assert_one_line_error(rc, err, "psi: looks like degrees")
    rc, _, err = run_cli(capsys, "identify", str(tmp_path / "absent.csv"))
    assert_one_line_error(rc, err, "no such file")
