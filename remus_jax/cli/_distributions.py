"""The command line's text forms of the Monte Carlo inputs, parsed into values: a current
distribution `KIND:P1[,P2]` (`rayleigh:0.5`, `uniform:0,360`) into a
`remus_jax.Distribution`, and a current's variation (`steady`,
`gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG`) into a `remus_jax.GaussMarkov` or
None. The library takes the values only; `to_text()` is the inverse of these parsers."""

from __future__ import annotations

import dataclasses
import math

from remus_jax._errors import ParameterError
from remus_jax._montecarlo._sampling import KINDS, Distribution, GaussMarkov, as_distribution

#: The kinds each quantity takes, with their parameters' text: a current's speed and
#: direction, and the field parameters a run varies (`FIELD_PARAMETERS`: the shifts of a
#: --current-file field, m, and the scale of its velocity, no unit).
_FORMS = {"speed": "fixed:S, uniform:A,B, rayleigh:MEAN or lognormal:MEDIAN,SIGMA (m/s)",
          "direction": "fixed:D, uniform:A,B or vonmises:MEAN,KAPPA (degrees towards)",
          "shift_north": "fixed:M or uniform:A,B (m)", "shift_east": "fixed:M or uniform:A,B (m)",
          "scale": "fixed:K, uniform:A,B or lognormal:MEDIAN,SIGMA (no unit)"}
_VARIATION = 'must be "steady" or "gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG"'


def _numbers(text: str, field: str, rest: str) -> tuple[float, ...]:
    try:
        params = tuple(float(x) for x in rest.split(","))
    except ValueError:
        raise ParameterError(field, "parameters must be numbers", text) from None
    if not all(math.isfinite(x) for x in params):
        raise ParameterError(field, "parameters must be finite", text)
    return params


def parse_distribution(text: str, quantity: str, field: str | None = None) -> Distribution:
    """A distribution's text, `KIND:P1[,P2]`, as a `Distribution` checked for the
    `quantity` ("speed", m/s, "direction", degrees towards, or a field parameter:
    "shift_north", "shift_east", m, "scale", no unit). Speeds: `fixed:S`,
    `uniform:A,B` (0 <= A <= B), `rayleigh:MEAN` (> 0), `lognormal:MEDIAN,SIGMA` (of log
    speed; MEDIAN > 0, SIGMA >= 0); directions: `fixed:D`, `uniform:A,B` (A <= B),
    `vonmises:MEAN,KAPPA` (KAPPA >= 0); shifts: `fixed:M`, `uniform:A,B` (A <= B); a
    scale: `fixed:K`, `uniform:A,B` (A <= B), `lognormal:MEDIAN,SIGMA`. Any other text is
    a `ParameterError` naming `field` (default `current QUANTITY distribution`) and the
    rule broken."""
    if quantity not in _FORMS:
        raise ParameterError("quantity", f"must be one of {', '.join(_FORMS)}", quantity)
    field = f"current {quantity} distribution" if field is None else field
    kinds = [k for k, cls in KINDS.items() if quantity in cls.quantities]
    if not isinstance(text, str) or ":" not in text:
        raise ParameterError(field, f"must look like KIND:PARAMS with KIND one of {', '.join(kinds)}", text)
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    if kind not in kinds:
        raise ParameterError(field, f"unknown kind {kind!r} (expected one of {', '.join(kinds)})", text)
    cls = KINDS[kind]
    params = _numbers(text, field, rest)
    n = len(dataclasses.fields(cls))
    if len(params) != n:
        raise ParameterError(field, f"{kind} takes {n} parameter(s)", text)
    rules = {"fixed": "speed must be >= 0", "rayleigh": "mean must be > 0",
             "lognormal": "needs MEDIAN > 0 and SIGMA >= 0", "vonmises": "concentration must be >= 0",
             "uniform": "needs 0 <= A <= B (m/s)" if quantity == "speed"
             else "needs A <= B (degrees; an interval across 0 is written like uniform:-10,10)"
             if quantity == "direction" else f"needs A <= B ({_FORMS[quantity].rpartition('(')[2]}"}
    try:
        return as_distribution(cls(*params), quantity)
    except ParameterError:
        raise ParameterError(field, rules[kind], text) from None


def parse_current_variation(text: str) -> GaussMarkov | None:
    """A current's variation in time from its text: None for "steady", else a
    `GaussMarkov` from `gauss-markov:TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG` (TAU s > 0; the
    standard deviations in m/s and degrees, >= 0); any other text is a `ParameterError`
    naming `current variation` and the rule."""
    field = "current variation"
    if not isinstance(text, str):
        raise ParameterError(field, _VARIATION, text)
    if text.strip().lower() == "steady":
        return None
    kind, _, rest = text.partition(":")
    if kind.strip().lower() != "gauss-markov":
        raise ParameterError(field, _VARIATION, text)
    params = _numbers(text, field, rest)
    if len(params) != 3:
        raise ParameterError(field, "gauss-markov takes 3 parameters: TAU,SPEED_SIGMA,DIRECTION_SIGMA_DEG", text)
    tau, ss, ds = params
    if not tau > 0:
        raise ParameterError(field, "TAU (the correlation time, s) must be > 0", text)
    if ss < 0 or ds < 0:
        raise ParameterError(field, "the standard deviations must be >= 0", text)
    return GaussMarkov(tau=tau, speed_sigma=ss, direction_sigma_deg=ds)
