"""Which manoeuvre identifies which coefficient (`remus_jax.identification`,
docs/identification.md): the Fisher information against an independent finite-difference
J^T W J of the scipy reference (tests/identify_reference.py, from tests/reference.py's
`fin_rates`), its sum over runs, its predicted standard errors against those `rj.identify`
states on a noisy run of the same manoeuvre (fitting the rudder's gain too), and the
ranking of an ill-posed case.

Every run is 20 s at 10 Hz, so one compiled information program serves them all (the fit's
coefficients the same six throughout: the sway-yaw four, Yv|v| and the rudder's gain).
"""

import functools
import math

import numpy as np
import pytest

import identify_reference as ir
import reference
import remus_jax as rj
from remus_jax import identification as ri
from remus_jax.tables import INERTIA_FIELDS

FIT = ri.FOUR + ("Yvv", "Yuudr")
DURATION = 20.0
FULL = (math.radians(13.6), math.radians(20.0))  # the full-rudder zig-zag
GENTLE = (math.radians(3.0), math.radians(3.0))


@pytest.fixture(scope="module")
def full_run(cfd):
    return ri.manoeuvre_run(cfd, *FULL, duration=DURATION)


@pytest.fixture(scope="module")
def full_info(cfd, full_run):
    return ri.information(cfd, full_run, FIT)


@pytest.fixture(scope="module")
def turn_info(cfd):
    return ri.information(cfd, ri.manoeuvre_run(cfd, FULL[0], duration=DURATION), FIT)


