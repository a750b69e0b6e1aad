"""The edge rules of issue 20 (items 5-7): float32 inputs, values of the wrong type and
meaningless values are refused with a ParameterError naming the field (the same rule in
the API as in the CLI); values that are legal but physically odd get a PhysicsWarning
naming the field."""

import warnings

import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from helpers import assert_one_line_error, run_cli

T = 3.91 * 1.5**2
RUDDER = dict(rho=1030.0, cl_alpha=3.12, area=0.00665, arm=-0.638)


@pytest.fixture(autouse=True)
def _fresh_warnings():
    # A PhysicsWarning is given once per process (remus_jax._errors._warned); each test
    # here sees its own.
    from remus_jax import _errors

    _errors._warned.clear()
    yield
    _errors._warned.clear()


# ---------------------------------------------------------------- float32 never leaks in

@pytest.mark.parametrize("make, field", [
    (lambda: rj.Rudder(**{**RUDDER, "rho": np.float32(1030.0)}), "rudder.rho"),
    (lambda: rj.Rudder(**{**RUDDER, "cl_alpha": jnp.asarray(3.12, dtype=jnp.float32)}), "rudder.cl_alpha"),
    (lambda: rj.Current(speed=np.float32(0.5), direction=0.0), "current.speed"),
    (lambda: rj.Current.from_degrees(0.5, np.float32(90.0)), "direction_deg"),
    (lambda: rj.HeadingAutopilot(kp=np.float16(2.0)), "autopilot.kp"),
    (lambda: rj.LineOfSight(lookahead=np.float32(6.0)), "los.lookahead"),
])
def test_a_float32_input_is_refused_not_upcast(make, field):
    # np.float32(3.12) is 3.119999886: upcast, it would be a silently other vehicle.
    with pytest.raises(rj.ParameterError, match="float32|float16") as e:
        make()
    assert e.value.field == field


def test_float64_and_integer_inputs_are_accepted_exactly():
    r = rj.Rudder(**{**RUDDER, "rho": np.float64(1030.0), "area": np.int64(1)})
    assert float(r.rho) == 1030.0 and float(r.area) == 1.0 and r.rho.dtype == jnp.float64
    assert float(rj.Current.from_degrees(0.5, 90).direction) == np.pi / 2


# ---------------------------------------------------------------- the wrong type: a ParameterError, not a traceback

@pytest.mark.parametrize("call, field", [
    (lambda v: rj.analyse(v, T, current=0.5), "current"),
    (lambda v: rj.analyse(v, T, current="0.5"), "current"),
    (lambda v: rj.analyse(v, T, current=rj.Current(np.array([0.1, 0.2]), np.array([0.0, 1.0]))), "current"),
    (lambda v: rj.simulate(v, T, [[1.5, 0, 0, 0, 0, 0]] * 2, [0.0, 1.0],
                           current=rj.Current(np.array([0.1, 0.2]), np.array([0.0, 1.0]))), "current"),
    (lambda v: rj.simulate(v, np.array([T, T]), [1.5, 0.0, 0.0], [0.0, 1.0]), "thrust"),
    (lambda v: rj.scale_rudder(v, arm_scale="2"), "arm_scale"),
    (lambda v: rj.scale_rudder(v, area_scale=None), "area_scale"),
    (lambda v: rj.thrust_for_speed(v, "1.5"), "speed"),
    (lambda v: rj.thrust_for_speed(v, True), "speed"),
    (lambda v: rj.compile_model(v, "8.8"), "thrust"),
    (lambda v: rj.Lanes(rtol="1e-6"), "method.rtol"),
    (lambda v: rj.Lanes(atol=[1e-9, 1e-9]), "method.atol"),
    (lambda v: rj.Vmap(max_steps="100"), "method.max_steps"),
    (lambda v: rj.load_vehicle(123), "path"),
    (lambda v: rj.Rudder(**{**RUDDER, "area": "0.1"}), "rudder.area"),
    (lambda v: rj.Rudder(**{**RUDDER, "arm": True}), "rudder.arm"),
    (lambda v: rj.HeadingAutopilot(kp="2"), "autopilot.kp"),
    (lambda v: rj.phase_portrait(v, T, [[1.5, 0.0, 0.0]], t1="100"), "t1"),
    (lambda v: rj.phase_portrait(v, T, [[1.5, 0.0, 0.0]], t1=True), "t1"),
    (lambda v: rj.sample_box(10, "1.5"), "U0"),
    (lambda v: rj.simulate(v, T, [1.5, 0.0, 0.0], "abc"), "ts"),
    (lambda v: rj.simulate_final(v, T, [[1.5, 0.0, 0.0]], "60"), "t1"),
    (lambda v: rj.turning_test(v, T, "0.1"), "rudder"),
    (lambda v: rj.turning_test(v, T, True), "rudder"),
    (lambda v: rj.turning_test(v, T, 0.1, rate_limit="10"), "rate_limit"),
    (lambda v: rj.zigzag_test(v, T, "0.1"), "rudder"),
    (lambda v: rj.load_montecarlo(5), "path"),
    (lambda v: rj.save_vehicle(v, 5), "path"),
])
def test_a_value_of_the_wrong_type_is_a_parameter_error_naming_the_field(cfd, call, field):
    with pytest.raises(rj.ParameterError) as e:
        call(cfd)
    assert e.value.field == field, str(e.value)


