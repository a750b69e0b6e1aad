"""The 6-DOF linearisation at the trim and the vertical-plane stability
(remus_jax.sixdof, docs/sixdof.md, "Linearisation and vertical stability", "Stern planes:
critical scales") against the independent numpy/scipy calculation
(tests/sixdof_reference.py: finite-difference Jacobians, numpy eigenvalues, brentq):
the Jacobian by AD, the modes and the heave-pitch Routh-Hurwitz terms, the Hopf speed and
how it moves, the critical stern-plane scales, the critical speed against the plane area,
and the eigenvalue gradients in the planes' area and arm."""

import jax.numpy as jnp
import numpy as np
import pytest

import remus_jax as rj
from remus_jax import sixdof as s6
from remus_jax._stability import hurwitz_stable, hurwitz_terms

import sixdof_reference as ref

# The reference's Jacobian is good to 1e-8 of its largest entry (its docstring); the
# bisections and brentq stop at 1e-13 to 1e-14 in a function whose slope is of order 1.
JAC_TOL = 1e-8
ROOT_TOL = 1e-9


@pytest.fixture(scope="module")
def v6():
    return rj.preset("cfd", dof=6)


@pytest.fixture(scope="module")
def neutral():
    return rj.preset("cfd", dof=6, neutral=True)


def _same_eigenvalues(a, b, tol):
    a, b = np.sort_complex(np.asarray(a)), np.sort_complex(np.asarray(b))
    np.testing.assert_allclose(a, b, rtol=0, atol=tol)


def test_modes_at_the_trim_against_the_reference(v6):
    st = s6.vertical_stability(v6)
    r = ref.vertical_modes(ref.params("cfd"))
    J, Jr = np.asarray(st.jacobian), r["J"]
    np.testing.assert_allclose(J, Jr, rtol=0, atol=JAC_TOL * np.abs(Jr).max())
    # jacobian6 at the same trim gives the same matrix (the trim's thrust and angles).
    tr = st.trim
    model = s6.compile_model6(v6, float(tr.thrust))
    np.testing.assert_allclose(np.asarray(s6.jacobian6(model, tr.state, tr.rudder, tr.stern_plane)), J, rtol=1e-12,
                               atol=1e-12)
    scale = JAC_TOL * np.abs(Jr).max() * 10  # eigenvalues of well-separated modes
    _same_eigenvalues(st.vertical_eigenvalues, r["eigenvalues"], scale)
    _same_eigenvalues(st.heave_pitch_eigenvalues, r["block_eigenvalues"], scale)
    _same_eigenvalues(st.eigenvalues, np.linalg.eigvals(Jr), 1e-6)
    a2, a0, hopf = (float(x) for x in st.hurwitz)
    np.testing.assert_allclose([a2, a0, hopf], [r["rh"]["a2"], r["rh"]["a0"], r["rh"]["hopf"]], rtol=1e-6)
    assert bool(st.stable) is r["rh"]["stable"] is False
    d = st.to_dict()
    assert d["stable"] is False and len(d["vertical_eigenvalues"]) == 5 and len(d["eigenvalues"]) == 12
    assert d["trim"]["status"] == "success"
    # The roll block (p, phi) is the undamped (p = 0 at trim: Kp|p| has no slope) righting oscillation.
    roll = np.asarray(st.roll_eigenvalues)
    np.testing.assert_allclose(np.abs(roll.imag), np.abs(np.linalg.eigvals(Jr[np.ix_((3, 9), (3, 9))]).imag),
                               rtol=1e-7)


def test_hurwitz_terms_are_the_cubic_of_numpy():
    rng = np.random.default_rng(3)
    for _ in range(5):
        A = rng.normal(size=(3, 3))
        a2, a0, hopf = (float(x) for x in hurwitz_terms(jnp.asarray(A)))
        c = np.poly(A)  # s^3 + c1 s^2 + c2 s + c3
        np.testing.assert_allclose([a2, a0, hopf], [c[1], c[3], c[1] * c[2] - c[3]], rtol=1e-12, atol=1e-12)
        assert bool(hurwitz_stable(jnp.asarray(A))) == bool(np.all(np.linalg.eigvals(A).real < 0))


