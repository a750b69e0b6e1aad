"""The measures of rudder change, as values: the objective f(a, k) of the design problem
(`optimise_rudder`, `design_front`), of the area and arm factors a and k (docs/design.md,
"The minimal rudder change"). Each measure is a class whose `__call__` is its formula;
`name` is what the command line and the JSON call it (`OBJECTIVES`).

The weights are an array field, so that under `jit` they are traced: the quadratic
measures (`Relative`, `Area`, `Arm`, `Weighted`) run one compiled program between them
(`program_form`), and a factor of weight 0 is held fixed at 1.
"""

from __future__ import annotations

import abc
from typing import Any, ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from .._errors import ParameterError
from .._validate import check_scalar

__all__ = ["AbstractObjective", "Relative", "Log", "Area", "Arm", "Weighted", "OBJECTIVES", "check_objective",
           "program_form"]


def _weights(w_area, w_arm) -> np.ndarray:
    # Each a concrete finite number by the one scalar rule (text, bools, float32 refused).
    w = np.asarray([check_scalar(name, value, "must be a finite number >= 0 (w_area, w_arm not both 0)")
                    for name, value in (("w_area", w_area), ("w_arm", w_arm))], dtype=np.float64)
    if not np.all(np.isfinite(w)) or np.any(w < 0) or not np.any(w > 0):
        raise ParameterError("w_area, w_arm", "must be two finite numbers >= 0, not both 0", (w_area, w_arm))
    return w


class AbstractObjective(eqx.Module):
    """A measure of rudder change f(x) of the factors x = (a, k) (area, arm scales);
    `weights` (w_a, w_k) its weights, a factor of weight 0 fixed at its nominal 1."""

    weights: Any
    #: The measure's name on the command line and in JSON ("objective": name).
    name: ClassVar[str]

    @abc.abstractmethod
    def __call__(self, x):
        """f(x) for the factors x = (a, k)."""


class _Quadratic(AbstractObjective):
    def __call__(self, x):
        """w_a (a - 1)^2 + w_k (k - 1)^2."""
        w = self.weights
        return w[0] * (x[0] - 1.0) ** 2 + w[1] * (x[1] - 1.0) ** 2


class Relative(_Quadratic):
    """The relative change (a - 1)^2 + (k - 1)^2 of area and arm (the default measure).

    **Arguments:** none.
    """

    name: ClassVar[str] = "relative"

    def __init__(self):
        self.weights = np.ones(2)


class Area(_Quadratic):
    """The change (a - 1)^2 of the area alone, the arm fixed (k = 1).

    **Arguments:** none.
    """

    name: ClassVar[str] = "area"

    def __init__(self):
        self.weights = np.array([1.0, 0.0])


class Arm(_Quadratic):
    """The change (k - 1)^2 of the arm alone, the area fixed (a = 1).

    **Arguments:** none.
    """

    name: ClassVar[str] = "arm"

    def __init__(self):
        self.weights = np.array([0.0, 1.0])


class Weighted(_Quadratic):
    """The weighted change w_a (a - 1)^2 + w_k (k - 1)^2; a factor of weight 0 is fixed at 1.

    **Arguments:** `w_area`, `w_arm` the weights w_a, w_k (finite, >= 0, not both 0).
    """

    name: ClassVar[str] = "weighted"

    def __init__(self, w_area, w_arm):
        self.weights = _weights(w_area, w_arm)


class Log(AbstractObjective):
    """The change in logarithms log(a)^2 + log(k)^2 (a halving costs what a doubling does).

    **Arguments:** none.
    """

    name: ClassVar[str] = "log"

    def __init__(self):
        self.weights = np.ones(2)

    def __call__(self, x):
        """w_a log(a)^2 + w_k log(k)^2 (both weights 1)."""
        w = self.weights
        return w[0] * jnp.log(x[0]) ** 2 + w[1] * jnp.log(x[1]) ** 2


#: The measures of change by name (the command line's `--objective`).
OBJECTIVES = {"relative": Relative, "log": Log, "area": Area, "arm": Arm, "weighted": Weighted}

_SPELLED = {"relative": "Relative()", "log": "Log()", "area": "Area()", "arm": "Arm()",
            "weighted": "Weighted(w_area, w_arm)"}


def check_objective(objective, allowed=tuple(OBJECTIVES)) -> AbstractObjective:
    """`objective` if it is a measure of change among the names `allowed`; otherwise (a
    string, another measure, anything else) a ParameterError naming `objective` that
    says which value to give."""
    spelled = ", ".join(f"remus_jax.objectives.{_SPELLED[n]}" for n in allowed)
    if isinstance(objective, str):
        if objective in allowed:
            raise ParameterError("objective", f"is a value, not a string: remus_jax.objectives.{_SPELLED[objective]}",
                                 objective)
        raise ParameterError("objective", f"is a value, not a string: one of {spelled}", objective)
    if not isinstance(objective, AbstractObjective) or objective.name not in allowed:
        raise ParameterError("objective", f"must be one of {spelled}", type(objective).__name__)
    return objective


def program_form(objective: AbstractObjective) -> AbstractObjective:
    """The measure as the compiled programs take it: every quadratic measure as the
    `Weighted` of its weights (one program for all of them), the weights float64 numpy
    (concrete, so no eager program is made for them)."""
    if isinstance(objective, _Quadratic):
        return Weighted(*objective.weights)
    return objective
