"""The edge rules (remus_jax/_validate.py): each rule's accepting and refusing cases, traced
values checked when the program runs, and the vehicle checked once per public call."""

import pathlib
import re
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import _validate as V
from remus_jax.tables import HYDRO_FIELDS, INERTIA_FIELDS

T = 10.0


def _refused(field, fn, *args, **kwargs):
    with pytest.raises(rj.ParameterError) as e:
        fn(*args, **kwargs)
    assert e.value.field == field, str(e.value)
    return str(e.value)


# ---------------------------------------------------------------- one rule per kind of value

@pytest.mark.parametrize("value, want", [(3, 3), (3.0, 3), (1e5, 100_000), (np.int64(7), 7), (np.float64(2.0), 2),
                                         (np.array(4), 4)])
def test_a_count_accepts_whole_numbers(value, want):
    n = V.check_count("n", value)
    assert n == want and type(n) is int


@pytest.mark.parametrize("value", [1.5, True, np.bool_(True), "3", float("nan"), float("inf"), None, [3]])
def test_a_count_refuses_fractions_bools_text_and_nan(value):
    _refused("n", V.check_count, "n", value)


def test_a_count_below_its_minimum_is_refused():
    assert V.check_count("n", 0, minimum=0) == 0
    assert "must be >= 1" in _refused("n", V.check_count, "n", 0)
    assert "a count, please" in _refused("n", V.check_count, "n", 0, rule="a count, please")


def test_a_traced_count_is_refused():
    with pytest.raises(rj.ParameterError, match="not a traced value"):
        jax.jit(lambda n: V.check_count("n", n))(3)


@pytest.mark.parametrize("value", [2.5, 2, np.float64(2.5), np.array(2.5)])
def test_a_scalar_accepts_one_finite_number(value):
    x = V.check_scalar("x", value)
    assert x == float(value) and type(x) is float


@pytest.mark.parametrize("value", ["2", True, np.bool_(False), [1.0, 2.0], np.zeros(2), float("nan"), float("inf"),
                                   None, np.float32(2.5), 1 + 2j])
def test_a_scalar_refuses_text_bools_arrays_nan_and_float32(value):
    _refused("x", V.check_scalar, "x", value)


def test_a_traced_scalar_is_refused():
    with pytest.raises(rj.ParameterError, match="not a traced value"):
        jax.jit(lambda x: V.check_scalar("x", x))(2.0)


def test_a_positive_scalar():
    assert V.check_positive_scalar("t", 0.5) == 0.5
    for bad in (0.0, -1.0, float("nan"), "1"):
        _refused("t", V.check_positive_scalar, "t", bad)


@pytest.mark.parametrize("value", [np.float32(1.0), np.ones(3, np.float32), jnp.ones(2, jnp.float32)])
def test_float32_is_refused_as_a_number(value):
    assert "lost digits" in _refused("x", V.float_array, value, "x")
    assert "lost digits" in _refused("x", V.number_array, "x", value)


@pytest.mark.parametrize("value", ["1.0", b"1", True, np.array([True, False]), None, object()])
def test_text_bools_and_other_objects_are_not_numbers(value):
    _refused("x", V.float_array, value, "x")


def test_numbers_become_float64():
    for value in (1, 2.5, [1, 2], np.arange(3), jnp.arange(3)):
        a = V.float_array(value, "x")
        assert a.dtype == jnp.float64
        np.testing.assert_array_equal(a, np.asarray(value, dtype=float))


def test_check_applies_finiteness_and_the_rule():
    assert V.check("x", [1.0, 2.0], "must be > 0", lambda v: v > 0) == [1.0, 2.0]
    assert "must be finite" in _refused("x", V.check, "x", [1.0, np.nan], "must be > 0", lambda v: v > 0)
    assert "must be > 0" in _refused("x", V.check, "x", [1.0, -2.0], "must be > 0", lambda v: v > 0)
    assert V.check("x", np.inf, "must be > 0", lambda v: v > 0, finite=False) == np.inf


