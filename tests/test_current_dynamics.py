"""The vector field in a current that varies in time or space, with Eq. 2's terms
(docs/theory.md, "Non-uniform and unsteady current (Eq. 2, Eq. 3)").

- A steady uniform current and calm water give today's field op for op (the same
  program as a copy of today's formula) and today's results bit for bit.
- The field against an independent numpy writing: Eq. 10's rows in dimensional masses
  with the current's forces added (the water's acceleration along the path, the
  Froude-Krylov force, the vehicle's own inertia and the strain term), solved with numpy,
  at random states in a tide, a shear, two vortices, a gridded field and a time-varying
  path with the opt-in, for a buoyant vehicle with its centre of gravity off the origin.
- A neutrally buoyant passive body at rest relative to the water stays there in an
  accelerating current (exactly), and lags the water without the Froude-Krylov term.
- In a Rankine vortex's core (solid-body rotation) such a body goes round the centre at
  the core's angular speed with its heading fixed (the model neglects the water's own
  rotation, r_c = 0).
- Trajectories through a vortex and a tide (by `simulate`, the lanes kernel and `Vmap`)
  against scipy's DOP853 (rtol 1e-12) on the numpy equations, and gradients with respect to a tidal amplitude and a vortex's
  circulation, and to a gridded field's values, by AD against central differences.
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import remus_jax as rj
from remus_jax import currents as C
from remus_jax._current import CalmWater
from remus_jax._fields import eq11_components, rates_components, vector_field
from remus_jax._integrate._simulate import integrate_trajectories

RNG = np.random.default_rng(2024)
VEHICLE = rj.preset("cfd")
THRUST = 30.0
# Table 1's displacement: 1030 kg/m^3 * 0.0315 m^3 (a 6 % buoyant vehicle, m = 30.5 kg).
DISPLACED = 1030.0 * 0.0315
# The package's integration for the trajectory comparisons (tight, so that its own error
# is well below the 1e-8 asked of the comparison) and scipy's reference tolerances.
RTOL, ATOL = 1e-11, 1e-12
REF_RTOL, REF_ATOL = 1e-12, 1e-13


# ------------------------------------------------------------------------- the numpy writing


def numbers(vehicle, displaced=None):
    """The vehicle's dimensional masses and total coefficients (numpy floats)."""
    h = vehicle.hull
    p = {k: float(getattr(h, k)) for k in ("m", "Izz", "a11", "a22", "a26", "a66", "xg")}
    p.update({k: float(getattr(vehicle, k)) for k in ("Xuu", "Yvv", "Yrr", "Yuv", "Yur", "Nvv", "Nrr", "Nuv", "Nur")})
    p["mF"] = p["m"] if displaced is None else float(displaced)
    return p


def rates_np(p, thrust, t, y, flow, fk=True, strain=True):
    """(C3)-(C5) of the current's terms on Eq. 10's rows (docs/theory.md), solved with the
    3x3 mass matrix: `flow(t, x, y) -> (V (2,), G (2, 2), d_t V (2,))` in numpy."""
    u, v, r, x, yy, psi = y
    c, s = np.cos(psi), np.sin(psi)
    R = np.array([[c, -s], [s, c]])
    V, G, dV = flow(t, x, yy)
    Vg = R @ np.array([u, v]) + V
    a = R.T @ (dV + G @ Vg)  # the water's acceleration along the path, body frame
    m, mF, xg = p["m"], p["mF"], p["xg"]
    mxg = m * xg + p["a26"]
    tau = np.array([-m * a[0], -m * a[1], -m * xg * a[1]])  # the vehicle's own inertia
    if fk:
        tau[:2] += mF * a
    if strain:
        sig = R.T @ (0.5 * (G + G.T)) @ R
        impulse = np.array([(mF + p["a11"]) * u, (mF + p["a22"]) * v + p["a26"] * r])
        tau[:2] -= sig @ impulse
    f = np.array([
        p["Xuu"] * u * abs(u) + thrust + (m + p["a22"]) * v * r + mxg * r**2,
        p["Yvv"] * v * abs(v) + p["Yrr"] * r * abs(r) + p["Yuv"] * u * v + p["Yur"] * u * r - (m + p["a11"]) * u * r,
        p["Nvv"] * v * abs(v) + p["Nrr"] * r * abs(r) + p["Nuv"] * u * v + p["Nur"] * u * r
        - (p["a22"] - p["a11"]) * u * v - mxg * u * r,
    ])
    M = np.array([[m + p["a11"], 0, 0], [0, m + p["a22"], mxg], [0, mxg, p["Izz"] + p["a66"]]])
    return np.concatenate([np.linalg.solve(M, f + tau), [u * c - v * s + V[0], u * s + v * c + V[1], r]])


