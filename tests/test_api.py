"""The public surface: `__all__` is exactly what remus_jax exports, and the method values."""

import ast
import importlib
import inspect
import types
from pathlib import Path

import pytest

import remus_jax as rj


#: The most names the top level may export (issue 21: one name per thing).
MAX_NAMES = 100
STUB = Path(rj.__file__).with_suffix(".pyi")


def stub_text() -> str:
    """remus_jax/__init__.pyi as generated from `_EXPORTS` (`python tests/test_api.py` writes it)."""
    lines = ['"""The public names of remus_jax for static tools (type checkers, the API pages),',
             'generated from `_EXPORTS` in __init__.py by `python tests/test_api.py`: do not edit."""',
             ""]
    lines += [f"from {module} import {attr} as {name}" for name, (module, attr) in rj._EXPORTS.items()]
    lines += [f"from . import {name} as {name}" for name in rj._SUBMODULES]
    lines += ["from ._version import __version__ as __version__", ""]
    return "\n".join(lines)


def _dict_keys(module, name):
    """The keys of the dict literal assigned to `name` in `module`'s source, in order."""
    tree = ast.parse(inspect.getsource(module))
    node = next(n for n in tree.body if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == name)
    return [k.value for k in node.value.keys]


def _imported(module):
    """The names a module binds by `from ... import ... as ...`, in order (repeats kept)."""
    tree = ast.parse(inspect.getsource(module))
    return [a.asname or a.name for n in tree.body if isinstance(n, ast.ImportFrom) for a in n.names]


def test_all_equals_the_exported_names():
    # One list: the lazy table, each name once (a repeated key of a dict literal would
    # silently collapse, so the source is read), at most MAX_NAMES; __all__ is its keys.
    keys = _dict_keys(rj, "_EXPORTS")
    assert len(keys) == len(set(keys)), "a name listed twice in _EXPORTS"
    assert rj.__all__ == keys == list(rj._EXPORTS)
    assert len(rj.__all__) <= MAX_NAMES, len(rj.__all__)
    # The names are loaded on first use: touch every one, then compare.
    for name in rj.__all__:
        getattr(rj, name)
    exported = {name for name, value in vars(rj).items()
                if not name.startswith("_") and not isinstance(value, types.ModuleType)
                and name not in ("annotations", "importlib")}
    assert set(rj.__all__) == exported
    assert set(dir(rj)) >= set(rj.__all__)
    with pytest.raises(AttributeError):
        rj.no_such_name  # noqa: B018


def test_the_stub_is_generated_from_the_table():
    assert STUB.read_text() == stub_text(), "remus_jax/__init__.pyi is stale: run python tests/test_api.py"


@pytest.mark.parametrize("namespace", ["results", "tables", "objectives"])
def test_each_namespace_lists_each_name_once(namespace):
    """`remus_jax.results` (what functions return) and `remus_jax.tables` (constants):
    each name imported once, none of them also at the top level."""
    module = importlib.import_module(f"remus_jax.{namespace}")
    names = _imported(module)
    assert len(names) == len(set(names)), namespace
    assert module.__all__ == sorted(names)
    assert not set(names) & set(rj.__all__)
    assert getattr(rj, namespace) is module
    if namespace in ("results", "objectives"):  # classes, each documenting its fields
        assert all(isinstance(getattr(module, n), type) and (getattr(module, n).__doc__ or "").strip() for n in names)


def test_every_public_name_has_a_docstring():
    missing = [n for n in rj.__all__ if callable(getattr(rj, n)) and not (getattr(rj, n).__doc__ or "").strip()]
    assert not missing, missing


# The compiled model (built by compile_model) and abstract bases; the results are in remus_jax.results.
_NOT_ENTRY_POINTS = {
    "Model", "AbstractCurrent", "CalmWater", "AbstractBatchMethod", "AbstractController",
}


def test_public_entry_points_document_their_arguments_and_returns():
    """diffrax style: a function with arguments says what each is (**Arguments:**) and
    what it returns (**Returns:**); a class a user builds says what its fields are."""
    import inspect

    missing = []
    for name in rj.__all__:
        obj = getattr(rj, name)
        if not (inspect.isfunction(obj) or inspect.isclass(obj)) or name in _NOT_ENTRY_POINTS:
            continue
        if inspect.isclass(obj) and issubclass(obj, Exception):
            continue
        doc = inspect.getdoc(obj) or ""
        wanted = ["**Arguments"] if inspect.isclass(obj) else ["**Returns"]
        if not inspect.isclass(obj) and inspect.signature(obj).parameters:
            wanted.append("**Arguments")
        missing += [f"{name}: {w}" for w in wanted if w not in doc]
    assert not missing, missing


#: Modules still under `from __future__ import annotations` (their annotations are strings):
#: rewritten in parallel (issue 21), each to drop it as the others have.
_STRING_ANNOTATIONS_LEFT = {"remus_jax._current", "remus_jax._fields", "remus_jax._integrate._field",
                            "remus_jax._integrate._methods", "remus_jax._integrate._simulate",
                            "remus_jax._integrate._tails", "remus_jax._vehicle", "remus_jax._vehicle_file"}


def test_public_signatures_show_types_not_strings():
    # inspect.signature (and help()) shows the types themselves: `method: Lanes | None`,
    # not the text 'Lanes | None' that `from __future__ import annotations` leaves.
    found = []
    for name in rj.__all__:
        obj = getattr(rj, name)
        if not callable(obj) or getattr(obj, "__module__", "") in _STRING_ANNOTATIONS_LEFT:
            continue
        try:
            sig = inspect.signature(obj)
        except (TypeError, ValueError):
            continue
        found += [f"{name}({p})" for p, v in sig.parameters.items() if isinstance(v.annotation, str)]
        found += [f"{name} -> " for _ in [0] if isinstance(sig.return_annotation, str)]
    assert not found, found
    method = inspect.signature(rj.turning_test).parameters["method"].annotation
    assert method == (rj.Lanes | None)


def test_methods_are_values_with_their_tolerances():
    m = rj.Lanes(rtol=1e-6, atol=1e-8)
    assert (m.rtol, m.atol) == (1e-6, 1e-8) and isinstance(m, rj.AbstractBatchMethod)
    assert set(rj.tables.METHODS) == {"lanes", "one_system", "vmap"}
    assert all(issubclass(c, rj.AbstractBatchMethod) for c in rj.tables.METHODS.values())
    assert hash(rj.Lanes()) == hash(rj.Lanes())  # usable as a cache key of compiled functions


if __name__ == "__main__":  # regenerate remus_jax/__init__.pyi from the table
    STUB.write_text(stub_text())
