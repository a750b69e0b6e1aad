"""Figures. Plotting lives apart from computing: these functions take results and draw them
(the phase portraits, Fig. 14, the design maps, Monte Carlo runs in open and closed loop, the
manoeuvres: spiral curves, spiral tests, and turning circles and zig-zags from their
histories, `remus_jax.manoeuvre_history`, and the co-design of the rudder and the gains:
its cost history and the tracks before and after).

matplotlib is imported lazily with the non-interactive Agg backend unless one is set.
Every figure says what it shows in its legend: each kind of mark drawn has an entry that
looks like it (a line for a line, a dot for a dot, a patch for a surface).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["plot_bifurcation", "plot_stability_map", "plot_portrait", "plot_portrait_3d", "plot_settling", "plot_current",
           "plot_track_fans", "plot_montecarlo_histograms", "plot_deviation_profile", "plot_spiral_curves",
           "plot_turning_circles", "plot_zigzag", "plot_spiral_tests", "save", "NO_CONTROL",
           "plot_design_front", "plot_movable_rudder"]

#: The note every Monte Carlo figure carries: the runs have no autopilot.
NO_CONTROL = "no heading control acts (rudder at zero): a stable rudder stops the turning, it does not steer back"

_STATE_NAMES = ("u (m/s)", "v (m/s)", "r (rad/s)")
_FATE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
_WS_COLOUR = "0.45"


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


# --- shared pieces ---------------------------------------------------------------------

def _fate_colours(portrait):
    cols = np.array([_FATE_COLOURS[i % len(_FATE_COLOURS)] for i in range(len(portrait.labels))] + ["0.6", "k"])
    return cols  # index -1: none (grey), -2: failed (black)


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


def _sheet_triangles(points):
    """Triangles over points that lie on a surface: a Delaunay triangulation in the surface's
    best-fitting plane, without the triangles that bridge gaps (an edge over 4 times the
    median). Returns the Triangulation's triangles (k, 3)."""
    from matplotlib.tri import Triangulation

    span = np.ptp(points, axis=0)
    x = (points - points.mean(axis=0)) / np.where(span > 0, span, 1.0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    plane = x @ vt[:2].T  # the surface is a graph over its two leading directions
    tri = Triangulation(plane[:, 0], plane[:, 1]).triangles
    edges = np.stack([np.linalg.norm(x[tri[:, a]] - x[tri[:, b]], axis=1) for a, b in ((0, 1), (1, 2), (2, 0))], axis=1)
    longest = edges.max(axis=1)
    return tri[longest <= 4.0 * np.median(edges)]


# --- Fig. 11: phase portraits --------------------------------------------------------------

def plot_portrait(portrait, *, trajectories=None, manifold=None, title=None):
    """Fig. 11 in three projections: initial states coloured by the equilibrium they reach.

    **Arguments:**

    - `portrait`: a `remus_jax.PhasePortrait`.
    - `trajectories` (k, n_t, 3): the paths of `portrait`'s first k initial states (save
      them densely early: the fast transients last about a second), drawn in the colour
      of their fate, each starting at a ring.
    - `manifold` (m, 3): points of the stable manifold Ws of the saddle x0. Ws contains
      the straight-running line (v = r = 0), so the (v, r) projection sees it edge-on,
      as the line dividing the basins; only that panel draws it (in the other two it
      would cover the basins).
    - `title`: replaces the default title.

    **Returns:** the matplotlib figure. Failed trajectories are black crosses; stable
    equilibria are filled, unstable ones open, each named beside its marker.
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    cols = _fate_colours(portrait)
    fig, axes = plt.subplots(1, 3, figsize=(14, 5.0), constrained_layout=True)
    pairs = ((0, 1), (0, 2), (1, 2))
    x = portrait.initial
    ok = portrait.fate != -2
    for ax, (i, j) in zip(axes, pairs):
        if manifold is not None and len(manifold) and (i, j) == (1, 2):
            ax.plot(manifold[:, i], manifold[:, j], ".", ms=1.5, color=_WS_COLOUR, zorder=1.5, rasterized=True)
        ax.scatter(x[ok, i], x[ok, j], s=3, c=cols[portrait.fate[ok]], alpha=0.5, lw=0, zorder=1, rasterized=True)
        if np.any(~ok):
            ax.plot(x[~ok, i], x[~ok, j], "kx", ms=5, zorder=3)
        if trajectories is not None:
            for k, tr in enumerate(trajectories):
                c = cols[portrait.fate[k]]
                ax.plot(tr[:, i], tr[:, j], lw=0.6, color=c, alpha=0.85, zorder=2)
                ax.plot(tr[0, i], tr[0, j], "o", ms=3.5, mfc="w", mec=c, mew=0.9, zorder=2.5)
        _draw_equilibria(ax, portrait.equilibria, i, j, portrait.labels)
        ax.set_xlabel(_STATE_NAMES[i])
        ax.set_ylabel(_STATE_NAMES[j])
        ax.grid(alpha=0.3)
    fractions = portrait.basin_fractions
    handles = [Line2D([], [], ls="", marker="o", ms=5, color=cols[i], label=f"initial state -> {lab} ({fractions[lab]:.1%})")
               for i, lab in enumerate(portrait.labels) if np.any(portrait.fate == i)]
    if np.any(portrait.fate == -1):
        handles.append(Line2D([], [], ls="", marker="o", ms=5, color=cols[-2], label=f"no equilibrium within {portrait.t1:g} s"))
    if trajectories is not None:
        handles.append(Line2D([], [], color="0.3", lw=1, marker="o", ms=3.5, mfc="w", mec="0.3", markevery=[0],
                              label=f"{len(trajectories)} trajectories from their start (ring), in their fate's colour"))
    if manifold is not None and len(manifold):
        handles.append(Line2D([], [], ls="", marker=".", ms=5, color=_WS_COLOUR, label="stable manifold Ws of x0 (edge-on, v-r panel)"))
    handles += _equilibrium_handles(portrait.equilibria)
    if np.any(~ok):
        handles.append(Line2D([], [], ls="", marker="x", color="k", label="failed trajectory"))
    fig.legend(handles=handles, loc="outside lower center", ncol=min(4, len(handles)), fontsize=8, frameon=False)
    fig.suptitle(title or f"Phase portrait: {len(portrait.fate)} initial states over {portrait.t1:g} s, calm water, rudder at zero")
    return fig


def plot_portrait_3d(portrait, *, trajectories=None, manifold=None, title=None):
    """Fig. 11 in 3-D: trajectories coloured by fate, the equilibria and the surface Ws.

    `manifold` (m, 3) points on the stable manifold Ws of x0, drawn as a translucent
    surface (triangulated in its best-fitting plane; gaps between points are left
    open), with the straight-running line v = r = 0 that lies on it. Other arguments as
    `plot_portrait`. **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cols = _fate_colours(portrait)
    fig = plt.figure(figsize=(8.5, 7.2), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    handles = []
    if manifold is not None and len(manifold) >= 3:
        tri = _sheet_triangles(manifold)
        ax.plot_trisurf(manifold[:, 0], manifold[:, 1], manifold[:, 2], triangles=tri, color="0.55", alpha=0.3,
                        lw=0.15, edgecolor=(0.3, 0.3, 0.3, 0.15), shade=True)
        u = np.concatenate([manifold[:, 0], portrait.initial[:, 0]])  # all of it lies on Ws, over the drawn range
        ax.plot([u.min(), u.max()], [0, 0], [0, 0], "k--", lw=1)
        handles.append(Patch(fc="0.55", alpha=0.45, label="stable manifold Ws of x0 (surface)"))
        handles.append(Line2D([], [], color="k", ls="--", lw=1, label="straight running v = r = 0 (on Ws)"))
    if trajectories is not None:
        for k, tr in enumerate(trajectories):
            c = cols[portrait.fate[k]]
            ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], lw=0.6, color=c)
            ax.plot(tr[:1, 0], tr[:1, 1], tr[:1, 2], "o", ms=3, mfc="w", mec=c, mew=0.8)
        for i, lab in enumerate(portrait.labels):
            if np.any(portrait.fate[: len(trajectories)] == i):
                handles.append(Line2D([], [], color=cols[i], lw=1.5, marker="o", ms=3.5, mfc="w", mec=cols[i],
                                      markevery=[0], label=f"trajectory from its start (ring) -> {lab}"))
    for e, lab in zip(portrait.equilibria, portrait.labels):
        ax.plot([e.u], [e.v], [e.r], **_equilibrium_style(e))
        ax.text(e.u, e.v, e.r + 0.06, _short(lab), fontsize=8, zorder=10)
    handles += _equilibrium_handles(portrait.equilibria)
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.9)
    ax.set_xlabel(_STATE_NAMES[0])
    ax.set_ylabel(_STATE_NAMES[1])
    ax.set_zlabel(_STATE_NAMES[2])
    ax.view_init(elev=18, azim=-42)
    ax.set_title(title or "Trajectories, equilibria and the stable manifold Ws of x0, the surface between the basins",
                 fontsize=10)
    return fig


