"""The 6-DOF command line as a new user meets it: `remus-jax template --dof 6` writes a 6-DOF
vehicle file that reads back as the preset (every key with its unit), the commands refuse a
vehicle with no level trim in one wording, at once, and a stern-plane step the planes cannot
make names its flag and the trim's share of the angle."""

import dataclasses
import math

import numpy as np

import remus_jax as rj
from helpers import assert_one_line_error, assert_trees_close, run_cli
from remus_jax.cli import template


def test_template_dof6_reads_back_as_the_6dof_preset(capsys, tmp_path):
    for neutral in (False, True):
        path = tmp_path / f"v6_{neutral}.toml"
        args = ["template", "--preset", "cfd", "--dof", "6", "--out", str(path)] + (["--neutral"] if neutral else [])
        rc, out, _ = run_cli(capsys, *args)
        assert rc == 0 and str(path) in out
        text = path.read_text()
        for table in ("[vertical]", "[planes]", "[totals_planes]"):
            assert table in text
        # Every key of the 6-DOF tables has its unit and meaning after it.
        for line in text[text.index("[vertical]"):].splitlines():
            if " = " in line and not line.startswith("#"):
                assert "  # " in line, line
        assert_trees_close(rj.load_vehicle(path), rj.preset("cfd", dof=6, neutral=neutral), rtol=1e-15)
    assert set(template.KEYS["vertical"]) == {f.name for f in dataclasses.fields(rj.preset("cfd", dof=6).vertical)}
    rc, _, err = run_cli(capsys, "template", "--preset", "cfd", "--neutral")
    assert_one_line_error(rc, err, "--neutral: is a 6-DOF option")


def _last(err):
    """The error line (stderr may hold "compiling ..." notes before it on a first run)."""
    assert "Traceback" not in err
    return err.splitlines()[-1] + "\n"


def _heavy(tmp_path, B=340.0):
    """A 6-DOF vehicle file whose stern planes cannot hold its buoyancy at cruise speed."""
    import equinox as eqx

    v = eqx.tree_at(lambda x: x.vertical.B, rj.preset("cfd", dof=6), B)
    return str(rj.save_vehicle(v, tmp_path / "heavy.toml"))


def test_no_trim_is_refused_in_one_wording_by_every_command(capsys, tmp_path):
    path = _heavy(tmp_path)
    errors = {}
    for command, extra in (("analyse", ()), ("manoeuvre", ()), ("montecarlo", ("--autopilot", "heading"))):
        rc, out, err = run_cli(capsys, command, "--vehicle", path, "--dof", "6", *extra, "--json")
        err = _last(err)
        assert_one_line_error(rc, err, f"B = 340 N of [vertical] of {path}: no level trim at 1.5 m/s")
        assert out == ""
        errors[command] = err
    assert errors["analyse"] == errors["manoeuvre"] == errors["montecarlo"]
    assert "try --neutral (B = W)" in errors["analyse"] and "the largest |B - W| they hold" in errors["analyse"]


def test_a_stern_plane_step_beyond_the_planes_names_its_flag_and_the_trim(capsys, tmp_path):
    # With the fin gain 9.64 (docs/sixdof.md, "Data") the trim needs -9.39 deg of stern
    # plane: the default -5 deg step would take the planes to -14.39 deg, beyond 13.6 deg.
    v = rj.preset("cfd", dof=6, fin_gain=9.64)
    path = str(rj.save_vehicle(v, tmp_path / "gain.toml"))
    rc, _, err = run_cli(capsys, "manoeuvre", "--vehicle", path, "--dof", "6")
    assert_one_line_error(rc, _last(err), "--plane-step: the trim's stern-plane angle -9.393 deg plus the step -5 deg is "
                          "-14.39 deg: must be within the stern planes' maximum deflection of +-13.6 deg")
    rc, _, err = run_cli(capsys, "manoeuvre", "--vehicle", path, "--dof", "6", "--plane-step", "-3",
                         "--pitch-zigzag", "5")
    assert_one_line_error(rc, _last(err), "--pitch-zigzag: the trim's stern-plane angle -9.393 deg plus the zig-zag angle "
                          "-5 deg is -14.39 deg")
    tr = rj.sixdof.trim(v)
    assert math.isclose(math.degrees(float(tr.stern_plane)), -9.393, abs_tol=5e-4)
    for flag, value in (("--plane-step", "0"), ("--pitch-zigzag", "-1")):
        rc, _, err = run_cli(capsys, "manoeuvre", "--preset", "cfd", "--dof", "6", flag, value)
        assert rc == 2 and flag in err
    rc, _, err = run_cli(capsys, "manoeuvre", "--preset", "cfd", "--plane-step", "-3")
    assert_one_line_error(rc, _last(err), "--plane-step: is a 6-DOF option")


def test_a_plane_design_without_trims_names_the_speeds_that_have_none(capsys):
    # B - W = 7 N: the planes hold it from about 0.8 m/s up, not at 0.5 and 0.714 m/s
    # (the grid 0.5-2 m/s, 8 speeds); the message names those two, checked against the
    # largest buoyancy the planes hold at each speed (`max_buoyancy`).
    rc, out, err = run_cli(capsys, "design", "--preset", "cfd", "--plane", "vertical", "--margin", "0.05",
                           "--max-speed", "2.0")
    assert rc == 1 and "not_converged" in out
    line = _last(err)
    assert "no level trim at 0.5, 0.714286 m/s with the vehicle's stern planes" in line
    assert "(--min-speed 0.928571)" in line
    v = rj.preset("cfd", dof=6)
    excess = float(v.vertical.B - v.vertical.W)
    held = [rj.sixdof.max_buoyancy(v, U).up for U in np.linspace(0.5, 2.0, 8)]
    assert [h < excess for h in held] == [True, True] + [False] * 6