def tide_np(period, major, minor, phase, direction):
    """One tidal ellipse (docs/currents.md, "Tidal current"), uniform."""
    def flow(t, x, y):
        w = 2 * np.pi / period
        ph = w * t - phase
        e, f = np.array([np.cos(direction), np.sin(direction)]), np.array([np.sin(direction), -np.cos(direction)])
        V = major * np.cos(ph) * e + minor * np.sin(ph) * f
        dV = -major * w * np.sin(ph) * e + minor * w * np.cos(ph) * f
        return V, np.zeros((2, 2)), dV
    return flow


def shear_np(speed, direction, shear, origin):
    def flow(t, x, y):
        e = np.array([np.cos(direction), np.sin(direction)])
        across = np.array([-np.sin(direction), np.cos(direction)])
        n = (np.array([x, y]) - origin) @ across
        return (speed + shear * n) * e, shear * np.outer(e, across), np.zeros(2)
    return flow


def vortex_np(centre, circulation, core, kind):
    """V = omega(d^2) (-d_y, d_x), omega = v_theta / r, and its gradient by the product rule."""
    def flow(t, x, y):
        d = np.array([x, y]) - centre
        q = d @ d / core**2
        k = circulation / (2 * np.pi * core**2)
        if kind == "rankine":
            om, dom = (k, 0.0) if q <= 1 else (k / q, -k / q**2 / core**2)
        else:
            om = k * (1 - np.exp(-q)) / q
            dom = k / core**2 * (q * np.exp(-q) - (1 - np.exp(-q))) / q**2  # d omega / d(|d|^2)
        perp = np.array([-d[1], d[0]])
        G = np.outer(perp, 2 * dom * d) + om * np.array([[0.0, -1.0], [1.0, 0.0]])
        return om * perp, G, np.zeros(2)
    return flow


def grid_np(time, north, east, values):
    """Trilinear in (t, x_N, y_E) on a grid, with its derivatives cell by cell."""
    axes = (time, north, east)

    def flow(t, x, y):
        q = (t, x, y)
        idx, w, inv = [], [], []
        for a, z in zip(axes, q):
            i = int(np.clip(np.searchsorted(a, z, side="right") - 1, 0, len(a) - 2))
            idx.append(i)
            w.append((z - a[i]) / (a[i + 1] - a[i]))
            inv.append(1.0 / (a[i + 1] - a[i]))
        V, dq = np.zeros(2), np.zeros((3, 2))
        for corner in np.ndindex(2, 2, 2):
            val = values[idx[0] + corner[0], idx[1] + corner[1], idx[2] + corner[2]]
            ws = [wi if ci else 1 - wi for wi, ci in zip(w, corner)]
            V += ws[0] * ws[1] * ws[2] * val
            for j in range(3):
                others = np.prod([ws[k] for k in range(3) if k != j])
                dq[j] += others * (inv[j] if corner[j] else -inv[j]) * val
        return V, dq[1:].T, dq[0]
    return flow


def path_np(t0, dt, cx, cy):
    def flow(t, x, y):
        i = int(np.clip(np.floor((t - t0) / dt), 0, len(cx) - 2))
        w = (t - t0) / dt - i
        V = np.array([cx[i] * (1 - w) + cx[i + 1] * w, cy[i] * (1 - w) + cy[i + 1] * w])
        return V, np.zeros((2, 2)), np.array([cx[i + 1] - cx[i], cy[i + 1] - cy[i]]) / dt
    return flow


