"""The 6-DOF model's figures (docs/sixdof.md, "Figures"): tracks in 3-D, depth and pitch
histories, the kept runs of a closed-loop Monte Carlo in 3-D currents, and the vertical
stability map over speed and stern-plane scale."""

from __future__ import annotations

import numpy as np

from .._errors import ParameterError
from .._status import Status
from ._common import _plt
from .manoeuvres import _DESIGN_COLOURS

#: Component indices of the 6-DOF state (u, v, w, p, q, r, x_N, y_E, z_D, phi, theta, psi).
_X, _Y, _Z, _THETA = 6, 7, 8, 10


def _items(runs, what: str) -> list:
    """`runs` as a list of (label, result, extra): one result, a dict label -> result, or
    a list of (label, result) or (label, result, extra)."""
    if isinstance(runs, dict):
        items = [(label, r) for label, r in runs.items()]
    elif isinstance(runs, (list, tuple)):
        items = list(runs)
    else:
        items = [(None, runs)]
    out = []
    for item in items:
        if not isinstance(item, (list, tuple)) or len(item) not in (2, 3):
            raise ParameterError("runs", f"must be a {what}, a dict label -> {what}, or a list of (label, {what})",
                                 type(item).__name__)
        out.append((item[0], item[1], item[2] if len(item) == 3 else None))
    return out


def _stopped(status) -> str:
    """'' for success, else the status's name in brackets (a run that stopped early)."""
    s = int(np.asarray(status))
    return "" if s == Status.success else f" ({Status(s).name})"


def _histories(result):
    """The saved times and states of a `Simulation6` (one trajectory or a batch) as lists
    of (ts (m,), ys (m, 12), status); a ParameterError where no states were saved."""
    if getattr(result, "ys", None) is None or getattr(result, "ts", None) is None:
        raise ParameterError("runs", "each run must be a simulate6 result with saved states (simulate6(..., ts=...))",
                             type(result).__name__)
    ts, ys, status = np.asarray(result.ts), np.asarray(result.ys), np.asarray(result.status)
    if ys.ndim == 2:
        return [(ts, ys, status)]
    return [(ts[i], ys[i], status[i]) for i in range(ys.shape[0])]


def plot_track3d(runs, *, projections: bool = True, title: str | None = None):
    """6-DOF tracks in the earth frame: x_N (north), y_E (east) and the depth z_D, drawn
    in 3-D with the depth increasing downward, and (with `projections`) the plan view
    (y_E, x_N) and the elevation (x_N, z_D) beside it (docs/sixdof.md, "Figures").

    **Arguments:** `runs` a `remus_jax.sixdof.Simulation6` with saved states
    (`simulate6(..., ts=...)`; one trajectory or a batch, each drawn), a dict label ->
    `Simulation6`, or a list of `(label, Simulation6)`; `projections` whether to add the
    two 2-D views; `title` replaces the default title.

    **Returns:** the matplotlib figure; each track starts at a triangle, a run that
    stopped early (its status other than `success`) says so in the legend.
    """
    plt = _plt()
    from matplotlib.lines import Line2D

    items = _items(runs, "Simulation6")
    fig = plt.figure(figsize=(13.0, 5.4) if projections else (7.4, 6.4), constrained_layout=True)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.25, 1.0)) if projections else fig.add_gridspec(1, 1)
    ax = fig.add_subplot(grid[:, 0], projection="3d")
    plan = fig.add_subplot(grid[0, 1]) if projections else None
    side = fig.add_subplot(grid[1, 1]) if projections else None
    handles = []
    n = 0
    for i, (label, result, _) in enumerate(items):
        colour = _DESIGN_COLOURS[i % len(_DESIGN_COLOURS)]
        tracks = _histories(result)
        for j, (_, y, status) in enumerate(tracks):
            x_n, y_e, z_d = y[:, _X], y[:, _Y], y[:, _Z]
            style = dict(color=colour, lw=1.5, alpha=1.0 if j == 0 else 0.6)
            ax.plot(x_n, y_e, z_d, **style)
            ax.plot([x_n[0]], [y_e[0]], [z_d[0]], "^", color=colour, ms=6)
            if projections:
                plan.plot(y_e, x_n, **style)
                plan.plot(y_e[0], x_n[0], "^", color=colour, ms=6)
                side.plot(x_n, z_d, **style)
                side.plot(x_n[0], z_d[0], "^", color=colour, ms=6)
            n += 1
        name = label if label is not None else f"run {i + 1}"
        many = f" ({len(tracks)} trajectories)" if len(tracks) > 1 else ""
        handles.append(Line2D([], [], color=colour, lw=1.5, label=name + many + _stopped(tracks[0][2])))
    handles.append(Line2D([], [], ls="none", marker="^", color="k", ms=6, label="start"))
    lo, hi = ax.get_zlim()
    ax.set_zlim(hi, lo)  # the depth increases downward
    ax.set_xlabel("x_N, north (m)")
    ax.set_ylabel("y_E, east (m)")
    ax.set_zlabel("depth z_D (m, down)")
    if projections:
        plan.set_xlabel("y_E, east (m)")
        plan.set_ylabel("x_N, north (m)")
        plan.set_aspect("equal", adjustable="datalim")
        plan.set_title("plan view", fontsize=9)
        side.set_xlabel("x_N, north (m)")
        side.set_ylabel("depth z_D (m, down)")
        side.invert_yaxis()
        side.set_title("elevation: depth against x_N", fontsize=9)
        for a in (plan, side):
            a.grid(alpha=0.3)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 4), fontsize=8)
    fig.suptitle(title or f"6-DOF track{'s' if n > 1 else ''} in the earth frame (depth positive down)", fontsize=11)
    return fig