def test_tolerances():
    V.check_tolerances(1e-8, 1e-10)
    for rtol, atol, field in ((0.0, 1e-8, "rtol"), (1e-8, -1.0, "atol"), ("1e-6", 1e-8, "rtol"),
                              (np.nan, 1e-8, "rtol"), ([1e-6, 1e-7], 1e-8, "rtol"), (1e-6, True, "atol")):
        _refused(field, V.check_tolerances, rtol, atol)
    _refused("method.rtol", V.check_tolerances, -1.0, 1e-8, "method.")


def test_float64_leaves():
    V.check_float64_leaves({"a": jnp.ones(2), "b": 1.0, "n": jnp.arange(2)}, "tree")
    assert "float32" in _refused("tree", V.check_float64_leaves, {"a": np.ones(2, np.float32)}, "tree")


def test_is_a_batch(cfd):
    batch = rj.stack_vehicles([cfd, cfd, cfd])
    assert V.batch_length(batch, "vehicle") == 3
    assert V.batch_length(cfd, "vehicle", single=True) is None
    assert V.batch_length(batch, "vehicle", single=True) == 3
    assert V.batch_shape(batch) == (3,) and V.batch_shape(cfd) == ()
    _refused("vehicle", V.batch_length, cfd, "vehicle")  # one vehicle is not a batch
    _refused("vehicles", V.batch_length, {"a": np.zeros(2), "b": np.zeros(3)}, "vehicles", single=True)
    _refused("vehicles", V.batch_length, {"a": np.zeros((2, 2))}, "vehicles")


def test_states():
    np.testing.assert_array_equal(V.as_states([1.5, 0, 0], "y0"), [1.5, 0.0, 0.0])
    assert V.as_states(np.zeros((4, 6)), "y0", batch=True).shape == (4, 6)
    assert V.as_states([1.0, 2.0, 3.0, 4.0], "x0", None, batch=False).shape == (4,)
    _refused("y0", V.as_states, [1.0, 2.0], "y0")  # 2 components
    _refused("y0", V.as_states, [1.0, np.nan, 0.0], "y0")
    _refused("y0", V.as_states, ["a", "b", "c"], "y0")
    _refused("y0", V.as_states, np.zeros(3, np.float32), "y0")
    _refused("y0", V.as_states, np.zeros(3), "y0", batch=True)
    _refused("y0", V.as_states, np.zeros((0, 3)), "y0", batch=True)
    _refused("y0", V.as_states, np.zeros((2, 3)), "y0", batch=False)
    _refused("x0", V.as_states, [], "x0", None)
    with pytest.raises(rj.ParameterError, match="not a traced value"):
        jax.jit(lambda y: V.as_states(y, "y0"))(jnp.zeros(3))


def test_a_bounds_pair():
    assert V.check_bounds_pair("b", (0.5, 2)) == (0.5, 2.0)
    assert V.check_bounds_pair("b", (-1, 0), positive=False) == (-1.0, 0.0)
    assert V.check_bounds_pair("b", (0.0, 0.0), positive=False, strict=False) == (0.0, 0.0)
    for bad in ((2.0, 0.5), (1.0, 1.0), (0.0, 1.0), (np.nan, 1.0), (1.0,), "ab", ("1", "2"), (True, 2.0), 3.0):
        _refused("b", V.check_bounds_pair, "b", bad)
    _refused("b", V.check_bounds_pair, "b", (1.0, 0.0), positive=False, strict=False)
    _refused("b", V.check_bounds_pair, "b", (np.float32(0.5), 2.0))  # float32, as every number is refused
    _refused("b", V.check_bounds_pair, "b", ([0.5, 1.0], 2.0))  # a pair of numbers, not arrays


def test_a_box_of_bounds():
    # With a shape: numbers or arrays broadcast to it, the order in every component;
    # finite=False lets a side be open (inf), never NaN.
    lo, hi = V.check_bounds_pair("x", (0.0, [1.0, np.inf]), positive=False, shape=(2,), finite=False)
    np.testing.assert_array_equal(lo, [0.0, 0.0])
    np.testing.assert_array_equal(hi, [1.0, np.inf])
    _refused("x", V.check_bounds_pair, "x", (0.0, [1.0, np.inf]), positive=False, shape=(2,))  # finite by default
    for bad in ((0.0, [1.0, np.nan]), ([0.0, 2.0], 1.0), ([0.0, 0.0, 0.0], 1.0), (0.0, "1"), (0.0,)):
        _refused("x", V.check_bounds_pair, "x", bad, positive=False, shape=(2,), finite=False)