def plot_settling(portrait, *, title=None):
    """When each trajectory settled (`PhasePortrait.t_settled`, from the linear tails):
    the initial states in the (u, v) and (v, r) projections coloured by settling time,
    and the distribution of settling times per basin. States that did not settle are
    grey crosses. **Returns:** the figure (four axes: two projections, the colour bar,
    the histogram)."""
    plt = _plt()
    from matplotlib.lines import Line2D

    t = portrait.t_settled
    if t is None or not np.any(np.isfinite(t)):
        raise ValueError("the portrait has no settling times: phase_portrait(..., linear_tail=True)")
    done = np.isfinite(t)
    x = portrait.initial
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.6), constrained_layout=True)
    for ax, (i, j) in zip(axes[:2], ((0, 1), (1, 2))):
        sc = ax.scatter(x[done, i], x[done, j], s=4, c=t[done], cmap="viridis", lw=0, rasterized=True)
        if np.any(~done):
            ax.plot(x[~done, i], x[~done, j], "x", color="0.5", ms=4)
        _draw_equilibria(ax, portrait.equilibria, i, j, portrait.labels)
        ax.set_xlabel(_STATE_NAMES[i])
        ax.set_ylabel(_STATE_NAMES[j])
        ax.grid(alpha=0.3)
    handles = _equilibrium_handles(portrait.equilibria)
    if np.any(~done):
        handles.append(Line2D([], [], ls="", marker="x", color="0.5", label="did not settle"))
    axes[0].legend(handles=handles, fontsize=7, loc="lower left", framealpha=0.9)
    fig.colorbar(sc, ax=axes[1], label="settling time (s)")
    fig.get_layout_engine().set(w_pad=0.12)  # room between the colour bar's label and the histogram
    cols = _fate_colours(portrait)
    bins = np.linspace(0.0, float(np.max(t[done])) * 1.02, 40)
    for k, label in enumerate(portrait.labels):
        sel = done & (portrait.fate == k)
        if np.any(sel):
            axes[2].hist(t[sel], bins=bins, histtype="step", lw=1.5, color=cols[k], label=f"-> {label} ({int(np.sum(sel))})")
    axes[2].set_xlabel("settling time (s)")
    axes[2].set_ylabel("initial states per bin")
    axes[2].legend(fontsize=8)
    axes[2].grid(alpha=0.3)
    med = float(np.median(t[done]))
    fig.suptitle(title or f"Time to settle near a stable equilibrium (its linear neighbourhood): "
                 f"{int(np.sum(done))} of {len(t)} initial states, median {med:.1f} s")
    return fig


