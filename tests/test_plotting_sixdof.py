"""The vertical stability map (remus_jax.sixdof.vertical_stability_map; docs/sixdof.md,
"Figures") against `vertical_stability` and the independent reference
(tests/sixdof_reference.py: scipy trim, finite-difference Jacobian, numpy Routh-Hurwitz),
its zero contour against the Hopf speeds of `critical_speed_vs_scale`, and the 6-DOF
figures (remus_jax.plotting.sixdof) as a reader sees them: labels with units, a legend
entry for each kind of line, the data drawn being the result's."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax import plotting  # noqa: E402
from remus_jax import sixdof as s6  # noqa: E402

import sixdof_reference as ref  # noqa: E402

# One grid for every map here (one compiled program): 8 speeds, 5 pairs of scales. The
# neutral vehicle's Hopf speeds of these scales: NaN (0.5: unstable throughout), 0.587
# (nominal), 1.848, inf (1.625: stable up to 3 m/s), and the nominal area with a longer arm
# (docs/sixdof.md, "Figures").
SPEEDS = np.linspace(0.2, 3.0, 8)
AREAS = np.array([0.5, 1.0, 1.5, 1.625, 1.0])
ARMS = np.array([1.0, 1.0, 1.0, 1.0, 1.3])
# The map and vertical_stability are the same trim and AD Jacobian (Newton to 1e-12 or
# better): agreement to rounding, with margin for another CPU. The reference's
# finite-difference Jacobian is good to 1e-8 of its largest entry (its docstring); the
# Routh-Hurwitz terms are products of up to three entries, 1e-6 relative as
# tests/test_sixdof_stability.py uses.
SAME_TOL = 1e-9
REF_RTOL = 1e-6


@pytest.fixture(scope="module")
def neutral():
    return rj.preset("cfd", dof=6, neutral=True)


@pytest.fixture(scope="module")
def v6():
    return rj.preset("cfd", dof=6)


@pytest.fixture(scope="module")
def smap(neutral):
    return s6.vertical_stability_map(neutral, SPEEDS, AREAS, ARMS)


@pytest.fixture(scope="module")
def smap6(v6):
    return s6.vertical_stability_map(v6, SPEEDS, AREAS, ARMS)


@pytest.fixture(scope="module")
def hopf(neutral):
    return s6.critical_speed_vs_scale(neutral, AREAS, ARMS)


def legend_texts(legend):
    return [t.get_text() for t in legend.get_texts()]


def test_the_map_is_vertical_stability_cell_by_cell(smap, neutral):
    assert smap.margin.shape == smap.status.shape == (AREAS.size, SPEEDS.size)
    assert np.all(smap.status == rj.Status.success)
    for i, j in ((1, 3), (2, 0), (4, 6), (3, 7)):
        v = s6.scale_planes(neutral, AREAS[i], ARMS[i])
        st = s6.vertical_stability(v, SPEEDS[j])
        np.testing.assert_allclose(smap.margin[i, j], float(st.margin), rtol=SAME_TOL,
                                   atol=SAME_TOL * np.abs(smap.margin[i]).max())
        assert bool(smap.stable[i, j]) is bool(st.stable)
    d = smap.to_dict()
    assert d["status"][0][0] == "success" and len(d["margin"]) == AREAS.size and len(d["stable"][0]) == SPEEDS.size


def test_the_map_with_the_speed_held_is_vertical_stability_with_it(neutral):
    m = s6.vertical_stability_map(neutral, SPEEDS[2:4], AREAS[1:3], hold_speed=True)
    for i, j in ((0, 0), (1, 1)):
        st = s6.vertical_stability(s6.scale_planes(neutral, AREAS[1 + i], 1.0), SPEEDS[2 + j], hold_speed=True)
        np.testing.assert_allclose(m.margin[i, j], float(st.margin), rtol=SAME_TOL)
    assert m.status.shape == (2, 2) and np.all(m.status == rj.Status.success)


def test_the_map_against_the_reference(smap):
    p = ref.params("cfd", neutral=True)
    for i, j in ((1, 1), (2, 4), (4, 2)):
        q = ref.scale_stern_planes(p, AREAS[i], ARMS[i])
        r = ref.routh_hurwitz(ref.vertical_modes(q, SPEEDS[j])["block"])["margin"]
        np.testing.assert_allclose(smap.margin[i, j], r, rtol=REF_RTOL, atol=REF_RTOL * abs(r))


def test_the_zero_contour_is_the_hopf_curve(smap, hopf):
    assert np.isnan(hopf[0]) and np.isposinf(hopf[3])
    assert np.all(np.isfinite(hopf[[1, 2, 4]]))
    assert (round(hopf[1], 3), round(hopf[2], 3)) == (0.587, 1.848)  # docs/sixdof.md, "Figures"
    for i, U in enumerate(hopf):
        m = smap.margin[i]
        if np.isposinf(U):  # stable at every speed of the Hopf grid (0.1 to 3 m/s)
            assert np.all(m > 0)
        elif np.isnan(U):  # unstable throughout
            assert np.all(m < 0)
        else:
            # The margin is positive below the Hopf speed, and flips sign between the grid
            # points that bracket it.
            j = int(np.searchsorted(SPEEDS, U)) - 1
            assert 0 <= j < SPEEDS.size - 1
            assert np.all(m[: j + 1] > 0) and m[j + 1] < 0, (i, U, m)
    # Larger or longer-armed planes raise the Hopf speed (docs/sixdof.md).
    assert hopf[2] > hopf[1] and hopf[4] > hopf[1]


def test_no_level_trim_is_a_status_and_nan(smap6, v6):
    # B = 306 N: the trim branch folds below about 0.89 m/s (docs/sixdof.md, "Trim").
    m = smap6
    assert m.status[1, 0] == rj.Status.not_converged and np.isnan(m.margin[1, 0]) and not m.stable[1, 0]
    assert m.status[1, 3] == rj.Status.success
    np.testing.assert_allclose(m.margin[1, 3], float(s6.vertical_stability(v6, SPEEDS[3]).margin), rtol=SAME_TOL)


@pytest.mark.parametrize("kwargs, field", [
    (dict(speeds=[0.0, 1.0]), "speeds"),
    (dict(speeds=[[1.0, 2.0]]), "speeds"),
    (dict(area_scales=[-1.0]), "area_scales"),
    (dict(arm_scales=[1.0, 1.0]), "arm_scales"),
    (dict(arm_scales=[0.0]), "arm_scales"),
    (dict(hold_speed="yes"), "hold_speed"),
])
def test_the_map_refuses_bad_input(neutral, kwargs, field):
    args = dict(speeds=[1.0, 2.0], area_scales=[1.0]) | kwargs
    with pytest.raises(rj.ParameterError) as e:
        s6.vertical_stability_map(neutral, **args)
    assert e.value.field == field


def test_the_map_refuses_a_3dof_vehicle():
    with pytest.raises(rj.ParameterError) as e:
        s6.vertical_stability_map(rj.preset("cfd"), [1.0], [1.0])
    assert e.value.field == "vehicle.vertical"


def rows(smap, index):
    """The map's rows `index` (its scales' pairs), as a map of its own."""
    return s6.VerticalStabilityMap(speeds=smap.speeds, area_scales=smap.area_scales[index],
                                   arm_scales=smap.arm_scales[index], margin=smap.margin[index],
                                   status=smap.status[index])


def test_map_figure_draws_the_boundary_and_the_hopf_curve(smap, hopf):
    area = slice(0, 4)  # the area scales, the arm nominal
    fig = plotting.plot_vertical_stability_map(rows(smap, area), hopf[area])
    ax = fig.axes[0]
    assert "(m/s" in ax.get_xlabel() and "area scale" in ax.get_ylabel() and ax.get_title()
    texts = legend_texts(ax.get_legend())
    assert {"stability boundary (margin 0)", "Hopf speed (critical_speed_vs_scale)",
            "stable at every speed of the Hopf grid", "nominal stern-plane area (scale 1)"} <= set(texts)
    assert "no level trim" not in texts  # every cell has a trim
    ok = np.isfinite(hopf[area])
    curve = [ln for ln in ax.lines if ln.get_linestyle() == "--"]
    assert len(curve) == 1
    np.testing.assert_allclose(curve[0].get_xydata(), np.stack([hopf[area][ok], AREAS[area][ok]], axis=1))
    assert "margin" in fig.axes[1].get_ylabel()  # the colour bar
    plt.close(fig)
    with pytest.raises(rj.ParameterError) as e:
        plotting.plot_vertical_stability_map(rows(smap, area), hopf[:2])
    assert e.value.field == "critical_speeds"
    # The nominal area with the arm scaled: a map over the arm scale.
    fig = plotting.plot_vertical_stability_map(rows(smap, [1, 4]), hopf[[1, 4]])
    assert "arm scale" in fig.axes[0].get_ylabel()
    plt.close(fig)
    # Scale pairs that are neither an area nor an arm axis are refused.
    with pytest.raises(rj.ParameterError) as e:
        plotting.plot_vertical_stability_map(smap)
    assert e.value.field == "smap.area_scales"


def test_map_figure_shows_cells_without_a_trim(smap6):
    fig = plotting.plot_vertical_stability_map(rows(smap6, slice(0, 4)), title="B = 306 N")
    texts = legend_texts(fig.axes[0].get_legend())
    assert "no level trim" in texts and not any("Hopf" in t for t in texts)
    assert fig.axes[0].get_title() == "B = 306 N"
    plt.close(fig)


@pytest.fixture(scope="module")
def turns(neutral):
    """Two 13.6-deg turns from the trim, one heading north and one east: one saved batch,
    and the trim's stern-plane angle (held)."""
    tr = s6.trim(neutral, 1.5)
    y0 = np.stack([np.asarray(tr.state)] * 2)
    y0[1, 11] = np.pi / 2
    ds = float(tr.stern_plane)
    return s6.simulate6(neutral, 8.0, y0, rudder=float(np.deg2rad(13.6)), planes=ds,
                        ts=np.linspace(0.0, 8.0, 41)), ds


