"""The `remus-jax` command: JSON keys, the table, one-line errors with exit status 2."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from remus_jax.cli import main

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml"


def run(capsys, *argv):
    rc = main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_analyse_json_has_the_documented_keys(capsys):
    rc, out, _ = run(capsys, "analyse", "--preset", "cfd", "--speed", "1.5", "--json")
    assert rc == 0
    d = json.loads(out)
    for key in ("preset", "U0", "thrust", "x0_eigenvalues", "straight_line_stable", "criteria", "equilibria", "turning_radius"):
        assert key in d
    assert d["preset"] == "cfd"
    assert d["U0"] == pytest.approx(1.5)
    assert d["thrust"] == pytest.approx(3.91 * 1.5**2)
    assert d["straight_line_stable"] is False
    assert set(d["criteria"]) == {"G_plus_J", "GJ_minus_HI"}
    assert d["criteria"]["GJ_minus_HI"] < 0
    kinds = sorted(e["kind"] for e in d["equilibria"])
    assert kinds == ["saddle", "stable focus", "stable focus"]
    for e in d["equilibria"]:
        assert {"u", "v", "r", "stable", "kind", "eigenvalues"} <= set(e)
        assert all(len(z) == 2 for z in e["eigenvalues"])
    assert d["turning_radius"] > 0
    assert max(z[0] for z in d["x0_eigenvalues"]) > 0


def test_analyse_vehicle_file_thrust_and_current(capsys):
    rc, out, _ = run(
        capsys, "analyse", "--vehicle", str(EXAMPLE), "--thrust", "8.7975",
        "--current-speed", "0.5", "--current-direction", "90", "--json",
    )
    assert rc == 0
    d = json.loads(out)
    assert d["U0"] == pytest.approx(1.5, rel=1e-12)
    period = [e["turning_circle"]["period"] for e in d["equilibria"] if e["turning_circle"]][0]
    assert d["current"]["drift_per_turn"] == pytest.approx([0.5 * period] * 2)


def test_analyse_stable_design_reports_a_crab_angle(capsys):
    rc, out, _ = run(capsys, "analyse", "--arm-scale", "2.2", "--current-speed", "0.5", "--current-direction", "90", "--json")
    d = json.loads(out)
    assert rc == 0 and d["straight_line_stable"] is True
    assert d["turning_radius"] is None
    s = d["current"]["straight_run_at_heading_0"]
    assert s["crab_angle_deg"] == pytest.approx(18.434948822922, rel=1e-9)  # atan(0.5 / 1.5)


def test_analyse_table(capsys):
    rc, out, _ = run(capsys, "analyse", "--preset", "prestero")
    assert rc == 0
    assert "straight-line stable no" in out and "saddle" in out and "stable focus" in out


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["analyse", "--speed", "0"], "--speed: must be > 0"),
        (["analyse", "--thrust", "-2"], "--thrust: must be > 0"),
        (["analyse", "--current-speed", "-1"], "--current-speed: must be >= 0"),
        (["analyse", "--area-scale", "-1"], "area_scale: must be >= 0"),
        (["analyse", "--vehicle", "/nonexistent.toml"], "cannot read"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert needle in err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_argparse_errors_exit_2(capsys):
    for argv in (["analyse", "--speed", "nan"], ["analyse", "--preset", "x"], ["frobnicate"]):
        with pytest.raises(SystemExit) as e:
            main(argv)
        assert e.value.code == 2


def test_console_script_bad_file_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("format = ")
    p = subprocess.run(
        [sys.executable, "-m", "remus_jax", "analyse", "--vehicle", str(bad)], capture_output=True, text=True
    )
    assert p.returncode == 2
    assert p.stderr.startswith("remus-jax: error:") and "TOML syntax error" in p.stderr
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1


def test_help_explains_each_option(capsys):
    with pytest.raises(SystemExit) as e:
        main(["analyse", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--preset", "--vehicle", "--speed", "--thrust", "--current-speed", "--current-direction", "--json", "--arm-scale", "--area-scale"):
        assert opt in out


def test_design_json_has_the_documented_keys(capsys, tmp_path):
    rc, out, err = run(capsys, "design", "--preset", "cfd", "--margin", "0.05", "--robust", "presets",
                       "--sweep-points", "12", "--out", str(tmp_path / "figs"), "--json")
    assert rc == 0
    d = json.loads(out)
    assert d["critical_arm_scale"] == pytest.approx(1.9447636, abs=1e-6)
    assert d["critical_area_scale"] == pytest.approx(1.9654979, abs=1e-6)
    o = d["optimum"]
    for key in ("area_scale", "arm_scale", "area", "arm", "objective", "margin_achieved", "converged", "iterations"):
        assert key in o
    assert o["converged"] and o["margin_achieved"] >= 0.05
    assert d["robust"]["design"]["feasible"] and d["robust"]["n"] == 2
    for name in ("fig14_arm.png", "fig14_area.png", "stability_map.png"):
        assert (tmp_path / "figs" / name).stat().st_size > 10_000
    assert "critical factors" in err  # progress on stderr


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["design", "--margin", "-1"], "margin: must be >= 0"),
        (["design", "--area-bounds", "2,1"], "area_bounds: must satisfy lower < upper"),
        (["design", "--arm-bounds", "0,2"], "arm_bounds: lower bound must be > 0"),
        (["design", "--objective", "weighted"], "weights: required"),
        (["design", "--robust", "random", "--samples", "0"], "--samples: must be >= 1"),
        (["design", "--out", "/proc/forbidden"], "--out: cannot write"),
    ],
)
def test_design_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert needle in err and err.count("\n") == 1


def test_design_infeasible_is_reported_not_hidden(capsys):
    rc, out, _ = run(capsys, "design", "--margin", "0.1", "--area-bounds", "0.5,1.2", "--arm-bounds", "0.5,1.2", "--json")
    assert rc == 0
    o = json.loads(out)["optimum"]
    assert o["feasible"] is False and o["converged"] is False and o["margin_achieved"] < 0.1


def test_portrait_float32_gives_the_same_basins(capsys):
    argv = ["portrait", "--preset", "cfd", "--n", "64", "--t1", "60", "--json"]
    rc, out, _ = run(capsys, *argv)
    rc32, out32, _ = run(capsys, *argv, "--float32")
    assert rc == rc32 == 0
    a, b = json.loads(out), json.loads(out32)
    assert (a["dtype"], b["dtype"]) == ("float64", "float32")
    assert a["basin_fractions"] == b["basin_fractions"]
    # Without the linear tails: the same basins, and no settling times.
    rcn, outn, _ = run(capsys, *argv, "--no-linear-tail")
    c = json.loads(outn)
    assert rcn == 0 and (a["linear_tail"], c["linear_tail"]) == (True, False)
    assert c["basin_fractions"] == a["basin_fractions"]
    assert a["settling_s"]["port turn"]["max"] < 60 and c["settling_s"]["port turn"] is None


def test_portrait_json_summary_and_figures(capsys, tmp_path):
    rc, out, err = run(capsys, "portrait", "--preset", "cfd", "--n", "64", "--t1", "60", "--current-speed", "0.5",
                       "--trajectories", "8", "--out", str(tmp_path), "--json")
    assert rc == 0
    d = json.loads(out)
    for key in ("n", "basin_fractions", "failed", "wall_s"):
        assert key in d
    assert d["n"] == 64 and d["failed"] == 0
    assert d["basin_fractions"]["port turn"] + d["basin_fractions"]["starboard turn"] == pytest.approx(1.0)
    period = [e["turning_circle"]["period"] for e in d["equilibria"] if e["turning_circle"]][0]
    assert d["current"]["drift_per_turn"] == pytest.approx([0.5 * period] * 2)
    for name in ("portrait.png", "portrait_3d.png", "settling.png", "current.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert "integrated 64/64" in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["portrait", "--n", "0"], "--n: must be >= 1"),
        (["portrait", "--t1", "0"], "--t1: must be > 0"),
        (["portrait", "--t1", "-3"], "--t1: must be > 0"),
        (["portrait", "--n", "4", "--out", "/proc/forbidden"], "--out: cannot write"),
        (["portrait", "--n", "4", "--box", "1,0.5,-1,1,-1,1"], "box.u: min must be <= max"),
    ],
)
def test_portrait_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert needle in err and err.count("\n") == 1


def test_montecarlo_json_compares_designs_on_the_same_samples(capsys, tmp_path):
    rc, out, err = run(capsys, "montecarlo", "--samples", "8", "--horizon", "60", "--arm-scale", "2.2",
                       "--current-speed-dist", "fixed:0.5", "--current-direction-dist", "fixed:90",
                       "--disturbance", "none", "--out", str(tmp_path), "--json")
    assert rc == 0
    d = json.loads(out)
    for key in ("samples", "failed", "mean_final_position", "corridor_fraction", "wall_s"):
        assert key in d
    assert d["samples"] == 8 and d["failed"] == 0
    assert d["mean_final_position"] == pytest.approx([90.0, 30.0], rel=1e-9)  # (U0 t, Uc t): straight, crabbing
    assert set(d["designs"]) == {"nominal", "area x1, arm x2.2"}
    for name in ("tracks.png", "histograms.png", "deviation.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 500
    assert "8/8 samples" in err
    assert (tmp_path / "nominal.zarr").is_dir() and d["resumed_chunks"] == 0


def test_montecarlo_resumes_from_its_store_and_refuses_another_configuration(capsys, tmp_path):
    argv = ["montecarlo", "--samples", "8", "--horizon", "30", "--group", "4", "--chunk", "4", "--out", str(tmp_path)]
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0 and json.loads(out)["resumed_chunks"] == 0
    first = json.loads(out)
    rc, out, err = run(capsys, *argv, "--json")
    assert rc == 0 and json.loads(out)["resumed_chunks"] == 2 and "read back" in err
    assert json.loads(out)["mean_final_position"] == first["mean_final_position"]
    rc, out, err = run(capsys, *argv, "--seed", "1")
    assert rc == 2 and "another configuration (differs in: seed)" in err and err.count("remus-jax: error") == 1
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["montecarlo", "--samples", "0"], "--samples: must be >= 1"),
        (["montecarlo", "--horizon", "0"], "--horizon: must be > 0"),
        (["montecarlo", "--current-speed-dist", "rayleigh:-1"], "current speed distribution"),
        (["montecarlo", "--current-direction-dist", "vonmises:90"], "current direction distribution"),
        (["montecarlo", "--samples", "4", "--out", "/proc/forbidden"], "--out: cannot write"),
        (["montecarlo", "--current-variation", "gauss-markov:0,1,1"], "current variation: TAU"),
        (["montecarlo", "--group", "3", "--chunk", "4"], "--chunk: must be a positive multiple of --group"),
        (["montecarlo", "--devices", "99"], "--devices: only"),
    ],
)
def test_montecarlo_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert needle in err and err.count("\n") == 1


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_montecarlo_on_two_processes_with_jax_distributed(capsys, tmp_path):
    # Two processes on this machine stand in for two hosts: the same command in each,
    # one CPU device each; process 0 writes the store; the numbers equal one process's.
    import subprocess
    import sys

    common = ["montecarlo", "--samples", "14", "--horizon", "30", "--group", "4", "--chunk", "8", "--seed", "2",
              "--json"]

    def launch():
        port = str(_free_port())
        procs = [subprocess.Popen([sys.executable, "-m", "remus_jax", *common, "--out", str(tmp_path / "two"),
                                   "--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                                   "--process-id", str(i), "--devices", "1"],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in (0, 1)]
        outs = []
        for p in procs:
            out, err = p.communicate(timeout=240)
            assert p.returncode == 0, err[-2000:]
            outs.append(json.loads(out[out.index("\n{") + 1 if not out.startswith("{") else 0:]))  # gloo prints a line
        return outs

    a, b = launch()
    assert a["processes"] == 2 and a["devices"] == 2 and a["resumed_chunks"] == 0
    assert a["mean_final_position"] == b["mean_final_position"]
    rc, out, err = run(capsys, *common, "--out", str(tmp_path / "one"))
    assert rc == 0
    one = json.loads(out)
    assert one["processes"] == 1 and one["mean_final_position"] == a["mean_final_position"]  # bitwise
    assert (tmp_path / "two" / "summary.json").exists() and (tmp_path / "two" / "nominal.zarr").is_dir()
    a, b = launch()
    assert a["resumed_chunks"] == b["resumed_chunks"] == 2