def test_hopf_speed_and_how_it_moves(neutral):
    h = s6.hopf_speed(neutral)
    pn = ref.params("cfd", neutral=True)
    np.testing.assert_allclose(h.speed, ref.hopf_speed(pn), rtol=0, atol=ROOT_TOL)
    assert round(h.speed, 6) == 0.587120
    # The implicit-function derivatives against central differences of the Hopf speed of
    # the scaled planes (the same program).
    e = 1e-4
    up, dn = s6.critical_speed_vs_scale(neutral, [1 + e, 1 - e])
    np.testing.assert_allclose(h.d_area, (up - dn) / (2 * e), rtol=1e-5)
    up, dn = s6.critical_speed_vs_scale(neutral, [1.0, 1.0], [1 + e, 1 - e])
    np.testing.assert_allclose(h.d_arm, (up - dn) / (2 * e), rtol=1e-5)
    # zg: the reference's Hopf speed with zg moved.
    z = pn["z_g"]
    rz = [ref.hopf_speed(ref.params("cfd", neutral=True, z_g=z * (1 + s))) for s in (1e-4, -1e-4)]
    np.testing.assert_allclose(h.d_zg, (rz[0] - rz[1]) / (2e-4 * z), rtol=1e-4)
    assert h.d_area > 0 and h.d_arm > 0 and h.d_zg > 0  # docs/sixdof.md: all three raise it
    # Against the reference's critical speed of a larger plane area.
    np.testing.assert_allclose(s6.critical_speed_vs_scale(neutral, [1.2]),
                               ref.critical_speed_vs_scale(pn, [1.2]), rtol=0, atol=ROOT_TOL)


def test_critical_plane_scales_against_the_reference(neutral):
    r = ref.critical_plane_scales(ref.params("cfd", neutral=True))
    area, arm = s6.critical_plane_scale(neutral, "area"), s6.critical_plane_scale(neutral, "arm")
    np.testing.assert_allclose([area, arm], [r["area"], r["arm"]], rtol=0, atol=ROOT_TOL)
    assert (round(area, 6), round(arm, 6)) == (1.464324, 1.354169)
    # Just past the critical area the heave-pitch block is stable, just before it is not.
    assert bool(s6.vertical_stability(s6.scale_planes(neutral, area * (1 + 1e-6), 1.0)).stable)
    assert not bool(s6.vertical_stability(s6.scale_planes(neutral, area * (1 - 1e-6), 1.0)).stable)


def test_eigenvalue_gradients_in_the_planes_against_differences(v6):
    ev, grad = s6.plane_eigenvalue_gradients(v6)
    r = ref.heave_pitch_gradient(ref.params("cfd"))
    top = complex(ev[0])
    np.testing.assert_allclose(top, r["eigenvalue"], rtol=0, atol=1e-7)
    # The reference's Richardson differences are good to about 1e-6 (its docstring).
    np.testing.assert_allclose([complex(grad[0, 0]), complex(grad[0, 1])], [r["d_area"], r["d_arm"]], rtol=0,
                               atol=1e-5)
    # Central differences of the package's own eigenvalues (vertical_stability of the scaled planes).
    h = 1e-4
    for j, (da, dk) in enumerate(((h, 0.0), (0.0, h))):
        hp = [np.asarray(s6.vertical_stability(s6.scale_planes(v6, 1 + s * da, 1 + s * dk)).heave_pitch_eigenvalues)
              for s in (1, -1)]
        np.testing.assert_allclose(np.asarray(grad[:, j]), (hp[0] - hp[1]) / (2 * h), rtol=0, atol=1e-6)


def test_scale_planes_changes_the_vertical_totals_by_the_share(v6):
    v = s6.scale_planes(v6, 1.7, 1.3)
    p = ref.params("cfd", stern_area=1.7, stern_arm=1.3)
    got = [float(getattr(v, k)) for k in ("Zuw", "Zuq", "Muw", "Muq")]
    np.testing.assert_allclose(got, [p["Z_uw"], p["Z_uq"], p["M_uw"], p["M_uq"]], rtol=1e-13)
    # The rudders and their totals untouched.
    assert float(v.Yuv) == float(v6.Yuv) and float(v.rudder.area) == float(v6.rudder.area)
    with pytest.raises(rj.ParameterError) as e:
        s6.scale_planes(v6, -1.0, 1.0)
    assert e.value.field == "area_scale"
    with pytest.raises(rj.ParameterError):
        s6.scale_planes(rj.preset("cfd"), 1.0, 1.0)