def test_track3d_draws_depth_downward_with_projections(turns):
    sim, _ = turns
    fig = plotting.plot_track3d({"13.6 deg": sim})
    ax3, plan, side = fig.axes
    lo, hi = ax3.get_zlim()
    assert lo > hi  # depth increases downward
    assert "(m" in ax3.get_xlabel() and "(m" in ax3.get_ylabel() and "depth" in ax3.get_zlabel()
    assert "east" in plan.get_xlabel() and "north" in plan.get_ylabel()
    assert side.yaxis_inverted() and "depth" in side.get_ylabel()
    # The plan view is (y_E, x_N) of each trajectory of the batch.
    ys = np.asarray(sim.ys)
    tracks = [ln for ln in plan.lines if len(ln.get_xdata()) == ys.shape[1]]
    assert len(tracks) == 2
    np.testing.assert_allclose(tracks[0].get_xydata(), ys[0][:, [7, 6]])
    texts = legend_texts(fig.legends[0])
    assert texts == ["13.6 deg (2 trajectories)", "start"]
    assert fig._suptitle.get_text()
    plt.close(fig)
    flat = plotting.plot_track3d([("a", sim[0]), ("b", sim[1])], projections=False)
    assert len(flat.axes) == 1 and legend_texts(flat.legends[0]) == ["a", "b", "start"]
    plt.close(flat)


