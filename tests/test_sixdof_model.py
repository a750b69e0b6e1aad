"""The 6-DOF model (remus_jax.sixdof, docs/sixdof.md) against hand formulas: the mass
matrix and the lumped coefficients of the transcription's printed numbers, the scalar
forces against the matrix writing and Prestero's lumped writing, the reduction to the
horizontal model (Eq. 11) in the plane, the planar invariance and turning circle against
`rj.simulate`, the current in relative and ground velocities, the signs of the stern
planes, the Euler singularity's status, the vehicle's 6-DOF parts and their files."""

from pathlib import Path

import jax
import jax.numpy as jnp
import equinox as eqx
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import sixdof as s6

PRESETS = ("cfd", "prestero")


@pytest.fixture(scope="module")
def v6():
    return rj.preset("cfd", dof=6)


@pytest.fixture(scope="module")
def m6(v6):
    return s6.compile_model6(v6)


def planar(v):
    """The vehicle with zg = 0, K_prop = 0 and W = B: the horizontal plane is invariant."""
    return eqx.tree_at(lambda x: (x.vertical.zg, x.vertical.K_prop, x.vertical.B), v,
                       (0.0, 0.0, v.vertical.W))


def random_states(n, seed=0):
    rng = np.random.default_rng(seed)
    nu = rng.normal(size=(n, 6)) * [0.5, 0.3, 0.3, 0.4, 0.3, 0.3] + [1.2, 0, 0, 0, 0, 0]
    angles = rng.uniform(-1.2, 1.2, size=(n, 2))
    fins = rng.uniform(-0.2, 0.2, size=(n, 2))
    return nu, angles, fins


def test_the_mass_matrix_is_the_printed_one(m6):
    # docs/sixdof.md, "Equations of motion" (S3), to the printed digits.
    from sixdof_reference import PRINTED_M

    np.testing.assert_allclose(np.asarray(m6.M), PRINTED_M, rtol=0, atol=5e-5)
    np.testing.assert_allclose(np.asarray(m6.M_inv) @ PRINTED_M, np.eye(6), atol=1e-4)
    assert np.array_equal(np.asarray(m6.M), np.asarray(m6.M).T)


def test_the_mass_matrix_is_two_blocks_and_the_accelerations_are_its_solve():
    # docs/sixdof.md, "Equations of motion" (S3): with x_g = y_g = 0, M couples (u, w, q)
    # and (v, p, r) only, for any zg and added masses; M^-1 is its block inverse (the
    # entries between the blocks exactly zero) and `accelerations` (the two blocks) is
    # numpy's solve of the whole 6x6 system, to 1e-14 of the largest acceleration.
    from remus_jax._sixdof._model import BLOCKS

    v = rj.preset("prestero", dof=6)
    batch = rj.stack_vehicles([v, eqx.tree_at(lambda x: (x.vertical.zg, x.vertical.a35), v,
                                              (3.0 * v.vertical.zg, -2.5 * v.vertical.a35))])
    model = s6.compile_model6(batch)
    M, Mi = np.asarray(model.M), np.asarray(model.M_inv)
    between = np.ones((6, 6), bool)
    for b in BLOCKS:
        between[np.ix_(b, b)] = False
    assert np.all(M[:, between] == 0) and np.all(Mi[:, between] == 0)
    np.testing.assert_allclose(M @ Mi, np.broadcast_to(np.eye(6), M.shape), rtol=0, atol=1e-13)
    tau = np.random.default_rng(4).normal(size=(2, 6)) * [20, 20, 20, 1, 5, 5]
    acc = np.stack(s6.accelerations(model, tuple(jnp.asarray(tau.T))), axis=-1)
    want = np.linalg.solve(M, tau[..., None])[..., 0]
    assert np.max(np.abs(acc - want)) <= 1e-14 * np.max(np.abs(want))


