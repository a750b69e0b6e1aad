"""`remus-jax simulate`: its CSV against an independent scipy integration of the model
(tests/reference.py), the sample times, the columns over ground and through the water,
a stopped integration, and the refusals in one line."""

import csv
import io
import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import reference
from helpers import assert_one_line_error, run_cli

HEADER = "t,x,y,psi,u,v,r,rudder_deg,u_water,v_water"


def strict_json(text):
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def read_csv(text):
    lines = text.splitlines()
    assert lines[0] == HEADER
    rows = list(csv.DictReader(io.StringIO(text)))
    return {k: np.array([float(r[k]) for r in rows]) for k in HEADER.split(",")}


def reference_run(p, rudder, T, y0, ts, step, rudder_deg, current_speed, current_direction_deg):
    """An independent integration (scipy DOP853, numpy Eq. 10 with the rudder of
    tests/reference.py, Eq. 16 and the current) of the totals `p` with their rudder pair
    `rudder`: the rudder at 0 until `step`, then at `rudder_deg`; the states at `ts`."""
    beta = math.radians(current_direction_deg)

    def rates(t, y, dr):
        ur, vr, r, _, _, psi = y
        du = reference.fin_rates((ur, vr, r), p, T, dr, rudder=rudder)
        c, s = math.cos(psi), math.sin(psi)
        cx, cy = current_speed * math.cos(beta), current_speed * math.sin(beta)
        return [*du, ur * c - vr * s + cx, ur * s + vr * c + cy, r]

    out = np.empty((len(ts), 6))
    pieces = [(0.0, step, 0.0), (step, ts[-1], math.radians(rudder_deg))]
    y = np.asarray(y0, float)
    for a, b, dr in pieces:
        inside = (ts >= a) & ((ts < b) if b < ts[-1] else (ts <= b))
        sol = solve_ivp(rates, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-12, t_eval=ts[inside], args=(dr,),
                        dense_output=True)
        assert sol.success
        out[inside] = sol.y.T
        y = sol.sol(b)
    return out


def test_the_csv_matches_an_independent_integration(capsys, tmp_path):
    # The rudders 2.2 times as far aft (straight-line stable): a disturbed straight run
    # from (5, -3) m at heading 30 deg in a current of 0.4 m/s towards 60 deg; the rudder
    # steps from 0 to 10 deg at 4 s (turning to port).
    f = tmp_path / "run.csv"
    rc, out, err = run_cli(capsys, "simulate", "--preset", "cfd", "--arm-scale", "2.2", "--rudder", "10",
                           "--rudder-step", "4",
                           "--current-speed", "0.4", "--current-direction", "60", "--perturb", "0,0.05,0.02",
                           "--position", "5,-3", "--heading", "30", "--t1", "30", "--dt", "0.25",
                           "--out", str(f), "--json")
    assert rc == 0, err
    d = strict_json(out)
    c = read_csv(f.read_text())
    ts = np.arange(121) * 0.25
    np.testing.assert_array_equal(c["t"], ts)
    assert d["rows"] == 121 and d["status_name"] == "success" and d["file"] == str(f)
    assert d["columns"] == HEADER.split(",") and d["units"]["psi"] == "rad" and d["units"]["rudder_deg"] == "deg"
    np.testing.assert_array_equal(c["rudder_deg"], np.where(ts < 4, 0.0, 10.0))

    p, T = reference.scaled_totals("cfd", 1.0, 2.2), 3.91 * 1.5**2  # U0 = 1.5 m/s: T = -Xu|u| U0^2
    rudder = dict(reference.RUDDER, arm=2.2 * reference.RUDDER["arm"])
    y0 = [1.5, 0.05, 0.02, 5.0, -3.0, math.radians(30)]
    ref = reference_run(p, rudder, T, y0, ts, 4.0, 10.0, 0.4, 60.0)
    beta = math.radians(60)
    expected = {
        "x": ref[:, 3], "y": ref[:, 4], "psi": ref[:, 5], "r": ref[:, 2], "u_water": ref[:, 0], "v_water": ref[:, 1],
        # Over ground, in the body frame: the relative velocity plus the current turned into the body.
        "u": ref[:, 0] + 0.4 * np.cos(beta - ref[:, 5]), "v": ref[:, 1] + 0.4 * np.sin(beta - ref[:, 5]),
    }
    # The tolerance follows from the integrator's: each of the adaptive Tsit5 steps, about
    # 4 a second in a turn (some 120 over 30 s), errs by at most sqrt(6) (rtol |y_i| + atol)
    # per state in the RMS norm (rtol 1e-8, atol 1e-10, the defaults; the 1e-12 reference
    # is exact beside it; the values saved between steps come from Tsit5's interpolant,
    # of the same order). The design is straight-line stable and its turn a stable
    # focus, so velocity errors do not grow, and the steps' errors at most add up:
    # 120 x sqrt(6) ~ 300, below 1000: tol = 1000 (rtol max|y| + atol) per column. (The
    # nominal vehicle would not do: x0's sway-yaw eigenvalue +1.7/s amplifies early errors.)
    for name, want in expected.items():
        tol = 1000 * (1e-8 * np.max(np.abs(want)) + 1e-10)
        np.testing.assert_allclose(c[name], want, rtol=0, atol=tol, err_msg=name)
    assert abs(c["psi"][-1]) > 2 * math.pi / 3  # the run turned, the heading unwrapped
    assert d["final"]["x"] == c["x"][-1] and d["current"] == {"speed": 0.4, "direction_deg": 60.0}


