"""Currents in time and space (remus_jax.currents, docs/currents.md): each field against an
independent numpy writing at random points, gradients and time derivatives against central
differences, the tidal periods, the vortex's profile and zero divergence, the gridded
interpolation against exact multilinear fields and scipy, the lon/lat projection, the edge
rule, bad datasets, and vmap/grad over positions and grid values. Today's currents answer
the new interface with their old numbers, bit for bit, and what still refuses the new
currents names the argument (the dynamics with them: tests/test_current_dynamics.py)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr
from scipy.integrate import quad
from scipy.interpolate import RegularGridInterpolator

import remus_jax as rj
from remus_jax import currents as C

RNG = np.random.default_rng(24)
# Central differences of a smooth field with step h: truncation h^2 |f'''| / 6 plus rounding
# eps |f| / h; with h = 1e-4 of the length scale both are below 1e-8 relative.
FD_RTOL = 1e-7


def central(f, x, h):
    """Central differences of f (numpy, vector out) at x in each component: (out, in)."""
    x = np.asarray(x, float)
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


# ------------------------------------------------------------------------------------- today's currents


def test_todays_currents_answer_the_new_interface_bitwise():
    c = rj.Current.from_degrees(0.7, 33.0)
    pos = RNG.normal(size=(5, 2)) * 100
    v = np.asarray(c.earth_velocity(3.0, pos))
    cx, cy = c.velocity_at(3.0)
    assert np.array_equal(v, np.broadcast_to(np.array([cx, cy]), (5, 2)))
    v3 = np.asarray(c.earth_velocity(3.0, np.zeros((4, 3))))
    assert np.array_equal(v3[:, :2], np.broadcast_to(np.array([cx, cy]), (4, 2))) and np.all(v3[:, 2] == 0)
    assert c.uniform and c.steady and np.all(np.asarray(c.gradient(0.0, pos)) == 0)
    assert np.all(np.asarray(c.time_derivative(0.0, pos)) == 0)
    path = rj.CurrentPath(t0=0.0, dt=2.0, cx=jnp.array([0.1, 0.4, -0.2]), cy=jnp.array([0.0, 0.3, 0.1]))
    ts = np.array([0.5, 2.5, 3.9])
    vp = np.asarray(path.earth_velocity(ts, np.zeros((3, 2))))
    px, py = path.velocity_at(ts)
    assert np.array_equal(vp, np.stack([px, py], axis=-1))
    assert path.uniform and not path.steady
    # the time derivative (AD) is the slope of the interval
    np.testing.assert_allclose(path.time_derivative(ts, np.zeros((3, 2))), [[0.15, 0.15], [-0.3, -0.1], [-0.3, -0.1]],
                               rtol=1e-14)
    calm = rj.CalmWater()
    assert calm.steady and np.all(np.asarray(calm.earth_velocity(0.0, pos)) == 0)


def test_what_still_refuses_the_currents_of_remus_jax_currents():
    """The vector field takes them in the full state (tests/test_current_dynamics.py);
    the 3-state system, the linear tails, the functions without a position, the closed
    loop, `analyse` and the 6-DOF model refuse them, each naming the argument."""
    vehicle = rj.preset("cfd")
    vx = C.Vortex(centre=(0.0, 0.0), circulation=1.0, core=1.0)
    tide = C.TidalCurrent.from_constituents({"M2": {"major": 0.3}})
    for cur in (vx, tide, rj.CurrentPath(t0=0.0, dt=1.0, cx=jnp.zeros(3), cy=jnp.zeros(3), eq2=True)):
        with pytest.raises(rj.ParameterError, match="6 components") as err:
            rj.simulate(vehicle, 30.0, [1.5, 0, 0], np.array([0.0, 1.0]), current=cur)
        assert err.value.field == "current" and err.value.value == type(cur).__name__
    with pytest.raises(rj.ParameterError, match="6 components") as err:
        rj.simulate_final(vehicle, 30.0, np.array([[1.5, 0.0, 0.0]]), 10.0, current=vx)
    assert err.value.field == "current"
    with pytest.raises(rj.ParameterError, match="tails") as err:
        rj.simulate_final(vehicle, 30.0, np.array([[1.5, 0.0, 0.0]]), 10.0, current=tide,
                          tails=rj.linear_tails(vehicle, 30.0, rj.find_equilibria(rj.compile_model(vehicle, 30.0)),
                                                rtol=1e-8, atol=1e-10))
    assert err.value.field == "tails"
    plain = rj.CurrentPath(t0=0.0, dt=1.0, cx=jnp.zeros(3), cy=jnp.zeros(3))
    with pytest.raises(rj.ParameterError, match="eq2=True") as err:
        rj.simulate(vehicle, 30.0, [1.5, 0, 0, 0, 0, 0], np.array([0.0, 1.0]), current=plain + vx)
    assert err.value.field == "current"
    with pytest.raises(rj.ParameterError, match="velocity_at"):
        rj.kinematics(np.array([1.5, 0.0, 0.0]), 0.0, vx)
    for cur in (vx, tide):
        with pytest.raises(rj.ParameterError) as err:
            rj.analyse(vehicle, 30.0, current=cur)
        assert err.value.field == "current"
    from remus_jax import sixdof

    with pytest.raises(rj.ParameterError) as err:
        sixdof.simulate6(rj.preset("cfd", dof=6), 30.0, current=vx)
    assert err.value.field == "current"
    with pytest.raises(rj.ParameterError, match="velocity_at"):
        C.Vortex(centre=(0.0, 0.0), circulation=1.0, core=1.0).velocity_at(0.0)


# ------------------------------------------------------------------------------------- tides


def tide_numpy(t, period, major, minor, phase, direction, mean):
    """Each constituent's ellipse as a rotation of (a cos phi, -b sin phi) by the major
    axis's direction (a second writing of docs/currents.md, "Tidal current")."""
    out = np.array(mean, float)
    for T, a, b, g, th in zip(period, major, minor, phase, direction):
        phi = 2 * np.pi * t / T - g
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        out = out + rot @ np.array([a * np.cos(phi), -b * np.sin(phi)])
    return out