def test_a_batch_in_chunks_across_the_devices_is_the_batch_in_one(v6):
    # 12 runs (saved at 5 times) in chunks of 8 (one compiled call split across the
    # devices) and in one loop: each lane's arithmetic is its own, so the same to rounding.
    rng = np.random.default_rng(5)
    y0 = np.zeros((12, 12))
    y0[:, 0] = 1.5 + rng.uniform(-0.05, 0.05, 12)
    y0[:, 3:6] = rng.uniform(-0.02, 0.02, (12, 3))
    ts = np.linspace(0.0, 2.0, 5)
    one = s6.simulate6(v6, 2.0, y0, rudder=0.2, ts=ts)
    chunked = s6.simulate6(v6, 2.0, y0, rudder=0.2, ts=ts, chunk=8, devices=jax.devices())
    assert np.all(one.ok) and np.all(chunked.ok)
    np.testing.assert_allclose(chunked.final, one.final, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(chunked.ys, one.ys, rtol=1e-12, atol=1e-12)
    with pytest.raises(rj.ParameterError, match="chunk"):
        s6.simulate6(v6, 2.0, y0, chunk=4)


def test_the_lumped_coefficients_are_the_printed_ones(m6):
    # docs/sixdof.md, "Added-mass convention": Prestero's names from the hydro-only model.
    printed = {"Xwq": -35.5, "Xqq": -1.93, "Xvr": 35.5, "Xrr": -1.93, "Ywp": 35.5, "Ypq": 1.93, "Zvp": -35.5,
               "Zrp": 1.93, "Mvp": -1.93, "Mrp": 4.8096, "Nwp": -1.93, "Npq": -4.8096, "Zuq_total": -5.22,
               "Muw_total": 24.0, "Muq_total": -2.00}
    lumped = s6.lumped_coefficients(m6)
    for name, value in printed.items():
        assert float(lumped[name]) == pytest.approx(value, abs=1e-12), name
    # and the vertical totals of the preset: Prestero's converted (table D)
    v = rj.preset("prestero", dof=6)
    assert [float(x) for x in (v.Zww, v.Zqq, v.Zuw, v.Zuq, v.Mww, v.Mqq, v.Muw, v.Muq, v.Kpp)] == pytest.approx(
        [-131, -0.632, -28.6, -6.15, 3.18, -188, -10.57, -3.93, -0.130], abs=1e-12)


def prestero_form(c, lumped, nu, phi, theta, dr, ds):
    """tau in Prestero's lumped writing (docs/sixdof.md, "Added-mass convention"), with the
    rigid-body parts added as in his equations (K's added-mass terms vanish for the presets)."""
    L = lumped
    u, v, w, p, q, r = nu
    m, zg, W, B = c.m, c.zg, c.W, c.B
    st, ct, sp, cp = np.sin(theta), np.cos(theta), np.sin(phi), np.cos(phi)
    uu = u * abs(u)
    X = (c.Xuu * uu + (L["Xwq"] - m) * w * q + L["Xqq"] * q * q + (L["Xvr"] + m) * v * r + L["Xrr"] * r * r
         - m * zg * p * r - (W - B) * st + c.thrust)
    Y = (c.Yvv * v * abs(v) + c.Yrr * r * abs(r) + c.Yuv * u * v + (L["Ywp"] + m) * w * p
         + (L["Yur_total"] - m) * u * r + L["Ypq"] * p * q - m * zg * q * r + (W - B) * ct * sp + c.Gr * uu * dr)
    Z = (c.Zww * w * abs(w) + c.Zqq * q * abs(q) + c.Zuw * u * w + (L["Zuq_total"] + m) * u * q
         + (L["Zvp"] - m) * v * p + L["Zrp"] * r * p + m * zg * (p * p + q * q) + (W - B) * ct * cp - c.Gs * uu * ds)
    K = c.Kpp * p * abs(p) - (c.Izz - c.Iyy) * q * r + m * zg * (u * r - w * p) - zg * W * ct * sp + c.K_prop
    M = (c.Mww * w * abs(w) + c.Mqq * q * abs(q) + L["Muw_total"] * u * w + L["Muq_total"] * u * q
         + L["Mvp"] * v * p + (L["Mrp"] - (c.Ixx - c.Izz)) * r * p + m * zg * (v * r - w * q) - zg * W * st
         + c.Gs * c.xs * uu * ds)
    N = (c.Nvv * v * abs(v) + c.Nrr * r * abs(r) + L["Nuv_total"] * u * v + L["Nur_total"] * u * r
         + L["Nwp"] * w * p + (L["Npq"] - (c.Iyy - c.Ixx)) * p * q + c.Gr * c.xr * uu * dr)
    return np.array([X, Y, Z, K, M, N])


@pytest.mark.parametrize("options", [dict(name="cfd"), dict(name="prestero", fin_gain=9.64, neutral=True)])
def test_three_writings_of_tau_agree(options):
    # Scalar form (the field), matrix form (M, C_RB, C_A, D, g) and Prestero's lumped form
    # at 20 random full states, to 1e-13 of the largest term.
    model = s6.compile_model6(rj.preset(options.pop("name"), dof=6, **options))
    c = jax.tree.map(lambda a: float(a) if np.ndim(a) == 0 else np.asarray(a), model)
    lumped = {k: float(x) for k, x in s6.lumped_coefficients(model).items()}
    nu, angles, fins = random_states(20, seed=1)
    scalar = np.asarray(jax.vmap(lambda n, a, f: jnp.stack(s6.forces(model, tuple(n), a[0], a[1], f[0], f[1])))(
        nu, angles, fins))
    matrix = np.asarray(jax.vmap(lambda n, a, f: s6.matrix_forces(model, n, a[0], a[1], f[0], f[1]))(
        nu, angles, fins))
    lumps = np.stack([prestero_form(c, lumped, nu[i], *angles[i], *fins[i]) for i in range(20)])
    scale = np.max(np.abs(scalar), axis=1, keepdims=True)
    assert np.max(np.abs(scalar - matrix) / scale) < 1e-13
    assert np.max(np.abs(scalar - lumps) / scale) < 1e-13


@pytest.mark.parametrize("name", PRESETS)
def test_held_in_the_plane_it_is_eq11_with_the_rudder(name):
    # docs/sixdof.md, "Reduction to the horizontal model": w = p = q = 0, phi = theta = 0,
    # the X, Y, N rows solved (the Z, K, M rows taken by the constraint) are Eq. 11.
    v3, v6 = rj.preset(name), rj.preset(name, dof=6)
    model6 = s6.compile_model6(v6)
    model3 = rj.compile_model(v3, speed=1.5)
    rng = np.random.default_rng(2)
    rows = np.array([0, 1, 5])
    M3 = np.asarray(model6.M)[np.ix_(rows, rows)]
    for _ in range(5):
        u, v, r = rng.normal(size=3) * [0.3, 0.3, 0.3] + [1.4, 0, 0]
        dr = rng.uniform(-0.2, 0.2)
        tau = np.asarray(s6.forces(model6, (u, v, 0.0, 0.0, 0.0, r), 0.0, 0.0, dr, 0.0))
        planar_acc = np.linalg.solve(M3, tau[rows])
        eq11 = np.asarray(rj.rates(model3, jnp.array([u, v, r]), rudder=dr))
        assert np.max(np.abs(planar_acc - eq11)) <= 1e-14 * max(1.0, np.max(np.abs(eq11))), (planar_acc, eq11)


def test_free_planar_motion_stays_in_the_plane_and_turns_as_the_3dof_model():
    # zg = 0, K_prop = 0, W = B: M is block diagonal and the Z, K, M rows vanish
    # identically, so w, p, q, z, phi, theta stay exactly 0; the turning circle at 13.6 deg
    # after 200 s is rj.simulate's to the integrators' tolerance.
    v6 = planar(rj.preset("cfd", dof=6))
    dr = float(v6.rudder.max_deflection)
    tol = dict(rtol=1e-10, atol=1e-12)
    run = s6.simulate6(v6, 200.0, rudder=dr, planes=0.0, method=rj.Lanes(**tol))
    assert run.status == rj.Status.success
    out_of_plane = run.final[[2, 3, 4, 8, 9, 10]]
    assert np.all(out_of_plane == 0.0), out_of_plane
    three = rj.simulate(rj.preset("cfd"), rj.thrust_for_speed(rj.preset("cfd"), 1.5), [1.5, 0, 0, 0, 0, 0],
                        [0.0, 200.0], rudder=dr, **tol)
    final3 = np.asarray(three.ys[-1])
    six = run.final[[0, 1, 5, 6, 7, 11]]
    # the relative state to 1e-7, the positions (about 200 m travelled) to 1e-5 m
    np.testing.assert_allclose(six[:3], final3[:3], rtol=0, atol=1e-7)
    np.testing.assert_allclose(six[3:], final3[3:], rtol=0, atol=1e-5)


def test_a_stern_plane_step_pitches_the_nose_up_and_the_singularity_stops_with_its_status(v6):
    # ds = -5 deg (docs/sixdof.md, "Frames, state and signs"): nose up, the vehicle rises.
    # The same program (rudder and planes numbers) integrates a state started within 0.1
    # deg of theta = 90 deg: stopped at once, status euler_singular, the state kept.
    tol = rj.Lanes(rtol=1e-10, atol=1e-12)
    step = s6.simulate6(v6, 5.0, rudder=0.0, planes=np.deg2rad(-5.0), method=tol)
    assert step.status == rj.Status.success
    assert step.final[10] > np.deg2rad(5) and step.final[8] < -0.5
    up = s6.simulate6(v6, 5.0, rudder=0.0, planes=np.deg2rad(5.0), method=tol)
    assert up.final[10] < -np.deg2rad(5) and up.final[8] > 0.5
    y0 = np.zeros((2, 12))
    y0[:, 0] = 1.5
    y0[0, 10] = np.deg2rad(89.95)
    y0[1, 10] = np.deg2rad(89.0)  # from just below the limit: reaches it and stops there
    y0[1, 4] = 0.2
    sing = s6.simulate6(v6, 5.0, y0, rudder=0.0, planes=0.0, method=tol)
    assert [rj.Status(s).name for s in sing.status] == ["euler_singular", "euler_singular"]
    assert np.array_equal(sing.final[0], y0[0])
    assert np.cos(sing.final[1, 10]) < s6.COS_LIMIT and np.cos(sing.final[1, 10]) > 0.5 * s6.COS_LIMIT
    assert rj.Status.message(rj.Status.euler_singular).startswith("the pitch came within 0.1 deg")


def matmul(a, b):
    """The product of two 3x3 matrices given as nested lists (of scalars or arrays)."""
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def ground_field(model, current):
    """S12's other form: the state carries the ground-referenced velocities nu; nu_r = nu -
    nu_c in S2, nu' = nu_r' - omega x v_c, and the kinematics R nu (without the current)."""
    cN, cE, cD = current.velocity3()

    def field(t, y, args=None):
        phi, theta, psi = y[9], y[10], y[11]
        c, s = jnp.cos, jnp.sin
        # R = Rz(psi) Ry(theta) Rx(phi) as a product of the three rotations (S10)
        Rz = [[c(psi), -s(psi), 0.0], [s(psi), c(psi), 0.0], [0.0, 0.0, 1.0]]
        Ry = [[c(theta), 0.0, s(theta)], [0.0, 1.0, 0.0], [-s(theta), 0.0, c(theta)]]
        Rx = [[1.0, 0.0, 0.0], [0.0, c(phi), -s(phi)], [0.0, s(phi), c(phi)]]
        Rm = matmul(matmul(Rz, Ry), Rx)
        vc = [Rm[0][i] * cN + Rm[1][i] * cE + Rm[2][i] * cD for i in range(3)]  # R^T V_c
        u, v, w, p, q, r = y[:6]
        nu_r = (u - vc[0], v - vc[1], w - vc[2], p, q, r)
        acc = s6.accelerations(model, s6.forces(model, nu_r, phi, theta))
        du = acc[0] + r * vc[1] - q * vc[2]
        dv = acc[1] + p * vc[2] - r * vc[0]
        dw = acc[2] + q * vc[0] - p * vc[1]
        kin = s6.kinematics6((u, v, w, p, q, r), phi, theta, psi, None)
        return (du, dv, dw) + tuple(acc[3:]) + kin

    return field


def test_relative_and_ground_velocity_states_agree_in_a_3d_current(v6, m6):
    current = s6.Current3D.from_degrees(0.4, 60.0, 20.0)
    y0 = np.zeros(12)
    y0[0], y0[5], y0[11] = 1.5, 0.05, 0.3
    rel = s6.simulate6(v6, 20.0, y0, current=current, method=rj.Lanes(rtol=1e-10, atol=1e-12))
    # the same start in ground velocities: nu = nu_r + nu_c
    R = np.array(jax.jacobian(lambda v: jnp.stack(s6.kinematics6(tuple(v) + (0.0, 0.0, 0.0), 0.0, 0.0, 0.3)[:3]))(
        jnp.zeros(3)))
    g0 = y0.copy()
    g0[:3] += R.T @ np.asarray(current.velocity3())
    sol = rj.Lanes(rtol=1e-10, atol=1e-12).solve(ground_field(m6, current), jnp.asarray(g0[None]), 0.0, 20.0, None)
    ground = np.asarray(sol.final[0])
    assert rel.status == 0 and int(sol.status[0]) == 0
    np.testing.assert_allclose(ground[6:9], rel.final[6:9], rtol=0, atol=1e-6)
    np.testing.assert_allclose(ground[9:], rel.final[9:], rtol=0, atol=1e-8)
    # and a horizontal current is a Current3D of vertical angle 0
    flat = s6.Current3D.from_degrees(0.4, 60.0)
    assert np.allclose(np.asarray(flat.velocity3())[:2], np.asarray(rj.Current.from_degrees(0.4, 60.0).velocity))


def test_jit_vmap_and_grad_of_the_field(v6, m6):
    nu, angles, fins = random_states(4, seed=3)
    ys = np.concatenate([nu, np.zeros((4, 3)), angles[:, :1], angles[:, 1:], np.full((4, 1), 0.4)], axis=1)
    eager = np.array([np.asarray(s6.rates6(m6, 0.0, tuple(y), None, 0.05, -0.03)) for y in ys])
    jitted = jax.jit(lambda y: jnp.stack(s6.rates6(m6, 0.0, tuple(y), None, 0.05, -0.03)))
    np.testing.assert_allclose(np.asarray(jitted(ys[0])), eager[0], rtol=1e-14, atol=1e-15)
    mapped = np.asarray(jnp.stack(s6.rates6(m6, 0.0, tuple(jnp.asarray(ys.T)), None, 0.05, -0.03), axis=-1))
    np.testing.assert_allclose(mapped, eager, rtol=1e-14, atol=1e-15)

    def pitch_acc(area):
        v = eqx.tree_at(lambda x: x.planes.area, v6, area)
        return s6.rates6(s6.compile_model6(v), 0.0, tuple(ys[0]), None, 0.05, -0.03)[4]

    a0, h = float(v6.planes.area), 1e-6
    ad = float(jax.grad(pitch_acc)(a0))
    fd = (float(pitch_acc(a0 + h)) - float(pitch_acc(a0 - h))) / (2 * h)
    assert ad != 0 and ad == pytest.approx(fd, rel=1e-6)


def test_the_stern_planes_share_rescales_the_totals_as_the_rudders_does(v6):
    # docs/sixdof.md, "Control fins": -G, +G x, +G x, -G x^2 in Zuw, Zuq, Muw, Muq.
    G, x = 1030 * 3.12 * 0.00665, -0.638
    share = v6.planes.plane_share()
    assert [float(share[k]) for k in ("Zuw", "Zuq", "Muw", "Muq")] == pytest.approx(
        [-G, G * x, G * x, -G * x * x], rel=1e-15)
    bigger = eqx.tree_at(lambda v: v.planes.area, v6, 2 * v6.planes.area)
    assert float(bigger.Zuw - v6.Zuw) == pytest.approx(-G, rel=1e-12)
    assert float(bigger.Muq - v6.Muq) == pytest.approx(-G * x * x, rel=1e-12)
    assert float(bigger.Zww) == float(v6.Zww) and float(bigger.Yuv) == float(v6.Yuv)


def test_the_preset_options():
    base = rj.preset("cfd", dof=6)
    assert float(base.vertical.W) == 299.0 and float(base.vertical.B) == 306.0
    assert float(base.vertical.zg) == 0.0196 and float(base.vertical.K_prop) == -0.543
    assert float(rj.preset("cfd", dof=6, neutral=True).vertical.B) == 299.0
    assert float(rj.preset("cfd", dof=6, Mqq=-9.40).Mqq) == -9.40
    # the horizontal numbers are the 3-DOF preset's, bit for bit
    v3 = rj.preset("cfd")
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(base.hull), jax.tree.leaves(v3.hull)))
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(base.rudder), jax.tree.leaves(v3.rudder)))
    # fin_gain 9.64: Prestero's tabulated Yuudr, Nuudr, Zuuds, Muuds; the totals as tabulated
    gained = s6.compile_model6(rj.preset("cfd", dof=6, fin_gain=9.64))
    assert [float(gained.Gr), float(gained.Gr * gained.xr), -float(gained.Gs), float(gained.Gs * gained.xs)] == \
        pytest.approx([9.64, -6.15, -9.64, -6.15], abs=5e-3)
    assert float(gained.Yuv) == pytest.approx(-17.9, abs=1e-12)
    assert float(gained.Muw) == pytest.approx(-10.57, abs=1e-12)
    # the 6-DOF options are refused with dof=3, by name
    for option, value in (("neutral", True), ("Mqq", -9.4), ("fin_gain", 9.64)):
        with pytest.raises(rj.ParameterError) as e:
            rj.preset("cfd", **{option: value})
        assert e.value.field == option
    with pytest.raises(rj.ParameterError) as e:
        rj.preset("cfd", dof=4)
    assert e.value.field == "dof"
    with pytest.raises(rj.ParameterError) as e:
        rj.preset("cfd", dof=6, fin_gain=-1.0)
    assert e.value.field == "fin_gain"


