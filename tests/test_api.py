"""The public surface: `__all__` is exactly what remus_jax exports, and the method values."""

import types

import pytest

import remus_jax as rj


def test_all_equals_the_exported_names():
    # The names are loaded on first use: touch every one, then compare.
    assert sorted(set(rj.__all__)) == sorted(rj.__all__), "duplicates in __all__"
    for name in rj.__all__:
        getattr(rj, name)
    exported = {name for name, value in vars(rj).items()
                if not name.startswith("_") and not isinstance(value, types.ModuleType)
                and name not in ("annotations", "importlib", "TYPE_CHECKING")}
    assert set(rj.__all__) == exported
    assert set(dir(rj)) >= set(rj.__all__)
    # The lazy table, the names imported for tools under TYPE_CHECKING and __all__ agree.
    import ast
    import inspect

    assert set(rj._EXPORTS) == set(rj.__all__)
    tree = ast.parse(inspect.getsource(rj))
    guarded = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    names = {a.asname or a.name for node in guarded.body for a in node.names}
    assert names == set(rj.__all__)
    with pytest.raises(AttributeError):
        rj.no_such_name  # noqa: B018


def test_every_public_name_has_a_docstring():
    missing = [n for n in rj.__all__ if callable(getattr(rj, n)) and not (getattr(rj, n).__doc__ or "").strip()]
    assert not missing, missing


# Results the library builds (their docstrings list their fields) and abstract bases.
_NOT_ENTRY_POINTS = {
    "Model", "Coefficients", "FinStall", "StabilityCriteria", "Equilibrium", "TurningCircle", "Analysis",
    "Trajectory", "LinearTails", "PhasePortrait", "Branch", "BranchPoint", "Fold", "DesignResult",
    "MonteCarloResult", "AbstractCurrent", "CalmWater", "AbstractBatchMethod",
    "AbstractController", "ClosedLoopResult", "LinearClosedLoop", "HeadingMargins", "SteadyTurn", "DesignFront",
    "MovableDesign", "ClosedLoopCost", "CodesignRun", "CodesignResult",
    "SpiralCurve", "SpiralBranch", "SpiralFold", "BifurcationDiagram", "DiagramBranch",
    "TurningTest", "ZigZagTest", "PullOutTest", "SpiralTest", "NomotoModel",
    "Criterion",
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


def test_methods_are_values_with_their_tolerances():
    m = rj.Lanes(rtol=1e-6, atol=1e-8)
    assert (m.rtol, m.atol) == (1e-6, 1e-8) and isinstance(m, rj.AbstractBatchMethod)
    assert set(rj.METHODS) == {"lanes", "one_system", "vmap"}
    assert all(issubclass(c, rj.AbstractBatchMethod) for c in rj.METHODS.values())
    assert hash(rj.Lanes()) == hash(rj.Lanes())  # usable as a cache key of compiled functions
