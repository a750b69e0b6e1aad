"""A current's field in the horizontal plane (docs/currents.md, "Example fields"): the
speed in colour, the velocity as arrows or streamlines, one panel per time, and paths
through it."""

from __future__ import annotations

import textwrap

import numpy as np

from .._errors import ParameterError
from ._common import _plt

#: The colours of the paths drawn over a field (none of them in the speed's colour map).
_TRACK_COLOURS = ("tab:red", "magenta", "tab:orange", "w", "tab:cyan", "tab:pink")
_NO_DATA = "0.8"  # the colour of the points with no velocity: land, or outside the grid


def _track_style(colour: str) -> dict:
    """How a path of this colour is drawn (over the field and in the legend): a white one
    gets a dark outline and its start ring a dark edge, so that it shows on the legend's
    white ground (and on the light end of the colour map)."""
    from matplotlib import patheffects

    if colour != "w":
        return dict(line={}, ring=dict(mfc="none", mec=colour))
    outline = [patheffects.Stroke(linewidth=2.8, foreground="k"), patheffects.Normal()]
    return dict(line=dict(path_effects=outline), ring=dict(mfc="w", mec="k"))


def _grid_extent(current):
    """((north_min, north_max), (east_min, east_max)) of a current's grid (a sum: its first
    gridded term's), or None."""
    from .._flows_io import _grids

    grids = _grids(current)
    if not grids:
        return None
    g = grids[0]
    return ((float(g.north[0]), float(g.north[-1])), (float(g.east[0]), float(g.east[-1])))


def _describe(current) -> str:
    """A short description of a current for the default title."""
    from .. import currents as C

    if isinstance(current, C.SumCurrent):
        return " + ".join(_describe(c) for c in current.terms)
    if isinstance(current, C.Vortex):
        name = "Lamb-Oseen" if current.kind == "lamb-oseen" else "Rankine"
        return (f"{name} vortex, circulation {float(current.circulation):.4g} m$^2$/s, core radius "
                f"{float(current.core):g} m")
    if isinstance(current, C.TidalCurrent):
        periods = np.atleast_1d(np.asarray(current.period))
        named = {round(v, 3): k for k, v in C.TIDAL_PERIODS.items()}
        names = [named.get(round(float(p), 3), f"{float(p) / 3600:.4g} h") for p in periods]
        major = np.atleast_1d(np.asarray(current.major))
        return "tide: " + ", ".join(f"{n} {float(a):g} m/s" for n, a in zip(names, major))
    if isinstance(current, C.ShearCurrent):
        return (f"linear shear, {float(current.speed):g} m/s towards {np.degrees(float(current.direction)):g} deg, "
                f"{float(current.shear):g} 1/s across")
    if isinstance(current, C.GriddedCurrent):
        return f"gridded current, {current.north.shape[0]} x {current.east.shape[0]} nodes"
    return type(current).__name__


def _when(t: float, steady: bool) -> str:
    if steady:
        return "steady"
    return f"t = {t:g} s" + (f" ({t / 3600:.3g} h)" if abs(t) >= 3600 else "")


def _key_speed(vmax: float) -> float:
    """A round speed for the arrows' key: 1, 2 or 5 times a power of ten, at most `vmax`."""
    if not vmax > 0:
        return 1.0
    p = 10.0 ** np.floor(np.log10(vmax))
    return float(max(m * p for m in (1.0, 2.0, 5.0) if m * p <= vmax * (1 + 1e-12)))