def test_bad_input_is_refused_by_name(v6):
    with pytest.raises(rj.ParameterError) as e:
        s6.compile_model6(rj.preset("cfd"))
    assert e.value.field == "vehicle.vertical" and "preset(name, dof=6)" in e.value.rule
    with pytest.raises(rj.ParameterError) as e:
        s6.simulate6(rj.preset("cfd"), 1.0)
    assert e.value.field == "vehicle.vertical"
    with pytest.raises(rj.ParameterError) as e:
        rj.preset("cfd").Zuw  # noqa: B018
    assert e.value.field == "vehicle.vertical"
    stalled = eqx.tree_at(lambda v: v.planes.stall_angle, v6, 0.3)
    with pytest.raises(rj.ParameterError) as e:
        s6.compile_model6(stalled)
    assert e.value.field == "planes.stall_angle"
    with pytest.raises(rj.ParameterError) as e:
        s6.simulate6(v6, 1.0, planes=0.5)  # beyond 13.6 deg
    assert e.value.field == "planes" and "stern planes' maximum deflection" in e.value.rule
    with pytest.raises(rj.ParameterError) as e:
        s6.simulate6(v6, 1.0, current=rj.Current(speed=np.ones(2), direction=np.zeros(2)))
    assert e.value.field == "current"
    fields = {k: float(getattr(v6.vertical, k)) for k in s6.VERTICAL_FIELDS}
    for field, value in (("W", 0.0), ("B", -1.0), ("Ixx", 0.0), ("a33", -1.0), ("zg", float("nan"))):
        with pytest.raises(rj.ParameterError) as e:
            s6.VerticalHull(**{**fields, field: value})
        assert e.value.field == f"vertical.{field}"
    with pytest.raises(rj.ParameterError) as e:
        rj.Vehicle(hull=v6.hull, rudder=v6.rudder, vertical=v6.vertical)
    assert e.value.field == "vehicle.vertical, vehicle.planes"
    jax.config.update("jax_enable_x64", False)
    try:
        with pytest.raises(rj.ParameterError) as e:
            s6.compile_model6(v6)
    finally:
        jax.config.update("jax_enable_x64", True)
    assert e.value.field == "jax_enable_x64"


