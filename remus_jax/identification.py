"""Which manoeuvre identifies which coefficient (docs/identification.md, "Which manoeuvre
identifies which coefficient"): the companions of `remus_jax.identify` that plan an
experiment before it is run. `manoeuvre_run` simulates the logged run of a candidate
manoeuvre (a turning circle or a zig-zag), `information` gives the Fisher information of
runs for a fit's coefficients (from the fit's own residuals), and `rank_designs` ranks
candidates and their combinations by D-optimality. Not in the top-level namespace:
`from remus_jax import identification`.
"""

from ._identify._experiment import FOUR, Information, Ranking, information, manoeuvre_run, rank_designs
from ._identify._fit import DEFAULT_NOISE, FITTABLE

__all__ = ["DEFAULT_NOISE", "FITTABLE", "FOUR", "Information", "Ranking", "information", "manoeuvre_run", "rank_designs"]