def plot_current_field(current, t=0.0, *, extent=None, nodes: int = 21, style: str = "quiver", tracks=None,
                       title: str | None = None):
    """A current's horizontal field, seen from above with north up (docs/currents.md,
    "Example fields"): the speed in colour (colour bar in m/s) and the velocity as arrows
    (with a key of a round speed) or as streamlines, at one time or several (a panel
    each, one colour scale); points without a velocity (land, or outside a grid) grey;
    optionally paths through the field.

    **Arguments:** `current` any current of remus_jax.currents (or a uniform one);
    `t` a time (s) or a sequence of times; `extent` ((north_min, north_max),
    (east_min, east_max)) (m) the area drawn (default a grid's own; a current without a
    grid needs it); `nodes` the arrows (or streamline seeds) along each side (>= 2);
    `style` "quiver" or "streamlines"; `tracks` a dict label -> positions (n, 2 or 3)
    (x_N, y_E[, z_D]) (m) of paths to draw, each starting at a ring; `title` replaces
    the default (the current's description).

    **Returns:** the matplotlib figure."""
    from matplotlib.colors import ListedColormap
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    from .._validate import check_count

    plt = _plt()
    if style not in ("quiver", "streamlines"):
        raise ParameterError("style", 'must be "quiver" or "streamlines"', style)
    nodes = check_count("nodes", nodes, 2)
    box = _grid_extent(current) if extent is None else extent
    if box is None:
        raise ParameterError("extent", "give the area to draw, ((north_min, north_max), (east_min, east_max)) (m): "
                             "this current has no grid of its own", type(current).__name__)
    try:
        (n0, n1), (e0, e1) = ((float(a), float(b)) for a, b in box)
    except (TypeError, ValueError):
        raise ParameterError("extent", "must be ((north_min, north_max), (east_min, east_max)) (m)", box) from None
    if not (np.isfinite([n0, n1, e0, e1]).all() and n0 < n1 and e0 < e1):
        raise ParameterError("extent", "must be finite, with min < max on each axis (m)", ((n0, n1), (e0, e1)))
    times = [float(x) for x in np.atleast_1d(np.asarray(t, dtype=float))]
    if not times or not np.all(np.isfinite(times)):
        raise ParameterError("t", "must be a finite time or a non-empty sequence of them (s)", t)
    tracks = {} if tracks is None else dict(tracks)
    paths = {}
    for label, p in tracks.items():
        p = np.asarray(p, dtype=float)
        if p.ndim != 2 or p.shape[1] not in (2, 3):
            raise ParameterError("tracks", "each path must be positions (n, 2 or 3) (x_N, y_E[, z_D]) (m)",
                                 {str(label): p.shape})
        paths[str(label)] = p

    from .._flows_io import evaluate

    def field(ns, es, time):
        pos = np.stack(np.meshgrid(ns, es, indexing="ij"), axis=-1)
        c = np.asarray(evaluate(current, time, pos))
        return c[..., 0], c[..., 1]  # north, east

    fine_n, fine_e = np.linspace(n0, n1, 4 * nodes + 1), np.linspace(e0, e1, 4 * nodes + 1)
    arrow_n, arrow_e = np.linspace(n0, n1, nodes), np.linspace(e0, e1, nodes)
    speeds = [np.hypot(*field(fine_n, fine_e, time)) for time in times]
    vmax = max([float(np.nanmax(s)) for s in speeds if np.isfinite(s).any()] or [1.0])
    vmax = vmax if vmax > 0 else 1.0
    cmap = plt.get_cmap("viridis").with_extremes(bad=_NO_DATA)
    k = len(times)
    width = min(4.6 * k + 1.6, 17.0)
    fig, axes = plt.subplots(1, k, figsize=(width, (width - 1.6) / k + 1.4), squeeze=False, constrained_layout=True)
    axes = axes[0]
    steady = bool(current.steady)
    missing = False
    mappable = None
    key = _key_speed(vmax)
    first = None  # the first panel's arrows: the one key measures them (every panel has their scale)
    for ax, time, speed in zip(axes, times, speeds):
        missing |= bool(np.isnan(speed).any())
        if style == "quiver":
            mappable = ax.pcolormesh(fine_e, fine_n, np.ma.masked_invalid(speed), cmap=cmap, vmin=0.0, vmax=vmax,
                                     shading="nearest")
            cn, ce = field(arrow_n, arrow_e, time)
            spacing = min(n1 - n0, e1 - e0) / (nodes - 1)
            q = ax.quiver(arrow_e, arrow_n, np.ma.masked_invalid(ce), np.ma.masked_invalid(cn), color="w",
                          edgecolor="k", linewidth=0.6, angles="xy", scale_units="xy",
                          scale=vmax / (0.9 * spacing), width=0.004, zorder=3)
            first = q if first is None else first
        else:
            if np.isnan(speed).any():  # grey where there is no velocity, as the colour map's "bad" colour
                ax.pcolormesh(fine_e, fine_n, np.ma.masked_where(~np.isnan(speed), np.zeros_like(speed)),
                              cmap=ListedColormap([_NO_DATA]), shading="nearest")
            cn, ce = field(fine_n, fine_e, time)
            with np.errstate(invalid="ignore"):
                sp = ax.streamplot(fine_e, fine_n, ce, cn, color=np.hypot(cn, ce), cmap=cmap,
                                   norm=plt.Normalize(0.0, vmax), density=nodes / 15.0, linewidth=1.0, arrowsize=0.9)
            mappable = sp.lines
        for i, (label, p) in enumerate(paths.items()):
            colour = _TRACK_COLOURS[i % len(_TRACK_COLOURS)]
            look = _track_style(colour)  # not `style`: that is the field's (quiver or stream)
            ax.plot(p[:, 1], p[:, 0], color=colour, lw=1.6, zorder=4, **look["line"])
            ax.plot(p[0, 1], p[0, 0], "o", ms=6, mew=1.5, zorder=5, **look["ring"])
        ax.set_xlim(e0, e1)
        ax.set_ylim(n0, n1)
        ax.set_aspect("equal")
        ax.set_xlabel("east y$_E$ (m)")
        ax.set_title(_when(time, steady), fontsize=10)
    axes[0].set_ylabel("north x$_N$ (m)")
    bar = fig.colorbar(mappable, ax=list(axes), shrink=0.9)
    bar.set_label("speed (m/s)")
    if style == "quiver":
        # One key, above the first panel: a key is placed in the axes of the arrows it is
        # given, so the last panel's (q) put it over that panel's title.
        axes[0].quiverkey(first, 0.04, 1.035, key, f"{key:g} m/s", labelpos="E", coordinates="axes",
                          fontproperties={"size": 8})
        handles = [Line2D([], [], ls="", marker=r"$\rightarrow$", ms=14, color="k",
                          label=f"water velocity (arrows to scale: key {key:g} m/s)")]
    else:
        handles = [Line2D([], [], color=cmap(0.6), lw=1.2, label="streamline of the water velocity (colour: speed)")]
    if missing:
        handles.append(Patch(fc=_NO_DATA, ec="0.5", label="no velocity: land or outside the grid"))
    for i, label in enumerate(paths):
        colour = _TRACK_COLOURS[i % len(_TRACK_COLOURS)]
        look = _track_style(colour)
        handles.append(Line2D([], [], color=colour, lw=1.6, marker="o", ms=6, markevery=[0],
                              label=f"{label} (ring: start)", **look["line"], **look["ring"]))
    fig.legend(handles=handles, loc="outside lower center", ncol=1 if k == 1 else min(len(handles), 3), fontsize=8,
               framealpha=0.9)
    text = title if title is not None else f"Current field: {_describe(current)}"
    fig.suptitle(textwrap.fill(text, width=int(11 * width)), fontsize=11)  # (about 11 characters an inch)
    return fig
