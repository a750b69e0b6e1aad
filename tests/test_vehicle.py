"""Vehicle pytrees: presets equal the paper's tables, the rudder split, validation."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from reference import RUDDER, TABLE5, TABLE6, rudder_share, scaled_totals, totals


@pytest.mark.parametrize("name", ["cfd", "prestero"])
def test_preset_totals_equal_tables_5_and_6(name):
    v = rj.preset(name)
    expected = totals(name)
    for k in rj.tables.HYDRO_FIELDS:
        assert float(getattr(v, k)) == pytest.approx(expected[k], rel=1e-14, abs=1e-14), k
    for k in rj.tables.INERTIA_FIELDS:
        assert float(getattr(v.hull, k)) == expected[k], k
    assert float(v.hull.length) == 1.33


def test_a22_is_the_corrected_added_mass_not_the_table_6_typo(cfd):
    # The extracted Table 6 prints a22 = -17.9 (the Yuv value in the wrong row).
    assert float(cfd.hull.a22) == 35.5


def test_hull_share_is_total_minus_nominal_rudder_share(cfd):
    share = rudder_share(**RUDDER)
    for k, s in share.items():
        assert float(getattr(cfd.hull, k)) == pytest.approx(totals("cfd")[k] - s, rel=1e-14)
    # Coefficients the rudder does not touch are the totals themselves.
    for k in ("Xuu", "Yvv", "Yrr", "Nvv", "Nrr"):
        assert float(getattr(cfd.hull, k)) == totals("cfd")[k]


@pytest.mark.parametrize("area_scale, arm_scale", [(2.0, 1.0), (1.0, 2.0), (0.5, 1.7), (0.0, 1.0)])
def test_scale_rudder_changes_totals_by_the_rudder_shares(cfd, area_scale, arm_scale):
    v = rj.scale_rudder(cfd, area_scale=area_scale, arm_scale=arm_scale)
    ref = scaled_totals("cfd", area_scale, arm_scale)
    for k in rj.tables.HYDRO_FIELDS:
        assert float(getattr(v, k)) == pytest.approx(ref[k], rel=1e-13, abs=1e-13), k
    assert float(v.rudder.area) == pytest.approx(RUDDER["area"] * area_scale)
    assert float(v.rudder.arm) == pytest.approx(RUDDER["arm"] * arm_scale)


def test_with_rudder_sets_absolute_values(cfd):
    v = rj.with_rudder(cfd, area=0.01, arm=-0.9)
    ref = rj.scale_rudder(cfd, area_scale=0.01 / RUDDER["area"], arm_scale=-0.9 / RUDDER["arm"])
    for k in rj.tables.HYDRO_FIELDS:
        assert float(getattr(v, k)) == pytest.approx(float(getattr(ref, k)), rel=1e-12)


def test_leaves_are_float64_arrays(cfd):
    leaves = jax.tree.leaves(cfd)
    assert len(leaves) == 18 + 7  # 16 hull coefficients, length, tail; 7 rudder fields
    assert all(isinstance(x, jax.Array) and x.dtype == jnp.float64 for x in leaves)


def test_stack_vehicles_gives_a_leading_batch_axis(cfd, prestero):
    batch = rj.stack_vehicles([cfd, prestero, cfd])
    assert all(x.shape == (3,) for x in jax.tree.leaves(batch))
    np.testing.assert_allclose(np.asarray(batch.Yuv), [-17.9, -28.6, -17.9], rtol=1e-14)


def _hull_kwargs(**over):
    kw = dict(TABLE6, **TABLE5["cfd"])
    kw.update(over)
    return kw


@pytest.mark.parametrize(
    "over, field",
    [
        (dict(m=float("nan")), "hull.m"),
        (dict(Yvv=float("inf")), "hull.Yvv"),
        (dict(m=0.0), "hull.m"),
        (dict(m=-1.0), "hull.m"),
        (dict(Izz=-3.0, a66=-2.0), "hull.Izz"),
        (dict(a11=-31.0), "hull.a11"),
        (dict(a22=-31.0), "hull.a22"),
        (dict(Xuu=0.0), "hull.Xuu"),
        (dict(Xuu=1.0), "hull.Xuu"),
    ],
)
def test_invalid_hull_is_refused_naming_the_field(over, field):
    with pytest.raises(rj.ParameterError) as e:
        rj.Hull(**_hull_kwargs(**over))
    assert e.value.field == field
    assert field in str(e.value)


def test_singular_sway_yaw_mass_matrix_is_refused():
    # 1 - EF = 0 when (m xg + a26)^2 = (m + a22)(Izz + a66).
    m22, i66 = 30.5 + 35.5, 3.45 + 4.88
    a26 = math.sqrt(m22 * i66)
    with pytest.raises(rj.ParameterError, match="1 - E F"):
        rj.Hull(**_hull_kwargs(a26=a26))


@pytest.mark.parametrize(
    "over, field",
    [
        (dict(area=-0.001), "rudder.area"),
        (dict(rho=0.0), "rudder.rho"),
        (dict(arm=float("nan")), "rudder.arm"),
        (dict(cl_alpha=-1.0), "rudder.cl_alpha"),
        (dict(max_deflection=0.0), "rudder.max_deflection"),
        (dict(max_deflection=math.pi / 2), "rudder.max_deflection"),
        (dict(rate_limit=0.0), "rudder.rate_limit"),
        (dict(rate_limit=float("nan")), "rudder.rate_limit"),
        (dict(stall_angle=-0.1), "rudder.stall_angle"),
        (dict(stall_angle=float("nan")), "rudder.stall_angle"),
    ],
)
def test_invalid_rudder_is_refused(over, field):
    with pytest.raises(rj.ParameterError) as e:
        rj.Rudder(**dict(RUDDER, **over))
    assert e.value.field == field


def test_negative_area_scale_is_refused(cfd):
    with pytest.raises(rj.ParameterError, match="area_scale"):
        rj.scale_rudder(cfd, area_scale=-0.5)
    with pytest.raises(rj.ParameterError, match="area"):
        rj.with_rudder(cfd, area=-0.01)


def test_unknown_preset_is_refused():
    with pytest.raises(rj.ParameterError, match="preset"):
        rj.preset("remus600")


def test_from_totals_names_missing_and_unknown_fields():
    kw = _hull_kwargs()
    del kw["Nur"]
    with pytest.raises(rj.ParameterError, match="Nur"):
        rj.Vehicle.from_totals(rudder=rj.preset("cfd").rudder, **kw)
    with pytest.raises(rj.ParameterError, match="Zww"):
        rj.Vehicle.from_totals(rudder=rj.preset("cfd").rudder, Zww=1.0, **_hull_kwargs())


def test_validation_is_skipped_for_traced_values_and_does_not_break_jit(cfd):
    # Constructing a vehicle inside jit must work (the checks need concrete values).
    @jax.jit
    def build(m):
        h = cfd.hull
        return rj.Hull(**{**{k: getattr(h, k) for k in rj.tables.INERTIA_FIELDS + rj.tables.HYDRO_FIELDS}, "m": m}).m * 2

    assert float(build(30.5)) == 61.0
