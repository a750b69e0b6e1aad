"""Figures. Plotting lives apart from computing: these functions take results and draw them,
one module per family of figures:

- `portraits`: the phase portraits of Fig. 11 (flat and in 3-D, with the stable manifold
  Ws), settling times, and Fig. 12 (trajectories in a steady current);
- `design`: Fig. 14 (the bifurcation diagram), the stability map, the trade-off front and
  the movable rudder;
- `manoeuvres`: spiral curves, spiral tests, and turning circles and zig-zags from their
  histories (`remus_jax.manoeuvre_history`);
- `montecarlo`: Monte Carlo runs without control;
- `control`: Monte Carlo runs under control, and the co-design of the rudder and the
  gains (its cost history and the tracks before and after);
- `currents`: a current's field, the speed in colour with arrows or streamlines, and
  paths through it;
- `sixdof`: the 6-DOF model's tracks in 3-D, depth and pitch histories, the kept runs of
  a closed-loop Monte Carlo in 3-D currents, and the vertical stability map over speed and
  stern-plane scale.

Every public function is also `remus_jax.plotting.NAME`. matplotlib is imported lazily with
the non-interactive Agg backend unless one is set. Every figure says what it shows in its
legend: each kind of mark drawn has an entry that looks like it (a line for a line, a dot
for a dot, a patch for a surface).
"""

from __future__ import annotations

from ._common import NO_CONTROL, _plt, save  # noqa: F401  (_plt: the lazy pyplot, for closing figures)
from .control import (
    controller_label,
    plot_closed_loop_profiles,
    plot_closed_loop_tracks,
    plot_codesign_history,
    plot_codesign_tracks,
)
from .currents import plot_current_field
from .design import plot_bifurcation, plot_design_front, plot_movable_rudder, plot_stability_map
from .manoeuvres import plot_spiral_curves, plot_spiral_tests, plot_turning_circles, plot_zigzag
from .montecarlo import plot_deviation_profile, plot_montecarlo_histograms, plot_track_fans
from .portraits import plot_current, plot_portrait, plot_portrait_3d, plot_settling
from .sixdof import plot_depth_keeping, plot_depth_pitch, plot_track3d, plot_vertical_stability_map

__all__ = [
    "save", "NO_CONTROL",
    "plot_portrait", "plot_portrait_3d", "plot_settling", "plot_current",
    "plot_bifurcation", "plot_stability_map", "plot_design_front", "plot_movable_rudder",
    "plot_spiral_curves", "plot_spiral_tests", "plot_turning_circles", "plot_zigzag",
    "plot_track_fans", "plot_montecarlo_histograms", "plot_deviation_profile",
    "controller_label", "plot_closed_loop_tracks", "plot_closed_loop_profiles",
    "plot_codesign_history", "plot_codesign_tracks",
    "plot_track3d", "plot_depth_pitch", "plot_vertical_stability_map", "plot_depth_keeping",
    "plot_current_field",
]
