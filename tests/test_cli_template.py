"""`remus-jax template`: the vehicle TOML it writes reads back as the same vehicle, leaf
for leaf (compared by path), carries a unit and a meaning for every key, covers the
repository's examples/ file, and refuses to overwrite without --force."""

import json
import re
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

import remus_jax as rj
from helpers import assert_one_line_error, run_cli
from remus_jax.cli import template

ROOT = Path(__file__).resolve().parents[1]

#: The unit of every key (docs/usage.md, the Hull and Rudder docstrings), written out
#: again here: each key's comment must begin with it.
UNITS = {
    "inertia": {"m": "kg", "Izz": "kg m^2", "a11": "kg", "a22": "kg", "a26": "kg m/rad", "a66": "kg m^2/rad",
                "xg": "m"},
    "geometry": {"length": "m", "tail": "m"},
    "hydrodynamics": {"Xuu": "kg/m", "Yvv": "kg/m", "Yrr": "kg m/rad^2", "Yuv": "kg/m", "Yur": "kg/rad", "Nvv": "kg",
                      "Nrr": "kg m^2/rad^2", "Nuv": "kg", "Nur": "kg m/rad"},
    "rudder": {"rho": "kg/m^3", "cl_alpha": "1/rad", "area": "m^2", "arm": "m", "max_deflection_deg": "deg",
               "rate_limit_deg_s": "deg/s", "stall_angle_deg": "deg"},
    "totals_rudder": {"rho": "kg/m^3", "cl_alpha": "1/rad", "area": "m^2", "arm": "m"},
}


def strict_json(text):
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))


def leaves(vehicle) -> dict:
    """Every leaf of a vehicle by its path (`.hull.Izz`, `.rudder.arm`, ...)."""
    return {jax.tree_util.keystr(path): np.asarray(x) for path, x in jax.tree_util.tree_flatten_with_path(vehicle)[0]}


def assert_same_vehicle(got, want):
    a, b = leaves(got), leaves(want)
    assert set(a) == set(b) and len(a) == 25  # 18 hull fields, 7 rudder fields
    differ = {k: (float(a[k]), float(b[k])) for k in b if not np.array_equal(a[k], b[k])}
    assert not differ, differ


@pytest.mark.parametrize("name", ["cfd", "prestero"])
@pytest.mark.parametrize("basis", ["totals", "hull"])
def test_the_template_reads_back_as_the_preset_leaf_by_leaf(capsys, tmp_path, name, basis):
    f = tmp_path / f"{name}.toml"
    rc, out, err = run_cli(capsys, "template", "--preset", name, "--basis", basis, "--out", str(f), "--json")
    assert rc == 0, err
    d = strict_json(out)
    assert d == {"preset": name, "vehicle": name, "file": str(f), "basis": basis, "name": d["name"],
                 "format": "remus_jax.vehicle/2", "rudder": {"area_scale": 1.0, "arm_scale": 1.0}}
    assert_same_vehicle(rj.load_vehicle(f), rj.preset(name))
    assert f'basis = "{basis}"' in f.read_text()


def test_every_key_has_its_unit_and_a_meaning(capsys):
    rc, text, _ = run_cli(capsys, "template", "--preset", "cfd")  # to stdout
    assert rc == 0
    assert_same_vehicle(rj.Vehicle.from_toml(text), rj.preset("cfd"))
    section, seen = None, {}
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("#") or not line.strip():
            continue
        m = re.fullmatch(r"\[(\w+)\]\s+# (.{10,})", line)
        if m:  # every table says what it holds
            section = m[1]
            continue
        key = line.split("=")[0].strip()
        if section is None:  # the top-level keys: the comment on the line above
            assert lines[i - 1].startswith(f"# {key}: ") and len(lines[i - 1]) > len(key) + 12, lines[i - 1]
            continue
        comment = line.split("#", 1)[1].strip()
        unit, _, meaning = comment.partition(": ")
        assert unit == UNITS[section][key], line
        assert len(meaning) > 10, line
        seen.setdefault(section, []).append(key)
    assert {s: set(k) for s, k in seen.items()} == {s: set(k) for s, k in UNITS.items()}


def test_the_template_covers_the_example_file(capsys, tmp_path):
    # `remus-jax template --preset cfd` is what examples/remus100_cfd.toml holds (a
    # pip-installed package has no examples folder).
    f = tmp_path / "my_remus.toml"
    assert run_cli(capsys, "template", "--preset", "cfd", "--out", str(f))[0] == 0
    assert_same_vehicle(rj.load_vehicle(f), rj.load_vehicle(ROOT / "examples" / "remus100_cfd.toml"))
    assert 'name = "REMUS 100, Li & Su CFD coefficients (Table 5) with Table 6"' in f.read_text()


