"""Figures of the co-design of the rudder and the gains (remus_jax._control._codesign):
the cost of every optimiser step, and tracks under control before and after. Plotting
lives apart from computing: these functions take a `CodesignResult` and closed-loop
runs (`remus_jax.simulate_closed_loop`) and draw them. Kept in their own module while
`remus_jax.plotting` is edited elsewhere; they use its backend set-up and `save`.
"""

from __future__ import annotations

import numpy as np

from .plotting import _plt, save

__all__ = ["plot_codesign_history", "plot_codesign_tracks", "save"]

_COLOURS = {"codesign": "tab:blue", "gains_only": "tab:orange", "passive_stable": "tab:green"}
_LABELS = {"codesign": "rudder and gains together", "gains_only": "gains alone, nominal rudder",
           "passive_stable": "gains alone, passive-stable rudder"}


def plot_codesign_history(result, *, title: str | None = None):
    """The closed-loop cost J of every optimiser step of the three runs of a
    `CodesignResult` (log scale), each run's returned iterate marked.

    **Returns:** the matplotlib figure.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for name, run in result.runs().items():
        h = np.asarray(run.history)
        p = run.params
        label = (f"{_LABELS[name]}: area x{p['area_scale']:.2f}, arm x{p['arm_scale']:.2f}, "
                 f"J = {float(run.cost.cost):.3g}{'' if run.straight_line_stable else ' (unstable)'}")
        ax.plot(np.arange(h.size), h, color=_COLOURS[name], lw=1.5, label=label)
        ax.plot(run.best_step, h[run.best_step], "o", color=_COLOURS[name], ms=5)
    ax.set_yscale("log")
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("J = mean <e^2> + w mean <delta^2> + size term")
    ax.set_title(title or "Co-design: the expected closed-loop cost over the sampled currents")
    ax.legend(fontsize=7)
    return fig


def plot_codesign_tracks(runs: dict, *, cross_track: bool = True, title: str | None = None):
    """Closed-loop runs of several designs on the same samples: the tracks (y against x),
    the cross-track (or heading) error and the rudder angle against time.

    **Arguments:** `runs` a dict label -> `remus_jax.ClosedLoopResult` (the same samples
    for each); `cross_track` True for a line of sight's cross-track error (m), False for
    a heading autopilot's heading error (deg). Failed samples are not drawn.
    **Returns:** the matplotlib figure.
    """
    plt = _plt()
    fig, (ax_t, ax_e, ax_d) = plt.subplots(3, 1, figsize=(6.4, 8.4), constrained_layout=True)
    colours = ("tab:red", "tab:blue", "tab:orange", "tab:green", "tab:purple")
    for i, (label, r) in enumerate(runs.items()):
        t = np.asarray(r.ts)
        s = np.asarray(r.states)
        e = np.asarray(r.cross_track) if cross_track else np.degrees(np.asarray(r.heading_error))
        d = np.degrees(np.asarray(r.rudder))
        c = colours[i % len(colours)]
        for j, k in enumerate(np.flatnonzero(np.asarray(r.status) == 0)):
            ax_t.plot(s[k, :, 3], s[k, :, 4], color=c, lw=0.8, alpha=0.6, label=label if j == 0 else None)
            ax_e.plot(t, e[k], color=c, lw=0.8, alpha=0.6)
            ax_d.plot(t, d[k], color=c, lw=0.8, alpha=0.6)
    for ax in (ax_t, ax_e, ax_d):
        ax.axhline(0.0, color="0.6", lw=0.8)
    ax_t.set_xlabel("x (m)")
    ax_t.set_ylabel("y (m, starboard positive)")
    ax_e.set_ylabel("cross-track error (m)" if cross_track else "heading error (deg)")
    ax_d.set_ylabel("rudder angle (deg)")
    ax_d.set_xlabel("t (s)")
    ax_e.sharex(ax_d)
    ax_t.set_title(title or "Under control in the sampled currents, before and after")
    ax_t.legend(fontsize=7)
    return fig
