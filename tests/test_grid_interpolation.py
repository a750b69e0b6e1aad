"""The gridded field's interpolation (remus_jax.currents.GriddedCurrent, docs/currents.md,
"Gridded fields"): the velocity against scipy's RegularGridInterpolator, and its analytic
spatial gradient and time derivative against forward-mode AD of a plain multilinear
formula written here (a binary search for the cell, the product of the weights over the
corners), on uniformly spaced axes (the cell found by arithmetic) and uneven ones (by the
binary search): inside, on nodes, on the grid's edges, beyond them (refused or clamped),
and next to a dry node; plus the second derivative by AD through the analytic gradient,
and the error that names where a coordinate's order breaks."""

import functools
import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

import remus_jax as rj
from remus_jax import currents as C

RNG = np.random.default_rng(7)
EPS = np.finfo(float).eps


def reference(axes, values, coords, clamp=False):
    """The multilinear interpolant at one point, in plain jax.numpy (differentiable): the
    cell by a binary search (the cell above a node, the last cell at the last node), the
    weights (x - a_i) / (a_{i+1} - a_i), the sum over the corners of their products times
    the node values. `clamp` moves the point onto the grid first."""
    idx, ws = [], []
    for a, x in zip(axes, coords):
        a = jnp.asarray(a)
        if clamp:
            x = jnp.clip(x, a[0], a[-1])
        if a.shape[0] == 1:
            idx.append(None)
            ws.append(None)
            continue
        i = jnp.clip(jnp.searchsorted(a, x, side="right") - 1, 0, a.shape[0] - 2)
        idx.append(i)
        ws.append((x - a[i]) / (a[i + 1] - a[i]))
    total = 0.0
    for corner in itertools.product((0, 1), repeat=len(axes)):
        if any(i is None and c for i, c in zip(idx, corner)):
            continue
        weight, at = 1.0, []
        for i, w, c in zip(idx, ws, corner):
            at.append(0 if i is None else i + c)
            if w is not None:
                weight = weight * (w if c else 1.0 - w)
        total = total + weight * jnp.asarray(values)[tuple(at)]
    return total


def grid(regular: bool, depth_nodes: int = 3, edge="refuse", dry=None):
    """A (time, depth, north, east) grid of random values with 3 components."""
    if regular:
        axes = [np.linspace(0.0, 3600.0, 4), np.linspace(0.0, 40.0, depth_nodes), np.linspace(-500.0, 500.0, 5),
                np.linspace(0.0, 800.0, 6)]
    else:
        def uneven(lo, hi, n):
            return np.sort(np.concatenate([[lo, hi], RNG.uniform(lo, hi, n - 2)]))

        axes = [uneven(0.0, 3600.0, 4), uneven(0.0, 40.0, depth_nodes), uneven(-500.0, 500.0, 5), uneven(0.0, 800.0, 6)]
    if depth_nodes == 1:
        axes[1] = np.array([10.0])
    values = RNG.normal(size=tuple(a.size for a in axes) + (3,)) * 0.3
    g = C.GriddedCurrent(time=jnp.asarray(axes[0]), depth=jnp.asarray(axes[1]), north=jnp.asarray(axes[2]),
                         east=jnp.asarray(axes[3]), values=jnp.asarray(values),
                         dry=None if dry is None else jnp.asarray(dry), edge=edge)
    return g, axes, values


def points(axes, k=6):
    """(t, position (k, 3)): random points inside, then every axis's first and last node
    and interior nodes (the point on a node along every axis at once, too)."""
    t = RNG.uniform(axes[0][0], axes[0][-1], k)
    pos = np.stack([RNG.uniform(a[0], a[-1], k) for a in (axes[2], axes[3], axes[1])], axis=-1)
    t = np.concatenate([t, [axes[0][0], axes[0][-1], axes[0][1], axes[0][2]]])
    nodes = np.array([[axes[2][0], axes[3][0], axes[1][0]], [axes[2][-1], axes[3][-1], axes[1][-1]],
                      [axes[2][1], pos[0, 1], axes[1][-1]], [axes[2][2], axes[3][3], pos[1, 2]]])
    return t, np.concatenate([pos, nodes])


@functools.partial(jax.jit, static_argnames="clamp")
def _expected(axes, values, t, p, clamp):
    def f(tt, pp):
        return reference(axes, values, (tt, pp[2], pp[0], pp[1]), clamp)

    one = lambda tt, pp: (f(tt, pp), jax.jacfwd(f, argnums=0)(tt, pp), jax.jacfwd(f, argnums=1)(tt, pp))  # noqa: E731
    return jax.vmap(one)(t, p)


