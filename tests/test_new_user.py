"""What a new user trips over (issue 11): float32, hidden values, TOML rudders, rudders
beyond the hull, infeasible designs, wrong-length states and the edge cases of the
library's inputs. Each test states what the library now does instead."""

import json
import os
import re
import subprocess
import sys

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import remus_jax as rj
from remus_jax._equilibria import default_starts
from remus_jax._fields import eq11, relative_velocity
from reference import RUDDER, margin, scaled_totals, sway_yaw_matrix
from helpers import strict_json
from test_vehicle_file import EXAMPLE, GOOD

# --------------------------------------------------------------------------------------
# 1. float32: one clear refusal naming the fix, never None, [] or an unconverged design

_WITHOUT_X64 = r"""
import json
import jax
import remus_jax as rj

out = {}

def attempt(name, f):
    try:
        r = f()
    except rj.ParameterError as e:
        out[name] = ["ParameterError", e.field, str(e)]
    except rj.VehicleFileError as e:
        out[name] = ["VehicleFileError", e.field, str(e)]
    except Exception as e:  # anything else is a failure of the test
        out[name] = [type(e).__name__, None, str(e)]
    else:
        out[name] = ["returned", None, repr(r)[:200]]

# Built without float64: refused at construction.
attempt("preset", lambda: rj.preset("cfd"))
attempt("Rudder", lambda: rj.Rudder(rho=1030.0, cl_alpha=3.12, area=0.00665, arm=-0.638))
attempt("load_vehicle", lambda: rj.load_vehicle(EXAMPLE))
# A current or controller built before float64 would keep float32 leaves when used later.
attempt("Current.from_degrees", lambda: rj.Current.from_degrees(0.5, 90))
attempt("Current", lambda: rj.Current(speed=0.5, direction=1.0))
attempt("HeadingAutopilot", lambda: rj.HeadingAutopilot())
attempt("LineOfSight", lambda: rj.LineOfSight())
# A distribution holds Python floats (built at any time): its samples would be float32.
attempt("Rayleigh.sample", lambda: rj.Rayleigh(0.5).sample(jax.random.key(0), 3))
attempt("VonMises.sample", lambda: rj.VonMises(90.0, 2.0).sample(jax.random.key(0), (2,)))

# A vehicle built in float64, then float64 switched off: every function refuses.
jax.config.update("jax_enable_x64", True)
v = rj.preset("cfd")
batch = rj.stack_vehicles([v, rj.preset("prestero")])
T = float(rj.thrust_for_speed(v, 1.5))
jax.config.update("jax_enable_x64", False)
calls = {
    "reduced_coefficients": lambda: rj.reduced_coefficients(v),
    "stability_criteria": lambda: rj.stability_criteria(v),
    "stability_margin": lambda: rj.stability_margin(v),
    "critical_scale": lambda: rj.critical_scale(v, "arm"),
    "optimise_rudder": lambda: rj.optimise_rudder(v, margin=0.05),
    "optimise_rudder(robust=True)": lambda: rj.optimise_rudder(batch, margin=0.05, robust=True),
    "stability_map": lambda: rj.stability_map(v, [1.0, 2.0], [1.0, 2.0]),
    "eigenvalue_gradients": lambda: rj.eigenvalue_gradients(v, T),
    "find_equilibria": lambda: rj.find_equilibria(v, T),
    "find_equilibria of a batch": lambda: rj.find_equilibria(batch, T),
    "analyse": lambda: rj.analyse(v, T),
    "compile_model": lambda: rj.compile_model(v, T),
    "thrust_for_speed": lambda: rj.thrust_for_speed(v, 1.5),
    "simulate": lambda: rj.simulate(v, T, [1.5, 0.0, 0.0], [0.0, 1.0]),
    "scale_rudder": lambda: rj.scale_rudder(v, 1.0, 2.0),
    "Vehicle.to_toml": lambda: v.to_toml(),
}
for name, f in calls.items():
    attempt(name, f)
print(json.dumps(out))
"""


