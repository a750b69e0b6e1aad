"""`remus-jax design --plane vertical|both` (docs/sixdof.md, "Stern-plane design"): the
JSON against the library, the flags refused before JAX starts with one line naming the
flag, and a 3-DOF vehicle file refused naming the missing table. One small grid (4 speeds)
throughout, the library's test's: the same compiled programs."""

from pathlib import Path

import numpy as np
import pytest

import remus_jax as rj
from remus_jax import sixdof as s6
from helpers import assert_one_line_error, run_cli as run
from helpers import strict_json
from remus_jax.cli._common import json_text

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml"
GRID = ("--max-speed", "2.0", "--n-speeds", "4")


def _errors(err):
    # (a first run also reports on stderr what it compiles: those progress lines are not the error)
    return "".join(line for line in err.splitlines(True) if not line.startswith("remus-jax: compiling"))


def test_design_plane_vertical_json_is_the_library_design(capsys):
    rc, out, _ = run(capsys, "design", "--preset", "cfd", "--plane", "vertical", "--neutral", "--margin", "0.05",
                     *GRID, "--json")
    assert rc == 0
    d = strict_json(out)
    assert d["plane"] == "vertical" and d["feasible"] is True and d["margin"] == 0.05
    assert (d["min_speed"], d["max_speed"], d["n_speeds"]) == (0.5, 2.0, 4)
    lib = s6.optimise_planes(rj.preset("cfd", dof=6, neutral=True), 0.05, max_speed=2.0, n_speeds=4).to_dict()
    assert d["planes"] == strict_json(json_text(lib))  # (the max margin, not computed: NaN, null in JSON)
    assert d["planes"]["max_margin"] is None
    assert d["planes"]["status"] == "success" and d["planes"]["active"][-1] is True


def test_design_plane_vertical_summary(capsys):
    rc, out, _ = run(capsys, "design", "--preset", "cfd", "--plane", "vertical", "--neutral", "--margin", "0.05",
                     *GRID)
    assert rc == 0
    assert "planes      area x1.2009" in out and "arm x1.23498" in out
    assert "over 4 speeds from 0.5 to 2 m/s" in out and "success (SQP" in out


@pytest.mark.parametrize("argv, needle", [
    (("--plane", "vertical", "--margin", "0.05"), "--max-speed: required with --plane vertical"),
    (("--max-speed", "2.0"), "--max-speed: is a --plane vertical|both option"),
    (("--neutral",), "--neutral: is a --plane vertical|both option"),
    (("--plane", "vertical", *GRID, "--robust", "presets"), "--robust: is not an option of --plane vertical"),
    (("--plane", "vertical", *GRID, "--max-turning-diameter", "5"),
     "--max-turning-diameter: is not an option of --plane vertical"),
    (("--plane", "both", *GRID, "--objective", "log"), "--objective"),
])
def test_design_plane_flags_refused_with_one_line(capsys, argv, needle):
    rc, _, err = run(capsys, "design", "--preset", "cfd", *argv)
    assert_one_line_error(rc, _errors(err), needle)


def test_design_plane_vertical_refuses_a_three_dof_vehicle_file(capsys):
    rc, _, err = run(capsys, "design", "--vehicle", str(EXAMPLE), "--plane", "vertical", *GRID)
    assert_one_line_error(rc, _errors(err), "--vehicle")
    assert "[vertical]" in err


def test_design_plane_both_json(capsys):
    rc, out, _ = run(capsys, "design", "--preset", "cfd", "--plane", "both", "--neutral", "--margin", "0.05",
                     "--vertical-margin", "0.05", *GRID, "--json")
    assert rc == 0
    d = strict_json(out)
    assert d["plane"] == "both" and d["shared_arm"] is True and d["feasible"] is True
    lib = s6.optimise_tail(rj.preset("cfd", dof=6, neutral=True), 0.05, 0.05, max_speed=2.0, n_speeds=4).to_dict()
    assert d["tail"] == strict_json(json_text(lib))
    assert np.isclose(d["tail"]["rudder_arm_scale"], d["tail"]["plane_arm_scale"], rtol=0, atol=0)


def test_design_plane_both_beyond_reach_reports_the_max_margin(capsys):
    rc, out, err = run(capsys, "design", "--preset", "cfd", "--plane", "both", "--neutral", "--margin", "0.05",
                       "--vertical-margin", "5", *GRID, "--json")
    assert rc != 0
    d = strict_json(out)
    t = d["tail"]
    assert d["feasible"] is False and t["status"] == "infeasible"
    # (the number itself is checked against SLSQP in tests/test_sixdof_design.py)
    assert 0 < t["max_margin"] < 5 and abs(t["max_margin"] - t["margin_achieved"]) < 1e-9
    assert "the largest margin within the bounds is" in err