def _plane_angles(result, extra, ts, ys):
    """The stern-plane angle (rad) at the saved times, or None where it is not known: a
    `SternPlaneStep`'s angle, else `extra` (a number, an array over the times, or a
    function `(t, y) -> angle` as `simulate6` takes)."""
    if extra is None and hasattr(result, "stern_plane"):
        return np.full(ts.shape, float(np.asarray(result.stern_plane)))
    if extra is None:
        return None
    if callable(extra):
        return np.array([float(np.asarray(extra(t, y))) for t, y in zip(ts, ys)])
    return np.broadcast_to(np.asarray(extra, dtype=float), ts.shape)


def _depth_pitch_series(result, extra):
    """(ts, depth, pitch, planes or None, status) of each trajectory of a `SternPlaneStep`,
    a `PitchZigzag` with its history or a `Simulation6` with saved states."""
    if hasattr(result, "first_overshoot"):  # a PitchZigzag: its history, one per angle
        if getattr(result, "pitch", None) is None:
            raise ParameterError("runs", "a PitchZigzag must carry its history (pitch_zigzag(..., history=200))")
        ts, depth, pitch, planes = (np.asarray(getattr(result, k)) for k in ("ts", "depth", "pitch", "planes"))
        status = np.asarray(result.status)
        if ts.ndim == 1:
            return [(ts, depth, pitch, planes, status)]
        return [(ts[i], depth[i], pitch[i], planes[i], status[i]) for i in range(ts.shape[0])]
    if hasattr(result, "pitch") and hasattr(result, "depth"):  # a SternPlaneStep
        ts = np.asarray(result.ts)
        return [(ts, np.asarray(result.depth), np.asarray(result.pitch), _plane_angles(result, extra, ts, None),
                 result.status)]
    return [(ts, ys[:, _Z], ys[:, _THETA], _plane_angles(result, extra, ts, ys), status)
            for ts, ys, status in _histories(result)]


