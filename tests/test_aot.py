"""Programs exported ahead of time (remus_jax/_aot.py): the same results with and without,
read back by a later call instead of traced, and a damaged or foreign file ignored."""

import jax
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import _aot, _analysis, _equilibria
from remus_jax._manoeuvre import _history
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


def _close(a, b):
    """An exported program (compiled with `_aot.CPU_COMPILER_OPTIONS` on the CPU) against the
    function traced and compiled with XLA's defaults: the same bits on the CPUs measured
    (docs/performance.md, "Latency"), but codegen options may round the last bit otherwise
    on another CPU, so the same dtypes and NaNs and values to 1e-13 of their size."""
    a, b = jax.device_get(a), jax.device_get(b)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        if x.dtype.kind in "fc":
            np.testing.assert_allclose(x, y, rtol=1e-13, atol=1e-13 * max(1.0, float(np.nanmax(np.abs(y), initial=0))))
        else:
            np.testing.assert_array_equal(x, y)


def _close_dicts(a, b):
    """`_close` for two `to_dict()` trees of numbers."""
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _close_dicts(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _close_dicts(x, y)
    elif isinstance(a, float) and isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-13, abs=1e-13, nan_ok=True)
    else:
        assert a == b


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
    _close(first, plain)
    files = sorted(p.name for p in aot.iterdir())
    assert len(files) == 1 and files[0].startswith("solve_starts-")
    # A later process: nothing in memory; the file is read back and the function never traced.
    _aot._loaded.clear()
    monkeypatch.setattr(_aot, "_export", lambda *a: pytest.fail("exported again"))
    traced = []
    again = _aot.call("solve_starts", lambda *a: traced.append(a), *args)
    assert not traced
    _same(again, first)  # one program: the same bits
    assert sorted(p.name for p in aot.iterdir()) == files


def test_an_exported_program_is_compiled_with_the_cpu_options_not_traced_again(aot, model):
    # An option this jaxlib's CPU compiler does not know would make every exported program
    # fall back to tracing its function (the same bits, silently slower): the program is
    # kept, compiled with remus_jax._aot.CPU_COMPILER_OPTIONS.
    plain = _analysis._x0_verdict(model)
    _close(_aot.call("x0_verdict", _analysis._x0_verdict, model), plain)
    (path,) = aot.iterdir()
    assert path.name in _aot._loaded
    if jax.default_backend() == "cpu":
        assert jax.jit(lambda x: x + 1.0, compiler_options=_aot.CPU_COMPILER_OPTIONS)(1.0) == 2.0


def test_other_shapes_or_static_values_are_other_programs(aot, model):
    args = _search(model)
    _aot.call("solve_starts", _equilibria._solve_from_starts, *args)
    more = (model, np.asarray(_equilibria.default_starts(4)), *args[2:])
    _close(_aot.call("solve_starts", _equilibria._solve_from_starts, *more), _equilibria._solve_from_starts(*more))
    steps = (*args[:5], 7)  # a static argument: part of the program
    _close(_aot.call("solve_starts", _equilibria._solve_from_starts, *steps), _equilibria._solve_from_starts(*steps))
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
    _close(_aot.call("x0_verdict", _analysis._x0_verdict, model), plain)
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
        _close(_aot.call("x0_verdict", _analysis._x0_verdict, model), _analysis._x0_verdict(model))
    finally:
        _aot.disable()


def test_analyse_gives_the_same_answer_with_and_without(aot):
    v = rj.preset("cfd")
    _aot.disable()
    plain = rj.analyse(v, 11.0).to_dict()
    _aot.enable(aot.parent)
    first = rj.analyse(v, 11.0).to_dict()  # exported and saved
    _close_dicts(first, plain)
    _aot._loaded.clear()
    assert rj.analyse(v, 11.0).to_dict() == first  # read back: the same program, the same bits
    assert {p.name.split("-")[0] for p in aot.iterdir()} == {"solve_starts", "x0_verdict"}


@pytest.fixture(scope="module")
def zigzag(cfd, cfd_thrust):
    return rj.zigzag_test(cfd, cfd_thrust, np.radians(10.0))


def _history_cases(zigzag):
    # (fractions, even, t1): manoeuvre_history's evenly spaced samples, fit_nomoto's
    # Gauss-Legendre nodes, and a history run on past the end of the run (one piece more).
    x, _ = np.polynomial.legendre.leggauss(200)
    even = np.append(np.arange(200) / 200, 1.0)
    return [(even, True, None), ((x + 1) / 2, False, None), (even, True, 1.3 * float(np.nanmax(zigzag.pieces.t)))]


def _saved_at_times(test, fractions, even, t1):
    """The history as diffrax saves at given times (`SaveAt(ts=...)`), the form that is not exported."""
    m = len(fractions)
    padded = np.concatenate([fractions, np.ones((-m) % _history._SAMPLES_MULTIPLE)])
    out = _history._pieces_history(*_history._padded_pieces(test, t1), padded, np.asarray(even), 1e-10, 1e-12, None)
    return tuple(np.asarray(a)[:, :m] for a in out[:3])


def test_the_manoeuvre_history_is_exported_and_gives_the_bits_of_saving_at_times(aot, zigzag, monkeypatch):
    # The exported history evaluates the solver's dense output at the sample times: the same
    # steps and the same interpolation as diffrax's SaveAt(ts=...), so the same bits.
    assert zigzag.ok
    cases = _history_cases(zigzag)
    expected = [_saved_at_times(zigzag, *case) for case in cases]
    for case, want in zip(cases, expected):
        _same(_history.history_samples(zigzag, case[0], case[1], 1e-10, 1e-12, case[2]), want)
    files = sorted(p.name for p in aot.iterdir())
    assert [f.split("-")[0] for f in files] == ["history"]  # one program for all three (padded to one shape)
    # A later process reads it back: the history is never traced.
    _aot._loaded.clear()
    monkeypatch.setattr(_aot, "_export", lambda *a: pytest.fail("exported again"))
    monkeypatch.setattr(_history, "_pieces_history", lambda *a: pytest.fail("traced"))
    for case, want in zip(cases, expected):
        _same(_history.history_samples(zigzag, case[0], case[1], 1e-10, 1e-12, case[2]), want)


def test_a_piece_longer_than_the_dense_output_is_saved_at_times_as_before(aot, zigzag, monkeypatch):
    # The zig-zag's pieces take tens to hundreds of steps: with room for 30, some do not
    # reach their end, and the history falls back to saving at the times (the bits of before).
    monkeypatch.setattr(_history, "_DENSE_STEPS", 30)
    for case in _history_cases(zigzag)[:2]:
        short = _history._pieces_history(*_history._padded_pieces(zigzag), np.concatenate([case[0], np.ones(
            (-len(case[0])) % _history._SAMPLES_MULTIPLE)]), np.asarray(case[1]), 1e-10, 1e-12, 30)
        assert not np.asarray(short[3]).all()  # the dense output alone would not do
        _same(_history.history_samples(zigzag, case[0], case[1], 1e-10, 1e-12), _saved_at_times(zigzag, *case))
