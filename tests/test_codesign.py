"""Co-design of the rudder and the gains: the expected closed-loop cost against an
independent time mean of the closed loop, its gradient through diffrax's checkpointed
adjoint against central differences, failed samples masked, and the optimiser's runs."""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import reproduce
from helpers import check_figures, check_wrote_lines, strict_json
from remus_jax.cli import main

U0 = 1.5
VEHICLE = rj.preset("cfd")
THRUST = rj.thrust_for_speed(VEHICLE, U0)
SPEED = rj.Rayleigh(0.3)
DIRECTION = rj.Uniform(0, 360)
# One small problem for the gradient tests (each compiles once): 8 currents, 20 s, the
# solver tight enough for central differences to check the adjoint to 1e-5.
N, T1 = 8, 20.0
TIGHT = rj.Vmap(rtol=1e-10, atol=1e-12, max_steps=1000)
CURRENTS = rj.sample_currents(1, N, SPEED, DIRECTION)
DISTURBANCES = np.asarray(rj.sample_disturbances(1, N, U0))
LOS = rj.LineOfSight(ki=0.3)
PARAMS = {"area_scale": 1.2, "arm_scale": 1.1, "kp": 2.0, "ki": 0.2, "kd": 1.5, "lookahead": 6.0, "los_ki": 0.3}
WEIGHT, SIZE_WEIGHT = 100.0, 0.01
STEPS = 4  # Adam steps per run of the reproduce entry's co-design (its default 20)


def cost(params, disturbances=DISTURBANCES):
    return rj.closed_loop_cost(params, VEHICLE, THRUST, LOS, CURRENTS, t1=T1, weight=WEIGHT, size_weight=SIZE_WEIGHT,
                               disturbances=disturbances, method=TIGHT)


def central_differences(params, disturbances=DISTURBANCES, h=1e-4):
    """dJ/dp by central differences with a relative step h."""
    out = {}
    for name, value in params.items():
        up, down = dict(params), dict(params)
        up[name], down[name] = value * (1 + h), value * (1 - h)
        out[name] = (float(cost(up, disturbances).cost) - float(cost(down, disturbances).cost)) / (2 * h * value)
    return out


# ---------------------------------------------------------------------------------------
# Inputs are checked at the edge


def test_bad_inputs_are_refused_by_name():
    def field(fn, **kw):
        with pytest.raises(rj.ParameterError) as e:
            fn(**kw)
        return e.value.field

    def c(**kw):
        args = dict(params=PARAMS, vehicle=VEHICLE, thrust=THRUST, controller=LOS, currents=CURRENTS, t1=T1)
        args.update(kw)
        return rj.closed_loop_cost(**args)

    assert field(c, params={"rudder_size": 1.0}) == "params"
    assert field(c, params={"lookahead": 6.0}, controller=rj.HeadingAutopilot()) == "params"
    assert field(c, params={"area_scale": -1.0}) == "params.area_scale"
    assert field(c, params={"kp": float("nan")}) == "params.kp"
    assert field(c, params={"lookahead": 0.0}) == "params.lookahead"
    assert field(c, currents=rj.Current(speed=0.3, direction=0.0)) == "currents"
    assert field(c, controller="pid") == "controller"
    assert field(c, controller=rj.HeadingAutopilot(kp=jnp.array([1.0, 2.0]))) == "controller"
    assert field(c, weight=-1.0) == "weight"
    assert field(c, size_weight=float("inf")) == "size_weight"
    assert field(c, t1=0.0) == "t1"
    assert field(c, ts=np.linspace(0.0, 2 * T1, 5)) == "ts"
    assert field(c, disturbances=np.zeros((N, 2))) == "disturbances"
    assert field(c, method=rj.Lanes()) == "method"

    def d(**kw):
        args = dict(vehicle=VEHICLE, thrust=THRUST, controller=LOS, currents=CURRENTS, t1=T1)
        args.update(kw)
        return rj.codesign(**args)

    assert field(d, free=("kp", "rudder_size")) == "free"
    assert field(d, free=("area_scale",)) == "free"  # no gain left for the comparisons
    assert field(d, bounds={"kp": (3.0, 1.0)}) == "bounds.kp"
    assert field(d, bounds={"kp": (0.0, 1.0)}) == "bounds.kp"
    assert field(d, bounds={"kp": (5.0, 10.0)}) == "bounds.kp"  # the start, kp = 2, lies outside
    assert field(d, bounds={"gain": (1.0, 2.0)}) == "bounds"
    assert field(d, steps=-1) == "steps"
    assert field(d, optimiser="adam") == "optimiser"
    assert field(d, margin=-0.1) == "margin"
    assert field(d, free=("los_ki", "kp"), controller=rj.LineOfSight(ki=0.0)) == "bounds.los_ki"  # log(0)