def expected(axes, values, t, p, clamp=False):
    """The reference's velocity, time derivative and gradient (AD) at the points (t, p):
    one compiled program for grids of one shape."""
    out = _expected(tuple(jnp.asarray(a) for a in axes), jnp.asarray(values), jnp.asarray(t, float),
                    jnp.asarray(p, float), clamp)
    return tuple(np.asarray(a) for a in out)


@eqx.filter_jit
def field(g, t, p):
    """The field's velocity, time derivative and gradient at (t, p), compiled."""
    return g.earth_velocity(t, p), g.time_derivative(t, p), g.gradient(t, p)


def check(g, axes, values, t, p, clamp=False):
    """The field's velocity, time derivative and gradient at (t, p) against the reference."""
    atol, datol = tolerance(values, axes)
    got, want = field(g, jnp.asarray(t, float), jnp.asarray(p, float)), expected(axes, values, t, p, clamp)
    for a, b, tol in zip(got, want, (atol, datol, datol)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=tol)


def tolerance(values, axes):
    # two formulas exact to rounding: a few ulps of the values, over the shortest cell for a derivative
    h = min(np.min(np.diff(a)) for a in axes if a.size > 1)
    return 64 * EPS * np.max(np.abs(values)), 64 * EPS * np.max(np.abs(values)) / h


@pytest.mark.parametrize("regular", [True, False])
def test_velocity_gradient_and_time_derivative_against_scipy_and_ad(regular):
    g, axes, values = grid(regular)
    assert g._regular == (regular,) * 4
    t, p = points(axes)
    ref = RegularGridInterpolator(tuple(axes), values, method="linear")(np.stack([t, p[:, 2], p[:, 0], p[:, 1]], -1))
    atol, datol = tolerance(values, axes)
    np.testing.assert_allclose(field(g, jnp.asarray(t), jnp.asarray(p))[0], ref, rtol=1e-13, atol=atol)
    check(g, axes, values, t, p)
    # a 2-D position is at depth 0 (the first depth node here): the (north, east) block
    g2 = np.asarray(eqx.filter_jit(lambda c, s, q: c.gradient(s, q))(g, jnp.asarray(t[:3]), jnp.asarray(p[:3, :2])))
    want = expected(axes, values, t[:3], np.concatenate([p[:3, :2], np.zeros((3, 1))], -1))[2][:, :2, :2]
    np.testing.assert_allclose(g2, want, rtol=1e-12, atol=datol)
    # the second derivative, by AD through the analytic gradient, is the reference's
    hess = eqx.filter_jit(lambda c, s, x: jax.jacfwd(lambda q: c.gradient(s, q))(x))(g, t[0], jnp.asarray(p[0]))
    want = jax.jit(jax.jacfwd(jax.jacfwd(lambda q: reference(axes, values, (t[0], q[2], q[0], q[1])))))(
        jnp.asarray(p[0]))
    np.testing.assert_allclose(hess, want, rtol=1e-10, atol=datol / np.min(np.diff(axes[2])))


def test_an_axis_of_one_node_and_the_edges():
    g, axes, values = grid(True, depth_nodes=1)
    t, p = points(axes, k=3)
    check(g, axes, values, t, p)
    grad = np.asarray(field(g, jnp.asarray(t), jnp.asarray(p))[2])
    assert np.all(grad[:, :, 2] == 0)  # constant with depth
    # beyond the grid: refused (NaN velocity and derivatives) or clamped (the edge's value,
    # constant along the axes it left)
    out_t = np.array([axes[0][-1] + 60.0, 100.0, 100.0])
    out_p = np.array([[0.0, 400.0, 10.0], [axes[2][-1] + 50.0, 400.0, 10.0], [0.0, -30.0, 10.0]])
    for a in field(g, jnp.asarray(out_t), jnp.asarray(out_p)):
        assert np.all(np.isnan(np.asarray(a)))
    gc = C.GriddedCurrent(time=g.time, depth=g.depth, north=g.north, east=g.east, values=g.values, dry=None,
                          edge="clamp")
    check(gc, axes, values, out_t, out_p, clamp=True)
    _, dt, grad = (np.asarray(a) for a in field(gc, jnp.asarray(out_t), jnp.asarray(out_p)))
    assert np.all(dt[0] == 0) and np.all(grad[1, :, 0] == 0) and np.all(grad[2, :, 1] == 0)
    assert np.any(grad[0] != 0)