def test_without_float64_every_entry_point_refuses_naming_the_fix():
    # A fresh process with float64 off (this test session has it on, tests/conftest.py).
    env = {k: val for k, val in os.environ.items() if k != "JAX_ENABLE_X64"}
    env["JAX_ENABLE_X64"] = "0"
    script = f"EXAMPLE = {str(EXAMPLE)!r}\n" + _WITHOUT_X64
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0, p.stderr[-2000:]
    out = strict_json(p.stdout.strip().splitlines()[-1])
    assert len(out) == 25
    for name, (kind, field, message) in out.items():
        assert kind == "ParameterError", (name, kind, message)
        assert field == "jax_enable_x64", (name, message)
        assert 'jax.config.update("jax_enable_x64", True)' in message, (name, message)
        # The message names what was called (a LineOfSight, not the autopilot it builds).
        classes = {"Rudder": "a Rudder", "Current.from_degrees": "a Current", "Current": "a Current",
                   "HeadingAutopilot": "a HeadingAutopilot", "LineOfSight": "a LineOfSight"}
        where = classes.get(name, name.removesuffix(" of a batch"))
        assert message.startswith(f"jax_enable_x64: {where} needs float64"), message


def test_a_vehicle_holding_float32_values_is_refused_by_name(cfd):
    # Leaves swapped for float32 arrays (as a vehicle built before float64 would hold).
    v32 = eqx.tree_at(lambda v: v.rudder.arm, cfd, jnp.asarray(-0.638, dtype=jnp.float32))
    for f in (rj.stability_margin, rj.stability_criteria, rj.reduced_coefficients,
              lambda v: rj.critical_scale(v, "arm"), lambda v: rj.optimise_rudder(v, 0.05),
              lambda v: rj.compile_model(v, speed=1.5)):
        with pytest.raises(rj.ParameterError, match="float32 values.*jax_enable_x64") as e:
            f(v32)
        assert e.value.field == "vehicle"


# --------------------------------------------------------------------------------------
# 5. Representations that show the numbers

def _numbers(text, name):
    """The numbers after `name=` in a repr."""
    m = re.search(rf"\b{name}=([^,()\n]+)", text)
    assert m, (name, text)
    return float(m.group(1))


def test_reprs_show_the_values(cfd):
    text = repr(cfd)
    for name in rj.tables.INERTIA_FIELDS + rj.tables.HYDRO_FIELDS + ("length", "tail"):
        assert _numbers(text, name) == pytest.approx(float(getattr(cfd.hull, name)), rel=1e-9)
    for name in rj.tables.RUDDER_FIELDS:
        assert _numbers(text, name) == pytest.approx(float(getattr(cfd.rudder, name)), rel=1e-9)
    assert "f64[]" not in text
    crit = rj.stability_criteria(cfd)
    text = repr(crit)
    assert _numbers(text, "G_plus_J") == pytest.approx(float(crit.G_plus_J), rel=1e-9)
    assert _numbers(text, "GJ_minus_HI") == pytest.approx(float(crit.GJ_minus_HI), rel=1e-9)
    assert "stable=False" in text  # the verdict of Eq. 15 for the CFD coefficients: a saddle
    model = rj.compile_model(cfd, speed=1.5)
    assert _numbers(repr(model), "U0") == pytest.approx(1.5, rel=1e-12)
    assert _numbers(repr(model), "G") == pytest.approx(float(model.coefficients.G), rel=1e-9)
    assert repr(rj.Current.from_degrees(0.5, 90.0)).startswith("Current(speed=0.5, direction=1.570796327")


def test_results_print_with_ten_digits_while_their_json_keeps_every_digit(cfd):
    model = rj.compile_model(cfd, 3.91 * 1.5**2)
    assert float(model.U0) != 1.5  # sqrt(T / -Xu|u|) rounds to 1.4999999999999998
    a = rj.analyse(cfd, 3.91 * 1.5**2)
    text = repr(a)
    assert "U0=1.5," in text and "1.4999999999999998" not in text
    turn = next(e for e in a.equilibria if e.turning_circle is not None)
    assert _numbers(text, "radius") == pytest.approx(turn.turning_circle.radius, rel=1e-9)
    assert _numbers(repr(turn), "u") == pytest.approx(turn.u, rel=1e-9)
    assert "radius=2.937425818, period=18.12118803," in repr(turn.turning_circle)
    assert a.to_dict()["U0"] == float(model.U0)  # what `remus-jax analyse --json` prints: every digit
    assert json.loads(json.dumps(a.to_dict()))["U0"] == float(model.U0)


