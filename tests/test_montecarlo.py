"""Monte Carlo of currents: sampling, the runner's statistics, determinism, bad input."""

import math

import jax
import numpy as np
import pytest

import remus_jax as rj
from remus_jax.cli._distributions import parse_current_variation, parse_distribution
mc = rj  # the Monte Carlo API is flat in remus_jax

T = 3.91 * 1.5**2


@pytest.mark.parametrize(
    "text, quantity, kind, params",
    [("fixed:0.5", "speed", "fixed", (0.5,)), ("uniform:0,1", "speed", "uniform", (0.0, 1.0)),
     ("rayleigh:0.5", "speed", "rayleigh", (0.5,)), ("lognormal:0.4,0.3", "speed", "lognormal", (0.4, 0.3)),
     ("vonmises:90,4", "direction", "vonmises", (90.0, 4.0)), ("uniform:0,360", "direction", "uniform", (0.0, 360.0))],
)
def test_parse_distribution(text, quantity, kind, params):
    # The command line's text into the value; to_text() is its inverse.
    d = parse_distribution(text, quantity)
    assert isinstance(d, rj.Distribution) and (d.kind, d.params) == (kind, params)
    assert parse_distribution(d.to_text(), quantity) == d


@pytest.mark.parametrize(
    "text, quantity",
    [("rayleigh", "speed"), ("gauss:1", "speed"), ("fixed:-0.5", "speed"), ("uniform:1,0", "speed"),
     ("uniform:-1,1", "speed"), ("rayleigh:0", "speed"), ("fixed:a", "speed"), ("uniform:1", "speed"),
     ("fixed:nan", "speed"), ("vonmises:90,-1", "direction"), ("rayleigh:1", "direction")],
)
def test_malformed_distributions_are_refused(text, quantity):
    with pytest.raises(rj.ParameterError, match=f"current {quantity} distribution"):
        parse_distribution(text, quantity)


@pytest.mark.parametrize("make, field, rule", [
    (lambda: rj.Rayleigh(0.0), "Rayleigh.mean", "> 0"), (lambda: rj.Rayleigh("0.5"), "Rayleigh.mean", "number"),
    (lambda: rj.Uniform(1.0, 0.0), "Uniform", "low <= high"), (lambda: rj.LogNormal(0.4, -1.0), "LogNormal.sigma", ">= 0"),
    (lambda: rj.VonMises(90.0, -1.0), "VonMises.kappa", ">= 0"), (lambda: rj.Fixed(float("nan")), "Fixed.value", "finite"),
    (lambda: rj.Fixed(True), "Fixed.value", "a number (got True)"), (lambda: rj.Uniform([0.0, 1.0], 2.0), "Uniform.low", "one finite real number"),
    (lambda: rj.Rayleigh(np.float32(0.5)), "Rayleigh.mean", "float32"), (lambda: rj.Fixed(1 + 2j), "Fixed.value", "one finite"),
    (lambda: rj.GaussMarkov(-1.0, 0.1, 1.0), "GaussMarkov.tau", "> 0"),
    (lambda: rj.GaussMarkov("20", 0.1, 1.0), "GaussMarkov.tau", "number"),
])
def test_distributions_are_checked_when_built(make, field, rule):
    with pytest.raises(rj.ParameterError) as e:
        make()
    assert e.value.field == field and rule in str(e.value), str(e.value)


