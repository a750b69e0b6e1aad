"""The 6-DOF level trim (remus_jax.sixdof.trim, docs/sixdof.md, "Trim") against the
independent numpy/scipy calculation (tests/sixdof_reference.py: MINPACK's hybr on its own
writing of the model): thrust fixed and speed held, the largest buoyancy the planes hold
(planes saturating at 1.5 m/s, the branch's fold at 1.0 m/s), the refusal of a trim that
does not exist, per-item status in a batch, and the gradient of the trim pitch in the
stern-plane area (implicit function theorem) against central differences."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import sixdof as s6

import sixdof_reference as ref

# Newton stops at a step below 1e-12 (relative) with a residual below 1e-9; hybr at xtol
# 1e-14. The trims are well conditioned (unknowns of order 1, Jacobian of order 1 to 100),
# so both are within about 1e-11 of the root: compare at 1e-9.
TOL = 1e-9


@pytest.fixture(scope="module")
def v6():
    return rj.preset("cfd", dof=6)


def _compare(tr, r):
    x = np.asarray(tr.state)
    np.testing.assert_allclose(x, r["x"], rtol=0, atol=TOL)
    np.testing.assert_allclose([float(tr.stern_plane), float(tr.rudder), float(tr.thrust), float(tr.speed)],
                               [r["ds"], r["dr"], r["T"], r["speed"]], rtol=TOL, atol=TOL)


def test_trim_thrust_fixed_and_speed_held_against_the_reference(v6):
    p = ref.params("cfd")
    tr = s6.trim(v6)
    assert tr.status == rj.Status.success
    _compare(tr, ref.trim(p))
    d = tr.to_dict()
    assert list(d)[:6] == ["stern_plane_deg", "pitch_deg", "thrust", "speed", "roll_deg", "rudder_deg"]
    # The numbers of the task (the reference at 1.5 m/s, W = 299, B = 306), 6 decimals.
    assert round(d["stern_plane_deg"], 6) == -4.236885 and round(d["pitch_deg"], 6) == -2.693476
    assert round(d["roll_deg"], 6) == -5.322308 and round(d["rudder_deg"], 6) == -0.680750
    held = s6.trim(v6, hold_speed=True)
    _compare(held, ref.trim(p, hold_speed=True))
    assert round(float(held.thrust), 6) == 9.097027 and abs(float(held.speed) - 1.5) < 1e-12
    # A given thrust is the fixed-thrust trim at that thrust (the same program).
    _compare(s6.trim(v6, thrust=9.0), ref.trim(p, thrust=9.0))


def test_trim_gradients_in_the_planes_by_the_implicit_function_theorem(v6):
    def trimmed(p):
        tr = s6.trim(eqx.tree_at(lambda v: (v.planes.area, v.planes.arm), v6, (p[0], p[1])))
        return jnp.stack([tr.pitch, tr.stern_plane])

    p0 = np.array([float(v6.planes.area), float(v6.planes.arm)])
    J = np.asarray(jax.jacrev(trimmed)(jnp.asarray(p0)))  # reverse mode: rows (pitch, ds), columns (area, arm)
    # Central differences, Richardson-combined (O(h^4)); each trim is within ~1e-11 of its
    # root, so the differences are good to ~1e-11 / h.
    for j in range(2):
        h = 1e-3 * abs(p0[j])
        e = np.eye(2)[j] * h
        d = [(np.asarray(trimmed(jnp.asarray(p0 + k * e))) - np.asarray(trimmed(jnp.asarray(p0 - k * e)))) / (2 * k * h)
             for k in (1, 2)]
        np.testing.assert_allclose(J[:, j], (4 * d[0] - d[1]) / 3, rtol=1e-6, atol=1e-11 / h)
    # The fin force is G u^2 (ds + w/u) (docs/sixdof.md, "Control fins"): a larger area
    # leaves the pitch (and u, w) as they are and scales ds + w/u down, so
    # d theta / d area = 0 and d ds / d area = -(ds + w/u) / area.
    tr = s6.trim(v6)
    u, w = float(tr.state[0]), float(tr.state[2])
    assert abs(J[0, 0]) < 1e-9 * abs(J[1, 0])
    np.testing.assert_allclose(J[1, 0], -(float(tr.stern_plane) + w / u) / p0[0], rtol=1e-9)
    # The arm moves the pitch: against the reference's trims with the arm scaled.
    r = [ref.trim(ref.params("cfd", stern_arm=1 + s))["theta"] for s in (1e-4, -1e-4)]
    np.testing.assert_allclose(J[0, 1] * p0[1], (r[0] - r[1]) / 2e-4, rtol=1e-5)


def test_a_batch_reports_a_trim_that_does_not_exist_per_item(v6):
    heavy = eqx.tree_at(lambda v: v.vertical.B, v6, 330.0)  # 31 N of net buoyancy: beyond 19.3 N
    batch = rj.stack_vehicles([v6, heavy])
    tr = s6.trim(batch)
    assert tr.shape == (2,)
    assert rj.Status(int(tr.status[0])) == rj.Status.success
    assert rj.Status(int(tr.status[1])) in (rj.Status.planes_saturated, rj.Status.not_converged)
    np.testing.assert_allclose(np.asarray(tr[0].state), np.asarray(s6.trim(v6).state), rtol=0, atol=1e-13)


def test_max_buoyancy_planes_and_fold_against_the_reference(v6):
    p = ref.params("cfd")
    mb = s6.max_buoyancy(v6)
    r = ref.max_buoyancy(p)
    assert mb.limit_up == mb.limit_down == r["limit_up"] == "planes"
    np.testing.assert_allclose([mb.up, mb.down], [r["up"], r["down"]], rtol=1e-9)
    assert round(mb.up, 6) == 19.300165
    # At 1.0 m/s (thrust -Xu|u| 1.0^2) the branch folds before the planes saturate.
    slow = s6.max_buoyancy(v6, 1.0)
    rs = ref.max_buoyancy(p, 1.0)
    assert slow.limit_up == rs["limit_up"] == "fold"
    assert round(slow.up, 2) == 9.05
    np.testing.assert_allclose([slow.up, slow.down], [rs["up"], rs["down"]], rtol=1e-8)


def test_a_trim_that_does_not_exist_is_refused_with_the_largest_buoyancy(v6):
    heavy = eqx.tree_at(lambda v: v.vertical.B, v6, 330.0)
    with pytest.raises(rj.ParameterError) as e:
        s6.trim(heavy)
    msg = str(e.value)
    assert msg.startswith("vertical.B: no level trim at 1.5 m/s: the stern planes cannot hold")
    assert "B - W = 31 N" in msg and "the largest |B - W| they hold at 1.5 m/s is 19.300165 N" in msg


@pytest.mark.parametrize("kwargs, field", [
    (dict(hold_speed=True, thrust=9.0), "thrust"),
    (dict(speed=1.0, thrust=9.0), "thrust, speed"),
    (dict(hold_speed=1), "hold_speed"),
    (dict(speed=-1.0), "speed"),
    (dict(speed=[1.0, 1.5]), "speed"),
    (dict(thrust=[8.0, 9.0]), "thrust"),
])
def test_trim_refusals(v6, kwargs, field):
    with pytest.raises(rj.ParameterError) as e:
        s6.trim(v6, **kwargs)
    assert e.value.field == field


def test_trim_of_a_3dof_vehicle_is_refused():
    with pytest.raises(rj.ParameterError) as e:
        s6.trim(rj.preset("cfd"))
    assert e.value.field == "vehicle.vertical"


def test_a_batch_gives_no_numbers_for_a_trim_that_does_not_exist(v6):
    # At 1.5 m/s the planes hold 19.30 N and the trim branch folds at about 21.5 N: at
    # B - W = 21.4 N a trim exists with |ds| past the maximum (the reference finds it with
    # no limit), at 23 and 31 N none exists at any deflection (the reference's NoTrim).
    p = ref.params("cfd")
    r = ref.trim(dict(p, B=320.4), ds_max=None)
    assert abs(r["ds"]) > float(v6.planes.max_deflection)
    with pytest.raises(ref.NoTrim):
        ref.trim(dict(p, B=322.0), ds_max=None)
    batch = rj.stack_vehicles([eqx.tree_at(lambda v: v.vertical.B, v6, b) for b in (306.0, 320.4, 322.0, 330.0)])
    for U in (1.5, 0.5):
        tr = s6.trim(batch, U)
        codes = [rj.Status(int(c)) for c in tr.status]
        if U == 1.5:
            assert codes == [rj.Status.success, rj.Status.planes_saturated] + [rj.Status.not_converged] * 2
        else:  # at 0.5 m/s the branch folds below 2 N: none of them trims
            assert codes[1:] == [rj.Status.not_converged] * 3
        bad = np.asarray(tr.status) != rj.Status.success
        for x in (tr.stern_plane, tr.pitch, tr.thrust, tr.speed, tr.roll, tr.rudder):
            assert np.all(np.isnan(np.asarray(x)[bad])) and np.all(np.isfinite(np.asarray(x)[~bad]))
        assert np.all(np.isnan(np.asarray(tr.state)[bad]))
    st = s6.vertical_stability(batch, 1.5)
    np.testing.assert_array_equal(np.asarray(st.status), np.asarray(s6.trim(batch, 1.5).status))
    assert bool(st.stable[1:].any()) is False
    assert np.all(np.isnan(np.asarray(st.margin)[1:])) and np.all(np.isnan(np.asarray(st.heave_pitch_eigenvalues)[1:]))
    assert np.isfinite(float(st.margin[0]))


def test_a_vehicle_without_righting_moment_is_refused_naming_zg():
    # zg = 0, K_prop = 0, W = B: the CG at the CB, so nothing rights the roll and no unique
    # trim exists (any roll angle balances); the Newton start must not be 0/0 either.
    v = rj.preset("cfd", dof=6, neutral=True)
    v = eqx.tree_at(lambda x: (x.vertical.zg, x.vertical.K_prop), v, (jnp.asarray(0.0), jnp.asarray(0.0)))
    with pytest.raises(rj.ParameterError) as e:
        s6.trim(v)
    assert e.value.field == "vertical.zg" and "rights the roll" in str(e.value)
