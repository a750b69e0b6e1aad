"""Identification from logged runs (docs/identification.md): the data in (`read_run`) and
the multiple-shooting fit (`identify`)."""

from ._data import Run, read_run
from ._fit import DEFAULT_NOISE, Identification, identify

__all__ = ["Run", "read_run", "Identification", "identify", "DEFAULT_NOISE"]