def test_tide_against_numpy_with_derivative_and_displacement():
    names = ["M2", "S2", "N2", "K1", "O1"]
    spec = {n: {"major": RNG.uniform(0.1, 0.6), "minor": RNG.uniform(-0.1, 0.1), "phase": RNG.uniform(0, 6),
                "direction": RNG.uniform(-3, 3)} for n in names}
    mean = rj.Current.from_degrees(0.12, 70.0)
    tide = C.TidalCurrent.from_constituents(spec, mean=mean)
    args = ([C.TIDAL_PERIODS[n] for n in names], *([spec[n][f] for n in names] for f in ("major", "minor", "phase",
                                                                                          "direction")))
    m = np.array(mean.velocity_at(None))
    ts = RNG.uniform(0, 3e5, 7)
    pos = RNG.normal(size=(7, 3)) * 500
    got = np.asarray(tide.earth_velocity(ts, pos))
    want = np.stack([tide_numpy(t, *args, m) for t in ts])
    np.testing.assert_allclose(got[:, :2], want, rtol=1e-13, atol=1e-15)
    assert np.all(got[:, 2] == 0) and tide.uniform and not tide.steady
    # time derivative against central differences of the numpy writing (h = 1 s of a 12 h period)
    dt = np.asarray(tide.time_derivative(ts, pos))[:, :2]
    fd = np.stack([central(lambda s: tide_numpy(s[0], *args, m), [t], 1.0)[:, 0] for t in ts])
    np.testing.assert_allclose(dt, fd, rtol=FD_RTOL, atol=1e-13)
    # AD of the velocity agrees with the exact derivative
    ad = jax.vmap(jax.jacfwd(lambda s, p: tide.earth_velocity(s, p)))(jnp.asarray(ts), jnp.asarray(pos))
    np.testing.assert_allclose(ad, tide.time_derivative(ts, pos), rtol=1e-12, atol=1e-16)
    # the displacement is the integral of the velocity
    for ta, tb in [(0.0, 5000.0), (1234.0, 98765.0)]:
        dx, dy = tide.displacement(ta, tb)
        for got_k, k in ((dx, 0), (dy, 1)):
            ref = quad(lambda s: tide_numpy(s, *args, m)[k], ta, tb, limit=400, epsabs=1e-12, epsrel=1e-13)[0]
            np.testing.assert_allclose(got_k, ref, rtol=1e-10, atol=1e-9)


