"""`remus-jax manoeuvre`: the JSON keys and their values against the library and an
independent scipy calculation of the steady-turn curve's folds, the table, the figures,
and one-line errors for bad input."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.optimize

import remus_jax as rj
from helpers import check_figures, check_wrote_lines
from helpers import run_cli as run
from reference import RUDDER, fin_rates, scaled_totals
from remus_jax.cli import main
from remus_jax.cli.manoeuvre import OUTPUTS


@pytest.fixture(scope="module")
def nominal_json():
    import io
    from contextlib import redirect_stderr, redirect_stdout

    buf = io.StringIO()
    with redirect_stdout(buf), redirect_stderr(io.StringIO()):
        assert main(["manoeuvre", "--preset", "cfd", "--json"]) == 0
    return strict_loads(buf.getvalue())


def strict_loads(text):
    """json.loads refusing the non-JSON constants NaN, Infinity and -Infinity."""
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def numpy_fold(area_scale=1.0, arm_scale=1.0, U0=1.5):
    """The fold of the port branch: the largest |dr| of a steady turn (u, v, dr) at fixed
    r < 0, Eq. 10 with the rudder (`fin_rates`), by fsolve on a fine grid of r and a
    parabola through the extreme."""
    p = scaled_totals("cfd", area_scale=area_scale, arm_scale=arm_scale)
    T = -p["Xuu"] * U0**2
    rudder = dict(RUDDER, area=RUDDER["area"] * area_scale, arm=RUDDER["arm"] * arm_scale)

    def rates(x, r):
        u, v, dr = x
        return fin_rates([u, v, r], p, T, dr, rudder)

    rs = np.linspace(-0.3, -0.2, 201)
    x, drs = np.array([1.1, 0.2, -0.08]), []
    for r in rs:
        x, info, _, msg = scipy.optimize.fsolve(rates, x, args=(r,), xtol=1e-13, full_output=True)
        assert np.max(np.abs(info["fvec"])) < 1e-13, msg
        drs.append(x[2])
    k = int(np.argmin(drs))
    a, b, c = np.polyfit(rs[k - 2:k + 3], drs[k - 2:k + 3], 2)
    r_fold = -b / (2 * a)
    return math.degrees(np.polyval([a, b, c], r_fold)), r_fold


def test_json_has_the_documented_keys_and_the_librarys_values(nominal_json):
    d = nominal_json
    assert {"spiral", "turning_circle", "zigzag", "pullout", "nomoto", "nomoto_zigzag_fit", "criteria"} <= set(d)
    tc = d["turning_circle"]
    want = rj.turning_test(rj.preset("cfd"), rj.thrust_for_speed(rj.preset("cfd"), 1.5))
    assert tc["rudder_deg"] == pytest.approx(13.6) and tc["rudder_rate_deg_per_s"] is None  # a step: inf, null
    assert d["rudder"]["rudder_rate_deg_per_s"] is None and d["pullout"]["rudder_rate_deg_per_s"] is None
    # The speed asked for (the default), not its round trip through the thrust (1.4999999999999998).
    assert d["U0"] == 1.5 and d["spiral"]["U0"] == 1.5
    for key in ("advance", "transfer", "tactical_diameter", "steady_diameter"):
        assert tc[key] == pytest.approx(getattr(want, key), rel=1e-12)
    assert tc["tactical_diameter_L"] == pytest.approx(tc["tactical_diameter"] / 1.33)
    assert {"first_overshoot_deg", "second_overshoot_deg", "period_s"} <= set(d["zigzag"])
    assert d["zigzag"]["name"] == "10/10" and d["zigzag"]["first_overshoot_deg"] > 10
    assert d["pullout"]["residual_r"] < 0 and not d["pullout"]["straight"]
    assert d["nomoto"]["T"] < 0 and d["nomoto"]["source"] == "linearisation"
    names = [c["name"] for c in d["criteria"]["table"]]
    assert names[:2] == ["advance", "tactical diameter"] and "by analogy" in d["criteria"]["note"]


def test_spiral_folds_are_the_continuations_and_match_an_independent_scipy_calculation(nominal_json):
    s = nominal_json["spiral"]
    v = rj.preset("cfd")
    curve = rj.spiral_curve(v, rj.thrust_for_speed(v, 1.5))
    want = json.loads(json.dumps(curve.to_dict()))
    assert {k: s[k] for k in want if k != "U0"} == {k: v for k, v in want.items() if k != "U0"}  # rj.spiral_curve's
    assert s["U0"] == 1.5 and want["U0"] == pytest.approx(1.5, rel=1e-15)  # its speed, to rounding
    assert s["ok"] and s["method"].startswith("rj.spiral_curve") and len(s["folds"]) == 2
    port = min(s["folds"], key=lambda f: f["rudder_deg"])
    dr, r = numpy_fold()
    assert port["converged"] and port["rudder_deg"] == pytest.approx(dr, abs=1e-7)
    assert port["r"] == pytest.approx(r, abs=1e-5)  # the yaw rate is flat in dr at a fold
    assert s["loop_width_deg"] == pytest.approx(-2 * dr, abs=2e-7)  # the mirror image


def test_a_straight_line_stable_design_has_no_loop_and_a_wider_circle(capsys, nominal_json):
    rc, out, _ = run(capsys, "manoeuvre", "--preset", "cfd", "--arm-scale", "2.2", "--json")
    assert rc == 0
    d = strict_loads(out)
    assert d["spiral"]["folds"] == [] and d["spiral"]["loop_width_deg"] == 0.0
    assert d["pullout"]["residual_r"] == 0 and d["pullout"]["straight"]
    assert d["turning_circle"]["tactical_diameter"] > 1.8 * nominal_json["turning_circle"]["tactical_diameter"]
    assert d["nomoto"]["T"] > 0


def test_rudder_rate_table_and_figures(capsys, tmp_path):
    rc, out, _ = run(capsys, "manoeuvre", "--preset", "cfd", "--rudder", "-8", "--zigzag", "8", "--rudder-rate", "10",
                     "--out", str(tmp_path / "m"))
    assert rc == 0
    assert "turning circle       rudder -8 deg (starboard), 10 deg/s: success" in out
    assert "zig-zag 8/8" in out and "IMO MSC.137(76)" in out and "by analogy" in out
    for name in OUTPUTS:
        assert (tmp_path / "m" / name).stat().st_size > 10_000
    # Run again into the same folder (its previous output is reused): every figure as PNG
    # and SVG with its caption, in the JSON and as the first run's `wrote` lines.
    rc, again, _ = run(capsys, "manoeuvre", "--preset", "cfd", "--rudder", "-8", "--zigzag", "8", "--rudder-rate",
                       "10", "--out", str(tmp_path / "m"), "--json")
    assert rc == 0
    captions = check_figures(strict_loads(again), tmp_path / "m")
    assert set(captions) == {"turning_circle", "zigzag", "spiral"}
    check_wrote_lines(out, tmp_path / "m", captions)
    # A previous output is reused; a folder of other files is refused.
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    rc, _, err = run(capsys, "manoeuvre", "--out", str(tmp_path / "other"))
    assert rc == 2 and "--out" in err
    # A zig-zag inside the spiral loop's width (+-5.4 deg) is not reached: no figure of it,
    # and a warning line says so.
    rc, out, err = run(capsys, "manoeuvre", "--preset", "cfd", "--rudder", "-8", "--zigzag", "5", "--rudder-rate", "10",
                       "--out", str(tmp_path / "m5"))
    assert rc == 0 and "zig-zag 5/5" in out and "not_reached" in out
    assert "remus-jax: warning: zig-zag 5/5 not_reached: zigzag.png not written" in err
    assert not (tmp_path / "m5" / "zigzag.png").exists() and (tmp_path / "m5" / "spiral.png").exists()


def test_a_vehicle_files_rudder_rate_is_every_manoeuvres_and_the_json_is_strict(capsys, tmp_path):
    # A vehicle file with a 10 deg/s rudder and no --rudder-rate: the turning circle, the
    # pull-out and the zig-zag all use it, as the library's defaults do. The 5/5 zig-zag
    # never checks the yaw (inside the spiral loop): its missing values are null, not NaN.
    path = tmp_path / "slow.toml"
    rj.save_vehicle(rj.preset("cfd"), path)
    text = path.read_text()
    assert text.count("rate_limit_deg_s = inf") == 1
    path.write_text(text.replace("rate_limit_deg_s = inf", "rate_limit_deg_s = 10"))
    rc, out, _ = run(capsys, "manoeuvre", "--vehicle", str(path), "--zigzag", "5", "--json")
    assert rc == 0
    d = strict_loads(out)
    vehicle = rj.load_vehicle(path)
    thrust = rj.thrust_for_speed(vehicle, 1.5)
    want = rj.turning_test(vehicle, thrust)  # the library's default: the vehicle's rate
    assert want.advance == pytest.approx(4.487, abs=1e-3)  # a step gives 3.699 m
    tc = d["turning_circle"]
    assert tc["advance"] == pytest.approx(want.advance, rel=1e-12) and tc["status"] == "success"
    assert tc["tactical_diameter"] == pytest.approx(want.tactical_diameter, rel=1e-12)
    for rate in (d["rudder"], tc, d["zigzag"], d["pullout"]):
        assert rate["rudder_rate_deg_per_s"] == pytest.approx(10.0, rel=1e-15)
    pull = rj.pullout_test(vehicle, thrust)
    assert d["pullout"]["turn_r"] == pytest.approx(pull.turn_r, rel=1e-10)
    z = d["zigzag"]
    assert z["status"] == "not_reached" and z["first_overshoot_deg"] is None
    assert z["switch_times_s"] == [None, None, None] and z["extremum_times_s"] == [None, None]
    assert d["U0"] == 1.5 and d["preset"] is None


def test_emit_json_writes_strict_json_for_every_command(capsys):
    from remus_jax.cli import _common

    _common.emit_json({"a": math.nan, "b": [math.inf, -math.inf, 1.5], "c": (np.float64("nan"), np.float32(2.0)),
                       "d": np.array([[1.0, np.nan], [np.inf, 3.0]]), "e": {"f": np.int64(3), "g": np.bool_(True)},
                       "h": None, "i": "NaN"})
    out = capsys.readouterr().out
    assert "NaN" not in out.replace('"NaN"', "") and "Infinity" not in out
    assert strict_loads(out) == {"a": None, "b": [None, None, 1.5], "c": [None, 2.0], "d": [[1.0, None], [None, 3.0]],
                                 "e": {"f": 3, "g": True}, "h": None, "i": "NaN"}


def test_reproduce_writes_strict_json(tmp_path, monkeypatch):
    # An inf rudder rate (a step) and a NaN that was not computed: null in the result's
    # cache file and in results.json, both strict JSON.
    from remus_jax import reproduce

    monkeypatch.setitem(reproduce.RESULTS, "nonfinite", lambda out: {"rate": math.inf, "x": [math.nan, 1.0]})
    res = reproduce.run_all(tmp_path, only=["nonfinite"])
    assert res["nonfinite"]["rate"] == math.inf  # in memory, as computed
    for f in (tmp_path / "results.json", *Path(tmp_path).rglob("nonfinite.json")):
        d = strict_loads(f.read_text())
        d = d.get("nonfinite", d)
        assert d["rate"] is None and d["x"] == [None, 1.0]


@pytest.mark.parametrize("argv, needle", [
    (["--rudder", "14"], "--rudder: must be nonzero and within the maximum deflection +-13.6 deg"),
    (["--rudder", "0"], "--rudder: must be nonzero"),
    (["--zigzag", "0"], "--zigzag: must be > 0"),
    (["--zigzag", "20"], "--zigzag: must be within the maximum deflection 13.6 deg"),
    (["--rudder-rate", "0"], "--rudder-rate: must be > 0"),
    (["--rudder-rate", "-5"], "--rudder-rate: must be > 0"),
    (["--rudder", "nan"], "--rudder: must be finite"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, _, err = run(capsys, "manoeuvre", *argv)
    assert rc == 2 and err.startswith("remus-jax: error: ") and err.count("\n") == 1, err
    assert needle in err and "Traceback" not in err