# ---------------------------------------------------------------- meaningless values: refused, in the API as in the CLI

@pytest.mark.parametrize("call, field, rule", [
    (lambda v: rj.scale_rudder(v, arm_scale=-1.0), "arm_scale", "must be > 0"),
    (lambda v: rj.scale_rudder(v, arm_scale=0.0), "arm_scale", "must be > 0"),
    (lambda v: rj.scale_rudder(v, area_scale=-0.5), "area_scale", "must be >= 0"),
    (lambda v: rj.HeadingAutopilot(kp=-1.0), "autopilot.kp", "must be >= 0"),
    (lambda v: rj.HeadingAutopilot(ki=-0.1), "autopilot.ki", "must be >= 0"),
    (lambda v: rj.HeadingAutopilot(kd=-1.5), "autopilot.kd", "must be >= 0"),
    # Beyond float64's range: the coefficients overflow (NaN eigenvalues before).
    (lambda v: rj.analyse(rj.scale_rudder(v, arm_scale=1e300), T), "coefficients", "not finite"),
    # A speed beyond that of sound in water (5e153 m/s before).
    (lambda v: rj.analyse(v, 1e308), "thrust", "speed of sound"),
    (lambda v: rj.compile_model(v, speed=2000.0), "speed", "speed of sound"),
])
def test_a_meaningless_value_is_refused(cfd, call, field, rule):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rj.PhysicsWarning)  # the far arm warns before it overflows
        with pytest.raises(rj.ParameterError, match=rule) as e:
            call(cfd)
    assert e.value.field == field


def test_a_rudder_at_zero_area_is_the_bare_hull(cfd):
    bare = rj.scale_rudder(cfd, area_scale=0.0)
    assert float(bare.Yuv) == float(bare.hull.Yuv)


# ---------------------------------------------------------------- physically odd but legal: a warning naming the field

def _hull(cfd, **change):
    values = {k: float(getattr(cfd.hull, k)) for k in rj.tables.INERTIA_FIELDS + rj.tables.HYDRO_FIELDS}
    return rj.Hull(**{**values, **change})


@pytest.mark.parametrize("make, field", [
    (lambda v: _hull(v, Yvv=100.0), "hull.Yvv"),
    (lambda v: _hull(v, Nrr=9.4), "hull.Nrr"),
    (lambda v: rj.Rudder(**{**RUDDER, "arm": 0.638}), "rudder.arm"),
    (lambda v: rj.with_rudder(v, arm=0.638), "rudder.arm"),
    (lambda v: rj.scale_rudder(v, arm_scale=20.0) and rj.analyse(rj.scale_rudder(v, arm_scale=20.0), T),
     "rudder.arm"),
    (lambda v: rj.analyse(v, rj.thrust_for_speed(v, 8.0)), "U0"),
    (lambda v: rj.Current.from_degrees(1e6, 90.0), "current.speed"),
])
def test_a_physically_odd_value_warns_naming_the_field(cfd, make, field):
    with pytest.warns(rj.PhysicsWarning) as record:
        make(cfd)
    assert len(record) == len({str(w.message) for w in record})  # each once
    assert any(str(w.message).startswith(f"{field} ") or str(w.message).startswith(f"{field}:")
               for w in record), [str(w.message) for w in record]


