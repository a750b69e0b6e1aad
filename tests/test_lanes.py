"""The lanes integrator is diffrax's Tsit5 with diffrax's PIDController, step for step.

On the same inputs, the lanes' Tsit5 step and its step-size decision are bitwise those
of diffrax's `Tsit5().step` and `PIDController.adapt_step_size` (both jitted and
vmapped). Whole trajectories, integrated one at a time by `diffeqsolve` and together by
the compiled lanes loop, take the same accepted and rejected steps, at accepted step
times equal to 1e-12 (bitwise in the runs here), forwards, backwards and in a current.
The lanes are compiled as one program, as every caller compiles them: run eagerly, the
first vector-field evaluation executes op by op, rounds differently from the fused
program, and the error estimate (a small difference of stage increments) turns that
rounding into a relative 1e-9 of the next step."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax._current import CalmWater, Current
from remus_jax._fields import rates_components
from remus_jax._equilibria import find_equilibria
from remus_jax._integrate import _lanes
from remus_jax._integrate._field import ModelField
from remus_jax._integrate._lanes import adapt_step, lanes_final, tsit5_step
from remus_jax._integrate._tails import tails_of

T = 3.91 * 1.5**2


def _field(t, y, args):
    model, current = args
    return rj.rates(model, y, t, current)


def _lanes_jitted(model, y0, t0, t1, current, rtol, atol, record):
    # Compiled as one program, as every caller of lanes_final compiles it. (Called
    # eagerly, its first vector-field evaluation runs op by op outside the loop, rounds
    # differently from a fused program, and the error estimate amplifies that.)
    run = jax.jit(lambda m, y, c: lanes_final(ModelField(m, c), y, t0, t1, None, jnp.asarray(150.0), rtol, atol,
                                              100_000, None, record))
    return run(model, y0, current)


def _diffrax_steps(model, y0, t0, t1, rtol, atol, current):
    # One vector field and array arguments: diffeqsolve compiles once per tolerance and
    # kind of current, not once per trajectory.
    sol = diffrax.diffeqsolve(diffrax.ODETerm(_field), diffrax.Tsit5(), jnp.asarray(float(t0)), jnp.asarray(float(t1)),
                              None, jnp.asarray(y0), args=(model, current),
                              stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
                              saveat=diffrax.SaveAt(steps=True), max_steps=4096)
    ts = np.asarray(sol.ts)
    return ts[np.isfinite(ts)], int(sol.stats["num_steps"])


@pytest.mark.parametrize("rtol, atol", [(1e-6, 1e-8), (1e-9, 1e-11)])
def test_accepted_step_times_equal_diffraxs_for_single_trajectories(cfd, rtol, atol):
    model = rj.compile_model(cfd, T)
    rng = np.random.default_rng(11)
    y0 = rng.uniform([0.2, -0.7, -0.7], [2.2, 0.7, 0.7], size=(5, 3))
    record = 2048
    _, status, _, _, (times, steps) = _lanes_jitted(model, jnp.asarray(y0), 0.0, 40.0, CalmWater(), rtol, atol,
                                                    record)
    assert np.all(np.asarray(status) == 0)
    for i in range(5):
        want, tried = _diffrax_steps(model, y0[i], 0.0, 40.0, rtol, atol, CalmWater())
        assert int(steps[i]) == tried  # accepted and rejected alike
        got = np.asarray(times[i])
        got = got[np.isfinite(got)]
        assert got.size == want.size, (got.size, want.size)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_the_step_size_decision_is_diffraxs_on_the_same_inputs():
    rng = np.random.default_rng(3)
    n = 4000
    y0 = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-3, 1, size=(n, 3))
    y1 = y0 + rng.normal(size=(n, 3)) * 1e-2
    err = rng.normal(size=(n, 3)) * 10.0 ** rng.uniform(-12, -4, size=(n, 3))
    err[:10] = 0.0  # a zero error: the largest factor
    err[10:20, 1] = np.nan  # a failed stage: rejected, smallest factor
    y1[20:30, 2] = np.nan
    t0 = rng.uniform(0, 50, n)
    t1 = t0 + 10.0 ** rng.uniform(-4, 0, n)
    rtol, atol = 1e-7, 1e-9
    ctrl = diffrax.PIDController(rtol=rtol, atol=atol)
    state = (jnp.array(1.0), jnp.array(1.0), False)

    def theirs(a, b, y, z, e):
        e = jnp.where(jnp.isnan(e), jnp.inf, e)  # as diffeqsolve's loop does before asking the controller
        keep, nt0, nt1, _, _, _ = ctrl.adapt_step_size(a, b, y, z, None, e, 5, state)
        return keep, nt0, nt1

    want = jax.jit(jax.vmap(theirs))(jnp.asarray(t0), jnp.asarray(t1), jnp.asarray(y0), jnp.asarray(y1),
                                     jnp.asarray(err))
    cols = lambda a: tuple(jnp.asarray(a[:, i]) for i in range(3))  # noqa: E731
    got = jax.jit(lambda *a: adapt_step(*a, rtol, atol))(jnp.asarray(t0), jnp.asarray(t1), cols(y0), cols(y1),
                                                          cols(err))
    for g, w in zip(got, want):  # bitwise
        np.testing.assert_array_equal(np.asarray(g), np.asarray(w))


def test_the_tsit5_step_is_diffraxs_to_rounding(cfd):
    model = rj.compile_model(cfd, T)
    rng = np.random.default_rng(4)
    y0 = rng.uniform([0.2, -0.7, -0.7], [2.2, 0.7, 0.7], size=(64, 3))
    h = 10.0 ** rng.uniform(-3, -0.5, 64)
    term = diffrax.ODETerm(lambda t, y, _: rj.rates(model, y))
    solver = diffrax.Tsit5()

    def theirs(y, dt):
        f0 = rj.rates(model, y)
        y1, err, _, _, _ = solver.step(term, 0.0, dt, y, None, (False, f0), False)
        return y1, err

    w1, werr = jax.jit(jax.vmap(theirs))(jnp.asarray(y0), jnp.asarray(h))
    field = lambda t, y: rates_components(model, t, y, CalmWater())  # noqa: E731
    cols = tuple(jnp.asarray(y0[:, i]) for i in range(3))
    g1, gerr, _ = jax.jit(lambda c, hh: tsit5_step(field, jnp.zeros(64), hh, c, field(0.0, c)))(cols, jnp.asarray(h))
    scale = np.abs(h)[:, None] * np.max(np.abs(np.asarray(jax.vmap(lambda y: rj.rates(model, y))(jnp.asarray(y0)))))
    np.testing.assert_array_equal(np.stack(g1, -1), np.asarray(w1))  # bitwise
    np.testing.assert_array_equal(np.stack(gerr, -1), np.asarray(werr))
    assert np.all(np.isfinite(scale))


def test_accepted_step_times_equal_diffraxs_backwards_and_with_a_current(cfd):
    model = rj.compile_model(cfd, T)
    cur = Current.from_degrees(0.4, 30.0)
    y0 = np.array([[1.3, 0.1, -0.05, 0.0, 0.0, 0.2], [0.9, -0.2, 0.3, 5.0, -1.0, 1.0]])
    for t1 in (30.0, -0.3):  # backwards the fast sway-yaw mode blows up within about 0.5 s
        _, status, _, _, (times, steps) = _lanes_jitted(model, jnp.asarray(y0), 0.0, t1, cur, 1e-8, 1e-10, 2048)
        assert np.all(np.asarray(status) == 0)
        for i in range(2):
            want, tried = _diffrax_steps(model, y0[i], 0.0, t1, 1e-8, 1e-10, cur)
            assert int(steps[i]) == tried
            got = np.asarray(times[i])
            got = got[np.isfinite(got)]
            assert got.size == want.size
            np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("save_ts", [(7.5, 15.0), (0.0,)])
def test_steps_after_the_last_save_time_are_diffraxs_up_to_t1(cfd, save_ts):
    """Save times that end before t1 (a field's last kink inside the run; only t0): past
    the last one the lanes step on to t1, taking diffrax's steps with
    `ClipStepSizeController(step_ts=save_ts)` (before, the step was clipped back onto
    the last save time, zero-length steps until max_steps)."""
    model = rj.compile_model(cfd, T)
    y0 = np.array([[1.3, 0.1, -0.05], [0.9, -0.2, 0.3]])
    ts = jnp.asarray(save_ts)
    run = jax.jit(lambda m, y: lanes_final(ModelField(m, CalmWater()), y, 0.0, 30.0, None, jnp.asarray(150.0), 1e-8,
                                           1e-10, 100_000, None, 2048, ts, (0,)))
    _, status, _, _, (times, steps), saved = run(model, jnp.asarray(y0))
    assert np.all(np.asarray(status) == 0)
    for i in range(2):
        controller = diffrax.ClipStepSizeController(diffrax.PIDController(rtol=1e-8, atol=1e-10), step_ts=ts)
        sol = diffrax.diffeqsolve(diffrax.ODETerm(_field), diffrax.Tsit5(), 0.0, 30.0, None, jnp.asarray(y0[i]),
                                  args=(model, CalmWater()), stepsize_controller=controller,
                                  saveat=diffrax.SaveAt(steps=True), max_steps=4096)
        want = np.asarray(sol.ts)
        want = want[np.isfinite(want)]
        assert int(steps[i]) == int(sol.stats["num_steps"])
        got = np.asarray(times[i])
        got = got[np.isfinite(got)]
        assert got.size == want.size and got[-1] == 30.0
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        assert np.all(np.isin(np.asarray(save_ts)[np.asarray(save_ts) > 0], got))  # stepped onto each
    assert np.all(np.isfinite(np.asarray(saved)))


def test_final_states_equal_diffraxs_to_rounding(cfd):
    rng = np.random.default_rng(12)
    y0 = rng.uniform([0.2, -0.7, -0.7], [2.2, 0.7, 0.7], size=(16, 3))
    final, status = rj.simulate_final(cfd, T, y0, 25.0, method=rj.Lanes(rtol=1e-7, atol=1e-9))
    ref, _ = rj.simulate_final(cfd, T, y0, 25.0, method=rj.Vmap(rtol=1e-7, atol=1e-9))
    assert np.all(status == 0)
    np.testing.assert_allclose(final, ref, rtol=0, atol=1e-12)


def test_a_rudder_function_is_evaluated_per_trajectory(cfd):
    # A constant rudder given as a function and as a number: the same final states.
    y0 = np.array([[1.5, 0.0, 0.0], [1.2, 0.1, -0.1]])
    a, _ = rj.simulate_final(cfd, T, y0, 20.0, rudder=0.1)
    b, _ = rj.simulate_final(cfd, T, y0, 20.0, rudder=lambda t, y: 0.1 + 0.0 * y[0])
    c, _ = rj.simulate_final(cfd, T, y0, 20.0, rudder=0.1, method=rj.Vmap())
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)
    np.testing.assert_allclose(a, c, rtol=0, atol=1e-7)
    assert np.max(np.abs(a - rj.simulate_final(cfd, T, y0, 20.0)[0])) > 1e-3


def test_a_fixed_rudder_beyond_the_maximum_deflection_is_refused(cfd):
    limit = float(cfd.rudder.max_deflection)
    for call in (lambda: rj.simulate_final(cfd, T, np.ones((2, 3)), 5.0, rudder=1.01 * limit),
                 lambda: rj.simulate(cfd, T, [1.5, 0.0, 0.0], [0.0, 1.0], rudder=-1.01 * limit),
                 lambda: rj.find_equilibria(cfd, T, rudder=1.01 * limit)):
        with pytest.raises(rj.ParameterError) as e:
            call()
        assert e.value.field == "rudder"
    rj.simulate_final(cfd, T, np.ones((2, 3)), 1.0, rudder=limit)  # at the limit: accepted


def _compiled(fn, compaction):
    # A fresh function, traced anew (compact_widths is read when a program is traced).
    out = jax.jit(lambda: fn(compaction))()
    jax.block_until_ready(out)
    return jax.tree.map(np.asarray, out)


@pytest.mark.parametrize("case", ["linear_tails", "events_and_lane_args", "saves_path_tails_own_currents"])
def test_compaction_gives_bitwise_the_results_of_one_loop_over_all_lanes(cfd, monkeypatch, case):
    # With COMPACT_MIN 8 a batch of 200 runs at widths 200, 56 and 16: the lanes still
    # running are gathered twice, those done are written back in their place. Every case
    # ends its trajectories at very different times, so the gathers do move lanes.
    model = rj.compile_model(cfd, T)
    rng = np.random.default_rng(21)
    n = 200
    assert _lanes.compact_widths(n) == (200,)
    monkeypatch.setattr(_lanes, "COMPACT_MIN", 8)
    assert _lanes.compact_widths(n) == (200, 56, 16)
    rtol, atol = 1e-7, 1e-9
    bound = jnp.asarray(150.0)
    if case == "linear_tails":
        y0 = jnp.asarray(rj.sample_box(n, 1.5, seed=3))
        tails = tails_of(model, find_equilibria(model), rtol=rtol, atol=atol).astuple(jnp.float64)

        def fn(compaction):
            return lanes_final(ModelField(model), y0, 0.0, 60.0, None, bound, rtol, atol, 100_000, tails, 64,
                               compaction=compaction)
    elif case == "events_and_lane_args":
        # Each trajectory its own rudder, end time and heading to reach (an event).
        y0 = jnp.asarray(np.column_stack([np.full(n, 1.5), np.zeros((n, 5))]))
        la = {"dr": jnp.asarray(rng.uniform(-0.2, 0.2, n)), "target": jnp.asarray(rng.uniform(0.3, 3.0, n))}
        t1 = jnp.asarray(rng.uniform(5.0, 40.0, n))
        event = lambda t, y, a: jnp.abs(y[5]) - a["target"]  # noqa: E731
        field = lambda t, y, a: rates_components(model, t, y, CalmWater(), a["dr"])  # noqa: E731

        def fn(compaction):
            return lanes_final(field, y0, 0.0, t1, la, bound, rtol, atol, 100_000, event=event, compaction=compaction)
    else:
        y0 = jnp.asarray(np.column_stack([rj.sample_box(n, 1.5, seed=4), rng.normal(size=(n, 3))]))
        # Each trajectory in its own current (the current's leaves go with the lanes).
        cur = Current.from_degrees(jnp.asarray(rng.uniform(0.0, 0.5, n)), jnp.asarray(rng.uniform(0, 360, n)))
        ts = jnp.linspace(0.0, 80.0, 9)
        tails = tails_of(model, find_equilibria(model), rtol=rtol, atol=atol, horizon=80.0).astuple(jnp.float64)

        def fn(compaction):
            return lanes_final(ModelField(model, cur), y0, 0.0, 80.0, None, bound, rtol, atol, 100_000, tails, 0, ts,
                               (3, 4, 5), compaction=compaction)
    compacted = _compiled(fn, True)
    one_loop = _compiled(fn, False)
    for a, b in zip(jax.tree.leaves(compacted), jax.tree.leaves(one_loop)):
        np.testing.assert_array_equal(a, b)
    status = compacted[1]
    assert np.all(status == 0)
    if case == "events_and_lane_args":  # most stop at their heading, the rest at their t1
        hit = np.isfinite(compacted[-1])
        assert 0.3 * n < hit.sum() < n
    else:  # finished by their tails at different times
        which = compacted[2]
        assert np.mean(which >= 0) > 0.5


def test_compaction_must_be_a_bool(cfd):
    with pytest.raises(rj.ParameterError, match="method.compaction: must be True or False"):
        rj.simulate_final(cfd, T, np.array([[1.5, 0.0, 0.0]]), 1.0, method=rj.Lanes(compaction="yes"))
    for bad, rule in (("no", "must be True or False"), (False, "manoeuvres always compact")):
        with pytest.raises(rj.ParameterError, match=f"method.compaction: {rule}"):
            rj.turning_test(cfd, T, method=rj.Lanes(compaction=bad))


def test_compaction_at_the_real_widths_changes_no_settling_time(cfd):
    # A portrait's chunk of 2,048 at the default widths (2,048 then 512): the settling
    # times, the most rounding-sensitive output (a step decided on a rounding), are
    # bitwise those of one loop. (The RMS norm as a dot over the components rounded
    # differently at the two widths and moved 4 of these settling times by up to 3e-8 s.)
    assert _lanes.compact_widths(2048) == (2048, 512)
    model = rj.compile_model(cfd, T)
    y0 = jnp.asarray(rj.sample_box(2048, 1.5, seed=3))
    rtol, atol = 1e-8, 1e-10
    tails = tails_of(model, find_equilibria(model), rtol=rtol, atol=atol).astuple(jnp.float64)

    def fn(compaction):
        return lanes_final(ModelField(model), y0, 0.0, 100.0, None, jnp.asarray(150.0), rtol, atol, 100_000, tails,
                           compaction=compaction)

    compacted, one_loop = _compiled(fn, True), _compiled(fn, False)
    for a, b in zip(compacted, one_loop):
        np.testing.assert_array_equal(a, b)
    assert np.all(compacted[1] == 0) and np.mean(compacted[2] >= 0) > 0.9  # settled by their tails