def leaves_equal(a, b, rtol=0.0):
    la, lb = jax.tree.leaves(a), jax.tree.leaves(b)
    return len(la) == len(lb) and all(np.allclose(x, y, rtol=rtol, atol=0) for x, y in zip(la, lb))


def test_vehicle_files_round_trip_the_6dof_parts(v6, tmp_path):
    edited = eqx.tree_at(lambda v: (v.planes.area, v.planes.max_deflection), v6, (0.008, np.deg2rad(20.0)))
    hull = rj.Vehicle.from_toml(edited.to_toml(basis="hull"))
    assert jax.tree.structure(hull) == jax.tree.structure(edited) and leaves_equal(hull, edited)
    back = rj.load_vehicle(rj.save_vehicle(edited, tmp_path / "six.toml", basis="totals"))
    assert leaves_equal(back, edited, rtol=1e-14)
    text = edited.to_toml()
    assert "[vertical]" in text and "[planes]" in text and "[totals_planes]" in text
    # a 3-DOF file loads as before: no 6-DOF parts, the same vehicle
    three = rj.load_vehicle(Path(__file__).resolve().parents[1] / "examples" / "remus100_cfd.toml")
    assert three.vertical is None and three.planes is None
    assert "[vertical]" not in three.to_toml()
    # a [vertical] without [planes] is refused, naming the table
    broken = text.split("[planes]")[0]
    with pytest.raises(rj.VehicleFileError) as e:
        rj.Vehicle.from_toml(broken)
    assert e.value.field == "[planes]"
    with pytest.raises(rj.VehicleFileError) as e:
        rj.Vehicle.from_toml(text.replace("W = 299.0", "W = -1.0"))
    assert e.value.field == "vertical.W"
    with pytest.raises(rj.VehicleFileError) as e:
        rj.Vehicle.from_toml(text.replace("[planes]\nrho = 1030.0", "[planes]\nrho = -1.0"))
    assert e.value.field == "planes.rho"