def test_samples_have_the_stated_statistics():
    key = jax.random.key(1)
    n = 40_000
    ray = np.asarray(rj.Rayleigh(0.5).sample(key, n))
    assert ray.mean() == pytest.approx(0.5, rel=0.02) and ray.min() >= 0
    uni = np.asarray(rj.Uniform(0.2, 0.4).sample(key, n))
    assert uni.min() >= 0.2 and uni.max() <= 0.4
    logn = np.asarray(rj.LogNormal(0.4, 0.3).sample(key, n))
    assert np.median(logn) == pytest.approx(0.4, rel=0.02)
    vm = np.radians(np.asarray(rj.VonMises(90, 4).sample(key, (200, n // 200))))  # in degrees, any shape
    assert vm.shape == (200, n // 200)
    assert math.degrees(math.atan2(np.mean(np.sin(vm)), np.mean(np.cos(vm)))) == pytest.approx(90.0, abs=1.0)
    np.testing.assert_array_equal(np.asarray(rj.Fixed(45).sample(key, 3)), 45.0)
    # Pure jax: a vmap over the parameters draws what each value alone draws.
    means = np.array([0.3, 0.9])
    batched = jax.vmap(lambda m: rj.Rayleigh(m).sample(key, 4))(means)
    for m, row in zip(means, np.asarray(batched)):
        np.testing.assert_allclose(row, np.asarray(rj.Rayleigh(float(m)).sample(key, 4)), rtol=1e-15)


# The runner tests share their compiled group solvers (and tests/test_plotting.py's):
# 8 samples, 31 save times, and keep_tracks=8 in a steady current (tracks cost nothing).
KEEP = dict(n_times=31, keep_tracks=8)


@pytest.fixture(scope="module")
def straight_runner(cfd):
    """A straight-line-stable vehicle (arm x2.2), undisturbed, in a 0.5 m/s current
    across its track, for 100 s (11 profile times)."""
    stable = rj.scale_rudder(cfd, arm_scale=2.2)
    return mc.run_montecarlo(stable, T, 8, speed=rj.Fixed(0.5), direction=rj.Fixed(90.0), disturbance="none",
                             horizon=100.0, n_profile=11, **KEEP)


def test_a_stable_vehicle_runs_straight_and_drifts_with_the_current(straight_runner):
    r = straight_runner
    # Heading stays 0; the relative motion is x0; the ground track is (U0 t, Uc t).
    np.testing.assert_allclose(r.final_x, 150.0, rtol=1e-9)
    np.testing.assert_allclose(r.final_y, 50.0, rtol=1e-9)
    np.testing.assert_allclose(r.heading_change, 0.0, atol=1e-12)
    np.testing.assert_allclose(r.line_deviation, 0.0, atol=1e-9)
    np.testing.assert_allclose(r.cross_track, 50.0, rtol=1e-9)
    assert not np.any(r.in_corridor)
    # Relative to the water it ran U0 t straight ahead: the drift (0, Uc t) removed.
    np.testing.assert_allclose(r.water_x, 150.0, rtol=1e-9)
    np.testing.assert_allclose(r.water_y, 0.0, atol=1e-9)
    s = r.summary()
    assert s["samples"] == 8 and s["failed"] == 0 and s["mean_final_position"] == pytest.approx([150.0, 50.0])
    assert s["distance_from_start"]["mean"] == pytest.approx(math.hypot(150.0, 50.0), rel=1e-9)
    assert s["distance_from_start"]["quantiles"]["0.95"] == pytest.approx(math.hypot(150.0, 50.0), rel=1e-9)
    assert s["water_distance"]["mean"] == pytest.approx(150.0, rel=1e-9)
    # A straight run does not circle: its line deviation is the whole story.
    assert not np.any(r.circling) and s["circling_fraction"]["mean"] == 0.0 and s["turns"]["mean"] < 1e-12
    assert s["line_deviation_not_circling"]["samples"] == 8
    assert s["line_deviation_not_circling"]["mean"] == s["line_deviation"]["mean"]
    assert s["mean_water_position"] == pytest.approx([150.0, 0.0], abs=1e-7)


def test_distances_from_the_start_do_not_cancel_as_the_vector_mean_does(cfd):
    # Currents in every direction: the endpoints scatter around the start, so the vector
    # mean of the final positions is short, while each sample ends about Uc T away. The
    # water-relative position removes the drift Uc T (cos beta, sin beta), here in numpy.
    r = mc.run_montecarlo(cfd, T, 8, speed=rj.Fixed(0.5), direction=rj.Uniform(0, 360), horizon=100.0, seed=4, **KEEP)
    drift = 0.5 * 100.0 * np.stack([np.cos(r.current_direction), np.sin(r.current_direction)])
    np.testing.assert_allclose(r.water_x, r.final_x - drift[0], rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(r.water_y, r.final_y - drift[1], rtol=1e-12, atol=1e-9)
    # The nominal vehicle circles (radius 2.94 m) near its start in the water: within 15 m
    # (the transient), while the current carries it 50 m.
    assert np.all(r.water_distance < 15.0) and np.all(np.abs(r.distance_from_start - 50.0) < 15.0)
    s = r.summary()
    d = np.hypot(r.final_x, r.final_y)
    half = 1.96 * np.std(d, ddof=1) / math.sqrt(8)
    assert s["distance_from_start"]["mean"] == pytest.approx(np.mean(d), rel=1e-12)
    assert s["distance_from_start"]["ci95"] == pytest.approx([np.mean(d) - half, np.mean(d) + half], rel=1e-12)
    assert s["distance_from_start"]["quantiles"] == pytest.approx(
        {str(q): np.quantile(d, q) for q in (0.05, 0.5, 0.95)}, rel=1e-12)
    assert np.hypot(*s["mean_final_position"]) < 0.6 * s["distance_from_start"]["mean"]
    for key, x in (("corridor_fraction", r.in_corridor), ("circling_fraction", r.circling)):
        # A fraction's normal interval, clipped to [0, 1].
        x = np.asarray(x, float)
        half = 1.96 * np.std(x, ddof=1) / math.sqrt(8)
        want = [max(np.mean(x) - half, 0.0), min(np.mean(x) + half, 1.0)]
        assert s[key]["ci95"] == pytest.approx(want, rel=1e-12, abs=1e-15), key
    for key in ("samples", "failed", "status_counts", "horizon", "corridor_half_width", "mean_final_position",
                "final_x", "final_y", "heading_change", "line_deviation", "cross_track", "corridor_fraction"):
        assert key in s  # the keys scripts read are kept


def test_the_nominal_vehicle_circles_near_the_start_in_calm_water(cfd):
    r = mc.run_montecarlo(cfd, T, 8, speed=rj.Fixed(0.0), direction=rj.Fixed(0.0), horizon=150.0, seed=3, corridor=6.5,
                          **KEEP)
    R = 2.9374
    assert np.all(np.hypot(r.final_x, r.final_y) < 2 * R + 15)  # the transient, then a circle
    assert np.all(np.abs(r.heading_change) > 2 * math.pi)  # several turns
    # Every sample circles, so its line deviation is the loops' size, not a course's error:
    # the summary flags it and has no straight runs to report a line deviation of.
    np.testing.assert_allclose(r.turns, np.abs(r.heading_change) / (2 * math.pi), rtol=1e-15)
    assert np.all(r.circling) and np.all(r.turns > 150.0 / 18.2 - 1.5)  # about one turn per period 18.1 s
    s = r.summary()
    assert s["circling_fraction"]["mean"] == 1.0 and s["turns"]["mean"] == pytest.approx(np.mean(r.turns), rel=1e-12)
    assert s["line_deviation_not_circling"] == {"mean": None, "ci95": None, "samples": 0}
    assert np.all(r.line_deviation > 0.9 * R)  # the loops: at least about a turning radius off any line
    df = r.to_dataframe()
    np.testing.assert_array_equal(df["circling"].to_numpy(), r.circling)
    assert df.attrs["units"]["turns"] == "1"
    # The corridor verdict and the cross-track extreme, recomputed from the kept tracks.
    side = np.max(np.abs(r.tracks[:, :, 1]), axis=1)
    np.testing.assert_allclose(r.cross_track, side, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(r.in_corridor, side <= 6.5)
    assert 0 < np.sum(r.in_corridor) < 8  # both verdicts occur


def test_same_seed_same_results_other_seed_other_results(cfd):
    a = mc.run_montecarlo(cfd, T, 8, horizon=30.0, seed=5, **KEEP)
    b = mc.run_montecarlo(cfd, T, 8, horizon=30.0, seed=5, **KEEP)
    c = mc.run_montecarlo(cfd, T, 8, horizon=30.0, seed=6, **KEEP)
    np.testing.assert_array_equal(a.final_x, b.final_x)
    np.testing.assert_array_equal(a.current_speed, b.current_speed)
    assert not np.array_equal(a.final_x, c.final_x)


@pytest.mark.parametrize(
    "kwargs, field",
    [(dict(samples=0), "samples"), (dict(horizon=0.0), "horizon"), (dict(horizon=-1.0), "horizon"),
     (dict(corridor=0.0), "corridor"), (dict(speed=rj.Fixed(-1.0)), "current speed distribution"),
     (dict(disturbance="large"), "disturbance")],
)
def test_bad_montecarlo_input_is_refused(cfd, kwargs, field):
    args = dict(samples=4, horizon=10.0)
    args.update(kwargs)
    with pytest.raises(rj.ParameterError) as e:
        mc.run_montecarlo(cfd, T, args.pop("samples"), **args)
    assert e.value.field == field


def test_a_plain_number_is_a_fixed_distribution(straight_runner, cfd):
    # speed=0.5 used to fail with "'float' object has no attribute 'to_text'".
    r = mc.run_montecarlo(rj.scale_rudder(cfd, arm_scale=2.2), T, 8, speed=0.5, direction=90, disturbance="none",
                          horizon=100.0, n_profile=11, **KEEP)
    assert r.config["current_speed_dist"] == "fixed:0.5" and r.config["current_direction_dist"] == "fixed:90.0"
    np.testing.assert_array_equal(r.final_y, straight_runner.final_y)


@pytest.mark.parametrize("kwargs, field, rule", [
    (dict(speed=True), "current speed distribution", "a remus_jax.Distribution (for example"),
    (dict(speed=None), "current speed distribution", "or a number (a fixed value, m/s)"),
    (dict(speed=[0.5]), "current speed distribution", "a remus_jax.Distribution (for example"),
    (dict(speed="rayleigh:0.5"), "current speed distribution", "the command line's form"),
    (dict(speed=-0.5), "current speed distribution", "speed must be >= 0"),
    (dict(speed=rj.Uniform(-0.5, 1.0)), "current speed distribution", "0 <= low"),
    (dict(speed=float("nan")), "current speed distribution", "finite"),
    (dict(direction=None), "current direction distribution", "degrees towards"),
    (dict(speed=rj.VonMises(0.0, 1.0)), "current speed distribution", "not of speed"),
    (dict(direction=rj.Rayleigh(0.5)), "current direction distribution", "not of direction"),
    (dict(variation=5.0), "current variation", "a remus_jax.GaussMarkov"),
    (dict(variation="gauss-markov:20,0.1,1"), "current variation", "the command line's form"),
    (dict(disturbance=None), "disturbance", '"default" or "none"'),
    (dict(horizon="300"), "horizon", "must be a number (got '300')"),
    (dict(horizon=True), "horizon", "must be a number (got True)"),
    (dict(horizon=None), "horizon", "must be a number"),
    (dict(horizon=np.array([1.0, 2.0])), "horizon", "must be one number > 0 (s)"),
    (dict(horizon=np.float32(300.0)), "horizon", "float32"),  # the one scalar rule refuses float32 too
    (dict(horizon=float("inf")), "horizon", "must be one number > 0 (s)"),
    (dict(corridor="10"), "corridor", "must be a number (got '10')"),
    (dict(corridor=-10.0), "corridor", "half-width must be one number > 0 (m)"),
    (dict(corridor=True), "corridor", "must be a number (got True)"),
    (dict(thrust=np.float32(7.0)), "thrust", "float32"),
    (dict(samples="4"), "samples", "whole number"), (dict(samples=True), "samples", "whole number"),
    (dict(samples=-1), "samples", ">= 1"), (dict(seed=True), "seed", "whole number"),
    (dict(seed="0"), "seed", "whole number"), (dict(n_times=31.5), "n_times", "not rounded"),
    (dict(keep_tracks=-1), "keep_tracks", "between 0"), (dict(chunk=-8), "chunk", "positive multiple"),
    (dict(group=True), "group", "whole number"), (dict(tails="no"), "tails", "True, False or None"),
    (dict(store=5), "store", "a folder's path"), (dict(progress=5), "progress", "callable"),
    (dict(thrust=[7.0, 8.0]), "thrust", "not a batch"), (dict(thrust="7"), "thrust", "number"),
    (dict(devices=1), "devices", "sequence of jax devices"), (dict(method=5), "method", "Lanes"),
])
def test_arguments_of_the_wrong_type_are_refused_by_name(cfd, kwargs, field, rule):
    args = dict(thrust=T, samples=4, horizon=10.0)
    args.update(kwargs)
    with pytest.raises(rj.ParameterError) as e:
        mc.run_montecarlo(cfd, args.pop("thrust"), args.pop("samples"), **args)
    assert e.value.field == field and rule in str(e.value), str(e.value)


def test_other_parameters_of_the_same_distributions_reuse_the_compiled_draw():
    # The distributions' kinds are compiled, their parameters are values: a sweep over
    # current speeds or directions compiles its draws once.
    from remus_jax._montecarlo._sampling import _draw

    def draw(speed, direction):
        return mc.sample_inputs(3, 0, 5, speed=speed, direction=direction, U0=1.5)

    a = draw(rj.Rayleigh(0.3), rj.VonMises(10, 2))
    compiled = _draw._cache_size()
    b = draw(rj.Rayleigh(0.9), rj.VonMises(250, 7))
    draw(rj.Rayleigh(0.5), rj.VonMises(90, 0))  # concentration 0 too
    assert _draw._cache_size() == compiled
    np.testing.assert_allclose(b["current_speed"], 3.0 * a["current_speed"], rtol=1e-15)  # sigma scales the draw


def test_von_mises_samples_match_scipy():
    import scipy.stats

    x = np.radians(np.asarray(rj.VonMises(0, 4).sample(jax.random.key(2), 20_000)))
    assert scipy.stats.kstest(x, scipy.stats.vonmises(4.0).cdf).pvalue > 0.01


# ---- slowly varying current, storage, resume, devices ---------------------------------

from remus_jax._montecarlo._store import MonteCarloStore  # noqa: E402

import reference  # noqa: E402


@pytest.mark.parametrize(
    "text, rule",
    [("gauss", "steady"), ("gauss-markov:1,2", "3 parameters"), ("gauss-markov:0,0.1,5", "TAU"),
     ("gauss-markov:100,-0.1,5", "standard deviations"), ("gauss-markov:100,x,5", "numbers"),
     ("gauss-markov:inf,0.1,5", "finite")],
)
def test_malformed_current_variation_is_refused(text, rule):
    with pytest.raises(rj.ParameterError, match=rule) as e:
        parse_current_variation(text)
    assert e.value.field == "current variation"


def test_gauss_markov_paths_have_the_stated_statistics():
    gm = rj.GaussMarkov(50, 0.1, 10)
    assert parse_current_variation("steady") is None and parse_current_variation(gm.to_text()) == gm
    assert parse_current_variation("gauss-markov:50,0.1,10") == gm
    ts = np.linspace(0.0, 400.0, 401)
    x = mc.sample_inputs(4, 0, 4000, speed=rj.Fixed(1.0), direction=rj.Fixed(0.0), U0=1.5, variation=gm, ts=ts)
    speed = np.hypot(x["path_cx"], x["path_cy"])
    direction = np.arctan2(x["path_cy"], x["path_cx"])
    np.testing.assert_allclose(speed[:, 0], 1.0, rtol=1e-12)  # starts at the sample's own current
    # Stationary spread after several correlation times, and the exact lag-dt correlation.
    assert np.std(speed[:, -1]) == pytest.approx(0.1, rel=0.05)
    assert np.degrees(np.std(direction[:, -1])) == pytest.approx(10.0, rel=0.05)
    dev = speed[:, 200:] - 1.0
    lag = np.sum(dev[:, 1:] * dev[:, :-1]) / np.sum(dev[:, :-1] ** 2)
    assert lag == pytest.approx(math.exp(-1.0 / 50.0), abs=0.01)


def test_sample_i_depends_on_the_seed_and_i_only():
    kw = dict(speed=rj.Rayleigh(0.5), direction=rj.VonMises(90, 4), U0=1.5)
    whole = mc.sample_inputs(7, 0, 10, **kw)
    part = mc.sample_inputs(7, 6, 10, **kw)
    for k in whole:
        np.testing.assert_array_equal(whole[k][6:], part[k])
    assert not np.array_equal(mc.sample_inputs(8, 0, 10, **kw)["current_speed"], whole["current_speed"])


def test_a_varying_current_moves_the_vehicle_as_scipy_integrates_it(cfd):
    # Independent check: scipy's RK45 on the reference model (Eq. 10 + Eq. 16) with the
    # same piecewise linear current velocity.
    import scipy.integrate

    kw = dict(speed=rj.Fixed(0.4), direction=rj.Fixed(60.0), horizon=60.0, n_times=31, seed=9,
              variation=rj.GaussMarkov(20, 0.2, 30))
    r = mc.run_montecarlo(cfd, T, 8, **kw)
    ts = r.ts
    x = mc.sample_inputs(9, 0, 8, speed=kw["speed"], direction=kw["direction"], U0=1.5, variation=kw["variation"],
                         ts=ts)
    p = reference.totals("cfd")
    for i in (0, 5):
        cx = lambda t: np.interp(t, ts, x["path_cx"][i])  # noqa: E731
        cy = lambda t: np.interp(t, ts, x["path_cy"][i])  # noqa: E731

        def f(t, y):
            d = reference.full_rates(y, p, T)
            return d + np.array([0, 0, 0, cx(t), cy(t), 0])

        def g(t, y):  # and the position relative to the water: the relative velocity, rotated
            return np.concatenate([f(t, y[:6]), reference.full_rates(y[:6], p, T)[3:5]])

        dv, dr, dpsi = x["disturbance"][i]
        # scipy too from node to node of the interpolated current (its kinks): stepped
        # across them, scipy's own error reached 1.8e-7 m at rtol 1e-11.
        y = np.array([1.5, dv, dr, 0, 0, dpsi, 0, 0])
        for a, b in zip(ts[:-1], ts[1:]):
            y = scipy.integrate.solve_ivp(g, (a, b), y, method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        # The solver steps onto the nodes too (stepping across them cost about 1e-5 m). Its
        # local error per step is within rtol (1e-8, the default Lanes) of the state; over
        # the run the global error may reach a multiple of that at the positions' scale:
        # allowed 10 rtol |position|, scipy's own error at rtol 1e-12 negligible beside it.
        # (Measured 3.5e-8 m on one machine; XLA's code, and so the rounding, differs
        # between CPUs, and a measured bound would not hold on another.)
        tol = 10 * rj.Lanes().rtol * max(1.0, float(np.max(np.abs(y[3:8]))))
        assert np.max(np.abs([r.final_x[i] - y[3], r.final_y[i] - y[4]])) < tol
        assert np.max(np.abs([r.water_x[i] - y[6], r.water_y[i] - y[7]])) < tol


@pytest.mark.parametrize("arm", [1.0, 2.2])
def test_closed_form_path_tails_match_stepping_to_the_horizon(cfd, arm):
    # Nominal: the samples settle into their turns; x2.2: onto straight running at x0.
    # After settling the path is computed in closed form; stepping on gives the same
    # positions, headings and statistics to far below the tolerance.
    v = rj.scale_rudder(cfd, arm_scale=arm)
    kw = dict(horizon=150.0, n_times=31, seed=2, variation=rj.GaussMarkov(30, 0.1, 20))
    a = mc.run_montecarlo(v, T, 8, **kw)
    b = mc.run_montecarlo(v, T, 8, tails=False, **kw)
    assert np.all(a.status == 0) and np.all(b.status == 0)
    for name in ("final_x", "final_y", "heading_change", "cross_track", "line_deviation"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-8)
    np.testing.assert_allclose(a.profile_xy, b.profile_xy, rtol=0, atol=1e-8)


def test_no_variation_and_a_zero_sigma_variation_agree(cfd):
    kw = dict(speed=rj.Fixed(0.4), direction=rj.Fixed(60.0), horizon=60.0, n_times=31, seed=9)
    a = mc.run_montecarlo(cfd, T, 8, keep_tracks=8, **kw)
    b = mc.run_montecarlo(cfd, T, 8, variation=rj.GaussMarkov(20, 0, 0), **kw)
    np.testing.assert_allclose(b.final_x, a.final_x, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(b.final_y, a.final_y, rtol=1e-9, atol=1e-9)


def test_deviation_profile_of_a_straight_runner_is_the_drift(straight_runner):
    r = straight_runner
    p = r.deviation_profile()
    np.testing.assert_allclose(p["t"], np.linspace(0, 100, 11))
    np.testing.assert_allclose(p["mean"], 0.5 * np.linspace(0, 100, 11), rtol=1e-9, atol=1e-9)
    assert r.profile_xy.shape == (8, 11, 2)


@pytest.mark.parametrize("method", [rj.Lanes(max_steps=20), rj.OneSystem(max_steps=20), rj.Vmap(max_steps=20)])
def test_a_failing_group_is_redone_per_trajectory_and_reported(cfd, method):
    # Lanes counts each sample's steps; a OneSystem group fails as a whole and is redone
    # sample by sample. Either way every sample reports its own status.
    r = mc.run_montecarlo(cfd, T, 8, horizon=30.0, n_times=31, method=method)
    assert np.all(r.status == 1)  # max_steps_reached, per sample; nothing raised, no NaN hidden
    s = r.summary()
    assert s["failed"] == 8 and s["status_counts"] == {"max_steps_reached": 8}


STORE_KW = dict(horizon=30.0, n_times=31, seed=5, group=4, chunk=4, keep_tracks=2)


def test_store_resumes_after_a_failed_write_and_loses_nothing(cfd, tmp_path, monkeypatch):
    fresh = mc.run_montecarlo(cfd, T, 12, **STORE_KW)
    real = MonteCarloStore._write_arrays
    calls = []

    def flaky(self, a, b, results, tracks):
        calls.append(a)
        if a == 4:  # the second chunk fails part-way: one array written, then an error
            self.root["final_x"][a:b] = results["final_x"]
            raise OSError("disk full")
        real(self, a, b, results, tracks)

    monkeypatch.setattr(MonteCarloStore, "_write_arrays", flaky)
    with pytest.raises(rj.StoreError, match="writing chunk 1 failed.*rerun"):
        mc.run_montecarlo(cfd, T, 12, store=tmp_path / "run", **STORE_KW)
    monkeypatch.setattr(MonteCarloStore, "_write_arrays", real)
    seen = []
    again = mc.run_montecarlo(cfd, T, 12, store=tmp_path / "run", progress=lambda *a: seen.append(a), **STORE_KW)
    assert again.resumed_chunks == 1  # chunk 0 was kept; chunk 1 (written part-way) was redone
    assert seen == [(0, 3, 0), (1, 3, 4), (2, 3, 8), (3, 3, 12)]  # the first before any chunk
    for name in ("final_x", "final_y", "line_deviation", "status", "current_speed", "disturbance", "profile_xy"):
        np.testing.assert_array_equal(getattr(again, name), getattr(fresh, name))  # bitwise
    np.testing.assert_array_equal(again.tracks, fresh.tracks)
    third = mc.run_montecarlo(cfd, T, 12, store=tmp_path / "run", **STORE_KW)
    assert third.resumed_chunks == 3
    np.testing.assert_array_equal(third.final_x, fresh.final_x)


def test_store_of_another_configuration_or_foreign_files_is_refused(cfd, tmp_path):
    mc.run_montecarlo(cfd, T, 8, store=tmp_path / "run", **STORE_KW)
    before = sorted(p.name for p in (tmp_path / "run").iterdir())
    with pytest.raises(rj.StoreError, match="another configuration.*seed"):
        mc.run_montecarlo(cfd, T, 8, store=tmp_path / "run", **dict(STORE_KW, seed=6))
    with pytest.raises(rj.StoreError, match="another configuration.*hull.Yvv"):
        other = rj.Vehicle(hull=cfd.hull.__class__(**{**{f: getattr(cfd.hull, f) for f in cfd.hull.__dataclass_fields__},
                                                       "Yvv": cfd.hull.Yvv * 1.01}), rudder=cfd.rudder)
        mc.run_montecarlo(other, T, 8, store=tmp_path / "run", **STORE_KW)
    assert sorted(p.name for p in (tmp_path / "run").iterdir()) == before
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "todo.txt").write_text("mine")
    with pytest.raises(rj.StoreError, match="not a remus_jax Monte Carlo store"):
        mc.run_montecarlo(cfd, T, 8, store=tmp_path / "notes", **STORE_KW)
    assert (tmp_path / "notes" / "todo.txt").read_text() == "mine"
    (tmp_path / "file").write_text("x")
    with pytest.raises(rj.StoreError, match="is a file"):
        mc.run_montecarlo(cfd, T, 8, store=tmp_path / "file", **STORE_KW)


def test_unwritable_store_is_refused_before_computing(cfd):
    with pytest.raises(rj.StoreError, match="cannot write"):
        mc.run_montecarlo(cfd, T, 8, store="/proc/remus_jax_store", **STORE_KW)


@pytest.mark.parametrize("kwargs, field", [(dict(group=0), "group"), (dict(group=4, chunk=6), "chunk"),
                                           (dict(keep_tracks=9), "keep_tracks"), (dict(n_profile=1), "n_profile"),
                                           (dict(variation="gauss-markov:0,1,1"), "current variation"),
                                           (dict(variation="steady"), "current variation")])
def test_bad_run_settings_are_refused(cfd, kwargs, field):
    with pytest.raises(rj.ParameterError) as e:
        mc.run_montecarlo(cfd, T, 8, horizon=10.0, **kwargs)
    assert e.value.field == field


# The store tests' run (STORE_KW, 14 samples) on two CPU devices in chunks of 8 (two
# groups of 4: one on each device), in a fresh process (the CPU device count is fixed
# when JAX starts its backend), against this process's run on one device in chunks of
# one group: neither the devices nor the chunking changes a bit.
_FIELDS = ("final_x", "final_y", "heading_change", "line_deviation", "cross_track", "status", "profile_xy", "tracks")
_TWO_DEVICES = r"""
import sys
import jax
jax.config.update("jax_num_cpu_devices", 2)
jax.config.update("jax_enable_x64", True)
import numpy as np
import remus_jax as rj
assert len(jax.devices()) == 2
kw = dict(horizon=30.0, n_times=31, seed=5, group=4, chunk=8, keep_tracks=2)
two = rj.run_montecarlo(rj.preset("cfd"), 3.91 * 1.5**2, 14, **kw)
np.savez(sys.argv[1], **{f: getattr(two, f) for f in %r})
""" % (_FIELDS,)


def test_two_cpu_devices_give_bitwise_the_results_of_one(cfd, tmp_path):
    import subprocess
    import sys

    out = tmp_path / "two.npz"
    p = subprocess.run([sys.executable, "-c", _TWO_DEVICES, str(out)], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    two = np.load(out)
    one = mc.run_montecarlo(cfd, T, 14, **STORE_KW)  # this process: one CPU device, chunks of one group
    assert one.summary()["failed"] == 0
    for f in _FIELDS:
        np.testing.assert_array_equal(two[f], getattr(one, f), err_msg=f)  # bitwise


def test_track_statistics_status_is_the_integrations_of_the_final_states_and_the_track():
    # Four samples: a track with a NaN, a final state with a NaN, a final velocity beyond
    # the bound, and a plain one; the codes written out here (remus_jax.Status).
    from remus_jax._montecarlo._statistics import track_statistics

    g, n_t = 4, 5
    ts = np.linspace(0.0, 1.0, n_t)
    x = np.tile(ts, (g, 1))
    y = np.zeros((g, n_t))
    x[0, 2] = np.nan
    final = np.ones((g, 6))
    final[1, 4] = np.nan
    final[2, 1] = 50.0
    out = track_statistics(ts, x, y, np.zeros((g, n_t)), final, 10.0, np.array([0, n_t - 1]), 1, (np.zeros(g),) * 2)
    expected = [rj.Status.non_finite, rj.Status.non_finite, rj.Status.left_bounds, rj.Status.success]
    assert np.asarray(out["status"]).tolist() == [int(s) for s in expected]