def test_a_dry_node_refuses_the_cells_around_it_only():
    dry = np.zeros((4, 3, 5, 6), bool)
    dry[:, :, 3, 3] = True  # a column of land at north node 3, east node 3
    g, axes, values = grid(False, dry=dry)
    mid_n, mid_e = 0.5 * (axes[2][3] + axes[2][4]), 0.5 * (axes[3][3] + axes[3][4])
    q = np.array([[mid_n, mid_e, 5.0],  # in a cell with the dry corner
                  [axes[2][3], axes[3][3], 5.0],  # on the dry node
                  [axes[2][4], mid_e, 5.0],  # on the last north node: the cell's dry corner weighs 0
                  [0.5 * (axes[2][0] + axes[2][1]), mid_e, 5.0]])  # away from it
    t = np.full(4, 1000.0)
    assert np.array_equal(np.asarray(eqx.filter_jit(lambda c, s, x: c.wet(s, x))(g, t, q)), [False, False, True, True])
    vel, dt, grad = (np.asarray(a) for a in field(g, jnp.asarray(t), jnp.asarray(q)))
    assert np.all(np.isnan(vel[:2])) and np.all(np.isnan(dt[:2])) and np.all(np.isnan(grad[:2]))
    check(g, axes, values, t[2:], q[2:])


def test_a_uniformly_spaced_axis_is_found_once():
    north, east = np.linspace(-1.0, 1.0, 5) * 1e3, np.array([0.0, 0.7, 2.0])
    vals = RNG.normal(size=(5, 3, 2))
    g = C.GriddedCurrent(north=jnp.asarray(north), east=jnp.asarray(east), depth=None, time=None,
                         values=jnp.zeros((5, 3, 2)), dry=None)
    assert g._regular == (True, False)
    # the flags are static: kept by tree_at and through jit
    g = eqx.tree_at(lambda m: m.values, g, jnp.asarray(vals))
    assert g._regular == (True, False)
    q = np.array([[-999.0, 0.1], [250.0, 1.9], [1000.0, 2.0], [-500.0, 0.7]])
    got = np.asarray(eqx.filter_jit(lambda c, p: c.earth_velocity(0.0, p))(g, jnp.asarray(q)))
    want = RegularGridInterpolator((north, east), vals, method="linear")(q)
    np.testing.assert_allclose(got, want, rtol=1e-13, atol=64 * EPS)
    # a node off its place by more than rounding: searched, not computed
    assert not C.GriddedCurrent(north=jnp.asarray([0.0, 1.0, 2.0 + 1e-9]), east=jnp.asarray(east), depth=None,
                                time=None, values=jnp.zeros((3, 3, 2)), dry=None)._regular[0]


def test_non_monotonic_coordinates_name_where_the_order_breaks():
    import xarray as xr

    xs = np.array([0.0, 10.0, 20.0, 30.0, 25.0, 40.0, 50.0, 60.0, 70.0, 80.0])
    ds = xr.Dataset({"u": (("y", "x"), np.ones((3, 10)), {"units": "m/s"}),
                     "v": (("y", "x"), np.ones((3, 10)), {"units": "m/s"})},
                    coords={"x": ("x", xs, {"units": "m"}), "y": ("y", [0.0, 1.0, 2.0], {"units": "m"})})
    with pytest.raises(rj.ParameterError, match=r"order breaks at index 4: 25\.0 after 30\.0") as err:
        C.GriddedCurrent.from_dataset(ds)
    assert err.value.field == "x" and err.value.value == {"index": 4, "values": [20.0, 30.0, 25.0, 40.0]}
    with pytest.raises(rj.ParameterError, match=r"index 3: 8\.5 after 8\.0 \(the coordinates before were "
                                                r"decreasing\)"):
        C.GriddedCurrent.from_dataset(ds.assign_coords(x=("x", [10.0, 9.0, 8.0, 8.5] + list(range(6)))))
    with pytest.raises(rj.ParameterError, match="coordinate 1 is nan") as err:
        C.GriddedCurrent.from_dataset(ds.assign_coords(y=("y", [0.0, np.nan, 2.0])))
    assert err.value.field == "y"
    with pytest.raises(rj.ParameterError, match=r"strictly increasing: the order breaks at index 2: 1\.0 after "
                                                r"2\.0") as err:
        C.GriddedCurrent(north=jnp.asarray([0.0, 2.0, 1.0]), east=jnp.arange(2.0), depth=None, time=None,
                         values=jnp.zeros((3, 2, 2)), dry=None)
    assert err.value.field == "grid.north"


@eqx.filter_jit
def together(c, t, p):
    """`velocity_and_derivatives` at (t, p), compiled (the vector field's one call)."""
    return c.velocity_and_derivatives(t, p)


