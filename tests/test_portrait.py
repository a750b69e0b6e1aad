"""Phase portraits (Fig. 11), the stable manifold, and the steady state in a current (Fig. 12)."""

import math

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate

import remus_jax as rj
from remus_jax._portrait import portrait_times
pp = rj  # the portrait API is flat in remus_jax
from reference import eq10_rates, full_rates as ref_full_rates, totals

T = 3.91 * 1.5**2


def test_every_state_reaches_one_of_the_two_turns(portrait):
    f = portrait.basin_fractions
    assert portrait.failed == 0 and f["none"] == 0 and f["x0"] == 0
    assert f["port turn"] + f["starboard turn"] == pytest.approx(1.0)
    # The box is symmetric in (v, r): the basins are of about equal size.
    assert abs(f["port turn"] - 0.5) < 0.1


def test_fates_match_scipy_on_independent_eq10(portrait):
    p = totals("cfd")
    for i in range(0, 300, 60):
        ref = scipy.integrate.solve_ivp(lambda t, y: eq10_rates(y, p, T), (0, 100), portrait.initial[i],
                                        method="DOP853", rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(portrait.final[i], ref.y[:, -1], atol=1e-6)
        e = portrait.equilibria[portrait.fate[i]]
        assert np.max(np.abs(ref.y[:, -1] - e.state)) < 1e-5


def test_mirror_states_have_mirror_fates(cfd, portrait):
    mirrored = portrait.initial * np.array([1.0, -1.0, -1.0])
    q = pp.phase_portrait(cfd, T, mirrored, chunk=128)
    labels = np.array(portrait.labels)
    swap = {"port turn": "starboard turn", "starboard turn": "port turn"}
    np.testing.assert_array_equal(labels[q.fate], [swap[x] for x in labels[portrait.fate]])


def _final_yaw_rate(y0, p, thrust, t1=60.0):
    sol = scipy.integrate.solve_ivp(lambda t, y: eq10_rates(y, p, thrust), (0.0, t1), y0, rtol=1e-9, atol=1e-11)
    return sol.y[2, -1]


def test_stable_manifold_spans_the_box_and_is_the_basin_boundary_by_an_independent_scipy_model(cfd):
    U0 = 1.5
    sheet = pp.stable_manifold(cfd, T, np.array(rj.tables.DEFAULT_BOX) * U0, seeds=7, n_s=10)
    box = np.array(rj.tables.DEFAULT_BOX) * U0
    assert sheet.shape[1] == 3 and np.all((sheet >= box[:, 0]) & (sheet <= box[:, 1]))
    # Ws spans the sampled box, not only a strip at u = U0 ...
    assert np.ptp(sheet[:, 0]) > 1.0 * U0 and np.max(np.abs(sheet[:, 2])) > 0.4 * U0
    # ... and states just either side of it (along x0's unstable eigenvector, from a
    # finite-difference Jacobian of the numpy model) turn opposite ways.
    p = totals("cfd")
    thrust = -p["Xuu"] * U0**2
    x0 = np.array([U0, 0.0, 0.0])
    jac = np.stack([(eq10_rates(x0 + h, p, thrust) - eq10_rates(x0 - h, p, thrust)) / 2e-6
                    for h in np.eye(3) * 1e-6], axis=1)
    w, vecs = np.linalg.eig(jac)
    unstable = np.real(vecs[:, np.argmax(w.real)])
    rng = np.random.default_rng(0)
    for point in sheet[rng.choice(len(sheet), 10, replace=False)]:
        a = _final_yaw_rate(point + 0.01 * unstable, p, thrust)
        b = _final_yaw_rate(point - 0.01 * unstable, p, thrust)
        assert abs(a) > 0.3 and abs(b) > 0.3 and math.copysign(1, a) != math.copysign(1, b), point


def test_stable_manifold_needs_a_saddle(cfd):
    # The straight-line-stable design (arm x2.2): x0 is a stable node, no 2-D Ws to trace.
    with pytest.raises(rj.ParameterError, match="saddle") as e:
        pp.stable_manifold(rj.scale_rudder(cfd, arm_scale=2.2), T)
    assert e.value.field == "vehicle"


def test_portrait_times_resolve_the_fastest_transient(cfd):
    fastest = max(abs(z.real) for e in rj.find_equilibria(cfd, T) for z in e.eigenvalues)
    ts = portrait_times(100.0)
    assert ts[0] == 0.0 and ts[-1] == 100.0 and np.all(np.diff(ts) > 0)
    early = ts[ts <= 3.0 / fastest]  # three time constants of the fastest mode
    assert np.max(np.diff(early)) <= 0.1 / fastest
    assert np.max(np.diff(ts)) <= 100.0 / 250  # and the slow spirals are not cut into chords
    with pytest.raises(rj.ParameterError, match="t1"):
        portrait_times(0.0)


def test_portrait_counts_failed_trajectories_instead_of_aborting(cfd):
    # A far-out state needs more steps than allowed: it fails alone and is counted.
    q = pp.phase_portrait(cfd, T, np.array([[1.5, 0.0, 0.0], [50.0, 40.0, 30.0]]), t1=50.0, method=rj.Lanes(max_steps=60))
    assert list(q.fate[:1]) == [q.labels.index("x0")] and q.fate[1] == -2
    assert q.failed == 1 and q.basin_fractions["failed"] == 0.5
    assert q.summary()["failed"] == 1


@pytest.mark.parametrize(
    "box, field",
    [(((1.0, 0.5), (-1, 1), (-1, 1)), "box.u"), (((0, 1), (-1, 1)), "box"), (((0, 1), (-1, np.nan), (-1, 1)), "box")],
)
def test_bad_box_is_refused(box, field):
    with pytest.raises(rj.ParameterError) as e:
        pp.sample_box(10, 1.5, box)
    assert e.value.field == field


@pytest.mark.parametrize(
    "kwargs, field",
    [(dict(t1=0.0), "t1"), (dict(t1=-5.0), "t1"), (dict(initial=np.full((2, 3), np.nan)), "initial"),
     (dict(initial=np.zeros((0, 3))), "initial"), (dict(tol=0.0), "tol"), (dict(tol=float("nan")), "tol"),
     (dict(tol=-1e-4), "tol"), (dict(tol=0.2), "tol")],
)
def test_bad_portrait_input_is_refused(cfd, kwargs, field):
    args = dict(initial=np.array([[1.5, 0.1, 0.0]]), t1=10.0)
    args.update(kwargs)
    with pytest.raises(rj.ParameterError) as e:
        pp.phase_portrait(cfd, T, args.pop("initial"), **args)
    assert e.value.field == field
    if kwargs.get("tol") == 0.2:  # above half the distance between two equilibria (0.1674 U0 for cfd)
        assert "below half the smallest distance between the equilibria" in e.value.rule
    with pytest.raises(rj.ParameterError, match="n"):
        pp.sample_box(0, 1.5)


def test_steady_state_in_a_current_matches_eq17_and_eq18(cfd):
    # Start on the starboard turning equilibrium; after the transients the relative state
    # is steady, the water-frame path is the Eq. 17 circle and each turn drifts Uc P.
    eq = [e for e in rj.find_equilibria(cfd, T) if e.turning_circle and e.r > 0][0]
    R, P = eq.turning_circle.radius, eq.turning_circle.period
    uc, beta = 0.5, 0.7
    cur = rj.Current(speed=uc, direction=beta)
    y0 = np.array([eq.u + 0.05, eq.v - 0.02, eq.r, 0.0, 0.0, 0.0])
    t_start = 120.0
    ts = t_start + np.linspace(0.0, P, 65)
    ts = np.concatenate([[0.0], ts])
    traj = rj.simulate(cfd, T, y0, ts, current=cur, rtol=1e-12, atol=1e-12)
    ys = np.asarray(traj.ys)[1:]
    np.testing.assert_allclose(ys[:, :3], np.tile(eq.state, (65, 1)), rtol=0, atol=1e-9)
    # Eq. 18: drift per turn = Uc P, towards beta.
    drift = ys[-1, 3:5] - ys[0, 3:5]
    np.testing.assert_allclose(drift, uc * P * np.array([math.cos(beta), math.sin(beta)]), rtol=1e-6)
    assert np.hypot(*drift) == pytest.approx(uc * P, rel=1e-6)
    # Eq. 17: in the water frame (the drift removed) the path is a circle of radius R.
    water = ys[:-1, 3:5] - uc * (ts[1:-1, None] - t_start) * np.array([math.cos(beta), math.sin(beta)])
    centre = water.mean(axis=0)
    np.testing.assert_allclose(np.hypot(*(water - centre).T), R, rtol=1e-6)
    # Fig. 12: the ground-referenced (u, v) trace a circle of radius Uc around (us, vs).
    g = np.asarray(rj.ground_velocity(ys[:, :3], ys[:, 5], cur))
    np.testing.assert_allclose(np.hypot(g[:, 0] - eq.u, g[:, 1] - eq.v), uc, rtol=1e-6)


def test_current_trajectory_matches_scipy(cfd):
    p = totals("cfd")
    y0 = np.array([1.2, 0.1, -0.1, 0.0, 0.0, 0.4])
    ts = np.linspace(0, 40, 5)
    traj = rj.simulate(cfd, T, y0, ts, current=rj.Current(speed=0.8, direction=2.0))
    ref = scipy.integrate.solve_ivp(lambda t, y: ref_full_rates(y, p, T, 0.8, 2.0), (0, 40), y0, t_eval=ts,
                                    method="DOP853", rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(np.asarray(traj.ys), ref.y.T, atol=1e-6)


# The module's portrait (300 states in chunks of 100) again, in a fresh process with two
# CPU devices: two chunks per round, one on each device.
_TWO_DEVICES = r"""
import sys
import jax
jax.config.update("jax_num_cpu_devices", 2)
jax.config.update("jax_enable_x64", True)
import numpy as np
import remus_jax as rj
assert len(jax.devices()) == 2
seen = []
two = rj.phase_portrait(rj.preset("cfd"), 3.91 * 1.5**2, rj.sample_box(300, 1.5, seed=1), chunk=128,
                        progress=lambda *a: seen.append(a))
# OneSystem and Vmap on one device and on both (16 states in chunks of 4: two rounds).
small = rj.sample_box(16, 1.5, seed=2)
per_method = {}
for name, method in (("one_system", rj.OneSystem()), ("vmap", rj.Vmap())):
    for k, devices in (("one", jax.devices()[:1]), ("two", jax.devices())):
        r = rj.phase_portrait(rj.preset("cfd"), 3.91 * 1.5**2, small, t1=20.0, chunk=4, method=method,
                              devices=devices)
        per_method[f"{name}_{k}_final"], per_method[f"{name}_{k}_status"] = r.final, r.status
np.savez(sys.argv[1], final=two.final, status=two.status, fate=two.fate, seen=np.array(seen), **per_method)
"""


def test_chunks_split_across_two_cpu_devices_give_the_same_portrait(portrait, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "two.npz"
    p = subprocess.run([sys.executable, "-c", _TWO_DEVICES, str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    two = np.load(out)
    # Each chunk is its own solve wherever it runs; XLA may round the two programs
    # differently (fused multiply-adds), so the match is to rounding, not bitwise.
    np.testing.assert_allclose(two["final"], portrait.final, rtol=0, atol=1e-10)
    np.testing.assert_array_equal(two["status"], portrait.status)
    np.testing.assert_array_equal(two["fate"], portrait.fate)
    assert two["seen"].tolist() == [[200, 300], [300, 300]]  # rounds of one chunk on each device
    # OneSystem and Vmap: bitwise the same on one device and on two (phase_portrait's docstring).
    for name in ("one_system", "vmap"):
        np.testing.assert_array_equal(two[f"{name}_two_final"], two[f"{name}_one_final"], err_msg=name)
        np.testing.assert_array_equal(two[f"{name}_two_status"], two[f"{name}_one_status"], err_msg=name)


def test_float32_portrait_reaches_the_same_fates_within_its_stated_error(cfd):
    y0 = rj.sample_box(400, 1.5, seed=6)
    T = 3.91 * 1.5**2
    a = rj.phase_portrait(cfd, T, y0, t1=60.0, method=rj.Lanes(rtol=1e-6, atol=1e-8))
    b = rj.phase_portrait(cfd, T, y0, t1=60.0, method=rj.Lanes(rtol=1e-6, atol=1e-8), dtype=jnp.float32)
    assert b.final.dtype == np.float64
    np.testing.assert_array_equal(a.fate, b.fate)
    assert np.max(np.abs(a.final - b.final)) < 2e-8  # docs/portraits.md: within 2e-8 with the linear tails
    c = rj.phase_portrait(cfd, T, y0, t1=60.0, method=rj.Lanes(rtol=1e-6, atol=1e-8), tails=False)
    d = rj.phase_portrait(cfd, T, y0, t1=60.0, method=rj.Lanes(rtol=1e-6, atol=1e-8), dtype=jnp.float32,
                          tails=False)
    np.testing.assert_array_equal(c.fate, d.fate)
    assert np.max(np.abs(c.final - d.final)) < 2e-6  # docs/portraits.md: within 2e-6 without them
    for kwargs, field in [(dict(dtype=jnp.float16), "dtype"), (dict(dtype=jnp.float32, method=rj.Vmap()), "dtype"),
                          (dict(dtype="float32"), "dtype"), (dict(dtype=None), "dtype"), (dict(dtype=jnp.int32), "dtype"),
                          (dict(dtype=np.float32), "rtol")]:
        with pytest.raises(rj.ParameterError) as e:
            rj.phase_portrait(cfd, T, y0[:4], **kwargs)
        assert e.value.field == field


def test_the_portrait_draws_each_fate_in_the_colour_its_legend_entry_shows(portrait):
    # States of no equilibrium (fate -1) and failed ones (-2, black crosses) among the rest:
    # each scatter dot has the colour of its fate's legend entry.
    import equinox as eqx
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import to_rgb

    from remus_jax import plotting

    fate = np.asarray(portrait.fate).copy()
    fate[:20], fate[20:25] = -1, -2
    status = np.asarray(portrait.status).copy()
    status[20:25] = 1
    p = eqx.tree_at(lambda q: (q.fate, q.status), portrait, (fate, status))
    fig = plotting.plot_portrait(p)
    entries = {h.get_label(): to_rgb(h.get_color()) for h in fig.legends[0].legend_handles
               if h.get_label().startswith(("initial state", "no equilibrium"))}
    none = next(c for label, c in entries.items() if label.startswith("no equilibrium"))
    dots = fig.axes[0].collections[0].get_facecolors()[:, :3]  # the states not failed, in order
    drawn = fate[fate != -2]
    np.testing.assert_allclose(dots[drawn == -1], np.broadcast_to(none, (20, 3)))
    for i, label in enumerate(p.labels):
        mine = [c for name, c in entries.items() if name.startswith(f"initial state -> {label} ")]
        if np.any(drawn == i):
            np.testing.assert_allclose(dots[drawn == i], np.broadcast_to(mine[0], (int(np.sum(drawn == i)), 3)))
    assert none != (0.0, 0.0, 0.0)  # grey, not the failed states' black
    plt.close(fig)
