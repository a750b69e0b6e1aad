"""Identification from logged runs (docs/identification.md): `read_run`'s checks, and
`identify` against synthetic zig-zags made by an independent scipy integration of Eq. 10
(tests/identify_reference.py, from tests/reference.py's `fin_rates`), not by remus_jax.

The fits are few and share their compiled programs (one configuration: the sway-yaw four
and a current; one more for the ill-posed case): each costs tens of seconds on two cores.
"""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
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
    return rj.identify(cfd, rj.read_run(clean_run), FOUR, current=True)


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


def test_the_ill_posed_case_is_flagged(cfd, truth):
    """Yv|v| from a gentle zig-zag (3 deg, switched at +-3 deg): the sway velocity stays
    small, so v|v| hardly acts, and the fit says so instead of answering with confidence."""
    run = ir.noisy(ir.zigzag(truth, amplitude_deg=3.0, switch_deg=3.0, duration=30.0), seed=3)
    fit = rj.identify(cfd, run, FOUR + ("Yvv",))
    assert any("Yvv" in w and "not identifiable" in w for w in fit.warnings), fit.warnings
    i = fit.fit.index("Yvv")
    assert fit.std[i] > 0.1 * abs(fit.value[i])
    assert fit.condition_number > 10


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


def test_the_standard_errors_are_the_gauss_newton_covariance(noisy_fit, truth, cfd, clean_run):
    """An independent check of the stated errors: the covariance of the four from a
    finite-difference sensitivity of the scipy reference's noiseless measurements,
    (S^T W S)^-1 with the segments' states held at the truth, can only be smaller than
    the fit's (which also pays for the current and the free states); and the same order."""
    names = FOUR
    base = ir.zigzag(truth, duration=60.0)
    chans = ("x", "y", "psi", "u", "v", "r")

    def meas(p):
        run = ir.zigzag(p, duration=60.0)
        return np.concatenate([run[c] / ir.NOISE[c] for c in chans])

    cols = []
    for k in names:
        h = 1e-4 * abs(truth[k])
        up, down = dict(truth), dict(truth)
        up[k] += h
        down[k] -= h
        cols.append((meas(up) - meas(down)) / (2 * h))
    S = np.stack(cols, axis=1)
    std_known = np.sqrt(np.diag(np.linalg.inv(S.T @ S)))
    ratio = noisy_fit.std / std_known
    assert np.all(ratio > 0.9) and np.all(ratio < 30), ratio
    assert base["t"].size == clean_run["t"].size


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
    with pytest.raises(rj.ParameterError, match="3-DOF"):
        rj.identify(rj.preset("cfd", dof=6), run)
    big = _columns()
    big["rudder_deg"][:] = 20.0
    with pytest.raises(rj.ParameterError, match="rudder_deg"):
        rj.identify(cfd, rj.read_run(big))
    assert jnp.result_type(float) == jnp.float64
