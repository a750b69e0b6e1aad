"""Monte Carlo of ocean currents: sampling, the sharded runner, path-keeping statistics
and the chunked store that resumes."""

from ._runner import run_montecarlo
from ._sampling import (
    DEFAULT_DISTURBANCE,
    Distribution,
    GaussMarkov,
    parse_current_variation,
    parse_distribution,
    sample_currents,
    sample_disturbances,
    sample_inputs,
)
from ._statistics import MonteCarloResult
from ._store import STORE_FORMAT, MonteCarloStore, load_montecarlo, stored_config

__all__ = ["run_montecarlo", "DEFAULT_DISTURBANCE", "Distribution", "GaussMarkov", "parse_current_variation",
           "parse_distribution", "sample_currents", "sample_disturbances", "sample_inputs", "MonteCarloResult",
           "STORE_FORMAT", "MonteCarloStore", "load_montecarlo", "stored_config"]
