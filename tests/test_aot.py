"""Programs exported ahead of time (remus_jax/_aot.py): the same results with and without,
read back by a later call instead of traced, and a damaged or foreign file ignored."""

import jax
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import _aot, _analysis, _equilibria
from remus_jax._model import compile_model


@pytest.fixture
def aot(tmp_path):
    _aot.enable(tmp_path)
    yield tmp_path / "aot"
    _aot.disable()


@pytest.fixture(scope="module")
def model():
    return compile_model(rj.preset("cfd"), 11.0)


def _same(a, b):
    a, b = jax.device_get(a), jax.device_get(b)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.asarray(x).dtype == np.asarray(y).dtype
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))  # bitwise (NaN where NaN)


def _search(model):
    return (model, np.asarray(_equilibria.default_starts(3)), None, 1e-12, 1e-12, 100)


def test_off_calls_the_program_itself(model):
    _aot.disable()
    assert _aot.folder() is None
    assert _aot.call("x0_verdict", _analysis._x0_verdict, model) is not None


def test_an_exported_program_gives_the_same_bits_and_is_read_back_not_traced(aot, model, monkeypatch):
    args = _search(model)
    plain = _equilibria._solve_from_starts(*args)
    first = _aot.call("solve_starts", _equilibria._solve_from_starts, *args)
    _same(first, plain)
    files = sorted(p.name for p in aot.iterdir())
    assert len(files) == 1 and files[0].startswith("solve_starts-")
    # A later process: nothing in memory; the file is read back and the function never traced.
    _aot._loaded.clear()
    monkeypatch.setattr(_aot, "_export", lambda *a: pytest.fail("exported again"))
    traced = []
    again = _aot.call("solve_starts", lambda *a: traced.append(a), *args)
    assert not traced
    _same(again, plain)
    assert sorted(p.name for p in aot.iterdir()) == files


def test_other_shapes_or_static_values_are_other_programs(aot, model):
    args = _search(model)
    _aot.call("solve_starts", _equilibria._solve_from_starts, *args)
    more = (model, np.asarray(_equilibria.default_starts(4)), *args[2:])
    _same(_aot.call("solve_starts", _equilibria._solve_from_starts, *more), _equilibria._solve_from_starts(*more))
    steps = (*args[:5], 7)  # a static argument: part of the program
    _same(_aot.call("solve_starts", _equilibria._solve_from_starts, *steps), _equilibria._solve_from_starts(*steps))
    assert len(list(aot.iterdir())) == 3


@pytest.mark.parametrize("damage", ["truncate", "flip", "garbage", "empty"])
def test_a_damaged_file_is_ignored_and_replaced(aot, model, damage):
    plain = _analysis._x0_verdict(model)
    _aot.call("x0_verdict", _analysis._x0_verdict, model)
    (path,) = aot.iterdir()
    data = path.read_bytes()
    path.write_bytes({"truncate": data[: len(data) // 2],
                      "flip": data[:-40] + bytes(b ^ 0xFF for b in data[-40:]),
                      "garbage": b"not a program at all\n" * 10,
                      "empty": b""}[damage])
    _aot._loaded.clear()
    _same(_aot.call("x0_verdict", _analysis._x0_verdict, model), plain)
    assert _aot._read(path) is not None  # exported again and saved whole


def test_a_program_that_cannot_be_exported_runs_as_it_is(aot):
    import equinox as eqx
    import jax.numpy as jnp

    @eqx.filter_jit
    def with_callback(x):
        jax.debug.callback(lambda v: None, x)
        return (x + 1,)

    (y,) = _aot.call("callback", with_callback, jnp.arange(3.0))
    np.testing.assert_array_equal(np.asarray(y), [1.0, 2.0, 3.0])
    assert not aot.exists() or not list(aot.iterdir())


def test_an_unwritable_folder_leaves_the_program_working(tmp_path, model):
    blocked = tmp_path / "file"
    blocked.write_text("")
    _aot.enable(blocked)
    try:
        _same(_aot.call("x0_verdict", _analysis._x0_verdict, model), _analysis._x0_verdict(model))
    finally:
        _aot.disable()


def test_analyse_gives_the_same_answer_with_and_without(aot):
    v = rj.preset("cfd")
    _aot.disable()
    plain = rj.analyse(v, 11.0).to_dict()
    _aot.enable(aot.parent)
    assert rj.analyse(v, 11.0).to_dict() == plain  # exported and saved
    _aot._loaded.clear()
    assert rj.analyse(v, 11.0).to_dict() == plain  # read back
    assert {p.name.split("-")[0] for p in aot.iterdir()} == {"solve_starts", "x0_verdict"}