def test_the_presets_and_their_usual_designs_do_not_warn(cfd, prestero):
    with warnings.catch_warnings():
        warnings.simplefilter("error", rj.PhysicsWarning)
        for v in (cfd, prestero, rj.scale_rudder(cfd, 2.0, 2.2)):
            rj.analyse(v, rj.thrust_for_speed(v, 2.5))


def test_the_cli_says_the_warning_in_one_line_and_goes_on(capsys, tmp_path, cfd):
    text = cfd.to_toml().replace("Yvv = -100.0", "Yvv = 100.0")
    assert "Yvv = 100.0" in text
    path = tmp_path / "pushing.toml"
    path.write_text(text)
    rc, out, err = run_cli(capsys, "analyse", "--vehicle", str(path))
    assert rc == 0 and "straight-line stable" in out
    lines = [line for line in err.splitlines() if "hull.Yvv" in line]
    assert len(lines) == 1 and lines[0].startswith("remus-jax: warning: hull.Yvv = 100"), err


def test_the_cli_refuses_an_overflowing_arm_in_one_line(capsys):
    rc, _, err = run_cli(capsys, "analyse", "--arm-scale", "1e300")
    warned = [line for line in err.splitlines() if line.startswith("remus-jax: warning: ")]
    assert len(warned) == 1 and "rudder.arm" in warned[0]  # once, however often the vehicle is checked
    err = "\n".join(line for line in err.splitlines() if line not in warned) + "\n"
    assert_one_line_error(rc, err, "coefficients: the reduced coefficients of Eq. 12 are not finite")


# ---------------------------------------------------------------- huge requests: refused with the figure, before allocating

def test_a_portrait_too_large_for_memory_is_refused_before_allocating(monkeypatch, cfd, capsys):
    import remus_jax._misc as misc

    monkeypatch.setattr(misc, "available_memory", lambda: 2**30)  # 1 GiB left
    with pytest.raises(rj.ParameterError, match=r"need about .* GiB of memory, and 1.0 GiB is available") as e:
        rj.sample_box(10**9, 1.5)
    assert e.value.field == "n"
    with pytest.raises(rj.ParameterError, match="states need about") as e:
        rj.phase_portrait(cfd, T, np.broadcast_to([1.5, 0.0, 0.0], (10**7, 3)))
    assert e.value.field == "initial"
    rc, _, err = run_cli(capsys, "portrait", "--n", "1000000000")
    assert_one_line_error(rc, err, "--n: 1,000,000,000 initial states (and their portrait) need about")
    assert rj.sample_box(1000, 1.5).shape == (1000, 3)  # what fits is unaffected


# ---------------------------------------------------------------- the speed asked for, as asked

@pytest.mark.parametrize("argv", [["analyse"], ["analyse", "--speed", "1.2"],
                                  ["portrait", "--n", "8", "--t1", "5", "--trajectories", "0"]])
def test_the_json_reports_the_speed_asked_for_not_its_rounded_round_trip(capsys, argv):
    # T = -Xu|u| U0^2 from the speed; sqrt(-T/Xu|u|) gives it back only to rounding.
    from helpers import strict_json

    rc, out, err = run_cli(capsys, *argv, "--json")
    assert rc == 0, err
    want = float(argv[argv.index("--speed") + 1]) if "--speed" in argv else 1.5
    assert strict_json(out)["U0"] == want


def test_a_warning_is_said_once_however_often_the_value_is_checked(capsys):
    # --speed 10: the thrust of the speed, then the model of the thrust, both see U0 = 10.
    rc, _, err = run_cli(capsys, "analyse", "--speed", "10")
    assert rc == 0
    assert [line for line in err.splitlines() if "warning" in line] == [
        "remus-jax: warning: U0 = 10 m/s: the straight-running speed is beyond 5 m/s, far outside the range the "
        "coefficients describe (the REMUS 100 runs at up to about 2.6 m/s); computing on"]
