"""`remus-jax analyse --dof 6`: the "trim" and "vertical" blocks (against the library),
the 3-DOF output unchanged by the option, a 3-DOF vehicle file refused with one line
naming [vertical], a trim that does not exist refused with one line giving the largest
buoyancy, and the text output."""

import json
from pathlib import Path

import remus_jax as rj
from helpers import assert_one_line_error, run_cli as run
from helpers import strict_json
from remus_jax import sixdof as s6

import sixdof_reference as ref

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml"


def test_analyse_dof6_json_adds_trim_and_vertical(capsys):
    rc3, out3, _ = run(capsys, "analyse", "--preset", "cfd", "--json")
    rc, out, _ = run(capsys, "analyse", "--preset", "cfd", "--dof", "6", "--neutral", "--json")
    assert rc3 == rc == 0
    d3, d6 = strict_json(out3), strict_json(out)
    trim, vertical = d6.pop("trim"), d6.pop("vertical")
    # The rest is the 3-DOF output, byte for byte (the 6-DOF vehicle's horizontal parts are the preset's).
    assert json.dumps(d6) == json.dumps(d3)
    assert list(trim) == ["stern_plane_deg", "pitch_deg", "thrust", "speed", "roll_deg"]
    v = rj.preset("cfd", dof=6, neutral=True)
    st = s6.vertical_stability(v, 1.5)
    for k in trim:
        assert trim[k] == st.trim.to_dict()[k]
    assert vertical["eigenvalues"] == [[float(z.real), float(z.imag)] for z in st.vertical_eigenvalues]
    assert vertical["stable"] is False
    assert vertical["critical_speed"] == s6.hopf_speed(v, sensitivities=False).speed
    assert round(vertical["critical_speed"], 6) == 0.587120
    # Without --dof 6 nothing changes: --dof 3 is today's output.
    rc, out, _ = run(capsys, "analyse", "--preset", "cfd", "--dof", "3", "--json")
    assert rc == 0 and out == out3


def test_analyse_dof6_table(capsys):
    rc, out, _ = run(capsys, "analyse", "--preset", "cfd", "--dof", "6", "--neutral")
    assert rc == 0
    assert "6-DOF trim" in out and "heave-pitch stable   no; loses stability at 0.5871" in out
    # With B = 306 N the planes cannot hold the buoyancy at low speed: no trims there, no Hopf point found.
    rc, out, _ = run(capsys, "analyse", "--preset", "cfd", "--dof", "6", "--json")
    assert rc == 0 and strict_json(out)["vertical"]["critical_speed"] is None
    assert s6.hopf_speed(rj.preset("cfd", dof=6), sensitivities=False).speed is None


def test_analyse_dof6_refusals(capsys):
    rc, _, err = run(capsys, "analyse", "--vehicle", str(EXAMPLE), "--dof", "6")
    assert_one_line_error(rc, err, "--vehicle")
    assert "[vertical]" in err
    rc, _, err = run(capsys, "analyse", "--preset", "cfd", "--neutral")
    assert_one_line_error(rc, err, "--neutral: is a 6-DOF option")
    # At 0.5 m/s the planes cannot hold 7 N of net buoyancy: one line with the largest they hold.
    rc, _, err = run(capsys, "analyse", "--preset", "cfd", "--dof", "6", "--speed", "0.5", "--json")
    # (a first run also reports on stderr what it compiles: those progress lines are not the error)
    err = "".join(line for line in err.splitlines(True) if not line.startswith("remus-jax: compiling"))
    assert_one_line_error(rc, err, "B = 306 N of preset cfd: no level trim at 0.5 m/s")
    assert "vertical.B" not in err and err.rstrip().endswith("try --neutral (B = W)")
    held = ref.max_buoyancy(ref.params("cfd"), 0.5)["up"]  # the independent calculation: 1.604373 N
    assert f"the largest |B - W| they hold at 0.5 m/s is {held:.6f} N" in err


def test_analyse_dof6_thrust_with_hold_speed_is_refused(capsys):
    rc, _, err = run(capsys, "analyse", "--preset", "cfd", "--dof", "6", "--hold-speed", "--thrust", "9")
    assert_one_line_error(rc, err, "--thrust and --hold-speed: cannot be combined (with --hold-speed the thrust "
                          "is solved)")