def test_track3d_needs_saved_states(neutral):
    run = s6.simulate6(neutral, 0.5)
    with pytest.raises(rj.ParameterError):
        plotting.plot_track3d(run)


def test_depth_pitch_history_of_a_step_and_a_simulation(neutral, turns):
    sim, ds = turns
    step = s6.stern_plane_step(neutral, duration=2.0, ts=np.linspace(0.0, 2.0, 21))
    fig = plotting.plot_depth_pitch([("step -5 deg", step), ("turn", sim[0], ds)])
    ax_z, ax_t, ax_s = fig.axes
    assert ax_z.yaxis_inverted() and "(m" in ax_z.get_ylabel()
    assert "(deg" in ax_t.get_ylabel() and "(deg" in ax_s.get_ylabel() and "(s)" in ax_s.get_xlabel()
    assert legend_texts(ax_z.get_legend()) == ["step -5 deg", "turn"]  # the colours of every panel
    np.testing.assert_allclose(ax_t.lines[0].get_ydata(), np.degrees(step.pitch))
    np.testing.assert_allclose(ax_z.lines[1].get_ydata(), np.asarray(sim.ys)[0, :, 8])
    np.testing.assert_allclose(ax_s.lines[0].get_ydata(), np.degrees(float(step.stern_plane)))
    assert ax_z.get_title()
    plt.close(fig)
    # A run without a plane angle has no line in the third panel, and the panel says so.
    fig = plotting.plot_depth_pitch(sim[1])
    assert len(fig.axes[2].lines) == 0 and "no stern-plane angle" in fig.axes[2].texts[0].get_text()
    assert legend_texts(fig.axes[0].get_legend()) == ["run 1"]
    plt.close(fig)