# --- Fig. 12: a steady current --------------------------------------------------------------

def plot_current(ts, ys, current, equilibria=(), *, title=None):
    """Fig. 12: ground-referenced body velocities (u, v) and earth-frame paths in a current.

    **Arguments:**

    - `ts` (n_t,), `ys` (k, n_t, 6): full states of k trajectories on `ts`.
    - `current`: the steady uniform `remus_jax.Current` they ran in.
    - `equilibria`: the calm-water equilibria (`remus_jax.find_equilibria`): in a current
      each stable one becomes a circle of radius Uc in the ground-referenced (u, v)
      (dashed) and its path a turning circle drifting with the current.

    **Returns:** the figure; one colour per trajectory in both panels, each starting at
    a ring.
    """
    from matplotlib.lines import Line2D

    from . import ground_velocity

    plt = _plt()
    fig, (a, b) = plt.subplots(1, 2, figsize=(13.5, 5.0), constrained_layout=True)
    uc = float(current.speed)
    deg = float(np.degrees(float(current.direction)))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for n, tr in enumerate(ys):
        c = colours[n % len(colours)]
        g = np.asarray(ground_velocity(tr[:, :3], tr[:, 5], current))
        a.plot(g[:, 0], g[:, 1], lw=0.8, color=c)
        a.plot(g[0, 0], g[0, 1], "o", ms=5, mfc="w", mec=c, mew=1.2)
        b.plot(tr[:, 3], tr[:, 4], lw=0.8, color=c)
    if len(ys):
        b.plot(ys[0, 0, 3], ys[0, 0, 4], "o", ms=6, mfc="w", mec="k", mew=1.2, zorder=5)
    th = np.linspace(0, 2 * np.pi, 200)
    cycles = False
    for e in equilibria:
        a.plot(e.u, e.v, **_equilibrium_style(e))
        if e.stable and e.turning_circle is not None:
            a.plot(e.u + uc * np.cos(th), e.v + uc * np.sin(th), "k--", lw=1)
            cycles = True
    handles = [Line2D([], [], ls="", marker="o", ms=5, mfc="w", mec="0.3", mew=1.2, label="start of a trajectory")]
    handles += _equilibrium_handles(equilibria)
    if cycles:
        handles.append(Line2D([], [], color="k", ls="--", lw=1, label=f"limit cycle: radius Uc = {uc:g} m/s"))
    # Both panels to scale (circles stay round) and each as large as its data: the limits
    # hug the data and the panels' widths follow their data's aspect ratios, so neither
    # panel pads an axis to keep its aspect.
    aspects = [_fit_to_data(ax) for ax in (a, b)]
    a.get_gridspec().set_width_ratios(aspects)
    width = 15.0
    fig.set_size_inches(width, 2.0 + (width - 1.8) / sum(aspects))  # panel height from the width left
    a.legend(handles=handles, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, framealpha=0.9)
    a.set_xlabel("u over ground (m/s)")
    a.set_ylabel("v over ground (m/s)")
    a.grid(alpha=0.3)
    a.set_title("Body velocities over ground; equilibria of calm water", fontsize=10)
    b.set_xlabel("x (m)")
    b.set_ylabel("y (m)")
    b.grid(alpha=0.3)
    b.set_title(f"Earth-frame paths over {float(ts[-1] - ts[0]):g} s from (0, 0) (ring); "
                f"current {uc:g} m/s towards {deg:g} deg (arrow)", fontsize=10, loc="left")
    # The current's arrow above the panel's top right corner, off the paths.
    u = np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])
    b.annotate("", xy=(0.985 + 0.012 * u[0], 1.04 + 0.03 * u[1]), xytext=(0.985 - 0.012 * u[0] * 3, 1.04 - 0.03 * u[1]),
               xycoords="axes fraction", annotation_clip=False,
               arrowprops=dict(arrowstyle="-|>", color="tab:cyan", lw=2))
    fig.suptitle(title or f"Fig. 12: a steady uniform current of {uc:g} m/s turns each stable equilibrium into a "
                 "limit cycle and the turning circle into a drifting loop")
    return fig


def _fit_to_data(ax, pad: float = 0.04) -> float:
    """Set `ax` to equal scales with limits that hug its data (`pad` of the span each
    side); its width / height ratio, for the figure's layout."""
    (x0, y0), (x1, y1) = ax.dataLim.get_points()
    dx, dy = max(x1 - x0, 1e-9), max(y1 - y0, 1e-9)
    ax.set_xlim(x0 - pad * dx, x1 + pad * dx)
    ax.set_ylim(y0 - pad * dy, y1 + pad * dy)
    ax.set_aspect("equal", adjustable="box")
    return float(np.clip(dx / dy, 0.5, 4.0))


# --- Fig. 14 and the design map --------------------------------------------------------------