def test_tidal_periods_and_ellipse():
    # the standard periods (hours): M2 12.4206012, S2 12, N2 12.65834751, K1 23.93447213, O1 25.81934171
    hours = {"M2": 12.4206012, "S2": 12.0, "N2": 12.65834751, "K1": 23.93447213, "O1": 25.81934171}
    for name, h in hours.items():
        assert C.TIDAL_PERIODS[name] == pytest.approx(h * 3600.0, rel=1e-15)
        tide = C.TidalCurrent.from_constituents({name: {"major": 0.5, "minor": 0.2, "phase": 0.4}})
        ts = RNG.uniform(0, 1e5, 5)
        later, now = tide.earth_velocity(ts + h * 3600.0, np.zeros(2)), tide.earth_velocity(ts, np.zeros(2))
        np.testing.assert_allclose(later, now, rtol=1e-9, atol=1e-12)
    # the ellipse: speed a along the major axis at phi = 0, |b| a quarter period later,
    # turning counterclockwise seen from above (north -> west) for b > 0
    th = 0.3
    tide = C.TidalCurrent(period=1000.0, major=0.5, minor=0.2, phase=0.0, direction=th)
    v0, v1 = np.asarray(tide.earth_velocity(0.0, np.zeros(2))), np.asarray(tide.earth_velocity(250.0, np.zeros(2)))
    np.testing.assert_allclose(v0, 0.5 * np.array([np.cos(th), np.sin(th)]), rtol=1e-14)
    np.testing.assert_allclose(v1, 0.2 * np.array([np.cos(th - np.pi / 2), np.sin(th - np.pi / 2)]), atol=1e-14)
    # a period by a number works as a named one
    a = C.TidalCurrent.from_constituents({"M2": {"major": 0.3}})
    b = C.TidalCurrent.from_constituents({12.4206012 * 3600.0: {"major": 0.3}})
    assert np.array_equal(np.asarray(a.earth_velocity(77.0, np.zeros(2))),
                          np.asarray(b.earth_velocity(77.0, np.zeros(2))))


def test_tide_bad_input():
    with pytest.raises(rj.ParameterError, match="unknown constituent"):
        C.TidalCurrent.from_constituents({"M3": {"major": 0.3}})
    with pytest.raises(rj.ParameterError) as err:
        C.TidalCurrent(period=1000.0, major=0.3, minor=0.5)
    assert err.value.field == "tide.minor"
    with pytest.raises(rj.ParameterError) as err:
        C.TidalCurrent(period=-1.0, major=0.3)
    assert err.value.field == "tide.period"
    with pytest.raises(rj.ParameterError, match="major"):
        C.TidalCurrent.from_constituents({"M2": {"minor": 0.1}})


# ------------------------------------------------------------------------------------- shear


def shear_numpy(x, U, beta, s, sz, origin):
    x = np.asarray(x, float)
    n = -(x[0] - origin[0]) * np.sin(beta) + (x[1] - origin[1]) * np.cos(beta)
    speed = U + s * n + (sz * (x[2] - origin[2]) if x.size == 3 else 0.0)
    out = [speed * np.cos(beta), speed * np.sin(beta)]
    return np.array(out + ([0.0] if x.size == 3 else []))


def test_shear_against_numpy_and_its_gradient():
    U, beta, s, sz, origin = 0.4, 0.9, 2e-3, -5e-3, (10.0, -20.0, 5.0)
    cur = C.ShearCurrent(speed=U, direction=beta, shear=s, vertical_shear=sz, origin=origin)
    assert not cur.uniform and cur.steady
    for k in (2, 3):
        pos = RNG.normal(size=(6, k)) * 100
        got = np.asarray(cur.earth_velocity(1.0, pos))
        want = np.stack([shear_numpy(p, U, beta, s, sz, origin) for p in pos])
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-16)
        g = np.asarray(cur.gradient(1.0, pos))
        fd = np.stack([central(lambda x: shear_numpy(x, U, beta, s, sz, origin), p, 1e-2) for p in pos])
        np.testing.assert_allclose(g, fd, rtol=FD_RTOL, atol=1e-12)
        ad = jax.vmap(jax.jacfwd(lambda p: cur.earth_velocity(1.0, p)))(jnp.asarray(pos))
        np.testing.assert_allclose(ad, g, rtol=1e-14, atol=1e-18)
        assert np.all(np.abs(np.trace(g, axis1=-2, axis2=-1)) < 1e-18)  # divergence-free
    # the speed is U on the line through the origin along the flow
    along = np.array(origin[:2]) + 50.0 * np.array([np.cos(beta), np.sin(beta)])
    assert np.linalg.norm(cur.earth_velocity(0.0, along)) == pytest.approx(U, rel=1e-14)


# ------------------------------------------------------------------------------------- vortex