def cases():
    """(name, package current, numpy flow, where the random states lie)."""
    tide = dict(period=300.0, major=0.4, minor=0.1, phase=0.3, direction=0.7)
    shear = dict(speed=0.2, direction=-0.4, shear=0.03, origin=(1.0, -2.0, 0.0))
    gt, gn, ge = np.array([0.0, 40.0, 90.0]), np.array([-30.0, -5.0, 10.0, 30.0]), np.array([-25.0, 0.0, 20.0, 35.0])
    gv = RNG.normal(scale=0.3, size=(3, 4, 4, 2))
    pt = dict(t0=0.0, dt=20.0, cx=np.array([0.1, 0.5, -0.2, 0.3]), cy=np.array([0.0, -0.3, 0.2, 0.4]))
    return [
        ("tide", C.TidalCurrent(**tide), tide_np(**tide)),
        ("shear", C.ShearCurrent(**shear), shear_np(shear["speed"], shear["direction"], shear["shear"],
                                                   np.array(shear["origin"][:2]))),
        ("lamb-oseen", C.Vortex(centre=(3.0, -1.0), circulation=4.0, core=5.0),
         vortex_np(np.array([3.0, -1.0]), 4.0, 5.0, "lamb-oseen")),
        ("rankine", C.Vortex(centre=(3.0, -1.0), circulation=40.0, core=15.0, kind="rankine"),
         vortex_np(np.array([3.0, -1.0]), 40.0, 15.0, "rankine")),
        ("gridded", C.GriddedCurrent(north=jnp.asarray(gn), east=jnp.asarray(ge), depth=None, time=jnp.asarray(gt),
                                     values=jnp.asarray(gv), dry=None), grid_np(gt, gn, ge, gv)),
        ("path", rj.CurrentPath(t0=0.0, dt=20.0, cx=jnp.asarray(pt["cx"]), cy=jnp.asarray(pt["cy"]), eq2=True),
         path_np(**pt)),
    ]


def random_states(n):
    """Random full states inside every case's field (and its grid), and times within it."""
    y = np.stack([RNG.uniform(0.5, 2.0, n), RNG.normal(0, 0.3, n), RNG.normal(0, 0.3, n),
                  RNG.uniform(-20, 20, n), RNG.uniform(-20, 20, n), RNG.uniform(-np.pi, np.pi, n)], axis=-1)
    return y, RNG.uniform(1.0, 59.0, n)


@pytest.fixture(scope="module")
def buoyant_model():
    """The CFD vehicle with its centre of gravity 2 cm ahead of the origin, displacing
    Table 1's volume: every one of the current's terms is non-zero."""
    vehicle = eqx.tree_at(lambda v: v.hull.xg, VEHICLE, jnp.asarray(0.02))
    model = rj.compile_model(vehicle, THRUST)
    return vehicle, eqx.tree_at(lambda mo: mo.inertia.displaced, model, jnp.asarray(DISPLACED))


# ------------------------------------------------------------------------- steady uniform: today's results


def todays_rates(model, t, y, current):
    """Today's field, copied: Eq. 11 and the kinematics with the uniform current's velocity."""
    comps = tuple(y[..., i] for i in range(y.shape[-1]))
    u, v, r = comps[0], comps[1], comps[2]
    d = eq11_components(u, v, r, model.coefficients, model.thrust, None, model.stall)
    if len(comps) == 3:
        return jnp.stack(d, axis=-1)
    c, s = jnp.cos(comps[5]), jnp.sin(comps[5])
    cx, cy = current.velocity_at(t)
    return jnp.stack(d + (u * c - v * s + cx, u * s + v * c + cy, r), axis=-1)


