"""Figures. Plotting lives apart from computing: these functions take results and draw them.

matplotlib is imported lazily with the non-interactive Agg backend unless one is set.
Every figure says what it shows in its legend: each kind of mark drawn has an entry that
looks like it (a line for a line, a dot for a dot, a patch for a surface).
"""

from __future__ import annotations

import numpy as np

__all__ = ["plot_bifurcation", "plot_stability_map", "plot_portrait", "plot_portrait_3d", "plot_settling", "plot_current",
           "plot_track_fans", "plot_montecarlo_histograms", "plot_deviation_profile", "save", "NO_CONTROL"]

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
    fig, (a, b) = plt.subplots(1, 2, figsize=(13.5, 5.0), constrained_layout=True, width_ratios=(1.0, 1.9))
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
    a.legend(handles=handles, fontsize=8, loc="upper right", framealpha=0.9)
    a.set_xlabel("u over ground (m/s)")
    a.set_ylabel("v over ground (m/s)")
    a.set_aspect("equal", adjustable="datalim")
    a.grid(alpha=0.3)
    a.set_title("Body velocities over ground; equilibria of calm water", fontsize=10)
    b.set_xlabel("x (m)")
    b.set_ylabel("y (m)")
    b.set_aspect("equal", adjustable="datalim")
    b.grid(alpha=0.3)
    b.set_title(f"Earth-frame paths over {float(ts[-1] - ts[0]):g} s from (0, 0); "
                f"current {uc:g} m/s towards {deg:g} deg", fontsize=10)
    b.annotate("", xy=(0.97, 0.9), xytext=(0.97 - 0.09 * np.cos(np.radians(deg)), 0.9 - 0.09 * np.sin(np.radians(deg))),
               xycoords="axes fraction", arrowprops=dict(arrowstyle="-|>", color="tab:cyan", lw=2))
    b.text(0.86, 0.93, "current", transform=b.transAxes, fontsize=8, color="tab:cyan", ha="right")
    fig.suptitle(title or f"Fig. 12: a steady uniform current of {uc:g} m/s turns each stable equilibrium into a "
                 "limit cycle and the turning circle into a drifting loop")
    return fig


# --- Fig. 14 and the design map --------------------------------------------------------------

def plot_bifurcation(sweep, *, title: str | None = None):
    """Fig. 14: the equilibria (u, v, r) against the rudder scale of a `remus_jax.Sweep`.

    Stable equilibria are drawn blue, unstable red; only forward (u > 0) equilibria are
    drawn. The grey dashed line marks the nominal rudder (factor 1), the black dotted
    one the critical scale where G J - H I = 0 (Eq. 15): the pitchfork.
    **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    if sweep.equilibria is None:
        raise ValueError("the sweep has no equilibria: rudder_sweep(..., equilibria=True)")
    fig, axes = plt.subplots(3, 1, figsize=(6.6, 7.6), sharex=True, constrained_layout=True)
    handles = []
    for stable, colour, label in ((True, "tab:blue", "stable equilibrium"), (False, "tab:red", "unstable equilibrium")):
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
            ax.plot(pts[:, 0], pts[:, i + 1], ".", ms=2.5, color=colour)
        handles.append(Line2D([], [], ls="", marker=".", ms=8, color=colour, label=label))
    from . import equilibrium_label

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
    fig, ax = plt.subplots(figsize=(7.2, 5.8), constrained_layout=True)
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
    ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.9)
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