def plot_bifurcation(sweep, *, title: str | None = None):
    """Fig. 14: the equilibria (u, v, r) against the rudder scale, of a `remus_jax.Sweep`
    (`rudder_sweep`: equilibria at each scale, drawn as dots) or of a
    `remus_jax.BifurcationDiagram` (`bifurcation_diagram`: the branches by continuation,
    drawn as lines).

    Stable equilibria are drawn blue, unstable red; only forward (u > 0) equilibria are
    drawn. The grey dashed line marks the nominal rudder (factor 1), the black dotted
    one the critical scale where G J - H I = 0 (Eq. 15): the pitchfork.
    **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    from . import BifurcationDiagram, equilibrium_label

    diagram = isinstance(sweep, BifurcationDiagram)
    if not diagram and sweep.equilibria is None:
        raise ValueError("the sweep has no equilibria: rudder_sweep(..., equilibria=True)")
    fig, axes = plt.subplots(3, 1, figsize=(6.6, 7.6), sharex=True, constrained_layout=True)
    handles = []
    colours = {True: "tab:blue", False: "tab:red"}
    if diagram:
        lo, hi = sweep.bounds
        for b in sweep.branches:
            cut = np.flatnonzero(np.diff(b.stable.astype(int))) + 1  # where the stability changes
            for k0, k1 in zip(np.r_[0, cut], np.r_[cut, len(b)]):
                k1 = min(k1 + 1, len(b))  # each part joins the next
                for i, ax in enumerate(axes):
                    ax.plot(b.scale[k0:k1], b.state[k0:k1, i], color=colours[bool(b.stable[k0])], lw=1.6)
            at_lo = int(np.argmin(b.scale))  # name each branch once, at its left end of the sway panel
            axes[1].annotate(b.label if b.label != "straight" else "straight (x0)", (b.scale[at_lo], b.state[at_lo, 1]),
                             xytext=(4, -11 if b.state[at_lo, 1] > 0 else 5), textcoords="offset points", fontsize=8)
        handles += [Line2D([], [], color=colours[s], lw=1.6, label=f"{'stable' if s else 'unstable'} equilibrium")
                    for s in (True, False)]
    else:
        for stable, label in ((True, "stable equilibrium"), (False, "unstable equilibrium")):
            pts = [
                (k, e.u, e.v, e.r)
                for k, eqs in zip(sweep.scales, sweep.equilibria)
                for e in eqs
                if e.stable == stable and e.u > 0
            ]
            if not pts:
                continue
            pts = np.array(pts)
            for i, ax in enumerate(axes):
                ax.plot(pts[:, 0], pts[:, i + 1], ".", ms=2.5, color=colours[stable])
            handles.append(Line2D([], [], ls="", marker=".", ms=8, color=colours[stable], label=label))
        lo, hi = float(np.min(sweep.scales)), float(np.max(sweep.scales))
        for e in sweep.equilibria[int(np.argmin(sweep.scales))]:
            if e.u > 0:  # name each branch once, at the left end of the sway panel
                axes[1].annotate(_short(equilibrium_label(e)), (lo, e.v), xytext=(4, -11 if e.v > 0 else 5),
                                 textcoords="offset points", fontsize=8)
    for ax, name in zip(axes, _STATE_NAMES):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        if lo <= 1.0 <= hi:
            ax.axvline(1.0, color="0.4", ls="--", lw=1)
        if sweep.critical is not None:
            ax.axvline(sweep.critical, color="k", ls=":", lw=1.2)
    if lo <= 1.0 <= hi:
        handles.append(Line2D([], [], color="0.4", ls="--", lw=1, label="nominal rudder (factor 1)"))
    if sweep.critical is not None:
        handles.append(Line2D([], [], color="k", ls=":", lw=1.2, label=f"critical scale {sweep.critical:.4f} (G J - H I = 0)"))
    which = "rudder arm scale kappa (xfin / xfin0)" if sweep.which == "arm" else "rudder area scale (Sfin / Sfin0)"
    axes[-1].set_xlabel(which)
    axes[0].legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.9)
    axes[0].set_title(title or f"Fig. 14: equilibria against the {sweep.which} factor (calm water, rudder at zero)",
                      fontsize=10)
    return fig


def plot_stability_map(area_scales, arm_scales, margins, *, margin=None, result=None, detail=None, title=None):
    """The stability margin over (area scale, arm scale), with the boundary and a design.

    **Arguments:**

    - `area_scales` (na,), `arm_scales` (nk,), `margins` (nk, na) from
      `remus_jax.stability_map`.
    - `margin`: the required margin, drawn as the dashed contour.
    - `result`: a single `remus_jax.DesignResult`; draws how the optimiser got there,
      as what its path is: for the KKT Newton method (`result.method == 0`) the start,
      its projection onto the active constraint (Newton's starting point) and the Newton
      solution; for the augmented Lagrangian one point per outer iteration. The dotted
      circle is the objective's level through the optimum ("relative" objective), which
      touches the margin contour there; an inset enlarges that corner.
    - `detail`: optional `(area_scales, arm_scales, margins)`, a finer map around the
      design for the inset (its contours are then accurate at the inset's scale).

    **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    a = np.asarray(area_scales)
    k = np.asarray(arm_scales)
    z = np.asarray(margins)
    fig, ax = plt.subplots(figsize=(7.6, 6.8), constrained_layout=True)
    lim = np.nanmax(np.abs(z))

    def draw(axis, a, k, z):
        mesh = axis.pcolormesh(a, k, z, cmap="RdBu", vmin=-lim, vmax=lim, shading="auto", rasterized=True)
        axis.contour(a, k, z, levels=[0.0], colors="k", linewidths=1.5)
        if margin is not None and margin > 0:
            axis.contour(a, k, z, levels=[margin], colors="k", linewidths=1.0, linestyles="--")
        axis.plot([1.0], [1.0], "ko", ms=6)
        if result is not None:
            path = _design_path(result)
            best = (float(result.area_scale), float(result.arm_scale))
            radius = float(np.hypot(best[0] - 1.0, best[1] - 1.0))
            th = np.linspace(0, 2 * np.pi, 400)
            axis.plot(1.0 + radius * np.cos(th), 1.0 + radius * np.sin(th), ":", color="0.2", lw=1)
            axis.plot(path[:, 0], path[:, 1], "-", color="tab:orange", lw=1.2)
            axis.plot(path[1:-1, 0], path[1:-1, 1], "s", color="tab:orange", mec="k", mew=0.5, ms=5)
            axis.plot(*best, "*", color="gold", mec="k", ms=15)
        return mesh

    mesh = draw(ax, a, k, z)
    fig.colorbar(mesh, ax=ax, label=r"margin $-\max\,\mathrm{Re}\,\lambda\;L/U_0$ (per body length)")
    handles = [Line2D([], [], color="k", lw=1.5, label="stability boundary (margin 0)")]
    if margin is not None and margin > 0:
        handles.append(Line2D([], [], color="k", lw=1.0, ls="--", label=f"required margin {margin:g}"))
    handles.append(Line2D([], [], ls="", marker="o", color="k", ms=6, label="nominal rudder (1, 1), the start"))
    if result is not None:
        newton = int(np.asarray(result.method)) == 0
        step = ("projection of the start onto the constraint (Newton's start)" if newton
                else "augmented Lagrangian: one point per outer iteration")
        handles.append(Line2D([], [], color="tab:orange", lw=1.2, marker="s", mec="k", mew=0.5, ms=5, label=step))
        handles.append(Line2D([], [], ls="", marker="*", color="gold", mec="k", ms=13,
                              label=f"{'KKT Newton solution' if newton else 'optimum'}: area x{float(result.area_scale):.3f}, "
                                    f"arm x{float(result.arm_scale):.3f}"))
        handles.append(Line2D([], [], color="0.2", ls=":", lw=1, label="least change: (a - 1)^2 + (k - 1)^2 at the optimum"))
        best = (float(result.area_scale), float(result.arm_scale))
        inset = ax.inset_axes([0.6, 0.6, 0.37, 0.37])
        draw(inset, *((a, k, z) if detail is None else (np.asarray(x) for x in detail)))
        w = 0.04
        inset.set_xlim(best[0] - w, best[0] + w)
        inset.set_ylim(best[1] - w, best[1] + w)
        inset.tick_params(labelsize=7)
        inset.set_aspect("equal")
        ax.indicate_inset_zoom(inset, edgecolor="0.3")
    ax.set_xlabel("rudder area scale (Sfin / Sfin0)")
    ax.set_ylabel("rudder arm scale (xfin / xfin0)")
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title or "Straight-line stability margin over the two rudder scales", fontsize=10)
    # Below the map, off the data (inside, it would hide the unstable corner and the circle).
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2, fontsize=7, framealpha=0.9)
    return fig