def test_steady_uniform_current_and_calm_water_are_todays_program_and_results():
    model = rj.compile_model(VEHICLE, THRUST)
    current = rj.Current.from_degrees(0.4, 30.0)
    assert not current.eq2_terms and not CalmWater().eq2_terms
    assert not rj.CurrentPath(t0=0.0, dt=1.0, cx=jnp.zeros(3), cy=jnp.zeros(3)).eq2_terms
    for cur in (current, CalmWater()):
        for n in (3, 6):
            y = jnp.asarray(RNG.normal(size=n))
            new = jax.make_jaxpr(lambda t, y, cur=cur: vector_field(t, y, (model, cur, None)))(0.5, y)
            old = jax.make_jaxpr(lambda t, y, cur=cur: todays_rates(model, t, y, cur))(0.5, y)
            assert str(new) == str(old)
    # and the same arrays: simulate against a solve of today's field, same controller
    y0 = jnp.asarray([[1.4, 0.05, 0.1, 0.0, 0.0, 0.2], [1.0, -0.1, 0.3, 5.0, -2.0, -1.0]])
    ts = jnp.linspace(0.0, 8.0, 9)
    run = rj.simulate(VEHICLE, THRUST, y0, ts, current=current)

    @jax.jit
    def reference(y0):
        def one(y):
            sol = diffrax.diffeqsolve(
                diffrax.ODETerm(lambda t, y, a: todays_rates(model, t, y, current)), diffrax.Tsit5(), t0=ts[0],
                t1=ts[-1], dt0=None, y0=y, saveat=diffrax.SaveAt(ts=ts),
                stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-10), max_steps=100_000, throw=False)
            return sol.ys
        return jax.vmap(one)(y0)

    ref = np.asarray(reference(y0))
    assert np.all(np.asarray(run.status) == 0)
    assert np.array_equal(np.asarray(run.ys), ref)


def test_phase_portrait_in_a_steady_uniform_current_is_calm_waters_bitwise():
    """The relative dynamics do not feel a steady uniform current: simulate_final's final
    relative states in one equal the portrait's (calm water), array for array."""
    initial = RNG.normal(size=(16, 3)) * [0.5, 0.3, 0.3] + [1.0, 0.0, 0.0]
    portrait = rj.phase_portrait(VEHICLE, THRUST, initial, t1=20.0, tails=False, chunk=16)
    final, status = rj.simulate_final(VEHICLE, THRUST, initial, 20.0, current=rj.Current.from_degrees(0.5, 120.0))
    assert np.all(status == portrait.status)
    assert np.array_equal(final, portrait.final)


# ------------------------------------------------------------------------- the terms against numpy


def test_the_field_with_eq2_terms_against_numpy(buoyant_model):
    vehicle, model = buoyant_model
    p = numbers(vehicle, DISPLACED)
    y, t = random_states(12)
    field = jax.jit(lambda t, y, cur: jnp.stack(rates_components(model, t, tuple(y.T), cur), axis=-1))
    still = lambda *_: (np.zeros(2), np.zeros((2, 2)), np.zeros(2))  # noqa: E731
    calm_np = np.stack([rates_np(p, THRUST, 0.0, yi, still) for yi in y])
    calm = np.asarray(field(jnp.asarray(t), jnp.asarray(y), CalmWater()))
    for name, current, flow in cases():
        assert current.eq2_terms, name
        got = np.asarray(field(jnp.asarray(t), jnp.asarray(y), current))
        want = np.stack([rates_np(p, THRUST, ti, yi, flow) for ti, yi in zip(t, y)])
        # the whole field, and the current's own terms (the difference from calm water's
        # dynamics), each to rounding of its own size
        scale = np.max(np.abs(want), axis=0)
        err = np.max(np.abs(got - want), axis=0) / scale
        assert np.all(err < 1e-12), (name, err)
        terms, want_terms = got[:, :3] - calm[:, :3], want[:, :3] - calm_np[:, :3]
        size = np.max(np.abs(want_terms))
        assert size > 1e-4, name  # the terms are there
        # the difference of two fields carries their rounding (of the field's size) too
        assert np.max(np.abs(terms - want_terms)) < 1e-12 * size + 1e-14 * np.max(scale[:3]), name


# ------------------------------------------------------------------------- a passive, neutrally buoyant body


def passive_model():
    """The CFD vehicle without thrust; compile_model's m_F = m (neutrally buoyant), xg = 0."""
    model = rj.compile_model(VEHICLE, THRUST)
    assert float(model.inertia.displaced) == float(model.inertia.m) and float(model.inertia.mxg) == 0.0
    return eqx.tree_at(lambda mo: mo.thrust, model, jnp.asarray(0.0))


