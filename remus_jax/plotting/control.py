"""Under control: closed-loop Monte Carlo tracks and profiles, and the co-design of the
rudder and the gains (its cost history and the tracks before and after)."""

from __future__ import annotations

import numpy as np

from ._common import _plt, draw_tracks, uniform_current_drawn

# --- Monte Carlo under control --------------------------------------------------------------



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
    scale, each track coloured by the direction its current flows towards (all one colour,
    without a colour bar, where no sample had a uniform current: a field alone). The cross-track
    axis is stretched (the tracks run hundreds of metres along a corridor metres wide):
    `plot_track_fans` keeps the aspect ratio, which suits the open loop's circles.

    `results` maps a name to a `remus_jax.results.MonteCarloResult` run with `keep_tracks` and a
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
    by_direction = uniform_current_drawn(results)
    r0 = next(iter(results.values()))
    for ax, (name, r) in zip(axes[:, 0], results.items()):
        draw_tracks(ax, r, by_direction, cmap, norm, lw=0.7, alpha=0.85)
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
    if by_direction:
        cb = fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes[:, 0].tolist(), shrink=0.9,
                          label="current flows towards (deg; 0 = +x, 90 = +y)")
        cb.set_ticks([0, 90, 180, 270, 360])
    fig.suptitle(title or f"Tracks over {r0.horizon:g} s in sampled currents under control", fontsize=11)
    fig.supxlabel(f"Controller: {controller_label(r0.controller)}. The cross-track axis is stretched.", fontsize=8)
    return fig


#: The text of a design's panels where no sample succeeded (nothing to take statistics over).
NO_SUCCESS = "no sample of {n} succeeded:\nno statistics to draw"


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
        if np.any(ok):
            top.fill_between(t, q["0.05"], q["0.95"], color=c, alpha=0.25, lw=0)
            top.plot(t, q["0.5"], color=c, lw=2)
            top.plot(t, np.max(np.abs(r.profile_xy[ok, :, 1]), axis=0), color=c, lw=1, ls=":")
            rud = r.rudder_profile((0.05, 0.5, 0.95))
            bottom.fill_between(t, rud["quantiles"]["0.05"], rud["quantiles"]["0.95"], color=c, alpha=0.25, lw=0)
            bottom.plot(t, rud["quantiles"]["0.5"], color=c, lw=2)
            bottom.plot(t, rud["max"], color=c, lw=1, ls=":")
        else:  # no statistics over no sample: say so in both panels
            for ax in (top, bottom):
                ax.text(0.5, 0.5, NO_SUCCESS.format(n=len(r.status)), transform=ax.transAxes, ha="center",
                        va="center", fontsize=9)
        top.axhline(r.corridor, color="k", ls="--", lw=1)
        top.set_title(name, fontsize=10)
        top.grid(alpha=0.3)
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


_CODESIGN_COLOURS = {"codesign": "tab:blue", "gains_only": "tab:orange", "passive_stable": "tab:green"}
_CODESIGN_LABELS = {"codesign": "rudder and gains together", "gains_only": "gains alone, nominal rudder",
                    "passive_stable": "gains alone, passive-stable rudder"}


def plot_codesign_history(result, *, title: str | None = None):
    """The closed-loop cost J of every optimiser step of the three runs of a
    `CodesignResult` (log scale), each run's returned iterate marked (docs/codesign.md).

    **Arguments:**

    - `result`: a `remus_jax.results.CodesignResult` (`remus_jax.codesign`).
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

    - `runs`: a dict label -> `remus_jax.results.ClosedLoopResult` (`remus_jax.simulate_closed_loop`,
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
