"""`remus-jax manoeuvre --dof 6`: the "turning_circle_6dof", "stern_plane_step" and "pitch_zigzag" blocks
(against the library), the 3-DOF output unchanged by the option, a 3-DOF vehicle file
refused with one line naming [vertical], --neutral refused without --dof 6, and the text
output."""

import json
import math
from pathlib import Path

import remus_jax as rj
from helpers import assert_one_line_error, run_cli as run
from helpers import strict_json
from remus_jax import sixdof as s6

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml"


def test_manoeuvre_dof6_json_adds_the_3d_manoeuvres_and_the_table(capsys):
    rc3, out3, _ = run(capsys, "manoeuvre", "--preset", "cfd", "--json")
    rc, out, _ = run(capsys, "manoeuvre", "--preset", "cfd", "--dof", "6", "--neutral", "--json")
    assert rc3 == rc == 0
    d3, d6 = strict_json(out3), strict_json(out)
    turn, step, zz = d6.pop("turning_circle_6dof"), d6.pop("stern_plane_step"), d6.pop("pitch_zigzag")
    # The rest is the 3-DOF output, byte for byte.
    assert json.dumps(d6) == json.dumps(d3)
    assert list(turn)[:5] == ["advance", "transfer", "tactical_diameter", "roll_deg", "depth_change"]
    v = rj.preset("cfd", dof=6, neutral=True)
    tc = s6.turning_circle6(v, float(v.rudder.max_deflection)).to_dict()
    for k in turn:
        assert turn[k] == tc[k], k
    assert turn["status"] == "success" and turn["rudder_deg"] == d3["turning_circle"]["rudder_deg"]
    ref = s6.stern_plane_step(v).to_dict()
    assert step == {"step_deg": -5.0, "duration": 10.0, **ref}
    assert 38.0 < step["pitch_deg"][50] < 44.0  # about 40 deg in 5 s (docs/sixdof.md)
    assert zz == s6.pitch_zigzag(v, math.radians(5.0)).to_dict() and zz["status"] == "success"
    # The text: the 3-DOF table, then a few lines of the 6-DOF manoeuvres.
    rc, text, _ = run(capsys, "manoeuvre", "--preset", "cfd", "--dof", "6", "--neutral")
    assert rc == 0
    assert f"6-DOF turning circle rudder {turn['rudder_deg']:g} deg from the trim" in text
    assert f"tactical diameter {turn['tactical_diameter']:.4f} m" in text
    assert f"largest pitch {step['max_pitch_deg']:.3f} deg" in text
    assert f"period {zz['period']:.3f} s" in text
    assert math.isfinite(turn["roll_deg"])


def test_manoeuvre_dof6_refusals(capsys):
    rc, _, err = run(capsys, "manoeuvre", "--vehicle", str(EXAMPLE), "--dof", "6")
    assert_one_line_error(rc, err, "--vehicle")
    assert "[vertical]" in err
    rc, _, err = run(capsys, "manoeuvre", "--preset", "cfd", "--neutral")
    assert_one_line_error(rc, err, "--neutral: is a 6-DOF option")
