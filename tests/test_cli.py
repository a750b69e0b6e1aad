"""The `remus-jax` command: JSON keys, the tables, one-line errors with exit status 2, the
--out folder rule, a closed pipe, and a --help that does not import JAX."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

import remus_jax as rj
from helpers import assert_one_line_error, run_cli as run
from helpers import strict_json
from remus_jax.cli import _common, build_parser, main, portrait

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml"


def test_analyse_json_has_the_documented_keys(capsys):
    rc, out, _ = run(capsys, "analyse", "--preset", "cfd", "--speed", "1.5", "--json")
    assert rc == 0
    d = strict_json(out)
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
    d = strict_json(out)
    assert d["U0"] == pytest.approx(1.5, rel=1e-12)
    period = [e["turning_circle"]["period"] for e in d["equilibria"] if e["turning_circle"]][0]
    assert d["current"]["drift_per_turn"] == pytest.approx([0.5 * period] * 2)


def test_analyse_stable_design_reports_a_crab_angle(capsys):
    rc, out, _ = run(capsys, "analyse", "--arm-scale", "2.2", "--current-speed", "0.5", "--current-direction", "90", "--json")
    d = strict_json(out)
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
        (["analyse", "--area-scale", "-1"], "--area-scale: must be >= 0"),
        (["analyse", "--arm-scale", "-1"], "--arm-scale: must be > 0"),
        (["analyse", "--arm-scale", "0"], "--arm-scale: must be > 0"),
        (["analyse", "--thrust", "1e308"], "--thrust: gives a straight-running speed U0 = 5.057e+153 m/s"),
        (["analyse", "--arm-scale", "inf"], "--arm-scale: must be finite"),
        (["analyse", "--vehicle", "/nonexistent.toml"], "--vehicle /nonexistent.toml: cannot read"),
        (["analyse", "--speed", "nan"], "--speed: must be finite"),
        (["analyse", "--speed", "fast"], "--speed: not a number"),
        (["analyse", "--preset", "x"], "preset: must be one of cfd, prestero"),
        (["analyse", "--preset", "cfd", "--vehicle", "v.toml"], "--vehicle: not allowed with argument --preset"),
        (["analyse", "--speed", "1", "--thrust", "2"], "--thrust: not allowed with argument --speed"),
        (["analyse", "--frobnicate"], "unrecognized arguments: --frobnicate"),
        (["frobnicate"], "invalid choice: 'frobnicate'"),
        ([], "required: COMMAND"),
    ],
)
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert_one_line_error(rc, err, needle)
    assert out == ""


def test_version_is_the_package_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out == f"remus-jax {rj.__version__}\n"


def test_build_parser_errors_exit_2_as_argparse_does(capsys):
    with pytest.raises(SystemExit) as e:
        build_parser().parse_args(["analyse", "--speed", "-1"])
    assert e.value.code == 2 and capsys.readouterr().err == "remus-jax: error: --speed: must be > 0 (got -1.0)\n"


def test_analyse_table_names_the_turn_that_drifts(capsys):
    rc, out, _ = run(capsys, "analyse", "--current-speed", "0.5", "--current-direction", "90")
    assert rc == 0
    drifts = [line.split() for line in out.splitlines() if "drifts" in line]
    assert sorted(words[1] for words in drifts) == ["port", "starboard"]  # "the port turning circle drifts ..."
    eqs = rj.analyse(rj.preset("cfd"), rj.thrust_for_speed(rj.preset("cfd"), 1.5)).equilibria
    period = {e.turning_circle.direction: e.turning_circle.period for e in eqs if e.stable and e.turning_circle}
    for words in drifts:
        assert words[5] == f"{0.5 * period[words[1]]:.4f}"


class _ClosedPipe:
    """A stdout whose reader has gone (`remus-jax ... | head`)."""

    def write(self, text):
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self):
        raise BrokenPipeError(32, "Broken pipe")


def test_a_closed_pipe_ends_quietly(capsys, monkeypatch):
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    rc = main(["analyse", "--json"])
    assert rc == 141  # 128 + SIGPIPE, as a shell reports a pipe's writer ended by it
    assert capsys.readouterr().err == ""


def test_console_script_bad_file_has_no_traceback(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("format = ")
    p = subprocess.run(
        [sys.executable, "-m", "remus_jax", "analyse", "--vehicle", str(bad)], capture_output=True, text=True
    )
    assert p.returncode == 2
    assert p.stderr.startswith("remus-jax: error:") and "TOML syntax error" in p.stderr
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1


def help_of(capsys, *argv):
    with pytest.raises(SystemExit) as e:
        main([*argv, "--help"])
    assert e.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_help_explains_each_option(capsys):
    out = help_of(capsys, "analyse")
    for opt in ("--preset", "--vehicle", "--speed", "--thrust", "--current-speed", "--current-direction", "--json", "--arm-scale", "--area-scale"):
        assert opt in out


def test_montecarlo_help_explains_horizon_disturbance_and_devices(capsys):
    out = help_of(capsys, "montecarlo")
    assert "95 % confidence" in out and "%%" not in out
    horizon = out[out.index("--horizon SECONDS") :]
    assert "how long each sample is integrated" in horizon and "Default 300." in horizon
    disturbance = out[out.index("--disturbance KIND") :]
    d = rj.tables.DEFAULT_DISTURBANCE  # the help states the library's standard deviations
    assert f"{d['v']:g} U0 (v_r), {d['r']:g} U0 (r, 1/m) and {d['psi_deg']:g} degrees (psi)" in disturbance
    assert "'none', every sample starts exactly at x0" in disturbance
    assert "On a CPU any N: JAX starts with N CPU devices" in out[out.index("--devices N") :]
    assert "'designs'" in out  # the JSON shape


def test_negative_leading_lists_parse_with_or_without_equals():
    for argv in (["portrait", "--box", "-1,1,-2,2,-3e-1,3"], ["portrait", "--box=-1,1,-2,2,-3e-1,3"]):
        args = build_parser().parse_args(_common.join_negative_values(argv))
        assert args.box == ((-1.0, 1.0), (-2.0, 2.0), (-0.3, 3.0))
    args = build_parser().parse_args(_common.join_negative_values(["design", "--margin", "-1e-3", "--json"]))
    assert args.margin == -1e-3 and args.json
    # Nothing after "--" is joined; plain values and flags are left alone.
    assert _common.join_negative_values(["--box", "-1,1", "--", "--x", "-1,2"]) == ["--box=-1,1", "--", "--x", "-1,2"]
    assert _common.join_negative_values(["--json", "--speed", "1.5"]) == ["--json", "--speed", "1.5"]


def test_lazy_help_imports_neither_jax_nor_the_library():
    # `remus_jax/__init__.py` imports the whole library (and JAX); the CLI package must add
    # nothing: load it under a bare parent package and ask for every --help.
    code = (
        "import sys, types\n"
        f"pkg = types.ModuleType('remus_jax'); pkg.__path__ = [{str(EXAMPLE.parents[1] / 'remus_jax')!r}]\n"
        "sys.modules['remus_jax'] = pkg\n"
        "from remus_jax.cli import main\n"
        "for argv in ([], ['analyse'], ['analyze'], ['design'], ['portrait'], ['montecarlo'], ['manoeuvre'],\n"
        "             ['codesign'], ['reproduce'], ['simulate'], ['template'], ['identify'], ['current-example']):\n"
        "    try:\n"
        "        main(argv + ['--help'])\n"
        "    except SystemExit as e:\n"
        "        assert e.code == 0\n"
        "heavy = sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib', 'numpy', 'equinox')\n"
        "               or m.startswith('remus_jax._') and not m.startswith('remus_jax.cli'))\n"
        "print('HEAVY', heavy)\n"
        # The same process, with the real package, then starts JAX with 3 CPU devices
        # (more than this machine's cores): any count is used, as --devices says.
        "for m in [m for m in sys.modules if m.split('.')[0] == 'remus_jax']:\n"
        "    del sys.modules[m]\n"
        "from remus_jax.cli import _common\n"
        "_common.start_jax(cpu_devices=3)\n"
        "print('DEVICES', len(_common.devices(3)))\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "HEAVY []" in p.stdout
    assert "DEVICES 3" in p.stdout


def test_console_help_does_not_import_jax():
    code = ("import sys\nfrom remus_jax.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print('jax' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.stdout.strip().endswith("False")


def test_design_json_has_the_documented_keys(capsys, tmp_path):
    rc, out, err = run(capsys, "design", "--preset", "cfd", "--margin", "0.05", "--robust", "presets",
                       "--sweep-points", "12", "--out", str(tmp_path / "figs"), "--json")
    assert rc == 0
    d = strict_json(out)
    assert d["critical_arm_scale"] == pytest.approx(1.9447636, abs=1e-6)
    assert d["critical_area_scale"] == pytest.approx(1.9654979, abs=1e-6)
    o = d["optimum"]
    for key in ("area_scale", "arm_scale", "area", "arm", "objective", "margin_achieved", "converged", "iterations"):
        assert key in o
    assert o["converged"] and o["margin_achieved"] >= 0.05
    assert d["robust"]["design"]["feasible"] and d["robust"]["n"] == 2
    for name in ("fig14_arm.png", "fig14_area.png", "stability_map.png"):
        assert (tmp_path / "figs" / name).stat().st_size > 10_000
    assert "critical scales" in err  # progress on stderr


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["design", "--margin", "-1"], "margin: must be >= 0"),
        (["design", "--area-bounds", "2,1"], "--area-bounds: must satisfy lower < upper"),
        (["design", "--arm-bounds", "0,2"], "--arm-bounds: lower bound must be > 0"),
        (["design", "--objective", "weighted"], "weights: required"),
        (["design", "--area-bounds", "-1,2"], "--area-bounds: lower bound must be > 0"),
        (["design", "--objective", "smallest"], "objective: must be one of relative"),
        (["design", "--robust", "random", "--samples", "0"], "--samples: must be >= 1"),
        (["design", "--robust", "random", "--perturbation", "100"], "--perturbation: must be in [0, 100)"),
        (["design", "--perturbation", "-5"], "--perturbation: must be in [0, 100)"),  # without --robust too
        (["design", "--sweep-points", "1"], "--sweep-points: must be >= 2"),
        (["design", "--out", "/proc/forbidden"], "--out: cannot write"),
    ],
)
def test_design_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert_one_line_error(rc, err, needle)


def test_a_wrong_objective_is_refused_before_jax_starts():
    # The name is read with the command line: one line, exit 2, and JAX never imported.
    code = ("import sys\nfrom remus_jax.cli import main\ntry:\n    rc = main(['design', '--objective', 'weird'])\n"
            "except SystemExit as e:\n    rc = e.code\nprint('EXIT', rc, 'jax' in sys.modules)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.stdout.strip().endswith("EXIT 2 False"), (p.stdout, p.stderr[-2000:])
    assert p.stderr.strip().splitlines() == ["remus-jax: error: --objective: must be one of relative, log, area, "
                                             "arm, weighted (got 'weird')"]
    from remus_jax.cli.design import OBJECTIVE_NAMES

    assert OBJECTIVE_NAMES == tuple(rj.tables.OBJECTIVES)  # the library's names, one for one


def test_design_quotes_the_paper_for_the_presets_only(capsys):
    rc, out, _ = run(capsys, "design", "--preset", "cfd")
    assert rc == 0 and "(G J - H I = 0; the paper: about 2)" in out
    rc, out, _ = run(capsys, "design", "--vehicle", str(EXAMPLE))
    assert rc == 0 and "(G J - H I = 0)" in out and "the paper" not in out


def test_design_infeasible_is_reported_not_hidden(capsys):
    rc, out, err = run(capsys, "design", "--margin", "0.1", "--area-bounds", "0.5,1.2", "--arm-bounds", "0.5,1.2", "--json")
    assert rc == 1 and "\nremus-jax: infeasible: " in "\n" + err  # the best compromise printed, exit 1
    assert strict_json(out)["feasible"] is False
    o = strict_json(out)["optimum"]
    assert o["feasible"] is False and o["converged"] is False and o["margin_achieved"] < 0.1


def test_portrait_float32_gives_the_same_basins(capsys):
    argv = ["portrait", "--preset", "cfd", "--n", "64", "--t1", "60", "--json"]
    rc, out, _ = run(capsys, *argv)
    rc32, out32, _ = run(capsys, *argv, "--float32")
    assert rc == rc32 == 0
    a, b = strict_json(out), strict_json(out32)
    assert (a["dtype"], b["dtype"]) == ("float64", "float32")
    assert a["basin_fractions"] == b["basin_fractions"]
    # Without the linear tails: the same basins, and no settling times.
    rcn, outn, _ = run(capsys, *argv, "--no-linear-tail")
    c = strict_json(outn)
    assert rcn == 0 and (a["linear_tail"], c["linear_tail"]) == (True, False)
    assert c["basin_fractions"] == a["basin_fractions"]
    assert a["settling_s"]["port turn"]["max"] < 60 and c["settling_s"]["port turn"] is None


def test_portrait_json_summary_and_figures(capsys, tmp_path):
    rc, out, err = run(capsys, "portrait", "--preset", "cfd", "--n", "64", "--t1", "60", "--current-speed", "0.5",
                       "--trajectories", "8", "--out", str(tmp_path), "--json")
    assert rc == 0
    d = strict_json(out)
    for key in ("n", "basin_fractions", "failed", "wall_s"):
        assert key in d
    assert d["n"] == 64 and d["failed"] == 0
    assert d["basin_fractions"]["port turn"] + d["basin_fractions"]["starboard turn"] == pytest.approx(1.0)
    period = [e["turning_circle"]["period"] for e in d["equilibria"] if e["turning_circle"]][0]
    assert d["current"]["drift_per_turn"] == pytest.approx([0.5 * period] * 2)
    assert d["current"]["limit_cycle_radius"] == 0.5
    for name in ("portrait.png", "portrait_3d.png", "settling.png", "current.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert "integrated 64/64" in err
    # The folder now holds a previous output of `portrait`: reused; `design` refuses it.
    assert _common.output_folder(tmp_path, "portrait", portrait.OUTPUTS) == tmp_path
    rc, _, err = run(capsys, "design", "--out", str(tmp_path))
    assert_one_line_error(rc, err, "holds files that remus-jax design does not write (current.png, portrait.png")


def test_out_refuses_a_folder_of_other_files(capsys, tmp_path):
    (tmp_path / "notes.txt").write_text("mine")
    (tmp_path / ".hidden").write_text("ignored")
    for argv in (["portrait", "--n", "4"], ["montecarlo", "--samples", "4"], ["design"], ["reproduce"]):
        rc, out, err = run(capsys, *argv, "--out", str(tmp_path))
        assert_one_line_error(rc, err, f"--out: '{tmp_path}' holds files that remus-jax {argv[0]} does not write (notes.txt)")
    assert sorted(p.name for p in tmp_path.iterdir()) == [".hidden", "notes.txt"]  # nothing written
    rc, out, err = run(capsys, "design", "--out", str(tmp_path / "notes.txt"))
    assert_one_line_error(rc, err, "is a file, not a folder")
    (tmp_path / "notes.txt").unlink()
    assert _common.output_folder(tmp_path, "design", ()) == tmp_path  # only hidden entries: empty


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["portrait", "--n", "0"], "--n: must be >= 1"),
        (["portrait", "--t1", "0"], "--t1: must be > 0"),
        (["portrait", "--t1", "-3"], "--t1: must be > 0"),
        (["portrait", "--n", "4", "--out", "/proc/forbidden"], "--out: cannot write"),
        (["portrait", "--n", "4", "--box", "1,0.5,-1,1,-1,1"], "box.u: min must be <= max"),
        (["portrait", "--n", "4", "--box", "-1,-2,-1,1,-1,1"], "box.u: min must be <= max"),  # parsed, then refused
        (["portrait", "--n", "4", "--box", "1,2,3"], "--box: expected six numbers"),
        (["portrait", "--trajectories", "-1"], "--trajectories: must be >= 0"),
        (["portrait", "--devices", "0"], "--devices: must be >= 1 (got 0)"),
        (["portrait", "--devices", "-2"], "--devices: must be >= 1 (got -2)"),
        # In-process JAX has started with one CPU device: a count needs a fresh process.
        (["portrait", "--n", "4", "--devices", "3"], "--devices: JAX had started in this process with 1 CPU device"),
    ],
)
def test_portrait_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert_one_line_error(rc, err, needle)


# The Monte Carlo commands below run 14 samples in chunks of 8, groups of 4 (two chunks):
# one compiled group solver for all of them (the nominal rudder's).
MC = ["--samples", "14", "--group", "4", "--chunk", "8"]


def test_montecarlo_json_compares_designs_on_the_same_samples(capsys, tmp_path):
    rc, out, err = run(capsys, "montecarlo", *MC, "--horizon", "60", "--arm-scale", "2.2",
                       "--current-speed-dist", "fixed:0.5", "--current-direction-dist", "fixed:90",
                       "--disturbance", "none", "--out", str(tmp_path), "--json")
    assert rc == 0
    d = json.loads(out, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))  # strict JSON
    # Top level: the run's settings; each design's summary under `designs`.
    settings = {"preset", "vehicle", "thrust", "samples", "seed", "current_speed_dist", "current_direction_dist",
                "current_variation", "disturbance", "horizon", "corridor", "group", "chunk", "devices",
                "processes", "designs", "figures", "captions", "design"}
    # The top level: the settings, plus (for older scripts) the statistics of the design
    # named by `design`, the last one run, exactly as in its own summary.
    assert d["design"] == "area x1, arm x2.2"
    last = d["designs"][d["design"]]
    assert set(d) == settings | set(last)
    for key in ("final_x", "final_y", "cross_track", "corridor_fraction", "line_deviation", "heading_change",
                "mean_final_position", "failed", "status_counts", "wall_s", "store", "resumed_chunks",
                "corridor_half_width"):
        assert d[key] == last[key]
    assert (d["samples"], d["horizon"], d["disturbance"], d["processes"]) == (14, 60.0, "none", 1)
    assert set(d["designs"]) == {"nominal", "area x1, arm x2.2"}
    s = d["designs"]["area x1, arm x2.2"]
    for key in ("samples", "failed", "mean_final_position", "corridor_fraction", "wall_s", "resumed_chunks", "store"):
        assert key in s
    assert s["samples"] == 14 and s["failed"] == 0
    assert s["mean_final_position"] == pytest.approx([90.0, 30.0], rel=1e-9)  # (U0 t, Uc t): straight, crabbing
    for name in ("tracks.png", "histograms.png", "deviation.png", "summary.json"):
        assert (tmp_path / name).stat().st_size > 500
    assert strict_json((tmp_path / "summary.json").read_text()) == d
    assert "14/14 samples" in err
    assert (tmp_path / "nominal.zarr").is_dir() and d["designs"]["nominal"]["resumed_chunks"] == 0


def test_montecarlo_resumes_from_its_store_and_refuses_another_configuration(capsys, tmp_path):
    argv = ["montecarlo", *MC, "--horizon", "30", "--out", str(tmp_path)]
    rc, out, err = run(capsys, *argv, "--json")
    first = strict_json(out)["designs"]["nominal"]
    assert rc == 0 and first["resumed_chunks"] == 0
    rc, out, err = run(capsys, *argv)  # the table, this time
    assert rc == 0 and "read back" in err and out.startswith("nominal: 14 samples (0 failed)")
    rc, out, err = run(capsys, *argv, "--json")
    again = strict_json(out)["designs"]["nominal"]
    assert rc == 0 and again["resumed_chunks"] == 2
    assert again["mean_final_position"] == first["mean_final_position"]
    rc, out, err = run(capsys, *argv, "--seed", "1")
    assert rc == 2 and "another configuration (differs in: seed)" in err and err.count("remus-jax: error") == 1
    assert "Traceback" not in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["montecarlo", "--samples", "0"], "--samples: must be >= 1"),
        (["montecarlo", "--horizon", "0"], "--horizon: must be > 0"),
        (["montecarlo", "--corridor", "-1"], "--corridor: must be > 0"),
        (["montecarlo", "--arm-scale", "0"], "--arm-scale: must be > 0"),
        (["montecarlo", "--disturbance", "large"], "disturbance: must be \"default\" or \"none\""),
        (["montecarlo", "--current-speed-dist", "rayleigh:-1"], "--current-speed-dist: mean must be > 0 (got 'rayleigh:-1')"),
        (["montecarlo", "--current-direction-dist", "vonmises:90"], "--current-direction-dist: vonmises takes 2 parameter(s)"),
        (["montecarlo", "--samples", "4", "--out", "/proc/forbidden"], "--out: cannot write"),
        (["montecarlo", "--current-variation", "gauss-markov:0,1,1"], "--current-variation: TAU"),
        (["montecarlo", "--group", "3", "--chunk", "4"], "--chunk: must be a positive multiple of group (3) (got 4)"),
        (["montecarlo", "--group", "0"], "--group: must be >= 1"),
        (["montecarlo", "--devices", "0"], "--devices: must be >= 1 (got 0)"),
        (["montecarlo", "--devices", "99"], "--devices: JAX had started in this process with 1 CPU device"),
    ],
)
def test_montecarlo_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc, out, err = run(capsys, *argv)
    assert_one_line_error(rc, err, needle)


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_montecarlo_on_two_processes_with_jax_distributed(capsys, tmp_path):
    # Two processes on this machine stand in for two hosts: the same command in each,
    # one CPU device each. One launch checks it all: the store of a one-process run, its
    # chunk 1 marked unfinished, is resumed by the two processes (both read that chunk 0
    # is done), which compute chunk 1 together; process 0 writes the store and the
    # summary; the numbers equal the one process's, bitwise.
    import subprocess
    import sys

    import zarr

    common = ["montecarlo", *MC, "--horizon", "30", "--seed", "2", "--json"]
    folder = tmp_path / "run"
    rc, out, err = run(capsys, *common, "--out", str(folder))
    assert rc == 0
    one = strict_json(out)
    assert one["processes"] == 1
    zarr.open_group(str(folder / "nominal.zarr"), mode="r+")["done"][1] = False
    (folder / "summary.json").unlink()
    port = str(_free_port())
    procs = [subprocess.Popen([sys.executable, "-m", "remus_jax", *common, "--out", str(folder),
                               "--distributed", "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2",
                               "--process-id", str(i), "--devices", "1"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in (0, 1)]
    outs = []
    for p in procs:
        out, err = p.communicate(timeout=240)
        assert p.returncode == 0, err[-2000:]
        outs.append(strict_json(out[out.index("\n{") + 1 if not out.startswith("{") else 0:]))  # gloo prints a line
    a, b = outs
    assert a["processes"] == 2 and a["devices"] == 2
    assert a["designs"]["nominal"]["resumed_chunks"] == b["designs"]["nominal"]["resumed_chunks"] == 1
    assert a["designs"]["nominal"]["mean_final_position"] == b["designs"]["nominal"]["mean_final_position"]
    assert one["designs"]["nominal"]["mean_final_position"] == a["designs"]["nominal"]["mean_final_position"]  # bitwise
    assert strict_json((folder / "summary.json").read_text())["processes"] == 2  # written again, by process 0
    assert rj.load_montecarlo(folder / "nominal.zarr").summary()["mean_final_position"] == \
        one["designs"]["nominal"]["mean_final_position"]


@pytest.mark.parametrize("text, expected", [("100", 100), ("1e2", 100), ("100.0", 100)])
def test_a_count_on_the_command_line_follows_the_librarys_rule(text, expected):
    # A whole number however it is written (as remus_jax's counts take 1e5); a fraction is refused.
    import argparse

    from remus_jax.cli._common import integer

    assert integer(text) == expected
    for bad in ("1.5", "abc", "inf", "nan"):
        with pytest.raises(argparse.ArgumentTypeError, match="whole number"):
            integer(bad)
