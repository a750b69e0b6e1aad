"""The one status enumeration, `remus_jax.Status`: its codes, their messages, and that the
integration, the manoeuvres and the steady turns report codes of it (the continuation's:
tests/test_continuation.py)."""

import collections
import math

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax._integrate._status import INTEGRATION_CODES, final_status, from_diffrax
from remus_jax._status import Status, status_counts, status_names


def test_every_status_has_its_own_message():
    messages = [Status.message(s) for s in Status]
    assert all(isinstance(m, str) and m for m in messages)
    assert len(set(messages)) == len(Status)  # no two codes say the same
    assert [Status.message(int(s)) for s in Status] == messages  # a plain int reads the same
    assert [Status.message(np.int32(s)) for s in Status] == messages  # so does an array's element
    with pytest.raises(ValueError):
        Status.message(max(Status) + 1)


def test_the_codes_are_distinct_and_name_themselves():
    assert sorted(int(s) for s in Status) == list(range(len(Status)))
    assert all(Status[s.name] is s and Status(int(s)) is s for s in Status)


def test_the_integration_codes_are_those_stored_runs_hold():
    # Monte Carlo stores of earlier versions hold these numbers: they must read the same.
    assert [(int(s), s.name) for s in INTEGRATION_CODES] == [
        (0, "success"), (1, "max_steps_reached"), (2, "non_finite"), (3, "solver_failed"), (4, "left_bounds")]


def test_status_names_and_counts():
    codes = np.array([[7, 0, 0], [4, 7, 0]], dtype=np.int32)
    assert status_names(codes) == ["not_converged", "success", "success", "left_bounds", "not_converged", "success"]
    want = collections.Counter(Status(int(c)).name for c in codes.ravel())
    got = status_counts(codes)
    assert got == dict(want) and list(got) == ["success", "left_bounds", "not_converged"]  # code order
    assert status_counts([]) == {}


def test_the_integration_reports_its_codes():
    # Every diffrax result, finite or not, maps to one of the integration's codes.
    results = list(diffrax.RESULTS._name_to_item.values())
    for finite in (True, False):
        got = [int(from_diffrax(r, jnp.asarray(finite))) for r in results]
        assert set(got) <= set(INTEGRATION_CODES)
    assert int(from_diffrax(diffrax.RESULTS.successful, jnp.asarray(True))) == Status.success
    assert int(from_diffrax(diffrax.RESULTS.max_steps_reached, jnp.asarray(False))) == Status.max_steps_reached
    assert int(from_diffrax(diffrax.RESULTS.successful, jnp.asarray(True), False)) == Status.non_finite
    final = jnp.array([[1.0, 0, 0, 0, 0, 0], [9.0, 0, 0, 0, 0, 0], [math.nan, 0, 0, 0, 0, 0]])
    assert np.asarray(final_status(final, 5.0)).tolist() == [Status.success, Status.left_bounds, Status.non_finite]


def test_the_steady_turns_report_status_codes(cfd):
    # A turn with the rudder and none without rudder authority: each a Status code, its
    # name in to_dict (the one spelling: "success", as everywhere).
    weak = rj.scale_rudder(cfd, area_scale=0.0)
    t = rj.steady_turning_diameter(rj.stack_vehicles([cfd, weak]))
    assert [Status(int(s)) for s in np.asarray(t.status)] == [Status.success, Status.not_with_rudder]
    assert rj.steady_turning_diameter(cfd).to_dict()["status"] == "success"
    assert rj.steady_turning_diameter(weak).to_dict()["status"] == "not_with_rudder"


def test_the_usage_page_lists_every_code_with_its_message():
    # docs/usage.md, "Status codes": the table is Status, row for row.
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "usage.md").read_text()
    section = text.split("\n## Status codes\n", 1)[1].split("\n## ", 1)[0]
    rows = [line.split(" | ") for line in section.splitlines() if line.startswith("| ") and line[2:3].isdigit()]
    got = [(int(r[0][2:]), r[1].strip("`"), r[2].removesuffix(" |")) for r in rows]
    assert got == [(int(s), s.name, Status.message(s)) for s in Status]
