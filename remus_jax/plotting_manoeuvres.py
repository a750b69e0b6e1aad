"""Figures of the manoeuvres (remus_jax._manoeuvre): the turning circle's track, the
zig-zag's heading and rudder against time, the simulated spiral tests. Plotting lives
apart from computing: these functions take results (and their histories from
`remus_jax.manoeuvre_history`) and draw them. Kept in their own module while
`remus_jax.plotting` is edited elsewhere; they use its backend set-up and `save`.
"""

from __future__ import annotations

import math

import numpy as np

from .plotting import _plt, save

__all__ = ["plot_turning_circles", "plot_zigzag", "plot_spiral_tests", "save"]

_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")


def plot_turning_circles(runs, *, title: str | None = None):
    """The tracks of turning circles, x along the original heading, y to starboard (m).

    **Arguments:** `runs` a list of `(label, test, (t, states))`: a `TurningTest` and its
    history (`remus_jax.manoeuvre_history(test, t1=...)`). Each track is marked where
    the heading has changed by 90 deg (advance, transfer) and 180 deg (tactical
    diameter); the legend gives the tactical and steady diameters in m and L.
    **Returns:** the matplotlib figure.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 6.8), constrained_layout=True)
    for i, (label, test, (t, y)) in enumerate(runs):
        colour = _COLOURS[i % len(_COLOURS)]
        ax.plot(y[:, 4], y[:, 3], color=colour, lw=1.6,
                label=f"{label}: tactical {test.tactical_diameter:.2f} m ({test.tactical_diameter_L:.2f} L), "
                f"steady {test.steady_diameter:.2f} m")
        for when, marker, name in ((test.time_90, "o", "90 deg"), (test.time_180, "s", "180 deg")):
            if np.isfinite(when):
                k = int(np.argmin(np.abs(t - when)))
                ax.plot(y[k, 4], y[k, 3], marker, color=colour, ms=6,
                        label=f"heading change {name}" if i == 0 else None, mfc="none" if marker == "s" else colour)
    ax.plot(0.0, 0.0, "k^", ms=7, label="rudder step (x0, heading 0)")
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.axvline(0.0, color="0.7", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("y, across the original heading (m, starboard positive)")
    ax.set_ylabel("x, along the original heading (m)")
    ax.set_title(title or "Turning circles from straight running (rudder step at t = 0)")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), fontsize=7)
    return fig


def plot_zigzag(test, history, *, title: str | None = None):
    """A zig-zag test's heading and rudder angle against time (deg).

    **Arguments:** `test` a `ZigZagTest`, `history` its `(t, states, rudder)` from
    `remus_jax.manoeuvre_history`. The dotted lines are the +-heading levels at which
    the rudder is reversed; the first and second overshoots are marked at the heading's
    extrema. **Returns:** the matplotlib figure.
    """
    plt = _plt()
    t, y, dr = history
    fig, ax = plt.subplots(figsize=(7.2, 4.2), constrained_layout=True)
    ax.plot(t, np.degrees(y[:, 5]), color="tab:blue", lw=1.6, label="heading psi")
    ax.plot(t, np.degrees(dr), color="tab:orange", lw=1.4, ls="--", label="rudder angle dr (positive: to port)")
    level = math.degrees(test.heading)
    for s in (-1, 1):
        ax.axhline(s * level, color="0.5", lw=0.8, ls=":")
    names = ("first", "second")
    for name, when, over in zip(names, test.extremum_times, (test.first_overshoot, test.second_overshoot)):
        if np.isfinite(when):
            k = int(np.argmin(np.abs(t - when)))
            ax.plot(t[k], math.degrees(y[k, 5]), "o", color="tab:red")
            ax.annotate(f"{name} overshoot {math.degrees(over):.1f} deg", (t[k], math.degrees(y[k, 5])),
                        textcoords="offset points", xytext=(6, 4), fontsize=8, color="tab:red")
    ax.set_xlabel("time since the first rudder order (s)")
    ax.set_ylabel("angle (deg)")
    rate = "a step" if math.isinf(test.rudder_rate) else f"{math.degrees(test.rudder_rate):g} deg/s"
    ax.set_title(title or f"Zig-zag {test.name} (rudder rate {rate}; period {test.period:.2f} s)")
    ax.legend(loc="best", fontsize=8)
    return fig


def plot_spiral_tests(direct=None, reverse=None, *, title: str | None = None):
    """Simulated spiral tests: the steady yaw rate against the rudder angle.

    **Arguments:** `direct` a direct `SpiralTest` (its steps on the way down and the way
    back up, drawn as triangles pointing the way the rudder moved), `reverse` a reverse
    `SpiralTest` (a line through its points: the whole steady-turn curve, the unstable
    branch included). Steps that did not settle are left out. **Returns:** the figure.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.6), constrained_layout=True)
    if reverse is not None:
        ok = reverse.settled
        ax.plot(np.degrees(reverse.rudder[ok]), reverse.r[ok], "-", color="0.4", lw=1.2,
                label="reverse spiral (yaw rate held, rudder read off)")
    if direct is not None:
        d = np.degrees(direct.rudder)
        down = np.concatenate([[True], np.diff(d) < 0])
        for mask, marker, label in ((down, "v", "direct spiral, rudder stepped down"),
                                    (~down, "^", "direct spiral, rudder stepped back up")):
            m = mask & direct.settled
            ax.plot(d[m], direct.r[m], marker, ls="none", ms=6, label=label)
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.axvline(0.0, color="0.7", lw=0.8)
    ax.set_xlabel("rudder angle dr (deg, positive: to port)")
    ax.set_ylabel("steady yaw rate r (rad/s)")
    ax.set_title(title or "Spiral tests by simulation")
    ax.legend(loc="best", fontsize=8)
    return fig
