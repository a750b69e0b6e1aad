"""The measures of rudder change, as values: the objective of `remus_jax.optimise_rudder`
and `remus_jax.design_front` (docs/design.md, "The minimal rudder change"). Each is a
class whose call is its formula f(x) of the factors x = (a, k) (area, arm scales) and
whose `name` is the command line's `--objective`. Each is listed once here.
"""

from ._design import AbstractObjective as AbstractObjective
from ._design import Relative as Relative
from ._design import Log as Log
from ._design import Area as Area
from ._design import Arm as Arm
from ._design import Weighted as Weighted

__all__ = sorted(name for name in dir() if not name.startswith("_"))