def test_apply_codesign_scales_the_rudder_and_sets_the_gains():
    v, c = rj.apply_codesign(PARAMS, VEHICLE, LOS)
    assert float(v.rudder.area) == pytest.approx(1.2 * float(VEHICLE.rudder.area), rel=1e-15)
    assert float(v.rudder.arm) == pytest.approx(1.1 * float(VEHICLE.rudder.arm), rel=1e-15)
    assert (float(c.autopilot.kp), float(c.lookahead), float(c.ki)) == (2.0, 6.0, 0.3)
    assert rj.codesign_parameters(v, c) == dict(PARAMS, area_scale=1.0, arm_scale=1.0)
    _, h = rj.apply_codesign({"kd": 3.0}, VEHICLE, rj.HeadingAutopilot())
    assert isinstance(h, rj.HeadingAutopilot) and float(h.kd) == 3.0 and float(h.kp) == 2.0
    assert set(rj.codesign_parameters(VEHICLE, h)) == {"area_scale", "arm_scale", "kp", "ki", "kd"}
    assert set(rj.tables.CODESIGN_PARAMETERS) == set(rj.tables.DEFAULT_CODESIGN_BOUNDS)


# ---------------------------------------------------------------------------------------
# The cost


# One compiled gradient for both gradient tests (the disturbances are traced).
GRAD = jax.jit(jax.grad(lambda p, d: cost(p, d).cost))


def assert_matches(g, fd):
    # Discretise-then-optimise gives the derivative of the discrete solution; at rtol 1e-10
    # it differs from the smooth one by about 1e-7 relative. Central differences with a
    # relative step of 1e-4 add a truncation of order 1e-8 and resolve a derivative only
    # to about 1e-9 absolute (the adaptive steps make J smooth to about 1e-13 of J ~ 0.3,
    # over 2 h p ~ 3e-4): 1e-5 relative, or 1e-8 absolute for the smallest component.
    assert set(g) == set(fd)
    for name in fd:
        assert float(g[name]) == pytest.approx(fd[name], rel=1e-5, abs=1e-8), name


def test_the_gradient_through_the_checkpointed_adjoint_matches_central_differences():
    g = GRAD(PARAMS, DISTURBANCES)
    fd = central_differences(PARAMS)
    assert_matches(g, fd)
    # Every parameter matters here (no gradient is zero by construction).
    assert min(abs(v) for v in fd.values()) > 1e-4


def test_a_failed_sample_is_left_out_of_the_cost_and_its_gradient_and_counted():
    # Sample 2 starts with a sway of 5 m/s and a yaw rate of 20 rad/s: it runs out of
    # steps (diffrax fills its saves with inf), the others finish.
    d = DISTURBANCES.copy()
    d[2] = (5.0, 20.0, 0.0)
    c = cost(PARAMS, d)
    assert [rj.Status(int(s)).name for s in c.status].count("max_steps_reached") == 1
    assert int(c.status[2]) == 1 and int(c.failed) == 1
    assert math.isnan(float(c.sample_tracking[2])) and math.isnan(float(c.sample_effort[2]))
    ok = np.arange(N) != 2
    want = (np.mean(np.asarray(c.sample_tracking)[ok]) + WEIGHT * np.mean(np.asarray(c.sample_effort)[ok])
            + SIZE_WEIGHT * float(c.size))
    assert float(c.cost) == pytest.approx(want, rel=1e-13)
    assert c.to_dict()["failures"] == {"max_steps_reached": 1}
    g = GRAD(PARAMS, d)
    assert all(np.isfinite(float(v)) for v in g.values())
    assert_matches(g, central_differences(PARAMS, d))