@pytest.mark.parametrize("kind", ["lamb-oseen", "rankine"])
def test_vortex_profile_sense_divergence_and_gradient(kind):
    gamma, core, centre = 8.0, 15.0, np.array([30.0, -40.0])
    vx = C.Vortex(centre=centre, circulation=gamma, core=core, kind=kind)
    r = np.concatenate([RNG.uniform(0.1, 3 * core, 20), [core]])
    ang = RNG.uniform(0, 2 * np.pi, r.size)
    d = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=-1)
    v = np.asarray(vx.earth_velocity(0.0, centre + d))
    if kind == "lamb-oseen":
        vt = gamma / (2 * np.pi * r) * (1 - np.exp(-(r**2) / core**2))
    else:
        vt = np.where(r <= core, gamma * r / (2 * np.pi * core**2), gamma / (2 * np.pi * r))
    # tangential: perpendicular to the radius, turning from north towards east for Gamma > 0
    tangent = np.stack([-np.sin(ang), np.cos(ang)], axis=-1)
    np.testing.assert_allclose(v, vt[:, None] * tangent, rtol=1e-13, atol=1e-16)
    # the circulation around a circle far outside the core (trapezoid rule: spectral for a periodic integrand)
    big = 10 * core
    th = np.linspace(0, 2 * np.pi, 257)[:-1]
    pts = centre + big * np.stack([np.cos(th), np.sin(th)], axis=-1)
    vel = np.asarray(vx.earth_velocity(0.0, pts))
    circ = np.mean(np.sum(vel * np.stack([-np.sin(th), np.cos(th)], axis=-1), axis=-1)) * 2 * np.pi * big
    expected = gamma * (1 - np.exp(-100.0)) if kind == "lamb-oseen" else gamma
    assert circ == pytest.approx(expected, rel=1e-12)
    # away from the Rankine core's edge the field is smooth: gradient by AD against
    # central differences, zero divergence, rigid rotation at the centre
    ok = np.abs(r - core) > 0.05 * core
    g = np.asarray(vx.gradient(0.0, centre + d[ok]))
    fd = np.stack([central(lambda x: np.asarray(vx.earth_velocity(0.0, x)), centre + p, 1e-3) for p in d[ok]])
    np.testing.assert_allclose(g, fd, rtol=1e-6, atol=1e-10)
    assert np.all(np.abs(np.trace(g, axis1=-2, axis2=-1)) < 1e-15)
    om = gamma / (2 * np.pi * core**2)
    np.testing.assert_allclose(vx.gradient(0.0, centre), [[0.0, -om], [om, 0.0]], atol=1e-17)
    assert np.all(np.isfinite(np.asarray(jax.grad(lambda p: vx.earth_velocity(0.0, p)[1])(jnp.asarray(centre)))))


def test_vortex_bad_input():
    with pytest.raises(rj.ParameterError) as err:
        C.Vortex(centre=(0.0, 0.0), circulation=1.0, core=0.0)
    assert err.value.field == "vortex.core"
    with pytest.raises(rj.ParameterError) as err:
        C.Vortex(centre=(0.0, 0.0), circulation=1.0, core=1.0, kind="burgers")
    assert err.value.field == "vortex.kind"


# ------------------------------------------------------------------------------------- sums


def test_sum_of_currents():
    tide = C.TidalCurrent.from_constituents({"M2": {"major": 0.4, "minor": 0.05, "direction": 0.2}})
    vx = C.Vortex(centre=(5.0, 5.0), circulation=3.0, core=4.0)
    sh = C.ShearCurrent(speed=0.1, direction=1.0, shear=1e-3)
    total = tide + vx + sh
    assert isinstance(total, C.SumCurrent) and len(total.terms) == 3
    assert not total.uniform and not total.steady
    assert (tide + rj.Current.from_degrees(0.1, 0.0)).uniform
    pos = RNG.normal(size=(4, 2)) * 10
    ts = RNG.uniform(0, 1e4, 4)
    for method in ("earth_velocity", "gradient", "time_derivative"):
        got = np.asarray(getattr(total, method)(ts, pos))
        want = sum(np.asarray(getattr(c, method)(ts, pos)) for c in (tide, vx, sh))
        np.testing.assert_allclose(got, want, rtol=1e-15, atol=1e-18)
    with pytest.raises(rj.ParameterError):
        total.displacement(0.0, 1.0)
    uniform = tide + rj.Current.from_degrees(0.1, 30.0)
    dx, _ = uniform.displacement(0.0, 100.0)
    tx, _ = tide.displacement(0.0, 100.0)
    assert float(dx) == pytest.approx(float(tx) + 100 * 0.1 * np.cos(np.deg2rad(30.0)), rel=1e-14)