def test_hopf_speed_is_none_where_the_trim_branch_folds(v6):
    # B = 306 N: at 0.5 m/s no level trim exists at any deflection (the reference's NoTrim
    # with no plane limit), so the margin has no sign change to find: None, derivatives too.
    with pytest.raises(ref.NoTrim):
        ref.trim(ref.params("cfd"), 0.5, ds_max=None)
    for sens in (True, False):
        h = s6.hopf_speed(v6, sensitivities=sens)
        assert h.speed is None and h.d_area is None and h.d_arm is None and h.d_zg is None


def test_critical_speed_vs_scale_tells_stable_throughout_from_no_answer(neutral, v6):
    # The reference: inf for a scale stable at both ends of the range (8: the Hopf point
    # lies above 3 m/s), NaN for one unstable at both (0.05: below 0.1 m/s).
    pn = ref.params("cfd", neutral=True)
    r = ref.critical_speed_vs_scale(pn, [0.05, 8.0])
    assert np.isnan(r[0]) and r[1] == np.inf
    out = s6.critical_speed_vs_scale(neutral, [0.05, 8.0, 1.0])
    assert np.isnan(out[0]) and out[1] == np.inf
    np.testing.assert_allclose(out[2], ref.hopf_speed(pn), rtol=0, atol=ROOT_TOL)
    # B = 306 N: no level trim at the low speeds (the trim branch folds): no answer, NaN.
    assert np.isnan(s6.critical_speed_vs_scale(v6, [8.0])[0])


def test_the_roll_block_is_undamped_to_first_order(v6):
    # docs/sixdof.md: only Kpp p|p| damps roll, so the linearised roll pair is imaginary
    # (about +-4.935j at 1.5 m/s); the reference's finite-difference Jacobian at its trim.
    p = ref.params("cfd")
    tr = ref.trim(p, 1.5)
    roll = [3, 9]  # p, phi
    J = ref.jacobian_fd(dict(p, T=tr["T"]), tr["x"], tr["dr"], tr["ds"], columns=roll)
    r = np.linalg.eigvals(J[np.ix_(roll, roll)])
    ev = np.asarray(s6.vertical_stability(v6, 1.5).roll_eigenvalues)
    np.testing.assert_allclose(np.sort(ev.imag), np.sort(r.imag), rtol=1e-6)
    assert np.all(np.abs(ev.real) < 1e-9) and round(float(np.abs(ev.imag).max()), 3) == 4.935


def test_the_cli_programs_are_exported_and_read_back_bit_for_bit(v6, tmp_path, monkeypatch):
    # `remus-jax analyse --dof 6` calls vertical_stability and hopf_speed through
    # remus_jax/_aot.py: a warm run reads both programs back instead of tracing them.
    from remus_jax import _aot
    from remus_jax._sixdof import _stability

    def answers():
        st = s6.vertical_stability(v6, 1.5)
        return st.to_dict(), np.asarray(st.jacobian), s6.hopf_speed(v6, sensitivities=False).to_dict()

    _aot.disable()
    plain = answers()
    _aot.enable(tmp_path)
    try:
        first = answers()
        assert {p.name.split("-")[0] for p in (tmp_path / "aot").iterdir()} == {"vertical6", "hopf6"}
        _aot._loaded.clear()  # a later process
        monkeypatch.setattr(_aot, "_export", lambda *a: pytest.fail("exported again"))
        monkeypatch.setattr(_stability, "_stability_batch", lambda *a: pytest.fail("traced"))
        monkeypatch.setattr(_stability, "_hopf_program", lambda *a: pytest.fail("traced"))
        again = answers()
    finally:
        _aot.disable()
    # read back, the one program: the same bits; against XLA's defaults (the cache off) the
    # same to rounding (remus_jax/_aot.py compiles it with CPU_COMPILER_OPTIONS)
    assert again[0] == first[0] and again[2] == first[2]
    np.testing.assert_array_equal(again[1], first[1])
    np.testing.assert_allclose(first[1], plain[1], rtol=1e-12, atol=1e-12 * np.abs(plain[1]).max())
    for key in ("margin", "stable"):
        assert first[0][key] == pytest.approx(plain[0][key], rel=1e-10, abs=1e-12)
    assert (first[2]["speed"] is None) == (plain[2]["speed"] is None)