def _design_path(result):
    """The distinct points of a `DesignResult.path` (rows past `iterations` repeat)."""
    path = np.asarray(result.path)[: int(result.iterations) + 1]
    keep = np.r_[True, np.any(np.abs(np.diff(path, axis=0)) > 0, axis=1)]
    return path[keep]


# --- Monte Carlo --------------------------------------------------------------------------

def _mc_title(title, text):
    return title or f"{text}; {NO_CONTROL}"


def plot_track_fans(results: dict, *, title=None):
    """Earth-frame tracks of Monte Carlo runs side by side, one panel per design, all on
    one scale, each track coloured by the direction its current flows towards.

    `results` maps a name to a `remus_jax.MonteCarloResult` run with `keep_tracks`.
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
    for ax, (name, r) in zip(axes[0], results.items()):
        deg = np.degrees(np.asarray(r.current_direction)[: len(r.tracks)]) % 360.0
        for tr, d in zip(r.tracks, deg):
            ax.plot(tr[:, 0], tr[:, 1], lw=0.6, alpha=0.8, color=cmap(norm(d)))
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
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, ax=axes[0].tolist(), shrink=0.8, label="current flows towards (deg; 0 = +x, 90 = +y)")
    cb.set_ticks([0, 90, 180, 270, 360])
    fig.suptitle(_mc_title(title, f"Tracks over {r0.horizon:g} s in sampled steady currents"), fontsize=11)
    return fig


def plot_deviation_profile(results: dict, *, title=None):
    """Distance from the intended track |y(t)| against time for Monte Carlo runs, one
    panel per design on one scale: the median and the 5-95 % band over the successful
    samples, with the other designs' medians in grey for comparison (`results` maps a
    name to a `remus_jax.MonteCarloResult`). **Returns:** the figure."""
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
    rate = "the rudder as a step" if math.isinf(test.rudder_rate) else \
        f"rudder rate {math.degrees(test.rudder_rate):g} deg/s"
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


# --- the trade-off front and movable rudders (remus_jax._design._front, _movable) ----------

_FAMILY_STYLE = {  # marker and label of each design family of a front
    "area": ("s", "area only (arm kept)"),
    "arm": ("^", "arm only (area kept; the paper's kappa)"),
    "combined": ("o", "area and arm together"),
}


def plot_design_front(front, *, nominal_diameter=None, nominal_margin=None, title=None):
    """The trade-off front: the straight-line stability margin against the steady turning
    diameter at full rudder (body lengths), one curve per design family of a
    `remus_jax.DesignFront`, each design coloured by its change from the nominal rudder.

    **Arguments:** `front` a `DesignFront`; `nominal_diameter` (body lengths) and
    `nominal_margin` of the nominal rudder, drawn as a dotted line when given. Infeasible
    points (no design in the bounds) are grey crosses; points whose steady turn was not
    solved are left out. **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    d = np.asarray(front.turning_diameter, dtype=float)
    m = np.asarray(front.margin_achieved, dtype=float)
    c = np.asarray(front.change, dtype=float)
    ok = np.asarray(front.feasible) & (np.asarray(front.turning_status) == 0)
    turned = np.asarray(front.turning_status) == 0
    fig, ax = plt.subplots(figsize=(7.4, 6.0), constrained_layout=True)
    shown = c[ok] if np.any(ok) else np.array([0.0, 1.0])
    lo = float(np.min(shown))
    norm = Normalize(vmin=lo, vmax=float(np.max(shown)) if np.ptp(shown) > 0 else lo + 1)
    cmap = plt.get_cmap("viridis")
    handles = []
    for f, name in enumerate(front.families):
        marker, label = _FAMILY_STYLE[name]
        order = np.argsort(d[f][ok[f]])
        ax.plot(d[f][ok[f]][order], m[f][ok[f]][order], "-", color="0.55", lw=1.0, zorder=2)
        ax.scatter(d[f][ok[f]], m[f][ok[f]], c=c[f][ok[f]], cmap=cmap, norm=norm, marker=marker, s=56,
                   edgecolors="k", linewidths=0.6, zorder=3)
        bad = ~np.asarray(front.feasible)[f] & turned[f]
        ax.plot(d[f][bad], m[f][bad], "x", color="0.5", ms=7, zorder=3)
        if np.any(ok[f]):  # name the curve at its far end
            last = np.flatnonzero(ok[f])[np.argmax(m[f][ok[f]])]
            ax.annotate({"area": "area only", "arm": "arm only"}.get(name, "area and arm"), (d[f][last], m[f][last]),
                        xytext=(6, 4), textcoords="offset points", fontsize=8)
        handles.append(Line2D([], [], color="0.55", lw=1.0, marker=marker, mfc="w", mec="k", ms=7, label=label))
    if np.any(~np.asarray(front.feasible) & turned):
        handles.append(Line2D([], [], ls="", marker="x", color="0.5", ms=7,
                              label="infeasible: no design in the bounds"))
    if nominal_diameter is not None:
        text = f"nominal rudder: {float(nominal_diameter):.2f} L"
        if nominal_margin is not None:
            text += f" (margin {float(nominal_margin):.2f}, unstable)" if nominal_margin < 0 else \
                f" (margin {float(nominal_margin):.2f})"
        ax.axvline(float(nominal_diameter), color="0.3", ls=":", lw=1.2)
        handles.append(Line2D([], [], color="0.3", ls=":", lw=1.2, label=text))
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    measure = {"relative": "(a - 1)^2 + (k - 1)^2", "log": "log(a)^2 + log(k)^2"}.get(front.objective,
                                                                                      "weighted change")
    fig.colorbar(sm, ax=ax, label=f"change from the nominal rudder, {measure}")
    ax.margins(x=0.1, y=0.08)  # room for the curves' names
    dr = float(np.degrees(float(np.reshape(np.asarray(front.turning_rudder), (-1,))[0])))
    ax.set_xlabel(f"steady turning diameter at {dr:.1f} deg of rudder (body lengths L)")
    ax.set_ylabel(r"margin $-\max\,\mathrm{Re}\,\lambda\;L/U_0$ (per body length)")
    ax.grid(alpha=0.3)
    swept = "margin" if front.swept == "margin" else "turning-diameter limit"
    ax.set_title(title or f"Stability against turning: the least rudder change for each {swept}", fontsize=10)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=7)
    return fig


