"""`remus_jax.plotting.plot_current_field` (docs/currents.md, "Example fields") as a reader
sees it: the arrows are the current's velocity at their nodes (east right, north up), the
colour is the speed on a colour bar in m/s, every kind of mark has a legend entry, land
is grey and named, the panels are the times asked for, and bad input is refused."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.collections import LineCollection, QuadMesh  # noqa: E402
from matplotlib.quiver import Quiver  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax import _flows_io as fio  # noqa: E402
from remus_jax import currents as C  # noqa: E402
from remus_jax import plotting  # noqa: E402


@pytest.fixture(scope="module")
def vortex_grid():
    return C.GriddedCurrent.from_dataset(fio.example_dataset("vortex", nodes=11, extent=2000.0))


def legend_texts(fig):
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def test_the_arrows_and_colours_are_the_field(vortex_grid):
    fig = plotting.plot_current_field(vortex_grid, nodes=5)
    ax = fig.axes[0]
    q = next(c for c in ax.collections if isinstance(c, Quiver))
    e, n = q.X, q.Y  # east on the horizontal axis, north up
    np.testing.assert_allclose(np.unique(e), np.linspace(-1000, 1000, 5))
    want = np.asarray(vortex_grid.earth_velocity(0.0, np.stack([n, e], -1)))
    np.testing.assert_allclose(q.U, want[:, 1], rtol=1e-12)  # east component
    np.testing.assert_allclose(q.V, want[:, 0], rtol=1e-12)  # north component
    mesh = next(c for c in ax.collections if isinstance(c, QuadMesh))
    fine = np.linspace(-1000, 1000, 21)
    pos = np.stack(np.meshgrid(fine, fine, indexing="ij"), -1)
    speed = np.hypot(*np.moveaxis(np.asarray(vortex_grid.earth_velocity(0.0, pos)), -1, 0))
    np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(21, 21), speed, rtol=1e-12)
    bar = fig.axes[-1]
    assert bar.get_ylabel() == "speed (m/s)"
    assert ax.get_xlabel().startswith("east") and ax.get_ylabel().startswith("north") and "(m)" in ax.get_xlabel()
    assert ax.get_title() == "steady"
    assert "gridded current, 11 x 11 nodes" in fig._suptitle.get_text()
    assert any(t.startswith("water velocity (arrows to scale: key 0.2 m/s)") for t in legend_texts(fig))
    assert not any("land" in t for t in legend_texts(fig))  # no land here: no entry for it
    plt.close(fig)


def test_times_make_panels_and_land_and_tracks_are_named(vortex_grid):
    import equinox as eqx

    dry = np.zeros((11, 11), bool)
    dry[8:, 8:] = True
    land = eqx.tree_at(lambda g: g.dry, vortex_grid, np.asarray(dry), is_leaf=lambda x: x is None)
    track = np.array([[0.0, 0.0], [200.0, 100.0], [400.0, 300.0]])
    fig = plotting.plot_current_field(land, nodes=6, style="streamlines", tracks={"a drifter": track},
                                      title="Streamlines")
    ax = fig.axes[0]
    assert any(isinstance(c, LineCollection) for c in ax.collections)
    texts = legend_texts(fig)
    assert "no velocity: land or outside the grid" in texts and "a drifter (ring: start)" in texts
    assert any(t.startswith("streamline of the water velocity") for t in texts)
    drawn = [ln for ln in ax.lines if len(ln.get_xdata()) == 3]
    np.testing.assert_allclose(drawn[0].get_xdata(), track[:, 1])  # east right
    np.testing.assert_allclose(drawn[0].get_ydata(), track[:, 0])
    assert fig._suptitle.get_text() == "Streamlines"
    plt.close(fig)
    tide = fio.example_current("tidal")
    fig = plotting.plot_current_field(tide, [0.0, 10800.0], extent=((-500, 500), (-800, 800)), nodes=3)
    panels = [a for a in fig.axes if a.get_title()]
    assert [a.get_title() for a in panels] == ["t = 0 s", "t = 10800 s (3 h)"]
    assert panels[0].get_xlim() == (-800.0, 800.0) and panels[0].get_ylim() == (-500.0, 500.0)
    assert "tide: M2 0.3 m/s" in fig._suptitle.get_text()
    plt.close(fig)


def test_bad_input_is_refused():
    with pytest.raises(rj.ParameterError) as err:
        plotting.plot_current_field(fio.example_current("vortex"))
    assert err.value.field == "extent"
    with pytest.raises(rj.ParameterError) as err:
        plotting.plot_current_field(fio.example_current("vortex"), extent=((0, 1), (1, 0)))
    assert err.value.field == "extent"
    with pytest.raises(rj.ParameterError) as err:
        plotting.plot_current_field(fio.example_current("vortex"), extent=((0, 1), (0, 1)), style="contour")
    assert err.value.field == "style"
    with pytest.raises(rj.ParameterError) as err:
        plotting.plot_current_field(fio.example_current("vortex"), extent=((0, 1), (0, 1)), tracks={"x": [1.0, 2.0]})
    assert err.value.field == "tracks"


def _luminance(colour) -> float:
    from matplotlib.colors import to_rgb

    r, g, b = to_rgb(colour)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def test_every_track_shows_in_the_legend_the_white_one_by_a_dark_edge(vortex_grid):
    # Six tracks use every colour of the palette, white among them: on the legend's white
    # ground each entry's ring must have a dark edge, and a white line a dark outline.
    from matplotlib.lines import Line2D
    from matplotlib.patheffects import Stroke

    from remus_jax.plotting.currents import _TRACK_COLOURS

    tracks = {f"track {i}": np.array([[0.0, 100.0 * i], [300.0, 100.0 * i + 50.0]]) for i in range(6)}
    fig = plotting.plot_current_field(vortex_grid, nodes=6, tracks=tracks)
    handles = {h.get_label(): h for leg in fig.legends for h in leg.legend_handles if isinstance(h, Line2D)}
    assert "w" in _TRACK_COLOURS  # (else this test shows nothing)
    for i, colour in enumerate(_TRACK_COLOURS):
        h = handles[f"track {i} (ring: start)"]
        assert _luminance(h.get_markeredgecolor()) < 0.9, (colour, h.get_markeredgecolor())
        if _luminance(h.get_color()) > 0.9:  # a white line: drawn over a dark stroke
            strokes = [e for e in h.get_path_effects() if isinstance(e, Stroke)]
            assert strokes and _luminance(strokes[0]._gc["foreground"]) < 0.5, h.get_path_effects()
    white = [ln for ln in fig.axes[0].lines if ln.get_marker() == "o" and ln.get_markerfacecolor() in ("w", (1, 1, 1, 1))]
    assert len(white) == 1 and _luminance(white[0].get_markeredgecolor()) < 0.5  # the ring on the field too
    plt.close(fig)


def test_a_figure_of_several_times_has_one_quiver_key_above_the_first_panel():
    # The key measures the first panel's arrows and sits in that panel (a key is placed in
    # its arrows' axes: the last panel's put it over that panel's title).
    from matplotlib.quiver import QuiverKey

    tide = fio.example_current("tidal")
    fig = plotting.plot_current_field(tide, [0.0, 3600.0, 7200.0, 10800.0], extent=((-500, 500), (-800, 800)),
                                      nodes=3)
    fig.canvas.draw()
    keys = [a for ax in fig.axes for a in ax.get_children() if isinstance(a, QuiverKey)]
    keys += [a for a in fig.get_children() if isinstance(a, QuiverKey)]
    assert len(keys) == 1
    panels = [a for a in fig.axes if a.get_title()]
    assert keys[0].Q.axes is panels[0] and keys[0].U == 0.2
    # Drawn inside the first panel's columns, left of the second panel.
    x_key = panels[0].transAxes.transform((keys[0].X, keys[0].Y))[0]
    assert panels[0].get_window_extent().x0 <= x_key < panels[1].get_window_extent().x0
    plt.close(fig)


def test_tracks_do_not_turn_the_arrows_into_streamlines(vortex_grid):
    # A track's style once overwrote the `style` argument: the panels after the first drew
    # streamlines, and the legend named streamlines under arrows (outside tester of issue
    # 24, finding 8). Every panel has its arrows, the legend the arrows' entry, one key.
    from matplotlib.quiver import QuiverKey

    track = np.array([[0.0, 0.0], [200.0, 100.0], [400.0, 300.0]])
    tide = fio.example_current("tidal")
    fig = plotting.plot_current_field(tide, [0.0, 3600.0, 7200.0], extent=((-500, 500), (-800, 800)), nodes=3,
                                      tracks={"a run": track})
    panels = [a for a in fig.axes if a.get_title()]
    assert len(panels) == 3
    for ax in panels:
        assert sum(isinstance(c, Quiver) for c in ax.collections) == 1
        assert not any(isinstance(c, LineCollection) for c in ax.collections)
    texts = legend_texts(fig)
    assert any(t.startswith("water velocity (arrows to scale") for t in texts)
    assert not any(t.startswith("streamline") for t in texts) and "a run (ring: start)" in texts
    assert len([a for ax in fig.axes for a in ax.get_children() if isinstance(a, QuiverKey)]) == 1
    plt.close(fig)