def test_a_steady_current_does_not_disturb_a_heading_autopilot():
    # In a steady uniform current the relative dynamics are those of calm water
    # (docs/theory.md): the heading autopilot's cost, from the disturbances alone, is the
    # same in the sampled currents as in calm water.
    calm = rj.Current(speed=np.zeros(N), direction=np.zeros(N))
    params = {"kp": 2.0, "ki": 0.2, "kd": 1.5}

    def c(currents):
        return rj.closed_loop_cost(params, VEHICLE, THRUST, rj.HeadingAutopilot(), currents, t1=T1, weight=1.0,
                                   disturbances=DISTURBANCES, method=TIGHT)

    a, b = c(CURRENTS), c(calm)
    assert int(a.failed) == 0 and float(a.tracking) > 0
    # The positions differ, and enter the step-size control: equal to the solver's rtol 1e-10
    # over 20 s, about 1e-8.
    np.testing.assert_allclose(np.asarray(a.sample_tracking), np.asarray(b.sample_tracking), rtol=1e-8)
    np.testing.assert_allclose(np.asarray(a.sample_effort), np.asarray(b.sample_effort), rtol=1e-8)


def test_a_rudder_that_cannot_stall_has_a_finite_gradient_when_traced(cfd):
    # Traced inside jit, an infinite stall angle keeps the stall's where in the field
    # (it cannot be told from a finite one); its branch not taken must not make a NaN.
    y = jnp.array([1.4, 0.05, 0.1])

    def f(vehicle, y):
        return jnp.sum(rj.rates(rj.compile_model(vehicle, THRUST), y, rudder=0.05) ** 2)

    traced = jax.jit(jax.grad(f, argnums=1))(cfd, y)
    concrete = jax.grad(f, argnums=1)(cfd, y)  # a concrete inf: the field without the stall
    assert np.all(np.isfinite(np.asarray(traced)))
    np.testing.assert_allclose(np.asarray(traced), np.asarray(concrete), rtol=1e-14)


# ---------------------------------------------------------------------------------------
# The optimiser, the comparisons and the answer (the reproduce entry's samples and
# horizon, so its compiled value and gradient; fewer Adam steps than its 20: each step
# is one more call of the same program, and what is checked holds after any number)


@pytest.fixture(scope="module")
def answer(tmp_path_factory):
    out = tmp_path_factory.mktemp("codesign")
    return reproduce.codesign_stability(out, steps=STEPS), out


def test_codesign_reports_three_runs_each_no_worse_than_its_start(answer):
    res, out = answer
    d = res["result"]
    assert set(d["runs"]) == {"codesign", "gains_only", "passive_stable"}
    passive = rj.optimise_rudder(VEHICLE, 0.05)
    for name, r in d["runs"].items():
        assert len(r["history"]) == d["settings"]["steps"] + 1 == STEPS + 1
        assert r["cost"]["cost"] == min(r["history"]) == r["history"][r["best_step"]]
        assert r["cost"]["cost"] <= r["start_cost"]["cost"]
        assert r["cost"]["failed"] == 0
        p = r["params"]
        for k, (lo, hi) in d["settings"]["bounds"].items():
            if k in r["free"]:
                assert lo * (1 - 1e-12) <= p[k] <= hi * (1 + 1e-12), (name, k)
        margin = float(rj.stability_margin(rj.scale_rudder(VEHICLE, p["area_scale"], p["arm_scale"])))
        assert r["stability_margin"] == pytest.approx(margin, rel=1e-12)
        assert r["straight_line_stable"] == (margin > 0)
    g, s = d["runs"]["gains_only"], d["runs"]["passive_stable"]
    assert (g["params"]["area_scale"], g["params"]["arm_scale"]) == (1.0, 1.0)
    assert s["params"]["area_scale"] == pytest.approx(float(passive.area_scale), rel=1e-12)
    assert s["params"]["arm_scale"] == pytest.approx(float(passive.arm_scale), rel=1e-12)
    assert s["stability_margin"] >= 0.05 - 1e-9 and g["stability_margin"] < 0
    # The three start from the same gains: the nominal and the co-design from one point.
    assert d["runs"]["codesign"]["history"][0] == g["history"][0]
    assert d["answer"]["stability_pays"] == (s["cost"]["cost"] < g["cost"]["cost"])
    assert (out / "codesign_history.png").stat().st_size > 1000