def test_a_batch_is_shown_by_shape_and_first_values(cfd, prestero):
    batch = rj.stack_vehicles([cfd, prestero, cfd, prestero])
    text = repr(batch.rudder)
    assert "area=f64[4](0.00665, 0.00665, 0.00665, ...)" in text
    assert "Yuv=f64[4](" in repr(batch)
    # Inside a trace the values do not exist: the repr says so instead of failing.
    seen = []
    jax.jit(lambda v: seen.append(repr(v)) or v.m)(cfd.hull)
    assert "m=f64[](traced)" in seen[0]


def test_design_result_repr_shows_the_design(cfd):
    text = repr(rj.optimise_rudder(cfd, 0.05))
    assert "feasible=True" in text and "converged=True" in text
    assert _numbers(text, "area_scale") == pytest.approx(1.4109, abs=1e-4)
    assert "path=f64[41,2](1, 1, " in text


# --------------------------------------------------------------------------------------
# 6. basis = "totals": [rudder] is the vehicle's rudder, [totals_rudder] the one the totals contain

def test_editing_the_rudder_arm_in_a_totals_file_moves_the_rudders_on_the_same_hull(cfd):
    edited = GOOD.replace("[rudder]\nrho = 1030.0\ncl_alpha = 3.12\narea = 0.00665\narm = -0.638",
                          "[rudder]\nrho = 1030.0\ncl_alpha = 3.12\narea = 0.00665\narm = -1.4036")
    assert edited != GOOD
    v = rj.Vehicle.from_toml(edited)
    # The hull is the file's totals less Prestero's rudder; the rudders sit at x2.2.
    expected = rj.scale_rudder(cfd, arm_scale=1.4036 / 0.638)
    for a, b in zip(jax.tree.leaves(v), jax.tree.leaves(expected)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14)
    # So the dynamics change as the paper says: at x2.2 the CFD vehicle is straight-line
    # stable (the independent numpy model agrees).
    assert bool(rj.stability_criteria(v).stable) and not bool(rj.stability_criteria(cfd).stable)
    assert float(rj.stability_margin(v)) == pytest.approx(margin(scaled_totals("cfd", 1.0, 2.2)), abs=1e-12)


def test_editing_both_rudders_keeps_the_totals_of_the_file(cfd):
    moved = GOOD.replace("arm = -0.638", "arm = -1.4036")  # in [rudder] and in [totals_rudder]
    v = rj.Vehicle.from_toml(moved)
    for k, value in v.totals().items():
        assert float(value) == pytest.approx(float(getattr(cfd, k)), rel=1e-13, abs=1e-13)
    assert float(v.rudder.arm) == -1.4036
    assert float(v.hull.Nur) != pytest.approx(float(cfd.hull.Nur))  # another hull share


def test_saved_totals_files_say_which_rudder_the_totals_contain(tmp_path):
    v = rj.scale_rudder(rj.preset("prestero"), area_scale=1.3, arm_scale=1.7)
    text = v.to_toml()
    assert '[totals_rudder]' in text and "tail = -0.719" in text
    back = rj.Vehicle.from_toml(text)
    for a, b in zip(jax.tree.leaves(back), jax.tree.leaves(v)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13)
    assert "[totals_rudder]" not in v.to_toml(basis="hull")


@pytest.mark.parametrize(
    "text, field, rule",
    [
        (GOOD[: GOOD.index("\n[totals_rudder]")], "[totals_rudder]", "missing table"),
        (GOOD.replace('basis = "totals"', 'basis = "hull"'), "totals_rudder", 'only with basis = "totals"'),
        (GOOD.replace("[totals_rudder]\nrho = 1030.0", "[totals_rudder]\nrho = -1.0"), "totals_rudder.rho",
         "must be > 0"),
        (GOOD.replace("tail = -0.719\n", ""), "geometry.tail", "missing"),
        (GOOD.replace("tail = -0.719", "tail = 0.2"), "geometry.tail", "must be < 0"),
        (GOOD.replace("tail = -0.719", "tail = -1.5"), "geometry.tail", "must be > -length"),
        (GOOD.replace("Izz = 3.45", "Izz = -4"), "inertia.Izz", "must be > 0"),
        (GOOD.replace("a11 = 0.93", "a11 = -0.5"), "inertia.a11", "must be >= 0"),
    ],
)
def test_bad_rudder_and_geometry_entries_name_the_key(text, field, rule):
    with pytest.raises(rj.VehicleFileError) as e:
        rj.Vehicle.from_toml(text, source="v.toml")
    assert e.value.field == field
    assert rule in str(e.value) and "v.toml" in str(e.value)


