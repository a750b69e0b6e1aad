"""The one generic results writer (remus_jax._results): `to_dict` from the fields'
metadata, nested results, batches indexed by a tree map, and the package's results that
use it."""

import json
import math
from typing import Any, ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax._results import Record, Result, complex_pairs, derived, finite_or_none, result_field


class Leaf(Record):
    name: str = eqx.field(static=True)
    value: Any


class Toy(Result):
    _SHAPE_FIELD: ClassVar[str] = "a"
    _DERIVED: ClassVar[tuple] = ("twice", derived("group/sum", lambda t: t.a + t.c),
                                 derived("maybe", lambda t: None, optional=True), derived("null", lambda t: None))
    _ORDER: ClassVar[tuple] = ("group", "a")

    a: Any
    angle: Any = result_field(("angle_deg", "deg"), "angle")
    c: Any = result_field("group/c", ("c_squared", lambda c: c**2))
    hidden: Any = result_field(None)
    status: Any = result_field(status=True)
    diameter: Any = result_field(valid="status")
    leaves: tuple = ()
    extra: Any = result_field(optional=True, default=None)

    @property
    def twice(self):
        return 2 * self.a


def toy(**kw):
    base = dict(a=1.5, angle=0.25, c=3.0, hidden=np.arange(4.0), status=0, diameter=4.0,
                leaves=(Leaf(name="x", value=np.float64(0.1)),))
    return Toy(**(base | kw))


def test_to_dict_follows_the_fields_metadata():
    d = toy().to_dict()
    want = {
        "group": {"c": 3.0, "sum": 4.5},
        "a": 1.5,
        "angle_deg": 0.25 * 180.0 / math.pi,
        "angle": 0.25,
        "c_squared": 9.0,
        "status": "success",
        "diameter": 4.0,
        "leaves": [{"name": "x", "value": 0.1}],  # a nested Record by its own to_dict (a static field is a field too)
        "twice": 3.0,
        "null": None,
    }
    assert d == want
    assert list(d) == list(want)  # `_ORDER` first, then the fields' and derived keys in order
    assert d["angle_deg"] == math.degrees(0.25)
    json.dumps(d)


def test_a_number_that_means_nothing_is_null_and_an_optional_field_is_written_where_given():
    d = toy(status=int(rj.Status.not_converged), extra=np.array([1, 2])).to_dict()
    assert d["diameter"] is None and d["status"] == "not_converged"
    assert d["extra"] == [1, 2] and "maybe" not in d


def test_a_batch_is_indexed_by_a_tree_map_and_a_single_item_result_refuses_a_batch():
    batch = toy(a=jnp.array([1.0, 2.0]), angle=jnp.array([0.1, 0.2]), c=jnp.array([3.0, 4.0]),
                hidden=jnp.zeros((2, 4)), status=jnp.array([0, 0]), diameter=jnp.array([4.0, 5.0]),
                leaves=())
    assert batch.shape == (2,)
    one = batch[1]
    assert one.shape == () and float(one.c) == 4.0 and one.hidden.shape == (4,)
    assert one.to_dict()["group"] == {"c": 4.0, "sum": 6.0}
    with pytest.raises(rj.ParameterError, match="index"):
        batch[2]

    # Written item by item and stacked: a static field and a common value too.
    d = batch.to_dict()
    assert d == _stacked(batch) and d["group"] == {"c": [3.0, 4.0], "sum": [4.0, 6.0]}
    assert d["leaves"] == [[], []] and d["null"] == [None, None] and list(d) == list(batch[0].to_dict())


def _item(d, i):
    """Item i of a batch's to_dict: every list taken at i, dicts key by key."""
    return {k: _item(v, i) for k, v in d.items()} if isinstance(d, dict) else d[i]


def _stacked(batch):
    from remus_jax._results import stack_dicts

    return stack_dicts([batch[i].to_dict() for i in range(len(batch))])


def test_a_batch_writes_null_and_names_item_by_item():
    b = Toy(a=np.array([1.0, 2.0]), angle=np.array([0.1, 0.2]), c=np.array([3.0, 4.0]),
            hidden=np.zeros((2, 4)), status=np.array([0, int(rj.Status.not_converged)]),
            diameter=np.array([4.0, 5.0]), leaves=(), extra=np.array([1, 2]))
    d = b.to_dict()
    assert d["diameter"] == [4.0, None] and d["status"] == ["success", "not_converged"]
    assert d["extra"] == [1, 2] and list(d)[:2] == ["group", "a"]
    for i in range(2):
        assert _item(d, i) == b[i].to_dict()
    nested = Toy(**{f: np.stack([getattr(b, f)] * 3) for f in ("a", "angle", "c", "hidden", "status", "diameter")},
                 leaves=())
    assert np.shape(nested.to_dict()["diameter"]) == (3, 2) and nested.to_dict()["diameter"][2] == [4.0, None]