def integrate(model, y0, ts, current):
    ys, status = integrate_trajectories(model, jnp.asarray(y0), jnp.asarray(ts), current, None, diffrax.Tsit5(),
                                        RTOL, ATOL, 100_000, None)
    assert np.all(np.asarray(status) == 0)
    return np.asarray(ys)


def reference(p, thrust, y0, ts, flow, **variant):
    """scipy's DOP853 on the numpy equations, stepping onto every save time (its dense
    output between steps is less accurate than its steps)."""
    out = [np.asarray(y0, float)]
    for ta, tb in zip(ts[:-1], ts[1:]):
        sol = solve_ivp(lambda t, y: rates_np(p, thrust, t, y, flow, **variant), (ta, tb), out[-1], method="DOP853",
                        rtol=REF_RTOL, atol=REF_ATOL)
        assert sol.success
        out.append(sol.y[:, -1])
    return np.stack(out)


def test_a_neutral_body_stays_with_accelerating_water_only_with_the_froude_krylov_term():
    tide = dict(period=60.0, major=0.5, minor=0.2, phase=0.4, direction=1.1)
    current = C.TidalCurrent(**tide)
    ts = np.linspace(0.0, 30.0, 31)
    y0 = np.array([0.0, 0.0, 0.0, 2.0, -1.0, 0.3])
    ys = integrate(passive_model(), y0[None], ts, current)[0]
    assert np.all(ys[:, :3] == 0.0)  # exactly at rest relative to the water
    assert np.all(ys[:, 5] == y0[5])
    dx, dy = current.displacement(0.0, ts)
    np.testing.assert_allclose(ys[:, 3:5], y0[3:5] + np.stack([dx, dy], axis=-1), rtol=0, atol=1e-9)
    # without M nu_c' + C(nu) nu_c (the vehicle's inertia alone) it lags the water
    p = numbers(VEHICLE)
    lag = reference(p, 0.0, y0, ts, tide_np(**tide), fk=False)
    assert np.max(np.abs(lag[:, :2])) > 0.05
    # a CurrentPath with the opt-in: the same, exactly at rest
    path = rj.CurrentPath(t0=0.0, dt=10.0, cx=jnp.asarray([0.0, 0.3, 0.1, -0.2]), cy=jnp.asarray([0.1, 0.0, 0.4, 0.2]),
                          eq2=True)
    d = rates_components(passive_model(), 12.0, tuple(jnp.asarray(y0)), path)
    assert all(float(x) == 0.0 for x in d[:3])


def test_solid_body_rotation_carries_a_neutral_body_round_without_turning_it():
    core, omega = 10.0, 0.05
    vortex = C.Vortex(centre=(1.0, 2.0), circulation=2 * np.pi * core**2 * omega, core=core, kind="rankine")
    ts = np.linspace(0.0, 60.0, 13)
    y0 = np.array([0.0, 0.0, 0.0, 5.0, 2.0, 0.7])  # 4 m from the centre, inside the core
    ys = integrate(passive_model(), y0[None], ts, vortex)[0]
    assert np.all(ys[:, :3] == 0.0) and np.all(ys[:, 5] == y0[5])
    ang = omega * ts  # clockwise seen from above: from north towards east
    want = np.stack([1.0 + 4.0 * np.cos(ang), 2.0 + 4.0 * np.sin(ang)], axis=-1)
    np.testing.assert_allclose(ys[:, 3:5], want, rtol=0, atol=1e-8)


# ------------------------------------------------------------------------- trajectories and gradients


def turning_state():
    """The stable turn to starboard (a stable focus): the currents perturb it, and the
    perturbations decay, so the comparison measures the integration, not chaos."""
    model = rj.compile_model(VEHICLE, THRUST)
    eq = [e for e in rj.find_equilibria(model) if e.state[2] > 0 and e.kind == "stable focus"]
    return np.asarray(eq[0].state)