def test_format_1_files_are_still_read_with_a_warning(cfd):
    old = (GOOD[: GOOD.index("\n[totals_rudder]")].replace("remus_jax.vehicle/2", "remus_jax.vehicle/1")
           .replace("tail = -0.719\n", ""))
    with pytest.warns(UserWarning, match=r"does not change the dynamics.*save_vehicle"):
        v = rj.Vehicle.from_toml(old)
    for a, b in zip(jax.tree.leaves(v), jax.tree.leaves(cfd)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-15)


# --------------------------------------------------------------------------------------
# 8. Rudders beyond the hull

def test_the_remus_tail_is_the_hull_length_aft_of_the_nose_less_the_centre_of_buoyancy(cfd):
    # Table 1: 1.33 m hull; Prestero: centre of buoyancy 0.611 m aft of the nose.
    assert rj.tables.REMUS_TAIL == pytest.approx(-(1.33 - 0.611), abs=1e-15)
    assert float(cfd.hull.tail) == rj.tables.REMUS_TAIL == float(rj.preset("prestero").hull.tail)
    # The nominal rudders sit on the tail cone, 0.081 m forward of the tail.
    assert float(cfd.aft_of_tail) == pytest.approx(-0.081, abs=1e-12)


def test_analysis_reports_where_the_rudders_sit(cfd):
    v = rj.scale_rudder(cfd, arm_scale=2.2)
    d = rj.analyse(v, float(rj.thrust_for_speed(v, 1.5)), starts=default_starts(3)).to_dict()
    assert d["rudder"] == pytest.approx(
        {"area": RUDDER["area"], "arm": 2.2 * RUDDER["arm"], "tail": -0.719,
         "aft_of_tail": -0.719 - 2.2 * RUDDER["arm"]}, rel=1e-14)
    assert d["rudder"]["aft_of_tail"] > 0.68  # on an extension, 0.685 m beyond the tail


def _slsqp_with_boom(m, arm_upper):
    res = scipy.optimize.minimize(
        lambda x: (x[0] - 1) ** 2 + (x[1] - 1) ** 2, [1.0, 1.0], method="SLSQP",
        bounds=((0.25, 4.0), (0.25, arm_upper)),
        constraints=[{"type": "ineq", "fun": lambda x: np.array(_shifted(scaled_totals("cfd", *x), m))}],
        options=dict(ftol=1e-14, maxiter=500))
    assert res.success
    return res.x


def _shifted(p, m):
    J = sway_yaw_matrix(p)
    t, d = np.trace(J), np.linalg.det(J)
    return -(t + 2 * m), d + m * t + m * m


def test_a_boom_bound_keeps_the_design_within_its_length_of_the_tail(cfd):
    free = rj.optimise_rudder(cfd, 0.05)
    assert float(free.aft_of_tail) > 0.18 and free.to_dict()["max_boom"] is None  # x1.41: 0.18 m beyond
    r = rj.optimise_rudder(cfd, 0.05, max_boom=0.1)
    d = r.to_dict()
    upper = (-0.719 - 0.1) / RUDDER["arm"]
    assert d["arm_scale_upper"] == pytest.approx(upper, rel=1e-14) and d["max_boom"] == 0.1
    assert d["feasible"] and d["converged"]
    assert d["aft_of_tail"] == pytest.approx(0.1, abs=1e-9)  # the bound is active
    np.testing.assert_allclose([d["area_scale"], d["arm_scale"]], _slsqp_with_boom(0.05, upper), atol=1e-6)
    assert margin(scaled_totals("cfd", d["area_scale"], d["arm_scale"])) >= 0.05
    # A boom longer than the arm bounds allow changes nothing.
    assert float(rj.optimise_rudder(cfd, 0.05, max_boom=10.0).arm_scale_upper) == 4.0


@pytest.mark.parametrize("boom, rule", [(-0.1, "must be finite and >= 0"), (float("nan"), "must be finite"),
                                        ("long", "must be a length")])
def test_bad_booms_are_refused(cfd, boom, rule):
    with pytest.raises(rj.ParameterError, match=rule) as e:
        rj.optimise_rudder(cfd, 0.05, max_boom=boom)
    assert e.value.field == "max_boom"


