"""`remus-jax montecarlo --dof 6 --autopilot heading`: closed-loop depth keeping in 3-D currents
(docs/sixdof.md, "Depth control"): the JSON against `sixdof.montecarlo6`, the text line, and
the refusals (one line naming the flag)."""

import re
from pathlib import Path

import numpy as np
import pytest

import remus_jax as rj
from helpers import assert_one_line_error, run_cli as run
from helpers import strict_json
from remus_jax import plotting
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
    assert_documented_keys(d, optional=("lookahead", "los_ki", "figures", "captions"))
    rc, text, _ = run(capsys, *ARGV)
    assert rc == 0 and text.startswith("6-DOF depth keeping: 8 samples (0 failed) over 40 s")


USAGE = Path(__file__).resolve().parents[1] / "docs" / "usage.md"


def documented_keys() -> dict:
    """The keys docs/usage.md lists for `montecarlo --dof 6 --json`: {"top": set, "summary":
    set, "runs": set}, each the backticked names of its sentence."""
    text = USAGE.read_text()
    start = text.index("`montecarlo --dof 6 --json` (and")
    paragraph = text[start:text.index("\n\n", start)]
    parts = re.split(r"Top-level keys:|Keys of `summary`|Keys of `runs`", paragraph)
    assert len(parts) == 4, "docs/usage.md: the --dof 6 paragraph names its three key lists"
    names = [set(re.findall(r"`([a-z_0-9]+)`", part)) for part in parts[1:]]
    return {"top": names[0], "summary": names[1] - {"mean", "std", "p95", "max"}, "runs": names[2]}


def assert_documented_keys(d: dict, optional=()):
    """The JSON's keys are those docs/usage.md lists (less the `optional` ones this run has not)."""
    doc = documented_keys()
    assert set(d) == doc["top"] - set(optional)
    assert set(d["summary"]) == doc["summary"]
    for stats in (v for v in d["summary"].values() if isinstance(v, dict)):
        assert set(stats) == {"mean", "std", "p95", "max"}
    assert set(d["runs"]) == doc["runs"]


def test_montecarlo_dof6_los_follows_the_x_axis_at_the_set_depth(capsys, tmp_path):
    # --autopilot los: the 3-DOF path (the earth x axis) at --depth, its --lookahead and --los-ki.
    argv = [*ARGV, "--depth", "2", "--lookahead", "8", "--los-ki", "0.3"]
    argv[argv.index("heading")] = "los"
    rc, out, _ = run(capsys, *argv, "--json", "--out", str(tmp_path / "mc"))
    assert rc == 0
    d = strict_json(out)
    assert (d["autopilot"], d["depth"], d["lookahead"], d["los_ki"]) == ("los", 2.0, 8.0, 0.3)
    assert_documented_keys(d)
    # --out: summary.json is what --json prints; the two figures of the first runs.
    assert strict_json((tmp_path / "mc" / "summary.json").read_text()) == d
    assert set(d["captions"]) == {"tracks", "depth_keeping"}
    for name in ("tracks.png", "depth_keeping.png"):
        assert (tmp_path / "mc" / name).stat().st_size > 10_000
    v = rj.preset("cfd", dof=6)
    pilot = s6.DepthAutopilot.from_trim(s6.trim(v, 1.5))
    path = s6.LineOfSight3D.from_waypoints((0.0, 0.0, 2.0), (100.0, 0.0, 2.0), lookahead=8.0, ki=0.3,
                                           heading=rj.HeadingAutopilot(), autopilot=pilot)
    mc = s6.montecarlo6(v, 8, current_speed=rj.Rayleigh(0.3), seed=3, duration=40.0, settle=20.0, autopilot=path,
                        keep_tracks=3)
    want = mc.to_dict()
    # The kept histories are the first runs': their sampled depth errors against the
    # integrated squares (trapezoid over 201 save times: a quadrature error well below 2 %)
    # and their final pitch; an item has none, and the figure refuses a result without them.
    k = mc.tracks
    assert k.states.shape == (3, 201, 12) and len(mc[0:2].current_speed) == 2 and mc[0].tracks is None
    quad = np.trapezoid(k.depth_error**2, k.ts, axis=1)
    assert np.sqrt(quad / 40.0) == pytest.approx(mc.depth_error_rms[:3], rel=2e-2)
    assert k.states[:, -1, 10] == pytest.approx(mc.final_pitch[:3], rel=1e-12)
    with pytest.raises(rj.ParameterError, match="kept tracks"):
        plotting.plot_depth_keeping(mc[0])
    with pytest.raises(rj.ParameterError, match="keep_tracks: must be between 0 and n"):
        s6.montecarlo6(v, 2, keep_tracks=3)
    for key in ("depth_error_rms", "depth_error_max", "final_depth_error", "cross_track_rms", "final_pitch_deg"):
        assert d["runs"][key] == pytest.approx(want[key], rel=1e-9, abs=1e-12), key
    # The line of sight holds the track the heading autopilot lets the current carry it off.
    rc, out, _ = run(capsys, *ARGV, "--depth", "2", "--json")
    held = strict_json(out)
    assert d["summary"]["cross_track_rms"]["mean"] < held["summary"]["cross_track_rms"]["mean"]
    rc, text, _ = run(capsys, *argv)
    assert rc == 0 and "line of sight along the x axis" in text


@pytest.mark.parametrize("extra, needle", [
    (("--lookahead", "8"), "--lookahead"),
    (("--area-scale", "2"), "--area-scale"),
])
def test_montecarlo_dof6_refusals(capsys, extra, needle):
    argv = list(ARGV)
    argv += list(extra)
    rc, _, err = run(capsys, *argv)
    assert_one_line_error(rc, err, needle)


def test_montecarlo_dof6_needs_an_autopilot(capsys):
    argv = list(ARGV)
    del argv[argv.index("--autopilot"):argv.index("--autopilot") + 2]
    rc, _, err = run(capsys, *argv)
    assert_one_line_error(rc, err, "--autopilot: --dof 6 needs --autopilot heading or los")


def test_the_6dof_flags_need_dof_6(capsys):
    for extra, needle in ((("--neutral",), "--neutral"), (("--depth", "5"), "--depth"),
                          (("--current-vertical-dist", "fixed:5"), "--current-vertical-dist")):
        rc, _, err = run(capsys, "montecarlo", "--preset", "cfd", "--samples", "8", *extra)
        assert_one_line_error(rc, err, f"{needle}: is a 6-DOF option")


def test_vehicle6_is_the_one_in_common():
    # moved to remus_jax.cli._common; remus_jax.cli.analyse keeps the name for its importers
    from remus_jax.cli import _common, analyse

    assert analyse.vehicle6 is _common.vehicle6
