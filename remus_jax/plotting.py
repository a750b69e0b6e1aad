"""Figures. Plotting lives apart from computing: these functions take results and draw them.

matplotlib is imported lazily with the non-interactive Agg backend unless one is set.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_bifurcation", "plot_stability_map", "plot_portrait", "plot_portrait_3d", "plot_settling", "plot_current",
           "plot_track_fans", "plot_montecarlo_histograms", "plot_deviation_profile", "save"]


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "cairo") and not matplotlib.is_interactive():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_bifurcation(sweep, *, title: str | None = None):
    """Fig. 14: the equilibria (u, v, r) against the rudder factor of a `remus_jax.Sweep`.

    Stable equilibria are drawn blue, unstable red; only forward (u > 0) equilibria are
    drawn. The dotted line marks the critical factor where G J - H I = 0.
    """
    plt = _plt()
    if sweep.equilibria is None:
        raise ValueError("the sweep has no equilibria: rudder_sweep(..., equilibria=True)")
    fig, axes = plt.subplots(3, 1, figsize=(6.4, 7.2), sharex=True, constrained_layout=True)
    names = ("u (m/s)", "v (m/s)", "r (rad/s)")
    for stable, colour, label in ((True, "tab:blue", "stable"), (False, "tab:red", "unstable")):
        pts = [
            (k, e.u, e.v, e.r)
            for k, eqs in zip(sweep.factors, sweep.equilibria)
            for e in eqs
            if e.stable == stable and e.u > 0
        ]
        if not pts:
            continue
        pts = np.array(pts)
        for i, ax in enumerate(axes):
            ax.plot(pts[:, 0], pts[:, i + 1], ".", ms=2.5, color=colour, label=label if i == 0 else None)
    for ax, name in zip(axes, names):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        if sweep.critical is not None:
            ax.axvline(sweep.critical, color="k", ls=":", lw=1)
    which = "rudder arm factor kappa (xfin / xfin0)" if sweep.which == "arm" else "rudder area factor (Sfin / Sfin0)"
    axes[-1].set_xlabel(which)
    axes[0].legend(loc="best", markerscale=4)
    crit = f", critical factor {sweep.critical:.4f}" if sweep.critical is not None else ""
    axes[0].set_title(title or f"Equilibria against the {sweep.which} factor{crit}")
    return fig


def plot_stability_map(area_factors, arm_factors, margins, *, margin=None, result=None, title=None):
    """The stability margin over (area factor, arm factor), with the boundary and a design.

    `margins` from `remus_jax.stability_map` (shape (len(arm), len(area))); the solid
    black line is the stability boundary (margin 0), the dashed one the required `margin`;
    `result` (a single `remus_jax.DesignResult`) adds the optimiser's path and optimum.
    """
    plt = _plt()
    a = np.asarray(area_factors)
    k = np.asarray(arm_factors)
    z = np.asarray(margins)
    fig, ax = plt.subplots(figsize=(6.4, 5.2), constrained_layout=True)
    lim = np.nanmax(np.abs(z))
    mesh = ax.pcolormesh(a, k, z, cmap="RdBu", vmin=-lim, vmax=lim, shading="auto")
    fig.colorbar(mesh, ax=ax, label="margin  -max Re(lambda) L / U0")
    ax.contour(a, k, z, levels=[0.0], colors="k", linewidths=1.5)
    if margin is not None and margin > 0:
        ax.contour(a, k, z, levels=[margin], colors="k", linewidths=1.0, linestyles="--")
    ax.plot([1.0], [1.0], "ko", ms=5, label="nominal rudder")
    if result is not None:
        n = int(result.iterations)
        path = np.asarray(result.path)[: n + 1]
        ax.plot(path[:, 0], path[:, 1], "-o", color="tab:orange", ms=3, lw=1, label="optimiser path")
        ax.plot([float(result.area_scale)], [float(result.arm_scale)], "*", color="gold", mec="k", ms=14, label="optimum")
    ax.set_xlabel("rudder area factor (Sfin / Sfin0)")
    ax.set_ylabel("rudder arm factor (xfin / xfin0)")
    ax.set_title(title or "Straight-line stability margin (solid line: boundary)")
    ax.legend(loc="lower left", fontsize=8)
    return fig


def save(fig, path, *, formats=("png",)):
    """Save a figure as `path` with each suffix of `formats`; returns the paths written."""
    from pathlib import Path

    plt = _plt()
    p = Path(path)
    out = []
    for fmt in formats:
        target = p.with_suffix("." + fmt)
        fig.savefig(target, dpi=150)
        out.append(str(target))
    plt.close(fig)
    return out


_FATE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")


def _fate_colours(portrait):
    cols = np.array([_FATE_COLOURS[i % len(_FATE_COLOURS)] for i in range(len(portrait.labels))] + ["0.6", "k"])
    return cols  # index -1: none (grey), -2: failed (black)


def plot_portrait(portrait, *, trajectories=None, manifold=None, title=None):
    """Fig. 11 in three projections: initial states coloured by the equilibrium they reach.

    `trajectories` (k, n_t, 3) with `portrait`'s first k fates draws their paths;
    `manifold` (m, 3) draws points of the saddle's stable manifold Ws (grey). Failed
    trajectories are black crosses; equilibria are filled (stable) or open (unstable).
    """
    plt = _plt()
    cols = _fate_colours(portrait)
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.4), constrained_layout=True)
    pairs = ((0, 1), (0, 2), (1, 2))
    names = ("u (m/s)", "v (m/s)", "r (rad/s)")
    x = portrait.initial
    ok = portrait.fate != -2
    for ax, (i, j) in zip(axes, pairs):
        if manifold is not None and len(manifold):
            ax.plot(manifold[:, i], manifold[:, j], ".", ms=1, color="0.75", zorder=0)
        ax.scatter(x[ok, i], x[ok, j], s=3, c=cols[portrait.fate[ok]], alpha=0.6, lw=0, zorder=1)
        if np.any(~ok):
            ax.plot(x[~ok, i], x[~ok, j], "kx", ms=5, zorder=3)
        if trajectories is not None:
            for k, tr in enumerate(trajectories):
                ax.plot(tr[:, i], tr[:, j], lw=0.6, color=cols[portrait.fate[k]], alpha=0.8, zorder=2)
        for e in portrait.equilibria:
            s = e.state
            ax.plot(s[i], s[j], "o", ms=8, mec="k", mfc="k" if e.stable else "w", zorder=4)
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
        ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], ls="", marker="o", color=cols[i], label=f"-> {lab}") for i, lab in enumerate(portrait.labels)]
    if manifold is not None:
        handles.append(plt.Line2D([], [], ls="", marker=".", color="0.6", label="stable manifold Ws of x0"))
    if np.any(~ok):
        handles.append(plt.Line2D([], [], ls="", marker="x", color="k", label="failed"))
    axes[0].legend(handles=handles, fontsize=8, loc="best")
    frac = ", ".join(f"{k} {v:.1%}" for k, v in portrait.basin_fractions.items() if v > 0)
    fig.suptitle(title or f"Phase portrait: {len(portrait.fate)} initial states over {portrait.t1:g} s ({frac})")
    return fig


def plot_portrait_3d(portrait, *, trajectories=None, manifold=None, title=None):
    """Fig. 11 in 3-D: trajectories coloured by fate, the equilibria and Ws."""
    plt = _plt()
    cols = _fate_colours(portrait)
    fig = plt.figure(figsize=(7.5, 6.5), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    if manifold is not None and len(manifold):
        ax.scatter(manifold[:, 0], manifold[:, 1], manifold[:, 2], s=1, c="0.7", alpha=0.4)
    if trajectories is not None:
        for k, tr in enumerate(trajectories):
            ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], lw=0.6, color=cols[portrait.fate[k]])
    for e in portrait.equilibria:
        ax.scatter([e.u], [e.v], [e.r], s=60, c="k" if e.stable else "w", edgecolors="k", depthshade=False)
    ax.set_xlabel("u (m/s)")
    ax.set_ylabel("v (m/s)")
    ax.set_zlabel("r (rad/s)")
    ax.set_title(title or "Trajectories, equilibria and the stable manifold Ws of x0")
    return fig


def plot_settling(portrait, *, title=None):
    """When each trajectory settled (`PhasePortrait.t_settled`, from the linear tails):
    the initial states in the (u, v) and (v, r) projections coloured by settling time,
    and the distribution of settling times per basin. States that did not settle are
    grey crosses."""
    plt = _plt()
    t = portrait.t_settled
    if t is None or not np.any(np.isfinite(t)):
        raise ValueError("the portrait has no settling times: phase_portrait(..., linear_tail=True)")
    done = np.isfinite(t)
    x = portrait.initial
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.2), constrained_layout=True)
    names = ("u (m/s)", "v (m/s)", "r (rad/s)")
    for ax, (i, j) in zip(axes[:2], ((0, 1), (1, 2))):
        sc = ax.scatter(x[done, i], x[done, j], s=4, c=t[done], cmap="viridis", lw=0)
        if np.any(~done):
            ax.plot(x[~done, i], x[~done, j], "x", color="0.5", ms=4)
        for e in portrait.equilibria:
            ax.plot(e.state[i], e.state[j], "o", ms=8, mec="k", mfc="k" if e.stable else "w")
        ax.set_xlabel(names[i])
        ax.set_ylabel(names[j])
        ax.grid(alpha=0.3)
    fig.colorbar(sc, ax=axes[1], label="settling time (s)")
    cols = _fate_colours(portrait)
    bins = np.linspace(0.0, float(np.max(t[done])) * 1.02, 40)
    for k, label in enumerate(portrait.labels):
        sel = done & (portrait.fate == k)
        if np.any(sel):
            axes[2].hist(t[sel], bins=bins, histtype="step", lw=1.5, color=cols[k], label=label)
    axes[2].set_xlabel("settling time (s)")
    axes[2].set_ylabel("initial states")
    axes[2].legend(fontsize=8)
    axes[2].grid(alpha=0.3)
    med = float(np.median(t[done]))
    fig.suptitle(title or f"Time to settle into the linear neighbourhood of a stable equilibrium (median {med:.1f} s)")
    return fig


def plot_current(ts, ys, current, equilibria=(), *, title=None):
    """Fig. 12: ground-referenced body velocities (u, v) and earth-frame paths in a current.

    `ys` (k, n_t, 6) full states on `ts`. In a steady uniform current each stable turning
    equilibrium becomes a circle of radius Uc in (u, v) (dashed) and the path a turning
    circle drifting with the current.
    """
    from . import ground_velocity

    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 5.2), constrained_layout=True)
    uc = float(current.speed)
    for tr in ys:
        g = np.asarray(ground_velocity(tr[:, :3], tr[:, 5], current))
        a.plot(g[:, 0], g[:, 1], lw=0.7)
        b.plot(tr[:, 3], tr[:, 4], lw=0.7)
    th = np.linspace(0, 2 * np.pi, 200)
    for e in equilibria:
        a.plot(e.u, e.v, "ko", ms=5)
        if e.stable and e.turning_circle is not None:
            a.plot(e.u + uc * np.cos(th), e.v + uc * np.sin(th), "k--", lw=1)
    a.set_xlabel("u (m/s), ground-referenced")
    a.set_ylabel("v (m/s), ground-referenced")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    a.set_title(f"Body velocities over ground (dashed: radius Uc = {uc:g} m/s)")
    b.set_xlabel("x (m)")
    b.set_ylabel("y (m)")
    b.set_aspect("equal", adjustable="datalim")
    b.grid(alpha=0.3)
    b.set_title(f"Earth-frame paths, current towards {np.degrees(float(current.direction)):g} deg")
    if title:
        fig.suptitle(title)
    return fig


def plot_track_fans(results: dict, *, title=None):
    """Earth-frame tracks of Monte Carlo runs side by side, one panel per design.

    `results` maps a name to a `remus_jax.MonteCarloResult` run with `keep_tracks`.
    The dashed lines are the corridor around the intended track (the x axis).
    """
    plt = _plt()
    fig, axes = plt.subplots(1, len(results), figsize=(6.2 * len(results), 5.2), constrained_layout=True, squeeze=False)
    for ax, (name, r) in zip(axes[0], results.items()):
        if r.tracks is None:
            raise ValueError(f"{name}: run_montecarlo(..., keep_tracks=K) keeps no tracks")
        for tr in r.tracks:
            ax.plot(tr[:, 0], tr[:, 1], lw=0.5, alpha=0.6)
        ax.axhline(r.corridor, color="k", ls="--", lw=1)
        ax.axhline(-r.corridor, color="k", ls="--", lw=1)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("x (m), the intended track")
        ax.set_ylabel("y (m)")
        ax.grid(alpha=0.3)
        ax.set_title(f"{name}: {len(r.tracks)} of {len(r.status)} tracks over {r.horizon:g} s")
    if title:
        fig.suptitle(title)
    return fig


def plot_deviation_profile(results: dict, *, title=None):
    """Distance from the intended track |y(t)| against time for Monte Carlo runs: the
    median and the 5-95 % band over the successful samples, one colour per design
    (`results` maps a name to a `remus_jax.MonteCarloResult`)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7.5, 4.6), constrained_layout=True)
    for name, r in results.items():
        p = r.deviation_profile((0.05, 0.5, 0.95))
        t, q = np.asarray(p["t"]), {k: np.asarray(v) for k, v in p["quantiles"].items()}
        (line,) = ax.plot(t, q["0.5"], lw=2, label=f"{name}: median")
        ax.fill_between(t, q["0.05"], q["0.95"], color=line.get_color(), alpha=0.2, label=f"{name}: 5-95 %")
    r0 = next(iter(results.values()))
    ax.axhline(r0.corridor, color="k", ls="--", lw=1, label="corridor half-width")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance from the intended track |y| (m)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"Deviation against time over {len(r0.status)} samples")
    return fig


def plot_montecarlo_histograms(results: dict):
    """Histograms of the path-keeping statistics of Monte Carlo runs, designs overlaid."""
    plt = _plt()
    fields = (("line_deviation", "largest distance from the best straight line (m)"),
              ("cross_track", "largest cross-track distance |y| (m)"),
              ("final_x", "final x (m)"))
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.2), constrained_layout=True)
    for ax, (field, label) in zip(axes, fields):
        for name, r in results.items():
            x = np.asarray(getattr(r, field))[r.status == 0]
            ax.hist(x, bins=40, alpha=0.55, label=name)
        ax.set_xlabel(label)
        ax.set_ylabel("samples")
        ax.grid(alpha=0.3)
    axes[0].legend()
    return fig