def test_a_boom_shorter_than_the_lowest_arm_needs_is_refused(cfd):
    with pytest.raises(rj.ParameterError, match="leaves no arm scale"):
        rj.optimise_rudder(cfd, 0.05, arm_bounds=(1.5, 4.0), max_boom=0.0)


# --------------------------------------------------------------------------------------
# 12. Infeasible design problems return the design of largest margin

def _reference_max_margin(names, box=((0.25, 4.0), (0.25, 4.0)), n=121):
    """Independent: the largest smallest margin over the box on the numpy model, from the
    best point of a grid by SLSQP on (a, k, m) with the shifted Routh-Hurwitz constraints."""
    def worst(x):
        return min(margin(scaled_totals(name, x[0], x[1])) for name in names)

    grid = [(worst((a, k)), a, k) for a in np.linspace(*box[0], n) for k in np.linspace(*box[1], n)]
    m0, a0, k0 = max(grid)
    def cons(y):
        return np.concatenate([_shifted(scaled_totals(name, y[0], y[1]), y[2]) for name in names])

    res = scipy.optimize.minimize(
        lambda y: -y[2], [a0, k0, m0], method="SLSQP", bounds=[box[0], box[1], (None, None)],
        constraints=[{"type": "ineq", "fun": cons}], options=dict(ftol=1e-15, maxiter=1000))
    return max(worst(res.x[:2]), m0)


@pytest.fixture(scope="module")
def infeasible_cfd(cfd):
    return rj.optimise_rudder(cfd, 100.0)


def test_an_infeasible_problem_returns_the_design_of_largest_margin(infeasible_cfd):
    d = infeasible_cfd.to_dict()
    assert not d["feasible"] and not d["converged"] and d["method"] == "max_margin"
    # The example: area x4, arm x0.85 reaches 2.564, not the 0.73 of area x4, arm x4.
    assert d["area_scale"] == 4.0 and d["arm_scale"] == pytest.approx(0.8507, abs=1e-4)
    achieved = margin(scaled_totals("cfd", d["area_scale"], d["arm_scale"]))
    assert d["margin_achieved"] == pytest.approx(achieved, abs=1e-10)
    # At least the independent maximum, less the 1e-11 the design keeps on the complex
    # side of the double eigenvalue (remus_jax._design._max_margin).
    assert achieved >= _reference_max_margin(["cfd"]) - 1e-10
    assert d["path"][0] == [1.0, 1.0] and len(d["path"]) == 3


def test_infeasible_problems_of_a_batch_equal_one_at_a_time(cfd, prestero, infeasible_cfd):
    batch = rj.optimise_rudder(rj.stack_vehicles([cfd, prestero]), 100.0)
    assert np.all(np.asarray(batch.method) == 2) and not np.any(np.asarray(batch.feasible))
    assert float(batch.arm_scale[0]) == pytest.approx(float(infeasible_cfd.arm_scale), abs=1e-10)
    assert float(batch.margin_achieved[1]) >= _reference_max_margin(["prestero"]) - 1e-10


def test_an_infeasible_robust_design_maximises_the_smallest_margin(cfd, prestero):
    r = rj.optimise_rudder(rj.stack_vehicles([cfd, prestero]), 5.0, robust=True)
    assert not bool(r.feasible) and int(r.method) == 2
    a, k = float(r.area_scale), float(r.arm_scale)
    worst = min(margin(scaled_totals(name, a, k)) for name in ("cfd", "prestero"))
    assert float(r.margin_achieved) == pytest.approx(worst, abs=1e-10)
    assert worst >= _reference_max_margin(["cfd", "prestero"], n=61) - 1e-10


def test_an_infeasible_one_factor_problem_keeps_the_other_factor(cfd):
    r = rj.optimise_rudder(cfd, 100.0, objective=rj.objectives.Arm())
    assert float(r.area_scale) == 1.0 and int(r.method) == 2
    ref = scipy.optimize.minimize_scalar(lambda k: -margin(scaled_totals("cfd", 1.0, k)), bounds=(0.25, 4.0),
                                         method="bounded", options=dict(xatol=1e-10))
    assert float(r.margin_achieved) >= -ref.fun - 1e-12
    assert float(r.arm_scale) == pytest.approx(ref.x, abs=1e-5)


# --------------------------------------------------------------------------------------
# 13. Wrong-length states are refused at every public function that takes one