def plot_depth_pitch(runs, *, title: str | None = None):
    """Depth, pitch and stern-plane angle against time, one panel each (docs/sixdof.md,
    "3-D manoeuvres", "Figures").

    **Arguments:** `runs` a `remus_jax.sixdof.SternPlaneStep`, a `PitchZigzag` with its
    history (`pitch_zigzag(..., history=200)`: the pitch zig-zag's depth, pitch and
    planes against time, one line per angle) or a `Simulation6` with saved
    states, a dict label -> result, or a list of `(label, result)` or `(label, result,
    planes)`, `planes` the stern-plane angle of a `Simulation6` run (rad: a number, an
    array over its save times, or the function `(t, y) -> angle` given to `simulate6`;
    without it that run has no line in the third panel); `title` replaces the default.

    **Returns:** the matplotlib figure (the depth axis positive down; a run that stopped
    early, status other than `success`, says so in the legend).
    """
    plt = _plt()

    items = _items(runs, "SternPlaneStep, PitchZigzag or Simulation6")
    fig, (ax_z, ax_t, ax_s) = plt.subplots(3, 1, figsize=(7.2, 7.6), sharex=True, constrained_layout=True)
    any_planes = False
    for i, (label, result, extra) in enumerate(items):
        colour = _DESIGN_COLOURS[i % len(_DESIGN_COLOURS)]
        name = label if label is not None else f"run {i + 1}"
        for j, (ts, depth, pitch, planes, status) in enumerate(_depth_pitch_series(result, extra)):
            text = (name + _stopped(status)) if j == 0 else None
            ax_z.plot(ts, depth, color=colour, lw=1.5, label=text)
            ax_t.plot(ts, np.degrees(pitch), color=colour, lw=1.5, label=text)
            if planes is not None:
                any_planes = True
                ax_s.plot(ts, np.degrees(planes), color=colour, lw=1.5, label=text)
    ax_z.invert_yaxis()
    ax_z.set_ylabel("depth z_D (m, down)")
    ax_t.set_ylabel("pitch theta (deg, nose up +)")
    ax_t.axhline(0.0, color="0.7", lw=0.8)
    ax_s.set_ylabel("stern planes ds (deg, + dives)")
    ax_s.set_xlabel("time since the stern-plane order (s)")
    if not any_planes:
        ax_s.text(0.5, 0.5, "no stern-plane angle given", transform=ax_s.transAxes, ha="center", va="center",
                  color="0.4")
    for a in (ax_z, ax_t, ax_s):
        a.grid(alpha=0.3)
    ax_z.legend(loc="best", fontsize=8)  # one legend: the runs' colours are the same in every panel
    ax_z.set_title(title or "Depth, pitch and stern-plane angle (6-DOF, open loop)", fontsize=10)
    return fig


def plot_vertical_stability_map(smap, critical_speeds=None, *, title: str | None = None):
    """The vertical stability map (docs/sixdof.md, "Figures"): the heave-pitch margin at
    the level trim over speed (x) and stern-plane scale (y: the area scale, or the arm
    scale of a map whose area scales are all one), red unstable, blue stable (a symmetric
    log scale), its zero contour the stability boundary, with the Hopf curve (the
    critical speed of each scale) drawn over it.

    **Arguments:** `smap` a `remus_jax.sixdof.VerticalStabilityMap`
    (`vertical_stability_map`; its speeds and the scales of its y axis strictly
    monotone); `critical_speeds` optionally the (n,) Hopf speeds of its scales
    (`critical_speed_vs_scale(vehicle, smap.area_scales, smap.arm_scales)`: `inf` drawn as
    a triangle at the right edge, stable at every speed, NaN left out); `title` replaces
    the default title.

    **Returns:** the matplotlib figure; cells without a level trim are grey.
    """
    plt = _plt()
    from matplotlib.colors import SymLogNorm
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    U = np.asarray(smap.speeds)
    area, arm = np.asarray(smap.area_scales), np.asarray(smap.arm_scales)
    z = np.asarray(smap.margin)
    monotone = lambda x: x.size > 1 and (np.all(np.diff(x) > 0) or np.all(np.diff(x) < 0))  # noqa: E731
    if not monotone(U):
        raise ParameterError("smap.speeds", "must be strictly monotone (the map's x axis)", U.shape)
    if monotone(area):
        a, k, which, other = area, arm, "area", "arm"
    elif monotone(arm):
        a, k, which, other = arm, area, "arm", "area"
    else:
        raise ParameterError("smap.area_scales", "the map's y axis: the area or the arm scales must be strictly "
                             "monotone (a map over one of them)", area.shape)
    fig, ax = plt.subplots(figsize=(7.6, 6.0), constrained_layout=True)
    cmap = plt.get_cmap("RdBu").with_extremes(bad="0.75")
    finite = z[np.isfinite(z)]
    lim = float(np.max(np.abs(finite))) if finite.size else 1.0
    lim = lim if lim > 0 else 1.0
    norm = SymLogNorm(linthresh=max(1e-3 * lim, 1e-12), vmin=-lim, vmax=lim, base=10)
    mesh = ax.pcolormesh(U, a, np.ma.masked_invalid(z), cmap=cmap, norm=norm, shading="auto", rasterized=True)
    fig.colorbar(mesh, ax=ax, label="heave-pitch margin min(a2, a0, a2 a1 - a0) (1/s; 1/s^3)")
    handles = [Patch(fc=cmap(0.85), label="stable (margin > 0)"), Patch(fc=cmap(0.15), label="unstable (margin < 0)")]
    if finite.size and finite.min() < 0 < finite.max():
        ax.contour(U, a, z, levels=[0.0], colors="k", linewidths=1.5)
        handles.append(Line2D([], [], color="k", lw=1.5, label="stability boundary (margin 0)"))
    if not np.all(np.isfinite(z)):
        handles.append(Patch(fc="0.75", label="no level trim"))
    if critical_speeds is not None:
        c = np.asarray(critical_speeds, dtype=float).reshape(-1)
        if c.shape != a.shape:
            raise ParameterError("critical_speeds", "must have one speed per scale of the map", c.shape)
        ok = np.isfinite(c)
        ax.plot(c[ok], a[ok], "o--", color="tab:orange", mec="k", mew=0.5, ms=5, lw=1.2)
        handles.append(Line2D([], [], color="tab:orange", ls="--", marker="o", mec="k", mew=0.5, ms=5, lw=1.2,
                              label="Hopf speed (critical_speed_vs_scale)"))
        up = np.isposinf(c)
        if np.any(up):
            ax.plot(np.full(int(up.sum()), U.max()), a[up], ">", color="tab:orange", mec="k", ms=7, clip_on=False)
            handles.append(Line2D([], [], ls="none", marker=">", color="tab:orange", mec="k", ms=7,
                                  label="stable at every speed of the Hopf grid"))
    if a.min() <= 1.0 <= a.max():
        ax.axhline(1.0, color="0.2", lw=1.0, ls=":")
        handles.append(Line2D([], [], color="0.2", lw=1.0, ls=":", label=f"nominal stern-plane {which} (scale 1)"))
    ax.set_xlabel("speed U (m/s; thrust -Xu|u| U^2)")
    ax.set_ylabel(f"stern-plane {which} scale (x nominal {'Sfin' if which == 'area' else 'xfin'})")
    held = "" if np.all(k == 1.0) else (f"; {other} scale {k[0]:g}" if np.all(k == k[0])
                                        else f"; {other} scales {k.min():g}-{k.max():g}")
    ax.set_title(title or f"Vertical (heave-pitch) stability at the level trim{held}", fontsize=10)
    ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=2, fontsize=8)
    return fig