def test_stdout_csv_in_calm_water_and_the_sample_times(capsys):
    rc, out, err = run_cli(capsys, "simulate", "--rudder", "-5", "--t1", "1", "--dt", "0.3")
    assert rc == 0, err
    c = read_csv(out)
    # 0.3 s steps up to 1 s: four rows, the times as written (not 0.8999999999999999)
    np.testing.assert_array_equal(c["t"], [0.0, 0.3, 0.6, 0.9])
    assert out.splitlines()[1].startswith("0.0,0.0,0.0,0.0,")
    # Calm water: over ground is through the water.
    np.testing.assert_array_equal(c["u"], c["u_water"])
    np.testing.assert_array_equal(c["v"], c["v_water"])
    assert c["r"][-1] > 0  # a negative rudder turns to starboard
    assert "integrating" in err


def test_a_stopped_integration_writes_the_rows_before_and_exits_1(capsys, tmp_path):
    f = tmp_path / "short.csv"
    rc, out, err = run_cli(capsys, "simulate", "--rudder", "10", "--t1", "50", "--dt", "1", "--max-steps", "20",
                           "--out", str(f), "--json")
    assert rc == 1
    assert "remus-jax: warning: the integration stopped at t = " in err and "max_steps_reached" in err
    d = strict_json(out)
    assert d["status_name"] == "max_steps_reached" and d["expected_rows"] == 51
    c = read_csv(f.read_text())
    assert 1 <= len(c["t"]) == d["rows"] < 51 and np.all(np.isfinite(np.stack(list(c.values()))))


@pytest.mark.parametrize("argv, needle", [
    (["--t1", "1", "--dt", "2"], "--dt: must be <= --t1 (1 s) (got 2.0)"),
    (["--t1", "1e6", "--dt", "0.01"], "--dt: --t1 1e+06 s every 0.01 s gives 100,000,001 rows, more than 10,000,000"),
    (["--t1", "0"], "--t1: must be > 0"),
    (["--horizon", "-1"], "--horizon: must be > 0"),
    (["--dt", "-1"], "--dt: must be > 0"),
    (["--rudder", "14"], "--rudder: must be within the maximum deflection +-13.6 deg"),
    (["--rudder", "5", "--rudder-step", "60"], "--rudder-step: must be < --t1 (60 s)"),
    (["--initial", "1.5,0"], "--initial: expected three numbers"),
    (["--json"], "--json: needs --out FILE.csv"),
])
def test_refusals_are_one_line(capsys, argv, needle):
    rc, out, err = run_cli(capsys, "simulate", *argv)
    assert_one_line_error(rc, err, needle)
    assert out == ""


def test_out_refuses_a_folder_and_an_existing_file_without_force(capsys, tmp_path):
    rc, _, err = run_cli(capsys, "simulate", "--out", str(tmp_path))
    assert_one_line_error(rc, err, "is a folder: give a file name")
    f = tmp_path / "mine.csv"
    f.write_text("keep me")
    rc, _, err = run_cli(capsys, "simulate", "--t1", "1", "--dt", "0.3", "--out", str(f))
    assert_one_line_error(rc, err, "exists: give --force to replace it")
    assert f.read_text() == "keep me"
    rc, _, err = run_cli(capsys, "simulate", "--out", str(tmp_path / "no" / "such.csv"))
    assert_one_line_error(rc, err, "does not exist")
    rc, out, err = run_cli(capsys, "simulate", "--rudder", "-5", "--t1", "1", "--dt", "0.3", "--out", str(f), "--force")
    assert rc == 0 and f.read_text().startswith(HEADER + "\n") and out.startswith(f"wrote {f}: 4 rows")
