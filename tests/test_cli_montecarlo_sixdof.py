"""`remus-jax montecarlo --dof 6 --autopilot heading`: closed-loop depth keeping in 3-D currents
(docs/sixdof.md, "Depth control"): the JSON against `sixdof.montecarlo6`, the text line, and
the refusals (one line naming the flag)."""

import pytest

import remus_jax as rj
from helpers import assert_one_line_error, run_cli as run
from helpers import strict_json
from remus_jax import sixdof as s6

ARGV = ("montecarlo", "--preset", "cfd", "--dof", "6", "--autopilot", "heading", "--samples", "8", "--horizon", "40",
        "--current-speed-dist", "rayleigh:0.3", "--seed", "3")


def test_montecarlo_dof6_json_is_the_librarys_run(capsys):
    rc, out, _ = run(capsys, *ARGV, "--json")
    assert rc == 0
    d = strict_json(out)
    assert d["dof"] == 6 and d["samples"] == 8 and d["current_vertical_dist"] == "uniform:-10,10"
    v = rj.preset("cfd", dof=6)
    mc = s6.montecarlo6(v, 8, current_speed=rj.Rayleigh(0.3), seed=3, duration=40.0, settle=20.0)
    assert d["runs"]["status"] == ["success"] * 8
    want = mc.to_dict()
    for key in ("current_speed", "current_direction_deg", "current_vertical_deg", "depth_error_rms",
                "final_depth_error"):
        assert d["runs"][key] == pytest.approx(want[key], rel=1e-12, abs=1e-15), key
    assert d["summary"]["n_success"] == 8
    assert d["summary"]["depth_error_rms"]["mean"] == pytest.approx(mc.summary()["depth_error_rms"]["mean"],
                                                                    rel=1e-12)
    rc, text, _ = run(capsys, *ARGV)
    assert rc == 0 and text.startswith("6-DOF depth keeping: 8 samples (0 failed) over 40 s")


@pytest.mark.parametrize("extra, needle", [
    (("--autopilot", "los"), "--autopilot"),
    (("--out", "somewhere"), "--out"),
    (("--area-scale", "2"), "--area-scale"),
])
def test_montecarlo_dof6_refusals(capsys, extra, needle):
    argv = list(ARGV)
    if extra[0] == "--autopilot":
        argv[argv.index("heading")] = extra[1]
    else:
        argv += list(extra)
    rc, _, err = run(capsys, *argv)
    assert_one_line_error(rc, err, needle)


def test_the_6dof_flags_need_dof_6(capsys):
    for extra, needle in ((("--neutral",), "--neutral"), (("--depth", "5"), "--depth"),
                          (("--current-vertical-dist", "fixed:5"), "--current-vertical-dist")):
        rc, _, err = run(capsys, "montecarlo", "--preset", "cfd", "--samples", "8", *extra)
        assert_one_line_error(rc, err, f"{needle}: is a 6-DOF option")