def test_complex_numbers_and_bounds():
    assert complex_pairs((1.5 + 0j, -1 - 2j)) == [[1.5, 0.0], [-1.0, -2.0]]
    assert Leaf(name="z", value=np.array([1 + 0j, 2 + 3j])).to_dict() == {"name": "z", "value": [1.0, [2.0, 3.0]]}
    assert finite_or_none(np.float64(2.5)) == 2.5
    assert finite_or_none(math.inf) is None and finite_or_none(jnp.nan) is None


def test_the_equilibria_and_the_analysis_write_their_keys_in_order(cfd, cfd_thrust):
    a = rj.analyse(cfd, cfd_thrust, current=rj.Current(0.5, 0.7))
    d = a.to_dict()
    assert list(d) == ["U0", "thrust", "x0_eigenvalues", "straight_line_stable", "criteria", "equilibria",
                       "turning_radius", "rudder", "current"]
    assert d["criteria"] == {"G_plus_J": a.G_plus_J, "GJ_minus_HI": a.GJ_minus_HI}
    assert d["rudder"] == {"area": a.rudder_area, "arm": a.rudder_arm, "tail": a.tail,
                           "aft_of_tail": a.tail - a.rudder_arm}
    assert d["x0_eigenvalues"] == [[e.real, e.imag] for e in a.x0_eigenvalues]
    e = a.equilibria[0]
    assert list(d["equilibria"][0]) == ["u", "v", "r", "stable", "kind", "eigenvalues", "turning_circle", "residual"]
    tc = d["equilibria"][0]["turning_circle"]
    assert tc == (None if e.turning_circle is None else
                  {"radius": e.turning_circle.radius, "period": e.turning_circle.period,
                   "drift_angle": e.turning_circle.drift_angle, "direction": e.turning_circle.direction})
    uc = 0.5
    assert d["current"]["drift_per_turn"] == [uc * t.turning_circle.period for t in a.stable_turns]
    assert "current" not in rj.analyse(cfd, cfd_thrust).to_dict()


def test_a_batch_of_steady_turns_is_indexed_and_its_to_dict_gives_lists(cfd):
    batch = rj.steady_turning_diameter(rj.stack_vehicles([cfd, rj.scale_rudder(cfd, arm_scale=1.5)]))
    d = batch.to_dict()
    assert list(d) == list(batch[0].to_dict()) and _item(d, 1) == batch[1].to_dict()
    one = batch[1]
    d = one.to_dict()
    u, v, r = (float(x) for x in np.asarray(one.state))
    assert d == {"rudder_deg": math.degrees(float(one.rudder)), "u": u, "v": v, "r": r,
                 "diameter": float(one.diameter), "diameter_over_length": float(one.diameter_over_length),
                 "status": "success"}


def test_a_batch_result_has_a_length_and_iterates_over_its_first_axis():
    class _Batch(Result):
        status: Any
        x: Any

    b = _Batch(status=jnp.zeros((3, 2), int), x=jnp.arange(6.0).reshape(3, 2))
    assert len(b) == 3
    items = list(b)
    assert len(items) == 3 and all(i.shape == (2,) for i in items)
    np.testing.assert_array_equal(np.stack([np.asarray(i.x) for i in items]), np.arange(6.0).reshape(3, 2))
    with pytest.raises(TypeError):
        len(b[0, 0])


def test_every_batch_result_writes_lists_nested_by_the_batch(cfd, cfd_thrust):
    # One behaviour across the result types: a batch's to_dict has one item's keys, and
    # item i of every list is what result[i].to_dict() writes (fields written as arrays,
    # per-item keys stacked, nested dicts key by key).
    two = rj.stack_vehicles([cfd, rj.scale_rudder(cfd, arm_scale=1.5)])
    batches = {
        "TurningTest": rj.turning_test(cfd, cfd_thrust, [0.1, -0.2]),
        "SteadyTurn": rj.steady_turning_diameter(two),
        "DesignResult": rj.optimise_rudder(two, 0.05),
        "ZigZagTest": rj.zigzag_test(cfd, cfd_thrust, [0.1, -0.2]),
    }
    for name, batch in batches.items():
        assert batch.shape == (2,), name
        d = json.loads(json.dumps(batch.to_dict()))
        for i in range(2):
            one = json.loads(json.dumps(batch[i].to_dict()))
            assert list(d) == list(one) and _item(d, i) == one, (name, i)