def plot_movable_rudder(design, curves, circles, *, title=None):
    """Movable rudders: the spiral curves (steady yaw rate against the rudder angle) and
    the turning circles of the cruise and the manoeuvring position of a
    `remus_jax.MovableDesign`.

    **Arguments:** `design` a `MovableDesign`; `curves` the pair of `SpiralCurve`s
    (`remus_jax.spiral_curve` of `design.vehicles(v)`), cruise first; `circles` the pair
    of `(TurningTest, history)` (`remus_jax.turning_test` at `design.turning_rudder`
    and `remus_jax.manoeuvre_history`, with `t1` past 360 deg of turn for a whole
    circle). Stable steady turns are solid, unstable dashed; the dotted lines mark the
    rudder angle of the turn. The tracks are in body lengths, each marked where its
    heading has turned by 180 deg. **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    fig, (left, right) = plt.subplots(1, 2, figsize=(12.4, 5.4), constrained_layout=True)
    colours = ("tab:blue", "tab:orange")
    margins = (float(design.cruise_margin), float(design.manoeuvre_margin))
    arms = (float(design.cruise_arm_scale), float(design.manoeuvre_arm_scale))
    names = ("cruise", "manoeuvre")
    handles = []
    for name, colour, curve, mar, arm in zip(names, colours, curves, margins, arms):
        for b in curve.branches():
            left.plot(b.rudder_deg, b.r, "-" if b.stable else "--", color=colour, lw=1.6 if b.stable else 1.2)
        state = "straight-line stable" if mar > 0 else "straight-line unstable"
        handles.append(Line2D([], [], color=colour, lw=1.6,
                              label=f"{name}: arm x{arm:.3f}, margin {mar:+.3f} ({state})"))
    handles += [Line2D([], [], color="0.3", lw=1.6, label="stable steady turn"),
                Line2D([], [], color="0.3", lw=1.2, ls="--", label="unstable steady turn")]
    dr = float(np.degrees(float(design.turning_rudder)))
    for s in (-1, 1):
        left.axvline(s * dr, color="0.4", ls=":", lw=1)
    handles.append(Line2D([], [], color="0.4", ls=":", lw=1, label=f"rudder angle of the turn, +-{dr:.1f} deg"))
    left.axhline(0.0, color="0.8", lw=0.8)
    left.set_xlabel("rudder angle dr (deg, positive: to port)")
    left.set_ylabel("steady yaw rate r (rad/s)")
    left.set_title("Spiral curves of the two positions", fontsize=10)
    left.grid(alpha=0.3)
    left.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=7)
    for name, colour, (test, (t, y, *_)) in zip(names, colours, circles):
        L = test.length
        right.plot(y[:, 4] / L, y[:, 3] / L, color=colour, lw=1.6,
                   label=f"{name}: steady diameter {test.steady_diameter_L:.2f} L, tactical "
                   f"{test.tactical_diameter_L:.2f} L")
        if np.isfinite(test.time_180):
            k = int(np.argmin(np.abs(t - test.time_180)))
            right.plot(y[k, 4] / L, y[k, 3] / L, "s", mfc="none", mec=colour, ms=7)
    right.plot([], [], "s", mfc="none", mec="0.3", ms=7, label="heading changed by 180 deg")
    right.plot(0.0, 0.0, "k^", ms=7, label="rudder step (heading 0)")
    right.set_aspect("equal", adjustable="datalim")
    right.set_xlabel("y / L, across the original heading (starboard positive)")
    right.set_ylabel("x / L, along the original heading")
    right.set_title(f"Turning circles at {dr:.1f} deg of rudder", fontsize=10)
    right.grid(alpha=0.3)
    right.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), fontsize=7)
    limit = float(design.max_turning_diameter)
    fig.suptitle(title or (f"Movable rudders: area x{float(design.area_scale):.3f}, cruise margin >= "
                           f"{float(design.margin):g}, manoeuvring diameter <= {limit:g} L"), fontsize=11)
    return fig


# --- Monte Carlo under control --------------------------------------------------------------

__all__ += ["controller_label", "plot_closed_loop_tracks", "plot_closed_loop_profiles"]


def controller_label(config: dict) -> str:
    """A controller's configuration (`MonteCarloResult.controller`) in words, for titles:
    'integral LOS (lookahead 6 m, ki 0.4 m/s), PID kp 2, ki 0.2 /s, kd 1.5 s'."""
    def pid(p):
        return f"PID kp {p['kp']:g}, ki {p['ki']:g} /s, kd {p['kd']:g} s" + (f", kv {p['kv']:g} s/m" if p["kv"] else "")

    if config["type"] == "LineOfSight":
        kind = "integral LOS" if config["ki"] else "LOS"
        return f"{kind} (lookahead {config['lookahead']:g} m, ki {config['ki']:g} m/s), {pid(config['autopilot'])}"
    return f"heading autopilot, {pid(config)}"


def plot_closed_loop_tracks(results: dict, *, title=None):
    """Earth-frame tracks of Monte Carlo runs under control, one row per design on one
    scale, each track coloured by the direction its current flows towards. The cross-track
    axis is stretched (the tracks run hundreds of metres along a corridor metres wide):
    `plot_track_fans` keeps the aspect ratio, which suits the open loop's circles.

    `results` maps a name to a `remus_jax.MonteCarloResult` run with `keep_tracks` and a
    controller; the dashed lines are the corridor around the intended track (the x axis).
    **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D

    for name, r in results.items():
        if r.tracks is None:
            raise ValueError(f"{name}: run_montecarlo(..., keep_tracks=K) keeps no tracks")
    n = len(results)
    fig, axes = plt.subplots(n, 1, figsize=(11, 2.6 * n + 1.4), sharex=True, sharey=True, squeeze=False,
                             layout="constrained")
    cmap, norm = plt.get_cmap("twilight_shifted"), Normalize(0.0, 360.0)
    r0 = next(iter(results.values()))
    for ax, (name, r) in zip(axes[:, 0], results.items()):
        deg = np.degrees(np.asarray(r.current_direction)[: len(r.tracks)]) % 360.0
        for tr, d in zip(r.tracks, deg):
            ax.plot(tr[:, 0], tr[:, 1], lw=0.7, alpha=0.85, color=cmap(norm(d)))
        for side in (1, -1):
            ax.axhline(side * r.corridor, color="k", ls="--", lw=1)
        ax.plot(0, 0, "o", ms=5, mfc="w", mec="k", zorder=5)
        ax.set_ylabel("y (m), cross-track")
        ax.grid(alpha=0.3)
        ax.set_title(f"{name}: {len(r.tracks)} of {len(r.status)} tracks", fontsize=10)
    axes[-1, 0].set_xlabel("x (m), along the intended track")
    axes[0, 0].legend(handles=[Line2D([], [], color="k", ls="--", lw=1, label=f"corridor |y| = {r0.corridor:g} m"),
                               Line2D([], [], ls="", marker="o", ms=5, mfc="w", mec="k", label="start")],
                      loc="upper right", fontsize=8, framealpha=0.9)
    cb = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[:, 0].tolist(), shrink=0.9,
                      label="current flows towards (deg; 0 = +x, 90 = +y)")
    cb.set_ticks([0, 90, 180, 270, 360])
    fig.suptitle(title or f"Tracks over {r0.horizon:g} s in sampled currents under control", fontsize=11)
    fig.supxlabel(f"Controller: {controller_label(r0.controller)}. The cross-track axis is stretched.", fontsize=8)
    return fig


