"""Fig. 11 and Fig. 12: phase portraits (flat and in 3-D, with the stable manifold Ws),
settling times and trajectories in a steady current."""

from __future__ import annotations

import numpy as np

from ._common import _draw_equilibria, _equilibrium_handles, _equilibrium_style, _fit_to_data, _plt, _short, _STATE_NAMES

_FATE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink")
_WS_COLOUR = "0.45"


def _fate_colours(portrait):
    cols = np.array([_FATE_COLOURS[i % len(_FATE_COLOURS)] for i in range(len(portrait.labels))] + ["k", "0.6"])
    return cols  # index -1: none (grey), -2: failed (black), as the legend names them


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

    - `portrait`: a `remus_jax.results.PhasePortrait`.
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
        handles.append(Line2D([], [], ls="", marker="o", ms=5, color=cols[-1], label=f"no equilibrium within {portrait.t1:g} s"))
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
        raise ValueError("the portrait has no settling times: phase_portrait(..., tails=True)")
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

    from .. import ground_velocity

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


