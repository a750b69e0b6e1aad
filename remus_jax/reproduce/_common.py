"""What every result shares: a statement (the paper's claim beside the computed value and
a verdict) and the figure formats."""

from __future__ import annotations

_FORMATS = ("png", "svg")


def _statement(claim, computed, verdict, reason=""):
    return {"paper": claim, "computed": computed, "verdict": verdict, "reason": reason}