# ------------------------------------------------------------------------------------- gridded fields


def grid_dataset(xs, ys, u, v, *, w=None, depth=None, time=None, units="m/s", xy=("x", "y")):
    dims = tuple(d for d, c in (("time", time), ("depth", depth)) if c is not None) + (xy[1], xy[0])
    coords = {xy[0]: (xy[0], xs, {"units": "m" if xy[0] == "x" else "degrees_east"}),
              xy[1]: (xy[1], ys, {"units": "m" if xy[1] == "y" else "degrees_north"})}
    if depth is not None:
        coords["depth"] = ("depth", depth, {"units": "m", "positive": "down"})
    if time is not None:
        coords["time"] = ("time", time, {"units": "s"})
    data = {"u": (dims, u, {"units": units}), "v": (dims, v, {"units": units})}
    if w is not None:
        data["w"] = (dims, w, {"units": units})
    return xr.Dataset(data, coords=coords)


def uneven(lo, hi, n):
    return np.sort(np.concatenate([[lo, hi], RNG.uniform(lo, hi, n - 2)]))


def test_gridded_reproduces_a_multilinear_field_exactly():
    """A field linear in each coordinate separately is interpolated exactly on any grid."""
    ts, zs, ns, es = uneven(0, 3600, 4), uneven(0, 50, 3), uneven(-500, 500, 5), uneven(0, 800, 6)

    def field(t, z, n, e):
        return ((1 + 1e-4 * t) * (2 - 0.01 * z) * (0.3 + 1e-3 * n) * (1 + 2e-3 * e) + 0.2 * t / 3600 * n / 500
                - 0.1 * z / 50 + 0.05)

    T, Z, N, E = np.meshgrid(ts, zs, ns, es, indexing="ij")
    u_east, v_north, w_up = field(T, Z, N, E), 0.5 * field(T, Z, E, N), 0.01 * field(Z, T, N, E)
    ds = grid_dataset(es, ns, u_east, v_north, w=w_up, depth=zs, time=ts)
    g = C.GriddedCurrent.from_dataset(ds)
    assert not g.steady and not g.uniform and g.dry is None
    k = 9
    q = np.stack([RNG.uniform(-500, 500, k), RNG.uniform(0, 800, k), RNG.uniform(0, 50, k)], axis=-1)
    tq = RNG.uniform(0, 3600, k)
    got = np.asarray(g.earth_velocity(tq, q))
    want = np.stack([0.5 * field(tq, q[:, 2], q[:, 1], q[:, 0]), field(tq, q[:, 2], q[:, 0], q[:, 1]),
                     -0.01 * field(q[:, 2], tq, q[:, 0], q[:, 1])], axis=-1)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-16)
    assert np.all(np.asarray(g.inside(tq, q)))
    # its gradient and time derivative (AD) against central differences of the exact field
    n0 = q[0]
    fd = central(lambda x: np.array([0.5 * field(tq[0], x[2], x[1], x[0]), field(tq[0], x[2], x[0], x[1]),
                                     -0.01 * field(x[2], tq[0], x[0], x[1])]), n0, 1e-3)
    np.testing.assert_allclose(g.gradient(tq[0], n0), fd, rtol=FD_RTOL, atol=1e-12)
    fdt = central(lambda s: np.array([0.5 * field(s[0], n0[2], n0[1], n0[0]), field(s[0], n0[2], n0[0], n0[1]),
                                      -0.01 * field(n0[2], s[0], n0[0], n0[1])]), [tq[0]], 1e-2)[:, 0]
    np.testing.assert_allclose(g.time_derivative(tq[0], n0), fdt, rtol=FD_RTOL, atol=1e-13)