def test_the_information_is_the_finite_difference_jtwj(cfd, full_run, full_info, monkeypatch):
    """J by forward differences of the scipy reference (step 1e-5, relative for a
    coefficient; its integration at rtol 1e-12, so its error is 1e-7 of a difference)
    with the run's rudder played back, each channel divided by its noise; the initial
    state's six columns eliminated (a Schur complement). The package integrates at rtol
    1e-8 and differentiates that solution exactly; the differences' truncation error is
    about 1e-5 of a column. 1e-3 of the largest element (and of each standard error) is the
    margin."""
    p = reference.totals("cfd")
    y0 = np.array([1.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    rudder_deg = np.degrees(full_run.rudder)

    def meas(params, start=y0, cl_scale=1.0):
        rudder = {**reference.RUDDER, "cl_alpha": reference.RUDDER["cl_alpha"] * cl_scale}
        # the same totals with a stronger fin: its gain changes, the totals are kept
        monkeypatch.setattr(ir, "fin_rates", functools.partial(reference.fin_rates, rudder=rudder))
        run = ir.zigzag(params, duration=DURATION, rudder_deg=rudder_deg, y0=start)
        return np.concatenate([run[c] / ir.NOISE[c] for c in ("x", "y", "psi", "u", "v", "r")])

    h = 1e-5
    base = meas(p)
    # a coefficient enters as a fraction of its size: value + |value| z
    cols = [(meas(p, cl_scale=1 + h) if k == "Yuudr" else meas({**p, k: p[k] + abs(p[k]) * h})) - base for k in FIT]
    cols += [meas(p, start=y0 + e) - base for e in np.eye(6) * h]
    S = np.stack(cols, axis=1) / h
    f = S.T @ S
    n = len(FIT)
    expected = f[:n, :n] - f[:n, n:] @ np.linalg.solve(f[n:, n:], f[n:, :n])
    got = np.asarray(full_info.matrix)
    assert full_info.parameters == FIT and int(full_info.status) == 0
    assert np.max(np.abs(got - expected)) < 1e-3 * np.max(np.abs(expected))
    np.testing.assert_allclose(full_info.relative_std, np.sqrt(np.diag(np.linalg.inv(expected))), rtol=1e-3)
    np.testing.assert_allclose(full_info.std, full_info.relative_std * np.abs(full_info.value), rtol=1e-12)


def test_the_information_of_two_runs_is_the_sum(cfd, full_run, full_info, turn_info):
    both = ri.information(cfd, [full_run, ri.manoeuvre_run(cfd, FULL[0], duration=DURATION)], FIT)
    total = full_info + turn_info
    np.testing.assert_allclose(both.matrix, total.matrix, rtol=1e-9, atol=1e-9 * np.max(np.abs(total.matrix)))
    assert total.runs == both.runs and int(total.n_measurements) == int(both.n_measurements)
    # more data, more information: the pair's D exceeds either run's
    assert total.log_det > max(full_info.log_det, turn_info.log_det)


def test_the_predicted_errors_are_what_identify_states(cfd, full_run):
    """A truth whose rudder has 10 % more lift than the CFD preset's (the same totals),
    logged with noise at the levels of the information: `identify`, from the CFD preset,
    fits the six (the gain among them) and states standard errors within 10 % of the
    predicted ones (its noise scale, the square root of a chi-square's mean over 1,206
    samples, varies by about 2 %, and its Jacobian is taken at the estimate, a few % off),
    and the truth lies within 3 of them."""
    rud = cfd.rudder
    inertia = {k: getattr(cfd.hull, k) for k in INERTIA_FIELDS}
    truth = rj.Vehicle.from_totals(rudder=rj.Rudder(rho=rud.rho, cl_alpha=1.1 * rud.cl_alpha, area=rud.area,
                                                    arm=rud.arm), length=cfd.hull.length, tail=cfd.hull.tail,
                                   **inertia, **cfd.totals())
    predicted = ri.information(truth, ri.manoeuvre_run(truth, *FULL, duration=DURATION), FIT)
    noisy = ri.manoeuvre_run(truth, *FULL, duration=DURATION, seed=5)
    fit = rj.identify(cfd, noisy, FIT, segment=DURATION)  # one shooting segment, as the information's
    assert fit.converged, fit.to_dict()
    ratio = np.asarray(fit.std) / predicted.std
    assert np.all(np.abs(ratio - 1) < 0.10), ratio
    err = np.asarray(fit.value) - predicted.value
    assert np.all(np.abs(err) < 3 * fit.std), err / fit.std
    assert fit.coefficients["Yuudr"]["std"] < 0.05 * fit.coefficients["Yuudr"]["value"]
    # the fitted vehicle: the gain in its rudder's lift slope, the fitted totals its totals
    v = fit.vehicle
    assert float(v.rudder.rho * v.rudder.cl_alpha * v.rudder.area) == pytest.approx(fit.coefficients["Yuudr"]["value"],
                                                                                    rel=1e-12)
    for k in FIT[:-1]:
        assert float(getattr(v, k)) == pytest.approx(fit.coefficients[k]["value"], rel=1e-12)


def test_the_ill_posed_case_ranks_lowest(cfd, full_info):
    """Yv|v| with the four from a gentle zig-zag (3 deg, switched at +-3 deg): the sway
    velocity stays small, v|v| hardly acts, and the five are not separable: their least
    determined combination, Yv|v| in it, has a predicted error beyond the 10 % that
    `identify` flags (about 20 %), where that of a full-rudder or a 10/10 zig-zag of the
    same length is a few %; every coefficient's error is larger, and the run ranks last."""
    gentle, medium = (ri.information(cfd, ri.manoeuvre_run(cfd, *angles, duration=DURATION), FIT)
                      for angles in (GENTLE, (math.radians(10.0), math.radians(10.0))))
    cands = {"full": full_info, "medium": medium, "gentle": gentle}
    ranking = ri.rank_designs(cands, size=1, fit=ri.FOUR + ("Yvv",))
    assert ranking.designs[-1] == ("gentle",)
    assert list(ranking.log_det) == sorted(ranking.log_det, reverse=True)
    rows = {r["design"][0]: r for r in ranking.rows()}
    assert rows["gentle"]["least_std"] > 0.1 > max(rows["full"]["least_std"], rows["medium"]["least_std"])
    assert all(rows["gentle"]["relative_std"][k] > rows["full"]["relative_std"][k] for k in ranking.fit)
    assert "Yvv" in [k for k, c in rows["gentle"]["least_identifiable"].items() if abs(c) >= 0.2]
    assert rows["gentle"]["condition_number"] > rows["full"]["condition_number"]
    pairs = ri.rank_designs(cands, size=2)
    assert len(pairs.designs) == 6 and len(pairs.designs[0]) == 2  # a pair beats every single run


@pytest.mark.parametrize("call, field", [
    (lambda v: ri.manoeuvre_run(v, 0.0), "rudder"),
    (lambda v: ri.manoeuvre_run(v, math.radians(20.0)), "rudder"),
    (lambda v: ri.manoeuvre_run(v, 0.1, 2.0), "heading"),
    (lambda v: ri.manoeuvre_run(v, 0.1, duration=0.5), "duration"),
    (lambda v: ri.manoeuvre_run(v, 0.1, rate=-1.0), "rate"),
    (lambda v: ri.manoeuvre_run(v, 0.1, seed=-1), "seed"),
    (lambda v: ri.manoeuvre_run(v, 0.1, speed=1.5, thrust=8.0), "thrust, speed"),
    (lambda v: ri.manoeuvre_run(rj.preset("cfd", dof=6), 0.1), "vehicle"),
    (lambda v: ri.information(v, [], FIT), "runs"),
    (lambda v: ri.rank_designs({}), "candidates"),
    (lambda v: ri.rank_designs({"a": 1.0}), "candidates"),
])
def test_bad_input_is_refused_naming_the_field(cfd, call, field):
    with pytest.raises(rj.ParameterError) as e:
        call(cfd)
    assert e.value.field == field


def test_bad_combinations_are_refused_naming_the_field(cfd, full_run, full_info, turn_info):
    with pytest.raises(rj.ParameterError) as e:
        ri.rank_designs({"a": full_info, "b": turn_info}, size=3)
    assert e.value.field == "size"
    with pytest.raises(rj.ParameterError) as e:
        ri.rank_designs({"a": full_info}, size=1, fit=("Nope",))
    assert e.value.field == "fit"
    with pytest.raises(rj.ParameterError) as e:
        full_info + full_info.subset(ri.FOUR)
    assert e.value.field == "other"
    with pytest.raises(rj.ParameterError) as e:
        ri.information(cfd, full_run, ("Nope",))
    assert e.value.field == "fit"
