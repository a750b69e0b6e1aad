"""Figures as a reader sees them: every mark drawn has a legend entry that looks like it,
and nothing in a legend is missing from the plot."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax import plotting  # noqa: E402


U0 = 1.5


@pytest.fixture(scope="module")
def T(cfd):
    return rj.thrust_for_speed(cfd, U0)


@pytest.fixture(scope="module")
def sheet(cfd, T):
    return rj.stable_manifold(cfd, T, np.array(rj.tables.DEFAULT_BOX) * U0, seeds=7, n_s=10)


@pytest.fixture(scope="module")
def trajectories(cfd, T, portrait):
    # What `remus-jax portrait --t1 60 --trajectories 8` draws (tests/test_cli.py): one compiled solve.
    return np.asarray(rj.simulate(cfd, T, portrait.initial[:8], np.linspace(0.0, 60.0, 400)).ys)


def is_at(line, x, y):
    xy = line.get_xydata()
    return len(xy) == 1 and np.allclose(xy[0], [x, y], atol=1e-9)


def legend_entries(legend):
    return dict(zip((t.get_text() for t in legend.get_texts()), legend.legend_handles))


def test_portrait_legend_lists_what_is_drawn(portrait, trajectories, sheet):
    assert portrait.basin_fractions["x0"] == 0.0  # no state goes to x0 ...
    fig = plotting.plot_portrait(portrait, trajectories=trajectories, manifold=sheet)
    entries = legend_entries(fig.legends[0])
    assert not any("-> x0" in t for t in entries)  # ... so the legend does not offer it
    assert any("-> port turn" in t for t in entries) and any("-> starboard turn" in t for t in entries)
    # Ws is drawn as dots, in the v-r panel only, and its entry is a dot of its colour.
    ws = [t for t in entries if "Ws" in t]
    assert len(ws) == 1
    drawn = [ln for ax in fig.axes for ln in ax.lines if len(ln.get_xdata()) == len(sheet)]
    assert len(drawn) == 1 and drawn[0].axes is fig.axes[2]
    assert entries[ws[0]].get_marker() == drawn[0].get_marker() == "."
    assert entries[ws[0]].get_linestyle() == drawn[0].get_linestyle() == "None"
    assert to_rgba(entries[ws[0]].get_color()) == to_rgba(drawn[0].get_color())
    # The equilibria: filled when stable, open (the saddle x0), each kind in the legend.
    assert entries["equilibrium: stable focus"].get_markerfacecolor() == "k"
    assert entries["equilibrium: saddle (unstable)"].get_markerfacecolor() == "w"
    x0 = [ln for ln in fig.axes[0].lines if is_at(ln, U0, 0.0)]
    assert len(x0) == 1 and x0[0].get_markerfacecolor() == "w"
    # Each drawn trajectory starts at a ring.
    starts = [ln for ln in fig.axes[0].lines if ln.get_marker() == "o" and ln.get_markersize() < 5]
    np.testing.assert_allclose([ln.get_xydata()[0] for ln in starts], trajectories[:, 0, :2])
    plt.close(fig)


def test_3d_portrait_draws_ws_as_a_surface_with_a_legend(portrait, trajectories, sheet):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plotting.plot_portrait_3d(portrait, trajectories=trajectories, manifold=sheet)
    ax = fig.axes[0]
    fig.canvas.draw()  # a 3-D collection has its polygons once projected
    surfaces = [c for c in ax.collections if isinstance(c, Poly3DCollection)]
    assert len(surfaces) == 1 and len(surfaces[0].get_paths()) > len(sheet)  # triangles over the points
    entries = legend_entries(ax.get_legend())
    assert "stable manifold Ws of x0 (surface)" in entries and "equilibrium: saddle (unstable)" in entries
    assert any("-> port turn" in t for t in entries)
    plt.close(fig)


def test_current_figure_starts_markers_and_a_full_path_panel(cfd, T):
    cur = rj.Current(speed=0.5, direction=0.0)
    ts = np.linspace(0.0, 60.0, 1500)  # the times of `remus-jax portrait --t1 60 --current-speed 0.5`'s figure
    y0 = np.concatenate([rj.sample_box(6, U0, seed=3), np.zeros((6, 3))], axis=1)  # as fig12_eq17_eq18
    ys = np.asarray(rj.simulate(cfd, T, y0, ts, current=cur).ys)
    fig = plotting.plot_current(ts, ys, cur, rj.find_equilibria(cfd, T))
    left, right = fig.axes[:2]
    rings = [ln for ln in left.lines if ln.get_marker() == "o" and ln.get_markerfacecolor() == "w"
             and ln.get_markeredgecolor() != "k"]
    assert len(rings) == 6  # one start per trajectory
    x0 = [ln for ln in left.lines if is_at(ln, U0, 0.0)]
    assert len(x0) == 1 and x0[0].get_markerfacecolor() == "w"  # the saddle is open, unlike the stable foci
    # Each panel is as large as its data: to scale, the data span at least 90 % of both
    # axes' ranges (no axis padded to keep the aspect), and no legend lies over the data.
    fig.canvas.draw()
    spans = {left: (np.ptp(left.dataLim.get_points(), axis=0)),  # trajectories, equilibria, limit cycles
             right: (np.ptp(ys[:, :, 3]), np.ptp(ys[:, :, 4]))}  # the paths
    for ax, (wx, wy) in spans.items():
        assert ax.get_aspect() == 1.0
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert wx >= 0.9 * (x1 - x0) and wy >= 0.9 * (y1 - y0)
    assert not _overlaps(left.get_legend(), left) and right.get_legend() is None
    plt.close(fig)


def _overlaps(legend, ax) -> bool:
    """Whether the legend's box overlaps the axes' data area (in display units)."""
    a, b = legend.get_window_extent(), ax.get_window_extent()
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_bifurcation_diagram_draws_its_branches_as_lines_through_the_pitchfork(cfd, T):
    d = rj.bifurcation_diagram(cfd, T, "arm", (0.5, 3.0))
    fig = plotting.plot_bifurcation(d)
    entries = legend_entries(fig.axes[0].get_legend())
    assert entries["stable equilibrium"].get_linestyle() == "-" and entries["unstable equilibrium"].get_linestyle() == "-"
    for ax in fig.axes:  # every branch point drawn, in the right colour, and the critical scale marked
        drawn = [ln for ln in ax.lines if len(set(ln.get_xdata())) > 1]
        assert sum(len(ln.get_xdata()) for ln in drawn) >= sum(len(b) for b in d.branches)
        assert {to_rgba(ln.get_color()) for ln in drawn} == {to_rgba("tab:blue"), to_rgba("tab:red")}
        xs = {round(float(ln.get_xdata()[0]), 6) for ln in ax.lines if len(set(ln.get_xdata())) == 1}
        assert {1.0, round(d.critical, 6)} <= xs  # the nominal rudder and the critical scale marked
    assert entries["nominal rudder (factor 1)"].get_linestyle() == "--"
    assert entries[f"critical scale {d.critical:.4f} (G J - H I = 0)"].get_linestyle() == ":"
    with pytest.raises(TypeError, match="BifurcationDiagram"):
        plotting.plot_bifurcation(rj.critical_scale(cfd, "arm"))
    plt.close(fig)


def test_spiral_curves_legend_names_each_design_loop_and_mark(cfd, T):
    curves = [("nominal", rj.spiral_curve(cfd, T)), ("arm x2.2", rj.spiral_curve(rj.scale_rudder(cfd, arm_scale=2.2), T))]
    fig = plotting.plot_spiral_curves(curves)
    ax = fig.axes[0]
    entries = legend_entries(ax.get_legend())
    assert {"nominal: loop 10.81 deg", "arm x2.2: single-valued", "stable steady turn",
            "unstable steady turn (saddle)", "fold (saddle-node)", "hysteresis loop: two stable turns"} <= set(entries)
    assert entries["unstable steady turn (saddle)"].get_linestyle() == "--"
    folds = [ln for ln in ax.lines if ln.get_marker() == "x"]
    assert sorted(float(ln.get_xdata()[0]) for ln in folds) == pytest.approx(
        [f.rudder_deg for f in curves[0][1].folds], abs=1e-12)
    assert len(ax.patches) == 1  # one loop shaded: the nominal curve's
    plt.close(fig)


@pytest.mark.parametrize("solver, step", [("KKTNewton", "projection of the start onto the constraint"),
                                          ("AugmentedLagrangian", "one point per outer iteration")])
def test_stability_map_legend_and_path(cfd, solver, step):
    a = np.linspace(0.5, 3.0, 12)
    grid = rj.stability_map(cfd, a, a)
    best = rj.optimise_rudder(cfd, 0.05, solver=getattr(rj, solver)())
    fig = plotting.plot_stability_map(a, a, grid, margin=0.05, result=best)
    ax = fig.axes[0]
    assert "$" in fig.axes[1].get_ylabel()  # the colour bar's label is mathtext
    entries = legend_entries(ax.get_legend())
    assert entries["required margin 0.05"].get_linestyle() == "--"
    assert any(step in t for t in entries)
    # The path drawn is the optimiser's distinct points, ending at the design.
    path = np.asarray(best.path)[: int(best.iterations) + 1]
    distinct = path[np.r_[True, np.any(np.diff(path, axis=0) != 0, axis=1)]]
    drawn = [ln for ln in ax.lines if ln.get_color() == "tab:orange" and ln.get_linestyle() == "-"]
    assert len(drawn) == 1 and len(drawn[0].get_xdata()) == len(distinct) >= 3
    np.testing.assert_allclose(drawn[0].get_xydata()[-1], [float(best.area_scale), float(best.arm_scale)])
    fig.canvas.draw()
    assert not _overlaps(ax.get_legend(), ax)  # the legend hides none of the map
    plt.close(fig)


@pytest.fixture(scope="module")
def runs(cfd, T):
    # The settings of tests/test_montecarlo.py's runs (8 samples, 31 save times, 8 tracks;
    # 11 profile times for the stable rudder): their compiled solvers serve these too.
    kw = dict(speed=rj.Rayleigh(0.5), direction=rj.Uniform(0, 360), horizon=30.0, seed=0, n_times=31, keep_tracks=8)
    return {"nominal": rj.run_montecarlo(cfd, T, 8, **kw),
            "arm x2.2": rj.run_montecarlo(rj.scale_rudder(cfd, arm_scale=2.2), T, 8, n_profile=11, **kw)}


def test_track_fans_colour_by_current_direction_on_one_scale(runs):
    fig = plotting.plot_track_fans(runs)
    panels = fig.axes[: len(runs)]
    assert len({ax.get_xlim() for ax in panels}) == 1 and len({ax.get_ylim() for ax in panels}) == 1
    cmap, (name, r) = plt.get_cmap("twilight_shifted"), next(iter(runs.items()))
    tracks = [ln for ln in panels[0].lines if len(ln.get_xdata()) == r.tracks.shape[1]]
    expected = [cmap((np.degrees(d) % 360.0) / 360.0) for d in r.current_direction[: len(r.tracks)]]
    np.testing.assert_allclose([to_rgba(ln.get_color())[:3] for ln in tracks], [c[:3] for c in expected])
    assert "current flows towards" in fig.axes[-1].get_ylabel()
    assert plotting.NO_CONTROL in fig._suptitle.get_text()
    plt.close(fig)


def test_histograms_are_step_outlines_on_common_bins(runs):
    fig = plotting.plot_montecarlo_histograms(runs)
    for ax in fig.axes:
        outlines = ax.patches
        assert len(outlines) == len(runs) and not any(p.get_fill() for p in outlines)
        edges = [np.unique(np.round(p.get_xy()[:, 0], 9)) for p in outlines]
        assert all(np.array_equal(edges[0], e) for e in edges)
    assert plotting.NO_CONTROL in fig._suptitle.get_text()
    plt.close(fig)


def test_deviation_panels_one_per_design_on_one_scale(runs):
    fig = plotting.plot_deviation_profile(runs)
    assert len(fig.axes) == len(runs) and len({ax.get_ylim() for ax in fig.axes}) == 1
    assert [ax.get_title() for ax in fig.axes] == list(runs)
    assert plotting.NO_CONTROL in fig._suptitle.get_text()
    plt.close(fig)