def test_gridded_agrees_with_scipy_on_a_random_grid():
    ns, es, zs = uneven(0, 1000, 7), uneven(-300, 300, 5), uneven(0, 30, 4)
    vals = RNG.normal(size=(zs.size, ns.size, es.size, 2)) * 0.3
    g = C.GriddedCurrent(north=jnp.asarray(ns), east=jnp.asarray(es), depth=jnp.asarray(zs), time=None,
                         values=jnp.asarray(vals), dry=None)
    q = np.stack([RNG.uniform(0, 1000, 20), RNG.uniform(-300, 300, 20), RNG.uniform(0, 30, 20)], axis=-1)
    q[0] = [ns[2], es[1], zs[3]]  # a node
    got = np.asarray(g.earth_velocity(0.0, q))
    for c in range(2):
        ref = RegularGridInterpolator((zs, ns, es), vals[..., c], method="linear")(q[:, [2, 0, 1]])
        np.testing.assert_allclose(got[:, c], ref, rtol=1e-13, atol=1e-15)
    assert np.all(got[:, 2] == 0)
    # vmap over positions is the batch call; grad over a grid value is its interpolation weight
    one = jax.vmap(lambda p: g.earth_velocity(0.0, p))(jnp.asarray(q))
    np.testing.assert_allclose(one, got, rtol=1e-15, atol=1e-18)
    p = q[5]

    def first(values):
        return eqx_replace(g, values).earth_velocity(0.0, p)[0]

    dv = np.asarray(jax.grad(first)(jnp.asarray(vals)))[..., 0]
    e = np.zeros_like(vals[..., 0])
    weights = np.zeros_like(e)
    for idx in np.ndindex(e.shape):
        e[idx] = 1.0
        weights[idx] = RegularGridInterpolator((zs, ns, es), e, method="linear")(p[[2, 0, 1]])[0]
        e[idx] = 0.0
    np.testing.assert_allclose(dv, weights, rtol=1e-13, atol=1e-15)
    assert np.sum(dv) == pytest.approx(1.0, rel=1e-14)


def eqx_replace(g, values):
    import equinox as eqx

    return eqx.tree_at(lambda m: m.values, g, values)


def test_gridded_edges_refuse_or_clamp():
    ns, es = np.linspace(0, 100, 5), np.linspace(0, 200, 3)
    vals = RNG.normal(size=(5, 3, 2))
    kw = dict(north=jnp.asarray(ns), east=jnp.asarray(es), depth=None, time=None, values=jnp.asarray(vals), dry=None)
    refuse, clamp = C.GriddedCurrent(**kw), C.GriddedCurrent(**kw, edge="clamp")
    q = np.array([[50.0, 100.0], [150.0, 100.0], [-1.0, -1.0], [100.0, 200.0]])
    assert np.array_equal(np.asarray(refuse.inside(0.0, q)), [True, False, False, True])
    v = np.asarray(refuse.earth_velocity(0.0, q))
    assert np.all(np.isnan(v[1:3])) and np.all(np.isfinite(v[[0, 3]]))
    vc = np.asarray(clamp.earth_velocity(0.0, q))
    np.testing.assert_allclose(vc[1], clamp.earth_velocity(0.0, np.array([100.0, 100.0])), rtol=1e-15)
    np.testing.assert_allclose(vc[2], vals[0, 0], rtol=1e-15)
    np.testing.assert_allclose(vc[3], vals[-1, -1], rtol=1e-15)
    assert not bool(clamp.inside(0.0, q[1]))
    with pytest.raises(rj.ParameterError) as err:
        C.GriddedCurrent(**kw, edge="wrap")
    assert err.value.field == "grid.edge"


def test_gridded_land_cells_are_dry():
    ns, es = np.linspace(0, 100, 5), np.linspace(0, 100, 5)
    u = RNG.normal(size=(5, 5))
    v = RNG.normal(size=(5, 5))
    u[4, 4] = np.nan  # land at the corner north 100, east 100
    v[4, 4] = np.nan
    g = C.GriddedCurrent.from_dataset(grid_dataset(es, ns, u, v))
    assert int(np.sum(np.asarray(g.dry))) == 1
    q = np.array([[90.0, 90.0], [10.0, 10.0], [75.0, 100.0]])
    assert np.array_equal(np.asarray(g.wet(0.0, q)), [False, True, True])  # a node next to land, weight 0: wet
    vel = np.asarray(g.earth_velocity(0.0, q))
    assert np.all(np.isnan(vel[0])) and np.all(np.isfinite(vel[1:]))