@pytest.fixture(scope="module")
def setup(cfd):
    T = float(rj.thrust_for_speed(cfd, 1.5))
    return cfd, T, rj.compile_model(cfd, T), rj.reduced_coefficients(cfd)


_FIVE = [1.4, 0.1, 0.05, 2.0, 3.0]
_FOUR = [1.4, 0.1, 0.05, 2.0]


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda v, T, m, c: rj.rates(m, jnp.array(_FIVE)), "y"),
        (lambda v, T, m, c: rj.rates(m, 1.5), "y"),
        (lambda v, T, m, c: eq11(jnp.array(_FOUR), c, T), "nu"),
        (lambda v, T, m, c: rj.kinematics(jnp.array(_FOUR), 0.0), "nu_r"),
        (lambda v, T, m, c: rj.kinematics(jnp.ones((2, 3)), jnp.zeros(5)), "psi"),
        (lambda v, T, m, c: rj.ground_velocity(jnp.array(_FOUR), 0.0, None), "nu_r"),
        (lambda v, T, m, c: rj.ground_velocity(jnp.ones((2, 3)), jnp.zeros(3), None), "psi"),
        (lambda v, T, m, c: relative_velocity(jnp.array(_FOUR), 0.0, None), "nu"),
        (lambda v, T, m, c: rj.jacobian(v, T, jnp.ones(6)), "nu"),
        (lambda v, T, m, c: rj.simulate(v, T, jnp.array(_FIVE), [0.0, 1.0]), "y0"),
        (lambda v, T, m, c: rj.simulate_final(v, T, jnp.array([_FOUR]), 1.0), "y0"),
        (lambda v, T, m, c: rj.phase_portrait(v, T, jnp.array([_FOUR])), "initial"),
        (lambda v, T, m, c: rj.find_equilibria(v, T, starts=[_FOUR]), "starts"),
    ],
)
def test_wrong_length_states_are_refused(setup, call, field):
    with pytest.raises(rj.ParameterError) as e:
        call(*setup)
    assert e.value.field == field


def test_the_jacobian_of_a_batch_of_states_is_a_batch_of_jacobians(setup):
    v, T, _, _ = setup
    states = jnp.array([[1.5, 0.0, 0.0], [1.2, 0.1, -0.2]])
    J = rj.jacobian(v, T, states)
    assert J.shape == (2, 3, 3)
    for i in range(2):
        np.testing.assert_array_equal(np.asarray(J[i]), np.asarray(rj.jacobian(v, T, states[i])))


# --------------------------------------------------------------------------------------
# 14. Edges of the library's inputs

def test_simulate_refuses_zero_steps_and_reports_a_blow_up_as_non_finite(setup):
    v, T, _, _ = setup
    with pytest.raises(rj.ParameterError) as e:
        rj.simulate(v, T, [1.5, 0.0, 0.0], [0.0, 1.0], max_steps=0)
    assert e.value.field == "max_steps"
    traj = rj.simulate(v, T, [1e200, 0.1, 0.0], [0.0, 1.0])
    assert rj.Status(int(traj.status)) == rj.Status.non_finite


def test_a_speed_whose_thrust_is_not_representable_is_named(cfd):
    with pytest.raises(rj.ParameterError, match="speed: is too small") as e:
        rj.compile_model(cfd, speed=1e-200)
    assert e.value.field == "speed" and e.value.value == 1e-200
    with pytest.raises(rj.ParameterError, match="speed: is too small"):
        rj.thrust_for_speed(cfd, 1e-160)  # a subnormal thrust, of a few digits only
    with pytest.raises(rj.ParameterError, match="speed: is too large"):
        rj.thrust_for_speed(cfd, 1e200)
    assert float(rj.thrust_for_speed(cfd, 1e-150)) == pytest.approx(3.91e-300, rel=1e-14)


def test_save_vehicle_to_an_unwritable_path_names_the_path(cfd, tmp_path):
    path = tmp_path / "no" / "such" / "dir" / "v.toml"
    with pytest.raises(rj.VehicleFileError, match="cannot write") as e:
        rj.save_vehicle(cfd, path)
    assert e.value.path == str(path) and str(path) in str(e.value)