@pytest.mark.parametrize("which", ["vortex", "tide"])
def test_trajectories_against_scipy(which):
    p = numbers(VEHICLE)
    if which == "vortex":
        current, flow = C.Vortex(centre=(2.0, 1.0), circulation=3.0, core=3.0), \
            vortex_np(np.array([2.0, 1.0]), 3.0, 3.0, "lamb-oseen")
    else:
        tide = dict(period=45.0, major=0.4, minor=0.15, phase=1.0, direction=-0.5)
        current, flow = C.TidalCurrent(**tide), tide_np(**tide)
    y0 = np.concatenate([turning_state(), [0.0, 0.0, 0.0]])
    ts = np.linspace(0.0, 30.0, 16)
    run = rj.simulate(VEHICLE, THRUST, y0, ts, current=current, rtol=RTOL, atol=ATOL)
    assert int(run.status) == 0
    ref = reference(p, THRUST, y0, ts, flow)
    assert np.max(np.abs(np.asarray(run.ys) - ref)) < 1e-8
    # the batch methods (the lanes kernel, simulate_final's default, and the vmapped
    # diffrax solve) integrate the same field
    for method in (rj.Lanes(rtol=RTOL, atol=ATOL), rj.Vmap(rtol=RTOL, atol=ATOL)):
        final, status = rj.simulate_final(VEHICLE, THRUST, y0[None], ts[-1], current=current, method=method)
        assert status[0] == 0 and np.max(np.abs(final[0] - ref[-1])) < 1e-8, type(method).__name__


def test_gradients_with_respect_to_a_tidal_amplitude_and_a_vortex_strength():
    ts = np.array([0.0, 6.0])
    y0 = np.concatenate([turning_state(), [0.0, 0.0, 0.0]])
    tol = 1e-10

    def final_position(params):
        major, circulation = params[0], params[1]
        current = C.TidalCurrent(period=40.0, major=major, minor=0.1, phase=0.2, direction=0.3) + \
            C.Vortex(centre=(1.5, 1.0), circulation=circulation, core=2.5)
        return rj.simulate(VEHICLE, THRUST, y0, ts, current=current, rtol=tol, atol=tol).ys[-1, 3:5]

    central_differences_agree(final_position, jnp.asarray([0.3, 2.0]))


def central_differences_agree(final_position, x, h=1e-3):
    """The Jacobian of `final_position` at `x` by reverse-mode AD through the solve equals
    central differences of step `h`, column by column (each column nonzero)."""
    jac = np.asarray(jax.jacrev(final_position)(x))
    for j in range(x.shape[0]):
        e = np.zeros(x.shape[0])
        e[j] = h
        fd = (np.asarray(final_position(x + e)) - np.asarray(final_position(x - e))) / (2 * h)
        assert np.max(np.abs(fd)) > 1e-2
        # central differences: truncation ~h^2 times the third derivative, and the adaptive
        # solves' error ~tol |x| / h (a few metres: ~1e-8), far below 1e-4 of the derivative
        np.testing.assert_allclose(jac[:, j], fd, rtol=1e-4, atol=1e-6 * np.max(np.abs(fd)))


def test_gradient_with_respect_to_a_gridded_fields_values():
    """A steady 4 x 4 grid: a scale of all its values and one node's east value, at rtol =
    atol = 1e-10. The path stays in one cell, the one whose corner it starts on: across a
    cell's side the field's gradient jumps, which the adaptive steps do not step onto."""
    axis = jnp.asarray([-20.0, 0.0, 20.0, 40.0])
    base = jnp.asarray(np.random.default_rng(5).uniform(-0.2, 0.2, size=(4, 4, 2)))
    y0 = np.array([float(rj.forward_speed(VEHICLE, THRUST)), 0.0, 0.02, 0.0, 0.0, 0.3])
    ts = np.array([0.0, 8.0])
    tol = 1e-10

    def final_position(params):
        values = base * (1.0 + params[0]) + jnp.zeros_like(base).at[1, 1, 1].set(params[1])
        grid = C.GriddedCurrent(north=axis, east=axis, depth=None, time=None, values=values, dry=None)
        return rj.simulate(VEHICLE, THRUST, y0, ts, current=grid, rtol=tol, atol=tol).ys[-1, 3:5]

    end = np.asarray(final_position(jnp.zeros(2)))
    assert np.all((end > 0.0) & (end < 20.0))  # it ends inside the cell [0, 20] x [0, 20] too
    central_differences_agree(final_position, jnp.asarray([0.0, 0.0]))
