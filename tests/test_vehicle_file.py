"""Vehicle TOML files: the example, round trips and every kind of bad file."""

from pathlib import Path

import numpy as np
import pytest

import remus_jax as rj
from helpers import assert_trees_close
from reference import RUDDER as REF_RUDDER

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml"


def test_example_file_is_the_cfd_preset():
    assert_trees_close(rj.load_vehicle(EXAMPLE), rj.preset("cfd"), rtol=1e-15)


@pytest.mark.parametrize("basis", ["totals", "hull"])
def test_round_trip(tmp_path, basis):
    v = rj.scale_rudder(rj.preset("prestero"), area_scale=1.37, arm_scale=2.11)
    path = rj.save_vehicle(v, tmp_path / "v.toml", name='my "AUV"', basis=basis)
    back = rj.load_vehicle(path)
    assert_trees_close(back, v, rtol=0.0 if basis == "hull" else 1e-13)


def test_hull_basis_takes_values_as_the_hull_share(tmp_path):
    v = rj.preset("cfd")
    text = v.to_toml(basis="hull")
    back = rj.Vehicle.from_toml(text)
    assert float(back.hull.Yuv) == float(v.hull.Yuv)
    assert float(back.Yuv) == pytest.approx(-17.9, rel=1e-14)


GOOD = EXAMPLE.read_text()


@pytest.mark.parametrize(
    "text, field, rule",
    [
        ("format = ", None, "TOML syntax error"),
        (GOOD.replace("Xuu = -3.91", "Xuu = -3.91\nXvv = 1.0"), "hydrodynamics.Xvv", "unknown key"),
        (GOOD.replace("Nur = -6.4\n", ""), "hydrodynamics.Nur", "missing"),
        (GOOD.replace("m = 30.5", 'm = "heavy"'), "inertia.m", "must be a number"),
        (GOOD.replace("m = 30.5", "m = true"), "inertia.m", "must be a number"),
        (GOOD.replace('basis = "totals"', 'basis = "both"'), "basis", "must be"),
        (GOOD.replace('format = "remus_jax.vehicle/2"', 'format = "v0"'), "format", "must be"),
        (GOOD + "\n[propeller]\nT = 1.0\n", "propeller", "unknown key"),
        # A value the vehicle refuses is named as the file spells it: [table].key.
        (GOOD.replace("m = 30.5", "m = -1.0"), "inertia.m", "must be > 0"),
        (GOOD.replace("m = 30.5", "m = nan"), "inertia.m", "must be finite"),
        (GOOD.replace("Xuu = -3.91", "Xuu = 0.5"), "hydrodynamics.Xuu", "must be < 0"),
        (GOOD.replace("Yvv = -100.0", "Yvv = inf"), "hydrodynamics.Yvv", "must be finite"),
        (GOOD.replace("length = 1.33", "length = 0.0"), "geometry.length", "must be > 0"),
        (GOOD.replace("Izz = 3.45", "Izz = 61.12").replace("a26 = -1.93", "a26 = 66.0"), "inertia.xg, inertia.a26",
         "must not be 0"),
        (GOOD.replace("area = 0.00665", "area = -0.00665"), "rudder.area", "must be >= 0"),
    ],
)
def test_bad_files_name_the_field_and_the_rule(tmp_path, text, field, rule):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(rj.VehicleFileError) as e:
        rj.load_vehicle(path)
    assert e.value.field == field
    assert rule in str(e.value)
    assert str(path) in str(e.value)


def test_a_hull_basis_file_names_its_keys_as_written():
    text = rj.preset("cfd").to_toml(basis="hull").replace("Izz = 3.45", "Izz = -4.0")
    with pytest.raises(rj.VehicleFileError) as e:
        rj.Vehicle.from_toml(text, source="h.toml")
    assert e.value.field == "inertia.Izz" and "hull.Izz" not in str(e.value)


def test_missing_table_and_missing_file(tmp_path):
    text = GOOD[: GOOD.index("\n[rudder]\n")]
    with pytest.raises(rj.VehicleFileError, match=r"\[rudder\]: missing table"):
        rj.Vehicle.from_toml(text)
    with pytest.raises(rj.VehicleFileError, match="cannot read"):
        rj.load_vehicle(tmp_path / "nope.toml")


