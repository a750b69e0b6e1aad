"""Monte Carlo runs without control: track fans, deviation profiles and histograms."""

from __future__ import annotations

import numpy as np

from ._common import NO_CONTROL, _plt, draw_tracks, uniform_current_drawn

# --- Monte Carlo --------------------------------------------------------------------------

def _mc_title(title, text):
    return title or f"{text}; {NO_CONTROL}"


def plot_track_fans(results: dict, *, title=None):
    """Earth-frame tracks of Monte Carlo runs side by side, one panel per design, all on
    one scale, each track coloured by the direction its current flows towards (all one
    colour, without a colour bar, where no sample had a uniform current: a field alone).

    `results` maps a name to a `remus_jax.results.MonteCarloResult` run with `keep_tracks`.
    The dashed lines are the corridor around the intended track (the x axis).
    **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    for name, r in results.items():
        if r.tracks is None:
            raise ValueError(f"{name}: run_montecarlo(..., keep_tracks=K) keeps no tracks")
    allxy = np.concatenate([np.asarray(r.tracks).reshape(-1, 2) for r in results.values()])
    allxy = allxy[np.isfinite(allxy).all(axis=1)]
    pad = 0.04 * np.ptp(allxy, axis=0)
    xlim, ylim = (allxy[:, 0].min() - pad[0], allxy[:, 0].max() + pad[0]), (allxy[:, 1].min() - pad[1], allxy[:, 1].max() + pad[1])
    fig, axes = plt.subplots(1, len(results), figsize=(5.2 * len(results) + 1.2, 5.6), constrained_layout=True, squeeze=False)
    cmap, norm = plt.get_cmap("twilight_shifted"), Normalize(0.0, 360.0)
    by_direction = uniform_current_drawn(results)
    for ax, (name, r) in zip(axes[0], results.items()):
        draw_tracks(ax, r, by_direction, cmap, norm, lw=0.6, alpha=0.8)
        ax.axhline(r.corridor, color="k", ls="--", lw=1)
        ax.axhline(-r.corridor, color="k", ls="--", lw=1)
        ax.plot(0, 0, "o", ms=5, mfc="w", mec="k", zorder=5)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_xlabel("x (m), along the intended track")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
        ax.set_title(f"{name}: {len(r.tracks)} of {len(r.status)} tracks", fontsize=10)
    r0 = next(iter(results.values()))
    axes[0, 0].legend(handles=[Line2D([], [], color="k", ls="--", lw=1, label=f"corridor |y| = {r0.corridor:g} m"),
                               Line2D([], [], ls="", marker="o", ms=5, mfc="w", mec="k", label="start")],
                      loc="lower left", fontsize=8, framealpha=0.9)
    if by_direction:
        sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
        cb = fig.colorbar(sm, ax=axes[0].tolist(), shrink=0.8, label="current flows towards (deg; 0 = +x, 90 = +y)")
        cb.set_ticks([0, 90, 180, 270, 360])
    fig.suptitle(_mc_title(title, f"Tracks over {r0.horizon:g} s in sampled steady currents"), fontsize=11)
    return fig


def plot_deviation_profile(results: dict, *, title=None):
    """Distance from the intended track |y(t)| against time for Monte Carlo runs, one
    panel per design on one scale: the median and the 5-95 % band over the successful
    samples, with the other designs' medians in grey for comparison (`results` maps a
    name to a `remus_jax.results.MonteCarloResult`). **Returns:** the figure."""
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    profiles = {}
    for name, r in results.items():
        p = r.deviation_profile((0.05, 0.5, 0.95))
        profiles[name] = (np.asarray(p["t"]), {q: np.asarray(v) for q, v in p["quantiles"].items()})
    n = len(results)
    fig, axes = plt.subplots(1, n, figsize=(4.6 * n, 4.4), sharex=True, sharey=True, constrained_layout=True, squeeze=False)
    r0 = next(iter(results.values()))
    for m, (ax, name) in enumerate(zip(axes[0], results)):
        c = colours[m % len(colours)]
        for other, (t, q) in profiles.items():
            if other != name:
                ax.plot(t, q["0.5"], color="0.6", lw=1)
        t, q = profiles[name]
        ax.fill_between(t, q["0.05"], q["0.95"], color=c, alpha=0.25, lw=0)
        ax.plot(t, q["0.5"], color=c, lw=2)
        ax.axhline(r0.corridor, color="k", ls="--", lw=1)
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        if m == 0:  # the same marks in every panel, in the panel's colour
            ax.legend(handles=[Line2D([], [], color=c, lw=2, label="median (the panel's design)"),
                               Patch(fc=c, alpha=0.25, label="5-95 % of its samples"),
                               Line2D([], [], color="0.6", lw=1, label="the other designs' medians"),
                               Line2D([], [], color="k", ls="--", lw=1, label=f"corridor |y| = {r0.corridor:g} m")],
                      loc="upper left", fontsize=7, framealpha=0.9)
    axes[0, 0].set_ylabel("distance from the intended track |y| (m)")
    fig.suptitle(_mc_title(title, f"Deviation against time, {len(r0.status)} samples"), fontsize=11)
    return fig


def plot_montecarlo_histograms(results: dict, *, title=None):
    """Histograms of the path-keeping statistics of Monte Carlo runs, designs overlaid as
    step outlines on common bins (successful samples). **Returns:** the figure."""
    plt = _plt()
    fields = (("line_deviation", "largest distance from the best straight line (m)"),
              ("cross_track", "largest cross-track distance |y| (m)"),
              ("final_x", "final x (m)"))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4), constrained_layout=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (field, label) in zip(axes, fields):
        data = {name: np.asarray(getattr(r, field))[r.status == 0] for name, r in results.items()}
        every = np.concatenate(list(data.values()))
        lo, hi = (float(np.min(every)), float(np.max(every))) if every.size else (0.0, 1.0)
        if hi - lo <= 1e-9 * max(1.0, abs(hi)):  # (nearly) one value: a bin around it
            half = 0.5 * max(1e-3 * abs(hi), 1e-3)
            lo, hi = lo - half, hi + half
        bins = np.linspace(lo, hi, 51)
        for m, (name, x) in enumerate(data.items()):
            ax.hist(x, bins=bins, histtype="step", lw=1.6, color=colours[m % len(colours)], label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("samples per bin")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    r0 = next(iter(results.values()))
    fig.suptitle(_mc_title(title, f"Path keeping over {r0.horizon:g} s, {len(r0.status)} samples per design"), fontsize=11)
    return fig