def test_devices():
    assert V.check_devices(None) == tuple(jax.devices())
    d = jax.devices()[0]
    assert V.check_devices([d]) == (d,)
    for bad in ([], [d, d], ["cpu"], 3):
        _refused("devices", V.check_devices, bad)


def test_memory(monkeypatch):
    from remus_jax import _misc

    monkeypatch.setattr(_misc, "available_memory", lambda: 2**30)
    V.check_memory("n", 1000, 8.0, "states")
    assert "1.0 GiB is available" in _refused("n", V.check_memory, "n", 10**9, 8.0, "states")


def test_a_deflection_within_the_fins_maximum(cfd):
    limit = float(cfd.rudder.max_deflection)
    assert V.check_deflection(0.5 * limit, cfd) == 0.5 * limit
    assert V.check_deflection(None, cfd) is None
    assert "maximum deflection" in _refused("rudder", V.check_deflection, 1.1 * limit, cfd)
    f = lambda t, y: 0.0  # noqa: E731 - a function saturates itself
    assert V.check_deflection(f, cfd) is f


def test_the_vehicle(cfd):
    V.check_vehicle(cfd, "here")
    V.check_single(cfd, "here")
    assert "takes a remus_jax.Vehicle" in _refused("vehicle", V.check_vehicle, cfd.hull, "here")
    assert "not a batch" in _refused("vehicle", V.check_single, rj.stack_vehicles([cfd, cfd]), "here")


def test_a_steady_current():
    V.check_steady_current(None)
    V.check_steady_current(rj.Current.from_degrees(0.5, 90))
    _refused("current", V.check_steady_current, (0.5, 90))
    batch = rj.Current(speed=jnp.ones(2), direction=jnp.zeros(2))
    assert "not a batch" in _refused("current", V.check_steady_current, batch)


# ---------------------------------------------------------------- traced values: checked when the program runs

def _raises_at_run_time(field, fn, *args):
    with pytest.raises(Exception, match=re.escape(field + ":")) as e:
        jax.block_until_ready(fn(*args))
    assert not isinstance(e.value, rj.ParameterError)  # raised by the program, not while tracing
    return str(e.value)


def test_a_vehicle_field_traced_is_checked_when_the_program_runs(cfd):
    r = cfd.rudder

    def rudder(area):
        return rj.Rudder(rho=r.rho, cl_alpha=r.cl_alpha, area=area, arm=r.arm).area

    assert float(jax.jit(rudder)(0.5)) == 0.5
    assert "must be >= 0" in _raises_at_run_time("rudder.area", jax.jit(rudder), -1.0)
    _raises_at_run_time("rudder.area", jax.jit(rudder), np.nan)
    hull = {f: getattr(cfd.hull, f) for f in INERTIA_FIELDS + HYDRO_FIELDS}
    _raises_at_run_time("hull.m", jax.jit(lambda m: rj.Hull(**{**hull, "m": m}).m), -3.0)
    # eager, the same rule raises at once
    _refused("rudder.area", rj.Rudder, rho=r.rho, cl_alpha=r.cl_alpha, area=-1.0, arm=r.arm)


def test_jacobian_and_straight_equilibrium_traced_check_the_thrust_and_the_rudder(cfd):
    np.testing.assert_allclose(jax.jit(rj.jacobian)(cfd, T), rj.jacobian(cfd, T), rtol=1e-13, atol=1e-13)
    assert "must be > 0" in _raises_at_run_time("thrust", jax.jit(rj.jacobian), cfd, -T)
    _raises_at_run_time("thrust", jax.jit(rj.straight_equilibrium), cfd, jnp.nan)
    beyond = 1.1 * float(cfd.rudder.max_deflection)
    assert "maximum deflection" in _raises_at_run_time("rudder", jax.jit(lambda d: rj.jacobian(cfd, T, rudder=d)),
                                                       beyond)
    ok = 0.5 * float(cfd.rudder.max_deflection)
    np.testing.assert_allclose(jax.jit(lambda d: rj.jacobian(cfd, T, rudder=d))(ok), rj.jacobian(cfd, T, rudder=ok),
                               rtol=1e-13, atol=1e-13)