def test_the_cost_is_the_time_mean_of_the_closed_loop_written_out(answer):
    # The co-designed run's cost parts against the same design simulated by the lanes (an
    # independent integrator of the closed loop, rtol 1e-8), the squared errors averaged
    # by numpy's trapezoidal rule. The cost's solver runs at rtol 1e-6 over 40 s: the two
    # agree to about 1e-5 of each time mean.
    res, _ = answer
    s, run = res["result"]["settings"], res["result"]["runs"]["codesign"]
    n, t1 = s["samples"], s["t1"]
    currents = rj.sample_currents(0, n, SPEED, DIRECTION)
    d = np.asarray(rj.sample_disturbances(0, n, U0))
    v, los = rj.apply_codesign(run["params"], VEHICLE, rj.LineOfSight(ki=0.3))
    y0 = np.zeros((n, 6))
    y0[:, 0], y0[:, 1], y0[:, 2], y0[:, 5] = U0, d[:, 0], d[:, 1], d[:, 2]
    r = rj.simulate_closed_loop(v, THRUST, los, y0, t1, current=currents)
    assert np.all(np.asarray(r.status) == 0) and run["cost"]["failed"] == 0
    ts = np.asarray(r.ts)
    track = np.mean(np.trapezoid(np.asarray(r.cross_track) ** 2, ts, axis=1) / t1)
    effort = np.mean(np.trapezoid(np.asarray(r.rudder) ** 2, ts, axis=1) / t1)
    assert run["cost"]["tracking"] == pytest.approx(track, rel=1e-4)
    assert run["cost"]["effort"] == pytest.approx(effort, rel=1e-4)
    p = run["params"]
    assert run["cost"]["size"] == pytest.approx((p["area_scale"] - 1) ** 2 + (p["arm_scale"] - 1) ** 2, rel=1e-14)
    assert s["size_weight"] == 0.0
    assert run["cost"]["cost"] == pytest.approx(track + s["weight"] * effort, rel=1e-4)


def test_the_reproduce_statements_carry_the_computed_numbers(answer):
    res, _ = answer
    first, second = res["statements"]
    d = res["result"]
    saving = d["answer"]["saving_passive_vs_gains_only"]
    assert f"{abs(saving):.0%}" in first["computed"] and first["verdict"] == "new result"
    assert f"{d['runs']['codesign']['params']['area_scale']:.3f}" in second["computed"]
    json.dumps(res)


def test_cli_codesign_json_and_figures(capsys, tmp_path):
    # The reproduce entry's sizes: the compiled value and gradient are reused.
    out = tmp_path / "cd"
    assert main(["codesign", "--samples", "16", "--horizon", "40", "--steps", "2", "--json", "--out", str(out)]) == 0
    d = strict_json(capsys.readouterr().out)
    assert d["preset"] == "cfd" and d["autopilot"] == "los" and d["settings"]["samples"] == 16
    assert set(d["runs"]) == {"codesign", "gains_only", "passive_stable"}
    assert strict_json((out / "codesign.json").read_text())["answer"] == d["answer"]
    captions = check_figures(d, out)  # PNG and SVG, each with its caption
    assert set(captions) == {"codesign_history", "codesign_tracks"}
    assert strict_json((out / "codesign.json").read_text())["captions"] == captions
    # Again into the same folder (its previous output is reused), as a table.
    assert main(["codesign", "--samples", "16", "--horizon", "40", "--steps", "2", "--out", str(out)]) == 0
    check_wrote_lines(capsys.readouterr().out, out, captions)


@pytest.mark.parametrize("argv, message", [
    (["--samples", "0"], "--samples: must be >= 1"),
    (["--weight", "-1"], "--weight: must be >= 0"),
    (["--free", "kp,nope"], "free: unknown parameter 'nope'"),
    (["--current-speed-dist", "gauss:1"], "--current-speed-dist: unknown kind"),
    (["--autopilot", "pid"], "--autopilot: invalid choice"),
])
def test_cli_codesign_refuses_bad_values_in_one_line(capsys, argv, message):
    assert main(["codesign", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