def test_gridded_conventions_units_and_flips():
    ns, es = np.linspace(0, 100, 3), np.linspace(0, 50, 4)
    u, v = RNG.normal(size=(3, 4)), RNG.normal(size=(3, 4))
    ref = C.GriddedCurrent.from_dataset(grid_dataset(es, ns, u, v))
    q = np.array([[30.0, 20.0], [70.0, 45.0]])
    base = np.asarray(ref.earth_velocity(0.0, q))
    # u is eastward, v northward: the package's (north, east) is (v, u)
    np.testing.assert_allclose(ref.values[..., 0], v, rtol=0)
    np.testing.assert_allclose(ref.values[..., 1], u, rtol=0)
    # cm/s and knots converted
    cms = C.GriddedCurrent.from_dataset(grid_dataset(es, ns, 100 * u, 100 * v, units="cm/s"))
    np.testing.assert_allclose(cms.earth_velocity(0.0, q), base, rtol=1e-14)
    kn = C.GriddedCurrent.from_dataset(grid_dataset(es, ns, u * 3600 / 1852, v * 3600 / 1852, units="knots"))
    np.testing.assert_allclose(kn.earth_velocity(0.0, q), base, rtol=1e-14)
    # decreasing coordinates are reversed: the same field
    flipped = C.GriddedCurrent.from_dataset(grid_dataset(es, ns[::-1], u[::-1], v[::-1]))
    np.testing.assert_allclose(flipped.earth_velocity(0.0, q), base, rtol=1e-15)
    # km coordinates
    km = grid_dataset(es / 1000, ns / 1000, u, v)
    km["x"].attrs["units"] = km["y"].attrs["units"] = "km"
    np.testing.assert_allclose(C.GriddedCurrent.from_dataset(km).earth_velocity(0.0, q), base, rtol=1e-14)
    # w upward is the down component's opposite; z positive up is depth's opposite
    zs = np.array([-20.0, -10.0, 0.0])
    w = RNG.normal(size=(3, 3, 4))
    ds = xr.Dataset({"u": (("z", "y", "x"), np.ones((3, 3, 4)), {"units": "m/s"}),
                     "v": (("z", "y", "x"), np.ones((3, 3, 4)), {"units": "m/s"}),
                     "w": (("z", "y", "x"), w, {"units": "m/s"})},
                    coords={"z": ("z", zs, {"units": "m"}), "x": ("x", es), "y": ("y", ns)})
    g = C.GriddedCurrent.from_dataset(ds)
    np.testing.assert_allclose(g.depth, [0.0, 10.0, 20.0])
    np.testing.assert_allclose(g.earth_velocity(0.0, np.array([ns[1], es[2], 10.0]))[2], -w[1, 1, 2], rtol=1e-15)
    # a datetime time axis: seconds after the first time
    times = np.array(["2026-01-01T00:00", "2026-01-01T01:00"], dtype="datetime64[ns]")
    dst = xr.Dataset({"u": (("time", "y", "x"), np.stack([u, 3 * u]), {"units": "m/s"}),
                      "v": (("time", "y", "x"), np.stack([v, 3 * v]), {"units": "m/s"})},
                     coords={"time": ("time", times), "x": ("x", es), "y": ("y", ns)})
    gt = C.GriddedCurrent.from_dataset(dst)
    np.testing.assert_allclose(gt.time, [0.0, 3600.0])
    np.testing.assert_allclose(gt.earth_velocity(1800.0, q), 2 * base, rtol=1e-14)


def test_lon_lat_projection():
    # the length of a degree on WGS84 at latitude p, by the standard series (to about 0.03 m):
    # latitude 111132.954 - 559.822 cos 2p + 1.175 cos 4p, longitude 111412.84 cos p - 93.5 cos 3p + 0.118 cos 5p
    p = np.deg2rad(45.0)
    xn = C.local_metres(45.5, 0.0, 45.0, 0.0)[0] - C.local_metres(44.5, 0.0, 45.0, 0.0)[0]
    _, ye = C.local_metres(45.0, 1.0, 45.0, 0.0)
    assert xn == pytest.approx(111132.954 - 559.822 * np.cos(2 * p) + 1.175 * np.cos(4 * p), abs=0.01)
    assert ye == pytest.approx(111412.84 * np.cos(p) - 93.5 * np.cos(3 * p) + 0.118 * np.cos(5 * p), abs=0.05)
    _, y180 = C.local_metres(10.0, -179.5, 10.0, 179.5)  # across the antimeridian
    assert y180 > 0
    lats, lons = np.array([50.0, 50.05, 50.1]), np.array([-4.2, -4.1, -4.0, -3.9])
    u, v = RNG.normal(size=(3, 4)), RNG.normal(size=(3, 4))
    ds = grid_dataset(lons, lats, u, v, xy=("lon", "lat"))
    g = C.GriddedCurrent.from_dataset(ds, origin=(50.05, -4.05))
    assert g.origin == (50.05, -4.05)
    xn, _ = C.local_metres(lats, -4.05, 50.05, -4.05)
    _, ye = C.local_metres(50.05, lons, 50.05, -4.05)
    np.testing.assert_allclose(g.north, xn, rtol=1e-15)
    np.testing.assert_allclose(g.east, ye, rtol=1e-15)
    node = np.array([xn[1], ye[2]])
    np.testing.assert_allclose(g.earth_velocity(0.0, node), [v[1, 2], u[1, 2]], rtol=1e-14)