def plot_depth_keeping(mc, *, title: str | None = None):
    """The kept runs of a closed-loop Monte Carlo in 3-D currents (`sixdof.montecarlo6(...,
    keep_tracks=K)`; docs/sixdof.md, "Depth control") against time, one panel each: the
    depth error e_z (m, positive below the set depth or the path), the cross-track error
    (m, positive to starboard) and the stern-plane angle (deg).

    **Arguments:** `mc` a `remus_jax.sixdof.MonteCarlo6` with kept tracks; `title` replaces
    the default title.

    **Returns:** the matplotlib figure; each run's legend entry names its current (speed,
    direction towards, angle below the horizontal), a run that stopped early says so.
    """
    tracks = getattr(mc, "tracks", None)
    if tracks is None:
        raise ParameterError("mc", "must be a montecarlo6 result with kept tracks (montecarlo6(..., keep_tracks=K))",
                             type(mc).__name__)
    plt = _plt()
    fig, (ax_z, ax_y, ax_s) = plt.subplots(3, 1, figsize=(7.2, 7.6), sharex=True, constrained_layout=True)
    for i in range(np.shape(tracks.status)[0]):
        colour = _DESIGN_COLOURS[i % len(_DESIGN_COLOURS)]
        label = (f"run {i + 1}: {float(mc.current_speed[i]):.2f} m/s towards "
                 f"{np.degrees(float(mc.current_direction[i])) % 360:.0f} deg, "
                 f"{np.degrees(float(mc.current_vertical[i])):+.1f} deg down" + _stopped(tracks.status[i]))
        ts = np.asarray(tracks.ts[i])
        ax_z.plot(ts, np.asarray(tracks.depth_error[i]), color=colour, lw=1.3, label=label)
        ax_y.plot(ts, np.asarray(tracks.cross_track[i]), color=colour, lw=1.3)
        ax_s.plot(ts, np.degrees(np.asarray(tracks.planes[i])), color=colour, lw=1.3)
    for a, text in ((ax_z, "depth error e_z (m, + below)"), (ax_y, "cross-track error (m, + starboard)"),
                    (ax_s, "stern planes ds (deg, + dives)")):
        a.axhline(0.0, color="0.7", lw=0.8)
        a.set_ylabel(text)
        a.grid(alpha=0.3)
    ax_s.set_xlabel("time (s)")
    ax_z.legend(loc="best", fontsize=7)  # one legend: the runs' colours are the same in every panel
    ax_z.set_title(title or f"Closed-loop depth keeping in 3-D currents: {np.shape(tracks.status)[0]} of "
                   f"{np.shape(mc.status)[0]} runs", fontsize=10)
    return fig
