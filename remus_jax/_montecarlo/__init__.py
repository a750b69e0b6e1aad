"""Monte Carlo of ocean currents: sampling, the sharded runner, path-keeping statistics
and the chunked store that resumes."""

from ._runner import run_montecarlo
from ._sampling import (
    DEFAULT_DISTURBANCE,
    Distribution,
    Fixed,
    GaussMarkov,
    LogNormal,
    Rayleigh,
    Uniform,
    VonMises,
    sample_currents,
    sample_disturbances,
    sample_inputs,
)
from ._statistics import MonteCarloResult
from ._store import STORE_FORMAT, MonteCarloStore, load_montecarlo, stored_config

__all__ = ["run_montecarlo", "DEFAULT_DISTURBANCE", "Distribution", "Fixed", "Uniform", "Rayleigh", "LogNormal",
           "VonMises", "GaussMarkov", "sample_currents", "sample_disturbances", "sample_inputs", "MonteCarloResult",
           "STORE_FORMAT", "MonteCarloStore", "load_montecarlo", "stored_config"]