def test_a_traced_value_of_a_bad_dtype_is_refused_while_tracing():
    with pytest.raises(rj.ParameterError, match="lost digits"):
        jax.jit(lambda x: V.check("x", x, "", None))(jnp.ones(2, jnp.float32))
    with pytest.raises(rj.ParameterError, match="bool"):
        jax.jit(lambda x: V.check("x", x, "", None))(jnp.ones(2, bool))


def test_an_unused_traced_check_leaves_the_program_as_it_was():
    # The package's inner programs call rules on traced values whose result they do not
    # use: no callback is left in the compiled program.
    def f(x):
        V.check("x", x, "must be > 0", lambda v: v > 0)
        return 2 * x

    assert "callback" not in jax.jit(f).lower(1.0).as_text()
    assert "callback" in jax.jit(lambda x: V.check("x", x, "must be > 0", lambda v: v > 0)).lower(1.0).as_text()


# ---------------------------------------------------------------- the vehicle checked once per public call

def _vehicle_checks(fn):
    """How many times `fn()` runs the vehicle check (`_validate.check_vehicle`, which
    `check_single` calls), however the modules imported it."""
    code, calls = V.check_vehicle.__code__, []

    def profile(frame, event, arg):
        if event == "call" and frame.f_code is code:
            calls.append(frame.f_back.f_code.co_name)

    previous = sys.getprofile()
    sys.setprofile(profile)
    try:
        fn()
    finally:
        sys.setprofile(previous)
    return calls


@pytest.mark.parametrize("name, call", [
    ("analyse", lambda v: rj.analyse(v, T)),
    ("find_equilibria", lambda v: rj.find_equilibria(v, T)),
    ("turning_test", lambda v: rj.turning_test(v, T)),
    ("optimise_rudder", lambda v: rj.optimise_rudder(v, 0.05)),
])
def test_the_vehicle_is_checked_once_per_public_call(cfd, name, call):
    calls = _vehicle_checks(lambda: call(cfd))
    assert len(calls) == 1, (name, calls)


def test_the_counter_counts(cfd):
    # (the counter itself: two public calls, two checks)
    assert len(_vehicle_checks(lambda: (rj.stability_margin(cfd), rj.stability_margin(cfd)))) == 2


# ---------------------------------------------------------------- one home

# (a rule's look-alike by name: `_positive_real_roots` of a polynomial is arithmetic, not a rule)
_LOOK_ALIKES = re.compile(r"^\s*def (_positive|_positive_(?:int|number|float|scalar|value|count)\w*|_scalar\w*|"
                          r"_finite\w*|_require_x64)\(", re.M)
_RULES = ("check_count", "check_scalar", "check_positive", "check_tolerances", "require_float64",
          "check_float64_leaves", "batch_length", "batch_shape", "as_states", "check_memory", "check_devices",
          "check_bounds_pair", "check_deflection", "check_vehicle", "check_single", "check_model",
          "check_steady_current", "float_array", "number_array")


def test_the_rules_live_in_one_module():
    package = pathlib.Path(rj.__file__).parent
    found = []
    for path in sorted(package.rglob("*.py")):
        if path.name == "_validate.py":
            continue
        text = path.read_text()
        found += [f"{path.relative_to(package)}: def {m.group(1)}" for m in _LOOK_ALIKES.finditer(text)]
        found += [f"{path.relative_to(package)}: def {name}" for name in _RULES
                  if re.search(rf"^def {name}\(", text, re.M)]
    assert found == []
    for name in _RULES:
        assert callable(getattr(V, name))


def test_error_if_is_the_runtime_check():
    # (the mechanism the traced rules rely on raises at run time, naming the message)
    with pytest.raises(Exception, match="x: bad"):
        jax.block_until_ready(jax.jit(lambda x: eqx.error_if(x, x < 0, "x: bad"))(-1.0))


@pytest.mark.parametrize("bad", ["1", True, np.float32(0.1), float("nan"), -1.0, [1.0]])
def test_the_weighted_objectives_weights_follow_the_scalar_rule(bad):
    with pytest.raises(rj.ParameterError, match="w_area"):
        rj.objectives.Weighted(bad, 2.0)
    np.testing.assert_array_equal(rj.objectives.Weighted(1, 3.0).weights, [1.0, 3.0])