def test_bad_datasets():
    ns, es = np.linspace(0, 100, 3), np.linspace(0, 50, 4)
    u, v = np.ones((3, 4)), np.ones((3, 4))
    with pytest.raises(rj.ParameterError, match="u \\(eastward\\) and v") as err:
        C.GriddedCurrent.from_dataset(grid_dataset(es, ns, u, v).drop_vars("v"))
    assert err.value.field == "dataset"
    ds = grid_dataset(es, ns, u, v)
    ds["u"].attrs["units"] = "furlongs/fortnight"
    with pytest.raises(rj.ParameterError, match="unknown velocity units") as err:
        C.GriddedCurrent.from_dataset(ds)
    assert err.value.field == "u"
    ds = grid_dataset(es, ns, u, v)
    del ds["v"].attrs["units"]
    with pytest.raises(rj.ParameterError, match="has no 'units' attribute, so its velocity units are unknown") as err:
        C.GriddedCurrent.from_dataset(ds)
    assert err.value.field == "v"
    with pytest.raises(rj.ParameterError, match="strictly monotonic") as err:
        C.GriddedCurrent.from_dataset(grid_dataset(np.array([0.0, 20.0, 10.0, 50.0]), ns, u, v))
    assert err.value.field == "x"
    bad = xr.Dataset({"u": (("a", "b"), u, {"units": "m/s"}), "v": (("a", "b"), v, {"units": "m/s"})})
    with pytest.raises(rj.ParameterError, match="dimensions"):
        C.GriddedCurrent.from_dataset(bad)
    with pytest.raises(rj.ParameterError) as err:
        C.GriddedCurrent(north=jnp.asarray(ns), east=jnp.asarray(es), depth=None, time=None,
                         values=jnp.full((3, 4, 2), jnp.nan), dry=None)
    assert err.value.field == "grid.values"


def test_jit_vmap_grad_over_positions_and_parameters_and_float32_refused():
    import equinox as eqx

    vx = C.Vortex(centre=(1.0, 2.0), circulation=5.0, core=3.0)
    pos = jnp.asarray(RNG.normal(size=(6, 2)) * 4)
    batch = vx.earth_velocity(0.0, pos)
    np.testing.assert_allclose(jax.vmap(lambda p: vx.earth_velocity(0.0, p))(pos), batch, rtol=1e-15)
    np.testing.assert_allclose(eqx.filter_jit(lambda c, p: c.earth_velocity(0.0, p))(vx, pos), batch, rtol=1e-14)
    # the velocity is linear in the circulation: its derivative is the velocity per unit circulation
    d = jax.grad(lambda g: eqx.tree_at(lambda c: c.circulation, vx, g).earth_velocity(0.0, pos[0])[1])(5.0)
    assert float(d) == pytest.approx(float(batch[0, 1]) / 5.0, rel=1e-14)
    tide = C.TidalCurrent(period=jnp.array([1000.0]), major=jnp.array([0.4]))
    da = jax.grad(lambda a: eqx.tree_at(lambda c: c.major, tide, a).earth_velocity(100.0, jnp.zeros(2))[0])(
        jnp.array([0.4]))
    assert float(da[0]) == pytest.approx(np.cos(2 * np.pi * 100.0 / 1000.0), rel=1e-14)
    with pytest.raises(rj.ParameterError, match="float32|double") as err:
        C.Vortex(centre=(0.0, 0.0), circulation=np.float32(1.0), core=1.0)
    assert err.value.field == "vortex.circulation"
    with pytest.raises(rj.ParameterError, match="float32|double") as err:
        C.GriddedCurrent(north=jnp.arange(3.0), east=jnp.arange(2.0), depth=None, time=None,
                         values=np.zeros((3, 2, 2), np.float32), dry=None)
    assert err.value.field == "grid.values"
    g = C.GriddedCurrent(north=jnp.arange(3.0), east=jnp.arange(2.0), depth=None, time=jnp.array([0.0, 60.0]),
                         values=jnp.zeros((2, 3, 2, 2)), dry=None)
    assert np.array_equal(np.asarray(g.step_ts()), [0.0, 60.0]) and not g.steady