def test_a_horizontal_current_is_a_current3d_of_vertical_angle_zero(m6):
    # Today's Current (and calm water) work in the 6-DOF field as horizontal currents.
    nu, angles, _ = random_states(3, seed=4)
    for i in range(3):
        y = tuple(nu[i]) + (0.0, 0.0, 0.0, angles[i, 0], angles[i, 1], 0.7)
        flat = np.asarray(s6.rates6(m6, 0.0, y, rj.Current.from_degrees(0.3, 40.0)))
        three = np.asarray(s6.rates6(m6, 0.0, y, s6.Current3D.from_degrees(0.3, 40.0, 0.0)))
        calm = np.asarray(s6.rates6(m6, 0.0, y, rj.CalmWater()))
        np.testing.assert_allclose(flat, three, rtol=1e-15, atol=1e-16)
        np.testing.assert_array_equal(calm, np.asarray(s6.rates6(m6, 0.0, y)))
        assert np.array_equal(flat[:6], calm[:6])  # only the kinematics feel the current
    down = np.asarray(s6.rates6(m6, 0.0, (0.0,) * 12, s6.Current3D.from_degrees(0.3, 0.0, 90.0)))
    assert down[8] == pytest.approx(0.3, rel=1e-15)  # a current straight down carries it down
    with pytest.raises(rj.ParameterError) as e:
        s6.Current3D(speed=0.3, direction=0.0, vertical_angle=2.0)
    assert e.value.field == "current.vertical_angle"
    with pytest.raises(rj.ParameterError):
        rj.simulate(rj.preset("cfd"), 8.8, [1.5, 0, 0, 0, 0, 0], [0.0, 1.0],
                    current=s6.Current3D(speed=0.1, direction=0.0))