def test_a_batch_cannot_be_written():
    with pytest.raises(rj.ParameterError, match="single vehicle"):
        rj.stack_vehicles([rj.preset("cfd"), rj.preset("prestero")]).to_toml()


# The rudder as a control surface: optional [rudder] keys in degrees.


def test_control_surface_keys_are_optional_and_default_to_the_rudder_defaults():
    back = rj.load_vehicle(EXAMPLE)  # the example file has none of them
    assert float(back.rudder.max_deflection) == float(np.deg2rad(13.6))
    assert np.isinf(float(back.rudder.rate_limit)) and np.isinf(float(back.rudder.stall_angle))


def test_control_surface_keys_are_written_in_degrees_and_read_back_to_the_last_bit(tmp_path):
    rng = np.random.default_rng(7)
    for _ in range(200):
        md, rate, stall = rng.uniform(1e-3, 1.5), rng.uniform(1e-3, 5.0), rng.uniform(1e-3, 1.5)
        rudder = rj.Rudder(**REF_RUDDER, max_deflection=md, rate_limit=rate, stall_angle=stall)
        v = rj.Vehicle(hull=rj.preset("cfd").hull, rudder=rudder)
        back = rj.Vehicle.from_toml(v.to_toml(basis="hull"))
        assert float(back.rudder.max_deflection) == md
        assert float(back.rudder.rate_limit) == rate
        assert float(back.rudder.stall_angle) == stall
    text = rj.preset("cfd").to_toml()
    assert "max_deflection_deg = 13.6\n" in text and "rate_limit_deg_s = inf\n" in text
    assert "stall_angle_deg = inf\n" in text
    path = rj.save_vehicle(v, tmp_path / "v.toml")
    assert float(rj.load_vehicle(path).rudder.stall_angle) == stall


def test_degrees_convert_to_radians_as_numpy_does_for_plain_values():
    text = GOOD.replace("arm = -0.638", "arm = -0.638\nmax_deflection_deg = 20\nrate_limit_deg_s = 30.0\n"
                        "stall_angle_deg = 15.5", 1)  # [rudder], not [totals_rudder]
    r = rj.Vehicle.from_toml(text).rudder
    assert float(r.max_deflection) == float(np.deg2rad(20.0))
    assert float(r.rate_limit) == pytest.approx(np.deg2rad(30.0), rel=1e-16)
    assert float(r.stall_angle) == float(np.deg2rad(15.5))


@pytest.mark.parametrize(
    "line, rule",
    [
        ("max_deflection_deg = 0", "must be in (0, 90) degrees"),
        ("max_deflection_deg = 90", "must be in (0, 90) degrees"),
        ("max_deflection_deg = inf", "must be in (0, 90) degrees"),
        ("max_deflection_deg = nan", "must be in (0, 90) degrees"),
        ('max_deflection_deg = "13.6"', "must be a number"),
        ("rate_limit_deg_s = 0.0", "must be > 0"),
        ("rate_limit_deg_s = -5", "must be > 0"),
        ("rate_limit_deg_s = nan", "must be > 0"),
        ("stall_angle_deg = -1.0", "must be > 0"),
        ("stall_angle_deg = true", "must be a number"),
    ],
)
def test_bad_control_surface_keys_name_the_key(line, rule):
    with pytest.raises(rj.VehicleFileError) as e:
        rj.Vehicle.from_toml(GOOD.replace("arm = -0.638", f"arm = -0.638\n{line}", 1), source="f.toml")
    assert e.value.field == "rudder." + line.split(" =")[0]
    assert rule in str(e.value) and "f.toml" in str(e.value)


def test_control_surface_keys_belong_to_rudder_not_to_totals_rudder():
    with pytest.raises(rj.VehicleFileError) as e:
        rj.Vehicle.from_toml(GOOD.rstrip("\n") + "\nmax_deflection_deg = 10\n")  # the last table: [totals_rudder]
    assert e.value.field == "totals_rudder.max_deflection_deg" and "unknown key" in str(e.value)
