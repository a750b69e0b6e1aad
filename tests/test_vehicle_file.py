"""Vehicle TOML files: the example, round trips and every kind of bad file."""

from pathlib import Path

import jax
import numpy as np
import pytest

import remus_jax as rj

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml"


def _leaves_equal(a, b, rtol=0.0):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=rtol, atol=0)


def test_example_file_is_the_cfd_preset():
    _leaves_equal(rj.load_vehicle(EXAMPLE), rj.preset("cfd"), rtol=1e-15)


@pytest.mark.parametrize("basis", ["totals", "hull"])
def test_round_trip(tmp_path, basis):
    v = rj.scale_rudder(rj.preset("prestero"), area_scale=1.37, arm_scale=2.11)
    path = rj.save_vehicle(v, tmp_path / "v.toml", name='my "AUV"', basis=basis)
    back = rj.load_vehicle(path)
    _leaves_equal(back, v, rtol=0.0 if basis == "hull" else 1e-13)


def test_hull_basis_takes_values_as_the_hull_share(tmp_path):
    v = rj.preset("cfd")
    text = rj.vehicle_to_toml(v, basis="hull")
    back = rj.vehicle_from_toml(text)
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
        (GOOD.replace("m = 30.5", "m = -1.0"), "hull.m", "must be > 0"),
        (GOOD.replace("m = 30.5", "m = nan"), "hull.m", "must be finite"),
        (GOOD.replace("Xuu = -3.91", "Xuu = 0.5"), "hull.Xuu", "must be < 0"),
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


def test_missing_table_and_missing_file(tmp_path):
    text = GOOD[: GOOD.index("\n[rudder]\n")]
    with pytest.raises(rj.VehicleFileError, match=r"\[rudder\]: missing table"):
        rj.vehicle_from_toml(text)
    with pytest.raises(rj.VehicleFileError, match="cannot read"):
        rj.load_vehicle(tmp_path / "nope.toml")


def test_a_batch_cannot_be_written():
    with pytest.raises(rj.ParameterError, match="single vehicle"):
        rj.vehicle_to_toml(rj.stack_vehicles([rj.cfd(), rj.prestero()]))