def test_the_sixdof_namespace_lists_its_names_once():
    assert s6.__all__ == sorted(set(s6.__all__))
    assert not set(s6.__all__) & set(rj.__all__)
    assert rj.sixdof is s6
    undocumented = [n for n in s6.__all__ if callable(getattr(s6, n)) and not (getattr(s6, n).__doc__ or "").strip()]
    assert not undocumented


def test_fin_angles_as_functions_of_time_and_state(m6):
    # The one calling convention of a fin angle: (t, y) of one trajectory, y its (12,)
    # state; over a batch's (n,) components the function is mapped trajectory by trajectory.
    nu, angles, _ = random_states(3, seed=5)
    ys = np.concatenate([nu, np.zeros((3, 3)), angles, np.zeros((3, 1))], axis=1)
    planes = lambda t, y: -0.05 * y[0] + 0.01 * t  # noqa: E731
    rudder = lambda t, y: 0.02 * y[11] - 0.03  # noqa: E731
    field = s6.SixDofField(m6, rudder=rudder, planes=planes)
    t = jnp.array([0.0, 1.0, 2.0])
    batch = np.stack(field(t, tuple(jnp.asarray(ys.T))), axis=-1)
    for i in range(3):
        ds, dr = -0.05 * ys[i, 0] + 0.01 * float(t[i]), 0.02 * ys[i, 11] - 0.03
        one = np.asarray(s6.rates6(m6, float(t[i]), tuple(ys[i]), None, dr, ds))
        np.testing.assert_allclose(batch[i], one, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(np.asarray(field(float(t[i]), tuple(ys[i]))), one, rtol=1e-14, atol=1e-15)
