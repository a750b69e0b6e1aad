"""Manoeuvres: spiral curves and spiral tests, turning circles and zig-zags."""

from __future__ import annotations

import math

import numpy as np

from ._common import _plt

# --- Manoeuvres ----------------------------------------------------------------------------

_DESIGN_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown")


def plot_spiral_curves(curves, *, tests=None, title: str | None = None):
    """Spiral curves (`remus_jax.spiral_curve`): the steady yaw rate against the rudder
    angle, one colour per design; stable steady turns solid, unstable ones dashed, the
    folds crossed, and the hysteresis loop of each curve (the rudder range where two
    stable turns coexist, `SpiralCurve.bistable`) shaded in its colour.

    **Arguments:** `curves` a list of `(label, SpiralCurve)` (or a dict label -> curve);
    `tests` optionally a list of `(label, SpiralTest)` from `remus_jax.spiral_test`
    drawn as triangles pointing the way the rudder moved (steps that did not settle are
    left out). **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    items = list(curves.items()) if isinstance(curves, dict) else list(curves)
    fig, ax = plt.subplots(figsize=(7.0, 6.0), constrained_layout=True)
    handles = []
    for i, (label, c) in enumerate(items):
        colour = _DESIGN_COLOURS[i % len(_DESIGN_COLOURS)]
        for part in c.branches():
            ax.plot(part.rudder_deg, part.r, color=colour, lw=1.8 if part.stable else 1.3,
                    ls="-" if part.stable else "--")
        for lo, hi in c.bistable():
            ax.axvspan(math.degrees(lo), math.degrees(hi), color=colour, alpha=0.12, lw=0)
        for f in c.folds:
            ax.plot(f.rudder_deg, f.r, "x", color="k", ms=7, mew=1.6)
        loop = f"loop {c.loop_width_deg:.2f} deg" if c.loop_width_deg > 0 else "single-valued"
        handles.append(Line2D([], [], color=colour, lw=1.8, label=f"{label}: {loop}"))
    for j, (label, test) in enumerate(tests or []):
        d = np.degrees(test.rudder)
        down = np.concatenate([[True], np.diff(d) < 0])
        for mask, marker, way in ((down, "v", "down"), (~down, "^", "back up")):
            m = mask & test.settled
            ax.plot(d[m], test.r[m], marker, ls="none", ms=6, mfc="none", mec="0.2")
        if j == 0:
            handles += [Line2D([], [], ls="none", marker="v", mfc="none", mec="0.2", label="spiral test, rudder down"),
                        Line2D([], [], ls="none", marker="^", mfc="none", mec="0.2", label="spiral test, back up")]
    handles += [Line2D([], [], color="0.3", lw=1.8, label="stable steady turn"),
                Line2D([], [], color="0.3", lw=1.3, ls="--", label="unstable steady turn (saddle)"),
                Line2D([], [], ls="none", marker="x", color="k", ms=7, mew=1.6, label="fold (saddle-node)"),
                Patch(fc="0.3", alpha=0.12, label="hysteresis loop: two stable turns")]
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.axvline(0.0, color="0.7", lw=0.8)
    ax.set_xlabel("rudder angle dr (deg, positive: to port)")
    ax.set_ylabel("steady yaw rate r (rad/s, positive: to starboard)")
    ax.grid(alpha=0.3)
    ax.set_title(title or "Spiral curves by continuation: steady turns against the rudder angle", fontsize=10)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=7)
    return fig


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
        colour = _DESIGN_COLOURS[i % len(_DESIGN_COLOURS)]
        ax.plot(y[:, 4], y[:, 3], color=colour, lw=1.6,
                label=f"{label}: tactical {test.tactical_diameter:.2f} m ({test.tactical_diameter_L:.2f} L), "
                f"steady {test.steady_diameter:.2f} m")
        for when, marker in ((test.time_90, "o"), (test.time_180, "s")):
            if np.isfinite(when):
                k = int(np.argmin(np.abs(t - when)))
                ax.plot(y[k, 4], y[k, 3], marker, color=colour, ms=6, mfc="none" if marker == "s" else colour)
    ax.plot(0.0, 0.0, "k^", ms=7, label="rudder order (x0, heading 0)")
    for marker, name in (("o", "90 deg: advance, transfer"), ("s", "180 deg: tactical diameter")):
        ax.plot([], [], marker, color="k", ms=6, mfc="none" if marker == "s" else "k", label=f"heading change {name}")
    ax.axhline(0.0, color="0.7", lw=0.8)
    ax.axvline(0.0, color="0.7", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("y, across the original heading (m, starboard positive)")
    ax.set_ylabel("x, along the original heading (m)")
    ax.set_title(title or "Turning circles from straight running (rudder order at t = 0)")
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
        ax.axhline(s * level, color="0.5", lw=0.8, ls=":", label=f"+-{level:g} deg: the rudder is reversed" if s > 0
                   else None)
    names = ("first", "second")
    for name, when, over in zip(names, test.extremum_times, (test.first_overshoot, test.second_overshoot)):
        if np.isfinite(when):
            k = int(np.argmin(np.abs(t - when)))
            ax.plot(t[k], math.degrees(y[k, 5]), "o", color="tab:red", label="overshoot (heading extremum)"
                    if name == "first" else None)
            ax.annotate(f"{name} overshoot {math.degrees(over):.1f} deg", (t[k], math.degrees(y[k, 5])),
                        textcoords="offset points", xytext=(6, 4), fontsize=8, color="tab:red")
    ax.set_xlabel("time since the first rudder order (s)")
    ax.set_ylabel("angle (deg)")
    rate = "the rudder as a step" if math.isinf(test.rate_limit) else \
        f"rudder rate {math.degrees(test.rate_limit):g} deg/s"
    ax.set_title(title or f"Zig-zag {test.name} ({rate}; period {test.period:.2f} s)")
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