def plot_closed_loop_profiles(results: dict, *, title=None, tracks: int = 5):
    """Cross-track error and rudder angle against time for Monte Carlo runs under control
    (`run_montecarlo(..., controller=...)`), one column per design on one scale.

    Top: the distance from the intended track |y| (m), the median, the 5-95 % band and
    the largest value over the successful samples at the profile times, the first
    `tracks` kept tracks at every save time (with `keep_tracks`), and the corridor.
    Bottom: |rudder angle| (deg), the same statistics (`MonteCarloResult.rudder_profile`),
    and the maximum deflection. `results` maps a name to a `MonteCarloResult`.
    **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    for name, r in results.items():
        if r.profile_rudder is None:
            raise ValueError(f"{name}: not a run under control (run_montecarlo(..., controller=...))")
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    n = len(results)
    fig, axes = plt.subplots(2, n, figsize=(4.8 * n + 0.6, 7.6), sharex=True, sharey="row", squeeze=False,
                             layout="constrained")
    r0 = next(iter(results.values()))
    for m, (name, r) in enumerate(results.items()):
        c = colours[m % len(colours)]
        cross = r.deviation_profile((0.05, 0.5, 0.95))
        t, q = np.asarray(cross["t"]), {k: np.asarray(v) for k, v in cross["quantiles"].items()}
        ok = r.status == 0
        top, bottom = axes[0, m], axes[1, m]
        if r.tracks is not None and tracks:
            for tr in r.tracks[:tracks]:
                top.plot(r.ts, np.abs(tr[:, 1]), color="0.55", lw=0.6)
        top.fill_between(t, q["0.05"], q["0.95"], color=c, alpha=0.25, lw=0)
        top.plot(t, q["0.5"], color=c, lw=2)
        top.plot(t, np.max(np.abs(r.profile_xy[ok, :, 1]), axis=0), color=c, lw=1, ls=":")
        top.axhline(r.corridor, color="k", ls="--", lw=1)
        top.set_title(name, fontsize=10)
        top.grid(alpha=0.3)
        rud = r.rudder_profile((0.05, 0.5, 0.95))
        bottom.fill_between(t, rud["quantiles"]["0.05"], rud["quantiles"]["0.95"], color=c, alpha=0.25, lw=0)
        bottom.plot(t, rud["quantiles"]["0.5"], color=c, lw=2)
        bottom.plot(t, rud["max"], color=c, lw=1, ls=":")
        limit = np.degrees(r.config["vehicle"]["rudder"]["max_deflection"])
        bottom.axhline(limit, color="k", ls="--", lw=1)
        bottom.set_xlabel("t (s)")
        bottom.grid(alpha=0.3)
        if m == 0:
            marks = [Line2D([], [], color=c, lw=2, label="median"), Patch(fc=c, alpha=0.25, label="5-95 % of the samples"),
                     Line2D([], [], color=c, lw=1, ls=":", label="largest")]
            top.legend(handles=marks + [Line2D([], [], color="0.55", lw=0.6, label=f"first {tracks} samples"),
                                        Line2D([], [], color="k", ls="--", lw=1, label=f"corridor {r.corridor:g} m")],
                       loc="upper right", fontsize=7, framealpha=0.9)
            bottom.legend(handles=marks + [Line2D([], [], color="k", ls="--", lw=1,
                                                  label=f"maximum deflection {limit:.3g} deg")],
                          loc="upper right", fontsize=7, framealpha=0.9)
    axes[0, 0].set_ylabel("cross-track error |y| (m)")
    axes[1, 0].set_ylabel("rudder angle |delta| (deg)")
    step = float(np.diff(r0.profile_ts[:2])[0])
    fig.suptitle(title or f"Under control: cross-track error and rudder against time, {len(r0.status)} samples per "
                 f"design", fontsize=11)
    fig.supxlabel(f"Controller: {controller_label(r0.controller)}. Bands and medians over the successful samples "
                  f"at the profile times (every {step:g} s), the thin lines at every save time. The intended track "
                  f"is the earth x axis.", fontsize=8, wrap=True)
    return fig


# --- Co-design of the rudder and the gains --------------------------------------------------

__all__ += ["plot_codesign_history", "plot_codesign_tracks"]

_CODESIGN_COLOURS = {"codesign": "tab:blue", "gains_only": "tab:orange", "passive_stable": "tab:green"}
_CODESIGN_LABELS = {"codesign": "rudder and gains together", "gains_only": "gains alone, nominal rudder",
                    "passive_stable": "gains alone, passive-stable rudder"}


def plot_codesign_history(result, *, title: str | None = None):
    """The closed-loop cost J of every optimiser step of the three runs of a
    `CodesignResult` (log scale), each run's returned iterate marked (docs/codesign.md).

    **Arguments:**

    - `result`: a `remus_jax.CodesignResult` (`remus_jax.codesign`).
    - `title`: the axes' title; default one that says what is drawn.

    **Returns:** the matplotlib figure.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
    for name, run in result.runs().items():
        h = np.asarray(run.history)
        p = run.params
        label = (f"{_CODESIGN_LABELS[name]}: area x{p['area_scale']:.2f}, arm x{p['arm_scale']:.2f}, "
                 f"J = {float(run.cost.cost):.3g}{'' if run.straight_line_stable else ' (unstable)'}")
        ax.plot(np.arange(h.size), h, color=_CODESIGN_COLOURS[name], lw=1.5, label=label)
        ax.plot(run.best_step, h[run.best_step], "o", color=_CODESIGN_COLOURS[name], ms=5)
    ax.set_yscale("log")
    ax.set_xlabel("optimiser step")
    ax.set_ylabel("J = mean <e^2> + w mean <delta^2> + size term")
    ax.set_title(title or "Co-design: the expected closed-loop cost over the sampled currents")
    ax.legend(fontsize=7)
    return fig


def plot_codesign_tracks(runs: dict, *, cross_track: bool = True, title: str | None = None):
    """Closed-loop runs of several designs on the same samples: the tracks (y against x),
    the cross-track (or heading) error and the rudder angle against time
    (docs/codesign.md). Failed samples are not drawn.

    **Arguments:**

    - `runs`: a dict label -> `remus_jax.ClosedLoopResult` (`remus_jax.simulate_closed_loop`,
      the same samples for each).
    - `cross_track`: True for a line of sight's cross-track error (m), False for a
      heading autopilot's heading error (deg).
    - `title`: the top axes' title; default one that says what is drawn.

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
