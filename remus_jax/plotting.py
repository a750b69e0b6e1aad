"""Figures. Plotting lives apart from computing: these functions take results and draw them.

matplotlib is imported lazily with the non-interactive Agg backend unless one is set.
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_bifurcation", "plot_stability_map", "save"]


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "cairo") and not matplotlib.is_interactive():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_bifurcation(sweep, *, title: str | None = None):
    """Fig. 14: the equilibria (u, v, r) against the rudder factor of a [`remus_jax.Sweep`][].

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

    `margins` from [`remus_jax.stability_map`][] (shape (len(arm), len(area))); the solid
    black line is the stability boundary (margin 0), the dashed one the required `margin`;
    `result` (a single [`remus_jax.DesignResult`][]) adds the optimiser's path and optimum.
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