def test_a_changed_rudder_and_a_vehicle_file(capsys, tmp_path):
    want = rj.scale_rudder(rj.preset("prestero"), area_scale=1.3, arm_scale=2.2)
    f = tmp_path / "hull.toml"
    assert run_cli(capsys, "template", "--preset", "prestero", "--area-scale", "1.3", "--arm-scale", "2.2",
                   "--basis", "hull", "--out", str(f))[0] == 0
    assert_same_vehicle(rj.load_vehicle(f), want)  # the hull's share as stored: bit for bit
    # With the totals, the hull share is totals - fin share again on reading: each leaf
    # within two roundings of the numbers subtracted.
    g = tmp_path / "totals.toml"
    rc, out, _ = run_cli(capsys, "template", "--preset", "prestero", "--area-scale", "1.3", "--arm-scale", "2.2",
                         "--out", str(g))
    assert rc == 0 and out.startswith(f"wrote {g}: REMUS 100, Prestero (2001b) coefficients (Table 5) with Table 6, "
                                      "rudder area x1.3, arm x2.2")
    got, totals = leaves(rj.load_vehicle(g)), {f".hull.{k}": abs(float(v)) for k, v in want.totals().items()}
    for path, x in leaves(want).items():
        scale = abs(float(x)) + totals.get(path, 0.0)
        assert got[path] == x or abs(float(got[path]) - float(x)) <= 4 * np.finfo(float).eps * scale, path
    # From a vehicle file: its name kept (or --name's).
    h = tmp_path / "again.toml"
    assert run_cli(capsys, "template", "--vehicle", str(f), "--basis", "hull", "--out", str(h))[0] == 0
    assert_same_vehicle(rj.load_vehicle(h), want)
    assert ('name = "REMUS 100, Prestero (2001b) coefficients (Table 5) with Table 6, rudder area x1.3, arm x2.2"'
            in h.read_text())
    rc, text, _ = run_cli(capsys, "template", "--vehicle", str(h), "--name", 'my "REMUS"')
    assert rc == 0 and 'name = "my \\"REMUS\\""' in text


def test_refuses_to_overwrite_without_force(capsys, tmp_path):
    f = tmp_path / "v.toml"
    f.write_text("mine")
    rc, out, err = run_cli(capsys, "template", "--out", str(f))
    assert_one_line_error(rc, err, f"--out: '{f}' exists: give --force to replace it")
    assert f.read_text() == "mine" and out == ""
    rc, _, _ = run_cli(capsys, "template", "--preset", "prestero", "--out", str(f), "--force")
    assert rc == 0
    assert_same_vehicle(rj.load_vehicle(f), rj.preset("prestero"))
    for argv, needle in ((["--out", str(tmp_path)], "is a folder: give a file name"),
                         (["--json"], "--json: needs --out FILE.toml"),
                         (["--name", "two\nlines"], "--name: must be one line of printable text"),
                         (["--preset", "nope"], "preset: must be one of cfd, prestero"),
                         (["--speed", "1.5"], "unrecognized arguments: --speed")):
        rc, _, err = run_cli(capsys, "template", *argv)
        assert_one_line_error(rc, err, needle)


# `remus-jax ARGV` in a fresh process, saying on stderr's last line whether JAX was imported.
_RUNNER = ("import sys; from remus_jax.cli import main; rc = main(sys.argv[1:]); "
           "print('jax imported' if 'jax' in sys.modules else 'no jax', rc, file=sys.stderr)")


@pytest.mark.parametrize("name", ["cfd", "prestero"])
@pytest.mark.parametrize("basis", ["totals", "hull"])
def test_a_preset_is_written_without_jax_and_as_the_vehicle_writes_it(name, basis):
    # `remus-jax template --preset` writes from remus_jax._presets' numbers and never imports
    # JAX (seconds); its text is the library's Vehicle.to_toml of rj.preset, to the last digit.
    p = subprocess.run([sys.executable, "-c", _RUNNER, "template", "--preset", name, "--basis", basis],
                       capture_output=True, text=True, timeout=300)
    assert p.stderr.splitlines()[-1:] == ["no jax 0"], p.stderr
    want = template.annotate(rj.preset(name).to_toml(name=template.PRESET_NAMES[name], basis=basis))
    assert p.stdout == want


def test_a_scaled_rudder_is_built_by_the_library():
    # The preset's numbers alone serve only the preset as it is: a scaled rudder (or a
    # vehicle file) is the library's vehicle, with JAX.
    p = subprocess.run([sys.executable, "-c", _RUNNER, "template", "--preset", "cfd", "--area-scale", "1.5"],
                       capture_output=True, text=True, timeout=300)
    assert p.stderr.splitlines()[-1:] == ["jax imported 0"], p.stderr
    want = rj.scale_rudder(rj.preset("cfd"), area_scale=1.5)
    assert p.stdout == template.annotate(want.to_toml(name=template.PRESET_NAMES["cfd"] + ", rudder area x1.5, arm x1"))
