"""The pieces every family of figures shares: matplotlib (imported lazily, Agg unless a
backend is set), `save`, the state axes' names and how equilibria are drawn."""

from __future__ import annotations

import numpy as np

#: The note every Monte Carlo figure carries: the runs have no autopilot.
NO_CONTROL = "no heading control acts (rudder at zero): a stable rudder stops the turning, it does not steer back"

_STATE_NAMES = ("u (m/s)", "v (m/s)", "r (rad/s)")


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "cairo") and not matplotlib.is_interactive():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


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



def _short(label: str) -> str:
    return label.replace(" turn", "")


def _equilibrium_style(e) -> dict:
    # Filled: stable (the turning circles); open: unstable (the saddle x0), in every figure.
    return dict(marker="o", ms=8, mec="k", mew=1.2, mfc="k" if e.stable else "w", ls="", zorder=5)


def _draw_equilibria(ax, equilibria, i, j, labels=None):
    for n, e in enumerate(equilibria):
        s = e.state
        ax.plot(s[i], s[j], **_equilibrium_style(e))
        if labels is not None:
            ax.annotate(_short(labels[n]), (s[i], s[j]), xytext=(7, 6), textcoords="offset points", fontsize=8,
                        bbox=dict(boxstyle="round,pad=0.15", fc="w", ec="none", alpha=0.8), zorder=6)


def _equilibrium_handles(equilibria):
    """Legend entries for the kinds of equilibria drawn, styled as drawn."""
    from matplotlib.lines import Line2D

    out, seen = [], set()
    for e in equilibria:
        text = f"equilibrium: {e.kind}" + ("" if e.stable else " (unstable)")
        if text not in seen:
            seen.add(text)
            out.append(Line2D([], [], **_equilibrium_style(e), label=text))
    return out



def _fit_to_data(ax, pad: float = 0.04) -> float:
    """Set `ax` to equal scales with limits that hug its data (`pad` of the span each
    side); its width / height ratio, for the figure's layout."""
    (x0, y0), (x1, y1) = ax.dataLim.get_points()
    dx, dy = max(x1 - x0, 1e-9), max(y1 - y0, 1e-9)
    ax.set_xlim(x0 - pad * dx, x1 + pad * dx)
    ax.set_ylim(y0 - pad * dy, y1 + pad * dy)
    ax.set_aspect("equal", adjustable="box")
    return float(np.clip(dx / dy, 0.5, 4.0))




#: A kept track's colour where no uniform current was drawn (a run in a field alone).
TRACK_COLOUR = "tab:blue"


def uniform_current_drawn(results: dict) -> bool:
    """Whether any kept track of the Monte Carlo runs `results` (name -> result) had a
    uniform current of nonzero speed, so that its direction means something: in a field
    run with the uniform current `fixed:0` the drawn directions belong to no current."""
    return any(np.any(np.asarray(r.current_speed)[: len(r.tracks)] != 0.0) for r in results.values())


def draw_tracks(ax, r, colour_by_direction: bool, cmap, norm, *, lw, alpha):
    """The kept tracks of the Monte Carlo result `r` on `ax`: coloured by the direction
    their uniform current flows towards (`cmap(norm(deg))`), or all `TRACK_COLOUR` where
    no uniform current was drawn (`uniform_current_drawn`)."""
    deg = np.degrees(np.asarray(r.current_direction)[: len(r.tracks)]) % 360.0
    for tr, d in zip(r.tracks, deg):
        ax.plot(tr[:, 0], tr[:, 1], lw=lw, alpha=alpha, color=cmap(norm(d)) if colour_by_direction else TRACK_COLOUR)