def test_an_inverted_uniform_direction_gets_a_message_of_its_own():
    from remus_jax.cli._distributions import parse_distribution

    with pytest.raises(rj.ParameterError) as e:
        parse_distribution("uniform:360,0", "direction")
    assert "speed" not in e.value.rule and "degrees" in e.value.rule and "A <= B" in e.value.rule
    with pytest.raises(rj.ParameterError, match=r"0 <= A <= B \(m/s\)"):
        parse_distribution("uniform:-1,2", "speed")
    with pytest.raises(rj.ParameterError, match="Uniform: needs low <= high") as e:
        rj.Uniform(360, 0)
    assert "Uniform(-10, 10)" in e.value.rule


def test_negative_inertia_is_refused_even_when_the_sum_is_positive():
    kw = {**rj.tables.paper_table_values("cfd"), "Izz": -4.0, "a66": 10.0}  # Izz + a66 > 0
    with pytest.raises(rj.ParameterError) as e:
        rj.Vehicle.from_totals(rudder=rj.preset("cfd").rudder, **kw)
    assert e.value.field == "hull.Izz"


_FAST = dict(horizon=10.0, n_times=11, n_profile=5, group=4, chunk=4)


@pytest.mark.parametrize(
    "call, field",
    [
        (lambda v, T: rj.simulate(v, T, [1.5, 0.0, 0.0], [0.0, 1.0], max_steps=1.5), "max_steps"),
        (lambda v, T: rj.simulate_final(v, T, [[1.5, 0.0, 0.0]], 1.0, method=rj.Lanes(max_steps=1.5)),
         "method.max_steps"),
        (lambda v, T: rj.phase_portrait(v, T, [[1.5, 0.0, 0.0]], method=rj.OneSystem(max_steps=2.5)),
         "method.max_steps"),
        (lambda v, T: rj.phase_portrait(v, T, [[1.5, 0.0, 0.0]], chunk=8.5), "chunk"),
        (lambda v, T: rj.run_montecarlo(v, T, 1.5, **_FAST), "samples"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, **{**_FAST, "group": 2.5}), "group"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, **{**_FAST, "chunk": 4.5}), "chunk"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, **{**_FAST, "n_times": 11.5}), "n_times"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, **{**_FAST, "n_profile": 3.5}), "n_profile"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, keep_tracks=1.5, **_FAST), "keep_tracks"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, seed=0.5, **_FAST), "seed"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, seed=True, **_FAST), "seed"),
        (lambda v, T: rj.run_montecarlo(v, T, 8, method=rj.Lanes(max_steps=1e3 + 0.5), **_FAST), "method.max_steps"),
        (lambda v, T: rj.sample_box(10.5, 1.5), "n"),
        (lambda v, T: rj.sample_box(10, 1.5, seed=0.5), "seed"),
        (lambda v, T: rj.stable_manifold(v, T, seeds=8.5), "seeds"),
        (lambda v, T: rj.stable_manifold(v, T, n_s=20.5), "n_s"),
        (lambda v, T: default_starts(3.5), "n_per_axis"),
        (lambda v, T: rj.find_equilibria(v, T, max_steps=1.5), "max_steps"),
        (lambda v, T: rj.critical_scale(v, "arm", n_grid=100.5), "n_grid"),
        (lambda v, T: rj.perturbed_vehicles(v, jax.random.key(0), 2.5), "n"),
        (lambda v, T: rj.perturbed_vehicles(v, jax.random.key(0), "2"), "n"),
        (lambda v, T: rj.AugmentedLagrangian(max_outer=1.5), "max_outer"),
        (lambda v, T: rj.AugmentedLagrangian(max_inner=10.5), "max_inner"),
        (lambda v, T: rj.sample_currents(0, 2.5, rj.Rayleigh(0.5), rj.Uniform(0, 360)), "n"),
        (lambda v, T: rj.sample_disturbances(0, float("nan"), 1.5), "n"),
    ],
)
def test_a_count_with_a_fraction_is_refused_naming_the_field(setup, call, field):
    v, T, _, _ = setup
    with pytest.raises(rj.ParameterError, match="whole number") as e:
        call(v, T)
    assert e.value.field == field


def test_a_count_written_as_a_whole_float_is_taken(setup):
    v, T, _, _ = setup
    assert rj.sample_box(1e2, 1.5).shape == (100, 3)  # 1e2 is a whole number: no rounding happens
    assert default_starts(np.int32(3)).shape == default_starts(3).shape