@pytest.mark.parametrize("case", ["regular", "uneven", "one depth node, clamped", "dry", "2-D position"])
def test_the_velocity_and_its_derivatives_together_are_the_three_methods_bitwise(case):
    # One `_evaluate` for the three (the vector field's Eq. 2 terms): the same arithmetic on
    # the same packed array as earth_velocity, time_derivative and gradient, so equal bit for
    # bit, NaN where the point has no velocity included; and the reference's (AD) values.
    dry = np.zeros((4, 3, 5, 6), bool)
    dry[:, :, 3, 3] = True
    g, axes, values = grid(case != "uneven", depth_nodes=1 if case.startswith("one") else 3,
                           edge="clamp" if case.endswith("clamped") else "refuse", dry=dry if case == "dry" else None)
    t, p = points(axes)
    t = np.concatenate([t, [axes[0][-1] + 60.0]])  # beyond the last time: refused, or clamped
    p = np.concatenate([p, p[:1]])
    if case == "2-D position":
        p = p[:, :2]
    got = together(g, jnp.asarray(t), jnp.asarray(p))
    three = field(g, jnp.asarray(t), jnp.asarray(p))
    for a, b in zip(got, three):
        assert a.shape == b.shape and np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    if case in ("regular", "uneven"):
        assert np.all(np.isnan(np.asarray(got[0])[-1]))  # refused beyond the grid
        check(g, axes, values, t[:-1], p[:-1])
    # a steady grid has no time derivative (None), as the default for a steady current
    steady = C.GriddedCurrent(time=None, depth=g.depth, north=g.north, east=g.east, values=g.values[0], dry=None)
    v, dt, gr = together(steady, 0.0, jnp.asarray(p))
    assert dt is None
    v3, _, gr3 = field(steady, 0.0, jnp.asarray(p))
    assert np.array_equal(np.asarray(v), np.asarray(v3), equal_nan=True)
    assert np.array_equal(np.asarray(gr), np.asarray(gr3), equal_nan=True)


def test_a_perturbed_field_per_trajectory_gives_the_three_methods_together_bitwise():
    # PerturbedCurrent moves and scales the base's three together; LaneCurrent maps them
    # over the trajectories (the closed loop's path in a field: one call per evaluation).
    from remus_jax._current_batch import LaneCurrent

    g, axes, _ = grid(True)
    n = 5
    pert = C.PerturbedCurrent(g, time_offset=jnp.asarray(RNG.uniform(0.0, 1800.0, n)),
                              shift=jnp.asarray(RNG.normal(0.0, 50.0, (n, 2))),
                              scale=jnp.asarray(RNG.uniform(0.5, 2.0, n)),
                              mean=rj.Current(speed=jnp.full(n, 0.2), direction=jnp.asarray(RNG.uniform(0, 6, n))))
    axes_ = pert.batch_axes()
    t = jnp.asarray(RNG.uniform(0.0, 1800.0, n))
    p = jnp.asarray(np.stack([RNG.uniform(-400, 400, n), RNG.uniform(100, 700, n)], -1))

    @eqx.filter_jit
    def both(c, t, p):
        lane = LaneCurrent(c, axes_, 0)
        return lane.velocity_and_derivatives(t, p), (lane.earth_velocity(t, p), lane.time_derivative(t, p),
                                                     lane.gradient(t, p))

    got, three = both(pert, t, p)
    for a, b in zip(got, three):
        assert a.shape == b.shape and np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)
    # one trajectory's against the formula c' = scale c(t + offset, p - shift) + mean
    i = 2
    one = eqx.tree_at(lambda q: (q.time_offset, q.shift, q.scale, q.mean), pert,
                      (pert.time_offset[i], pert.shift[i], pert.scale[i],
                       rj.Current(speed=pert.mean.speed[i], direction=pert.mean.direction[i])))
    v, dt, gr = together(g, t[i] + one.time_offset, p[i] - one.shift)
    mean = np.array([0.2 * np.cos(one.mean.direction), 0.2 * np.sin(one.mean.direction)])
    np.testing.assert_allclose(got[0][i], one.scale * np.asarray(v) + mean, rtol=1e-14, atol=1e-16)
    np.testing.assert_allclose(got[1][i], one.scale * np.asarray(dt), rtol=1e-14, atol=0)
    np.testing.assert_allclose(got[2][i], one.scale * np.asarray(gr), rtol=1e-14, atol=0)
    # a current that does not override it: its three methods (a vortex, steady: no time derivative)
    vx = C.Vortex(centre=(0.0, 0.0), circulation=1.0, core=1.0)
    v, dt, gr = together(vx, 0.0, p)
    v3, _, gr3 = field(vx, 0.0, p)
    assert dt is None
    assert np.array_equal(np.asarray(v), np.asarray(v3)) and np.array_equal(np.asarray(gr), np.asarray(gr3))
