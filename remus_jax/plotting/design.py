"""Fig. 14 (the bifurcation diagram), the stability map, the trade-off front and the
movable rudder."""

from __future__ import annotations

import numpy as np

from ._common import _plt, _STATE_NAMES

# --- Fig. 14 and the design map --------------------------------------------------------------

def plot_bifurcation(diagram, *, title: str | None = None):
    """Fig. 14: the forward equilibria (u, v, r) against the rudder scale, the branches of a
    `remus_jax.results.BifurcationDiagram` (`bifurcation_diagram`, by continuation) drawn as lines.

    Stable equilibria are drawn blue, unstable red. The grey dashed line marks the nominal
    rudder (factor 1), the black dotted one the critical scale where G J - H I = 0
    (Eq. 15): the pitchfork.

    **Arguments:** `diagram` a `BifurcationDiagram`; `title` replaces the default title.

    **Returns:** the figure.
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    from ..results import BifurcationDiagram

    if not isinstance(diagram, BifurcationDiagram):
        raise TypeError(f"plot_bifurcation draws a remus_jax.results.BifurcationDiagram, not {type(diagram).__name__}")
    fig, axes = plt.subplots(3, 1, figsize=(6.6, 7.6), sharex=True, constrained_layout=True)
    colours = {True: "tab:blue", False: "tab:red"}
    lo, hi = diagram.bounds
    for b in diagram.branches:
        cut = np.flatnonzero(np.diff(b.stable.astype(int))) + 1  # where the stability changes
        for k0, k1 in zip(np.r_[0, cut], np.r_[cut, len(b)]):
            k1 = min(k1 + 1, len(b))  # each part joins the next
            for i, ax in enumerate(axes):
                ax.plot(b.scale[k0:k1], b.state[k0:k1, i], color=colours[bool(b.stable[k0])], lw=1.6)
        at_lo = int(np.argmin(b.scale))  # name each branch once, at its left end of the sway panel
        axes[1].annotate(b.label if b.label != "straight" else "straight (x0)", (b.scale[at_lo], b.state[at_lo, 1]),
                         xytext=(4, -11 if b.state[at_lo, 1] > 0 else 5), textcoords="offset points", fontsize=8)
    handles = [Line2D([], [], color=colours[s], lw=1.6, label=f"{'stable' if s else 'unstable'} equilibrium")
               for s in (True, False)]
    for ax, name in zip(axes, _STATE_NAMES):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        if lo <= 1.0 <= hi:
            ax.axvline(1.0, color="0.4", ls="--", lw=1)
        if diagram.critical is not None:
            ax.axvline(diagram.critical, color="k", ls=":", lw=1.2)
    if lo <= 1.0 <= hi:
        handles.append(Line2D([], [], color="0.4", ls="--", lw=1, label="nominal rudder (factor 1)"))
    if diagram.critical is not None:
        handles.append(Line2D([], [], color="k", ls=":", lw=1.2, label=f"critical scale {diagram.critical:.4f} (G J - H I = 0)"))
    which = "rudder arm scale kappa (xfin / xfin0)" if diagram.which == "arm" else "rudder area scale (Sfin / Sfin0)"
    axes[-1].set_xlabel(which)
    axes[0].legend(handles=handles, loc="lower right", fontsize=8, framealpha=0.9)
    axes[0].set_title(title or f"Fig. 14: equilibria against the {diagram.which} factor (calm water, rudder at zero)",
                      fontsize=10)
    return fig


def plot_stability_map(area_scales, arm_scales, margins, *, margin=None, result=None, detail=None, title=None):
    """The stability margin over (area scale, arm scale), with the boundary and a design.

    **Arguments:**

    - `area_scales` (na,), `arm_scales` (nk,), `margins` (nk, na) from
      `remus_jax.stability_map`.
    - `margin`: the required margin, drawn as the dashed contour.
    - `result`: a single `remus_jax.results.DesignResult`; draws how the optimiser got there,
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


# --- the trade-off front and movable rudders (remus_jax._design._front, _movable) ----------

_FAMILY_STYLE = {  # marker and label of each design family of a front
    "area": ("s", "area only (arm kept)"),
    "arm": ("^", "arm only (area kept; the paper's kappa)"),
    "combined": ("o", "area and arm together"),
}


def plot_design_front(front, *, nominal_diameter=None, nominal_margin=None, title=None):
    """The trade-off front: the straight-line stability margin against the steady turning
    diameter at full rudder (body lengths), one curve per design family of a
    `remus_jax.results.DesignFront`, each design coloured by its change from the nominal rudder.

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
    `remus_jax.results.MovableDesign`.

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


