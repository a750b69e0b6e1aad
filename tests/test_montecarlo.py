"""Monte Carlo of currents: sampling, the runner's statistics, determinism, bad input."""

import math

import jax
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import montecarlo as mc

T = 3.91 * 1.5**2


@pytest.mark.parametrize(
    "text, quantity, kind, params",
    [("fixed:0.5", "speed", "fixed", (0.5,)), ("uniform:0,1", "speed", "uniform", (0.0, 1.0)),
     ("rayleigh:0.5", "speed", "rayleigh", (0.5,)), ("lognormal:0.4,0.3", "speed", "lognormal", (0.4, 0.3)),
     ("vonmises:90,4", "direction", "vonmises", (90.0, 4.0)), ("uniform:0,360", "direction", "uniform", (0.0, 360.0))],
)
def test_parse_distribution(text, quantity, kind, params):
    d = mc.parse_distribution(text, quantity)
    assert (d.kind, d.params) == (kind, params)


@pytest.mark.parametrize(
    "text, quantity",
    [("rayleigh", "speed"), ("gauss:1", "speed"), ("fixed:-0.5", "speed"), ("uniform:1,0", "speed"),
     ("uniform:-1,1", "speed"), ("rayleigh:0", "speed"), ("fixed:a", "speed"), ("uniform:1", "speed"),
     ("fixed:nan", "speed"), ("vonmises:90,-1", "direction"), ("rayleigh:1", "direction")],
)
def test_malformed_distributions_are_refused(text, quantity):
    with pytest.raises(rj.ParameterError, match=f"current {quantity} distribution"):
        mc.parse_distribution(text, quantity)


def test_samples_have_the_stated_statistics():
    key = jax.random.key(1)
    n = 40_000
    ray = np.asarray(mc.parse_distribution("rayleigh:0.5", "speed").sample(key, n))
    assert ray.mean() == pytest.approx(0.5, rel=0.02) and ray.min() >= 0
    uni = np.asarray(mc.parse_distribution("uniform:0.2,0.4", "speed").sample(key, n))
    assert uni.min() >= 0.2 and uni.max() <= 0.4
    logn = np.asarray(mc.parse_distribution("lognormal:0.4,0.3", "speed").sample(key, n))
    assert np.median(logn) == pytest.approx(0.4, rel=0.02)
    vm = np.asarray(mc.parse_distribution("vonmises:90,4", "direction").sample(key, n))
    assert math.degrees(math.atan2(np.mean(np.sin(vm)), np.mean(np.cos(vm)))) == pytest.approx(90.0, abs=1.0)
    fixed = np.asarray(mc.parse_distribution("fixed:45", "direction").sample(key, 3))
    np.testing.assert_allclose(fixed, math.radians(45.0))


def test_a_stable_vehicle_runs_straight_and_drifts_with_the_current(cfd):
    stable = rj.scale_rudder(cfd, arm_scale=2.2)
    r = mc.run_montecarlo(stable, T, 8, speed="fixed:0.5", direction="fixed:90", disturbance="none",
                          horizon=100.0, n_times=31)
    # Heading stays 0; the relative motion is x0; the ground track is (U0 t, Uc t).
    np.testing.assert_allclose(r.final_x, 150.0, rtol=1e-9)
    np.testing.assert_allclose(r.final_y, 50.0, rtol=1e-9)
    np.testing.assert_allclose(r.heading_change, 0.0, atol=1e-12)
    np.testing.assert_allclose(r.line_deviation, 0.0, atol=1e-9)
    np.testing.assert_allclose(r.cross_track, 50.0, rtol=1e-9)
    assert not np.any(r.in_corridor)
    s = r.summary()
    assert s["samples"] == 8 and s["failed"] == 0 and s["mean_final_position"] == pytest.approx([150.0, 50.0])


def test_the_nominal_vehicle_circles_near_the_start_in_calm_water(cfd):
    r = mc.run_montecarlo(cfd, T, 8, speed="fixed:0", direction="fixed:0", horizon=150.0, n_times=31, seed=3)
    R = 2.9374
    assert np.all(np.hypot(r.final_x, r.final_y) < 2 * R + 15)  # the transient, then a circle
    assert np.all(np.abs(r.heading_change) > 2 * math.pi)  # several turns
    assert np.all(r.in_corridor == (r.cross_track <= 10.0))


def test_same_seed_same_results_other_seed_other_results(cfd):
    # (8 samples and 31 save times in every runner test: one compilation for all of them.)
    a = mc.run_montecarlo(cfd, T, 8, horizon=30.0, n_times=31, seed=5)
    b = mc.run_montecarlo(cfd, T, 8, horizon=30.0, n_times=31, seed=5)
    c = mc.run_montecarlo(cfd, T, 8, horizon=30.0, n_times=31, seed=6)
    np.testing.assert_array_equal(a.final_x, b.final_x)
    np.testing.assert_array_equal(a.current_speed, b.current_speed)
    assert not np.array_equal(a.final_x, c.final_x)


@pytest.mark.parametrize(
    "kwargs, field",
    [(dict(samples=0), "samples"), (dict(horizon=0.0), "horizon"), (dict(horizon=-1.0), "horizon"),
     (dict(corridor=0.0), "corridor"), (dict(speed="fixed:-1"), "current speed distribution"),
     (dict(disturbance="large"), "disturbance")],
)
def test_bad_montecarlo_input_is_refused(cfd, kwargs, field):
    args = dict(samples=4, horizon=10.0)
    args.update(kwargs)
    with pytest.raises(rj.ParameterError) as e:
        mc.run_montecarlo(cfd, T, args.pop("samples"), **args)
    assert e.value.field == field


def test_von_mises_samples_match_scipy():
    import scipy.stats

    x = np.asarray(mc.parse_distribution("vonmises:0,4", "direction").sample(jax.random.key(2), 20_000))
    assert scipy.stats.kstest(x, scipy.stats.vonmises(4.0).cdf).pvalue > 0.01
