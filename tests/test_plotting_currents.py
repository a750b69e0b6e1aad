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
