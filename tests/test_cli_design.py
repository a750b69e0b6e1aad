"""`remus-jax design --max-turning-diameter D_OVER_L [--rudder DEG]`: the JSON keys against the
library, the summary, infeasible problems reported as what they are (exit status 1), and
one-line errors naming the flag."""

import math

import pytest

import remus_jax as rj
from helpers import assert_one_line_error, run_cli as run
from helpers import strict_json


def test_design_json_reports_the_turning_diameter_and_active_constraints(capsys, cfd):
    rc, out, _ = run(capsys, "design", "--preset", "cfd", "--margin", "0.05", "--max-turning-diameter", "4.5", "--json")
    assert rc == 0
    d = strict_json(out)
    assert d["max_turning_diameter"] == 4.5 and d["turning_rudder_deg"] == pytest.approx(13.6)
    o = d["optimum"]
    lib = rj.optimise_rudder(cfd, 0.05, max_turning_diameter=4.5).to_dict()
    for key in ("area_scale", "arm_scale", "margin_achieved", "turning_diameter", "active_constraints",
                "violated_constraints", "turning_rudder_deg", "max_turning_diameter", "aft_of_tail", "arm_scale_upper"):
        assert o[key] == lib[key], key
    assert o["turning_diameter"] == pytest.approx(4.5, abs=1e-9) and o["margin_achieved"] >= 0.05
    assert o["active_constraints"] == ["margin", "turning_diameter"] and o["feasible"] and o["converged"]
    assert d["feasible"] is True


def test_design_at_a_smaller_rudder_angle_and_its_summary(capsys, cfd):
    # At 10 deg the stability-only design turns in 5.31 L: asked for 5 L, the turn binds.
    rc, out, _ = run(capsys, "design", "--preset", "cfd", "--margin", "0.05", "--max-turning-diameter", "5",
                     "--rudder", "10")
    assert rc == 0
    lib = rj.optimise_rudder(cfd, 0.05, max_turning_diameter=5.0, turning_rudder=math.radians(10.0)).to_dict()
    assert lib["turning_rudder_deg"] == pytest.approx(10.0)
    assert f"steady turning diameter at 10 deg rudder {lib['turning_diameter']:.4f} L (at most 5 L)" in out
    assert "active constraints: margin, turning_diameter" in out


def test_design_infeasible_turning_problem_is_reported_not_hidden(capsys):
    rc, out, err = run(capsys, "design", "--preset", "cfd", "--margin", "0.3", "--max-turning-diameter", "3", "--json")
    assert rc == 1  # infeasible: the JSON is still written, and says so
    d = strict_json(out)
    o = d["optimum"]
    assert d["feasible"] is False and o["feasible"] is False and o["method"] == "max_margin"
    assert o["violated_constraints"] == ["margin"]
    assert o["margin_achieved"] < 0.3 and o["turning_diameter"] <= 3.0 * (1 + 1e-9)
    # Designs turn within 3 L, none of them with the margin: the best of those.
    assert ("remus-jax: infeasible: no design in the bounds that turns within 3 L has margin 0.3; the design "
            "reported is the one of largest margin of those; margin ") in err and "Traceback" not in err


def test_design_that_no_rudder_can_turn_says_what_it_returns_and_exits_1(capsys):
    # No rudder in the bounds turns within 1 L (the tightest, both factors at 0.25, turns in
    # 2.62 L): the design returned is the one of smallest diameter, not of largest margin.
    rc, out, err = run(capsys, "design", "--preset", "cfd", "--margin", "0.05", "--max-turning-diameter", "1")
    assert rc == 1
    assert "largest margin" not in out
    lines = out.splitlines()
    (what,) = [line.strip() for line in lines if "INFEASIBLE" in line]
    assert what.startswith("INFEASIBLE: no design in the bounds turns within 1 L; the design reported is the one of "
                           "smallest turning diameter there (a grid and Nelder-Mead, ")
    (violated,) = [line.strip() for line in lines if line.strip().startswith("violated:")]
    lib = rj.optimise_rudder(rj.preset("cfd"), 0.05, max_turning_diameter=1.0).to_dict()
    assert lib["area_scale"] == lib["arm_scale"] == 0.25
    assert lib["violated_constraints"] == ["margin", "turning_diameter"]
    assert violated == (f"violated: margin {lib['margin_achieved']:.6g}, needs >= 0.05 "
                        f"({0.05 - lib['margin_achieved']:.6g} short); turning diameter "
                        f"{lib['turning_diameter']:.4f} L, needs <= 1 L ({lib['turning_diameter'] - 1:.4f} L over)")
    assert "active constraints: area_lower, arm_lower" in out
    # The same on stderr in one line (the result above is still on stdout), no traceback.
    (note,) = [line for line in err.splitlines() if "infeasible" in line]
    assert note.startswith("remus-jax: infeasible: no design in the bounds turns within 1 L; ")
    assert note.endswith(violated[len("violated: "):]) and "Traceback" not in err


def test_the_perturbation_flag_is_named_in_its_error(capsys):
    # The library's field is `percent` (rj.perturbed_vehicles); the user typed --perturbation.
    rc, _, err = run(capsys, "design", "--robust", "random", "--samples", "4", "--perturbation", "100")
    assert_one_line_error(rc, err, "--perturbation: must be in [0, 100) (got 100.0)")
    assert "percent" not in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--max-turning-diameter", "-1"], "--max-turning-diameter: must be > 0"),
        (["--max-turning-diameter", "0"], "--max-turning-diameter: must be > 0"),
        (["--max-turning-diameter", "nan"], "--max-turning-diameter: must be finite"),
        (["--max-turning-diameter", "wide"], "--max-turning-diameter: not a number"),
        (["--max-turning-diameter", "4", "--rudder", "-5"], "--rudder: must be > 0"),
        (["--max-turning-diameter", "4", "--rudder", "0"], "--rudder: must be > 0"),
        (["--max-turning-diameter", "4", "--rudder", "20"], "--rudder: must be > 0 and at most the maximum "
                                                            "deflection 13.6 deg"),
        (["--max-turning-diameter", "4", "--rudder", "full"], "--rudder: not a number"),
    ],
)
def test_design_bad_turning_flags_exit_2_with_one_line(capsys, argv, needle):
    rc, _, err = run(capsys, "design", "--preset", "cfd", *argv)
    assert_one_line_error(rc, err, needle)
