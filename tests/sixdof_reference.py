"""An independent numpy/scipy calculation of the 6-DOF REMUS 100 model (Prestero 2001,
arranged to reduce exactly to Li & Su's horizontal model, docs/theory.md, Eq. 10).

It imports nothing from remus_jax and no jax. Equation labels S1..S12 are those of the
6-DOF transcription the package documents; the 3-DOF equations (Eq. 10-12 and the rudder
terms P, Q) are those of docs/theory.md, "Rudder deflection".

The 12 states, in this order, are x = (u, v, w, p, q, r, x_N, y_E, z_D, phi, theta, psi):
body velocities relative to the water (m/s), body rates (rad/s), North-East-Down position
(m, z_D is depth) and zyx Euler angles (rad). Forces and moments are ordered (X, Y, Z, K, M,
N) in N and N m. The rudder angle dr and stern-plane angle ds are in rad.

tau, the right-hand side of M nu' = tau (S2), is written three independent ways:

- `tau_scalar`: S4 + S5 + S6 + S7 + S8 + S9 term by term as printed;
- `tau_matrix`: -C_RB(nu) nu - C_A(nu) nu with the 6x6 Coriolis matrices built from the
  momenta of M_RB and M_A by general cross-product code, the restoring vector from the
  gravity and buoyancy vectors, the fin moments as r_fin x F;
- `tau_prestero`: Prestero's written-out equations with the lumped coefficients (`lumped`).

On top of the vector field: level trim at constant depth (`trim`, `max_buoyancy`), the
Jacobian by finite differences (`jacobian_fd`) and by hand at straight running
(`jacobian_analytic`), the vertical-plane modes and the heave-pitch cubic's Routh-Hurwitz
coefficients (`vertical_modes`, `routh_hurwitz`, `hopf_speed`), and the stern-plane design
(`scale_stern_planes`, `heave_pitch_gradient`, `critical_plane_scales`, `critical_speed_vs_scale`,
`minimal_plane_change`), with scipy.optimize's root finders and SLSQP.
"""

import math

import numpy as np
import scipy.integrate
import scipy.optimize

#: Cruise speed for the default thrust T = -X_uu U0^2 (m/s).
U0_DEFAULT = 1.5

# Table A (rigid body, hydrostatics, fluid), B (added mass), D (vertical plane and roll,
# hydro-only), E (fins), F (propulsion): the same for both presets.
_COMMON = dict(
    m=30.5, Ixx=0.177, Iyy=3.45, Izz=3.45, z_g=0.0196, W=299.0, B=306.0, rho=1030.0,
    a11=0.93, a22=35.5, a33=35.5, a44=0.0704, a55=4.88, a66=4.88, a26=-1.93, a35=1.93,
    Y_rr=0.632, Y_ur=8.62, N_rr=-94.0, N_ur=-6.40,
    Z_ww=-131.0, Z_qq=-0.632, Z_uw=-28.6, Z_uq=-6.15, M_ww=3.18, M_qq=-188.0, M_uw=-10.57,
    M_uq=-3.93, K_pp=-0.130,
    c_La=3.12, S_fin=0.00665, x_fin=-0.638, K_prop=-0.543,
)
# Table C (horizontal plane, hydro-only): the preset's columns.
_HORIZONTAL = {
    "cfd": dict(X_uu=-3.91, Y_vv=-100.0, N_vv=7.38, Y_uv=-17.9, N_uv=-30.0),
    "prestero": dict(X_uu=-3.87, Y_vv=-131.0, N_vv=-3.18, Y_uv=-28.6, N_uv=-16.9),
}
_FIN_KEYS = ("G_r", "x_r", "G_s", "x_s")


#: S3 as printed (docs/sixdof.md, "Equations of motion"), to its printed digits.
PRINTED_M = np.array([
    [31.43, 0, 0, 0, 0.5978, 0],
    [0, 66.0, 0, -0.5978, 0, -1.93],
    [0, 0, 66.0, 0, 1.93, 0],
    [0, -0.5978, 0, 0.2474, 0, 0],
    [0.5978, 0, 1.93, 0, 8.33, 0],
    [0, -1.93, 0, 0, 0, 8.33],
])


def params(preset="cfd", *, neutral=False, Mqq=None, fin_gain=None, rudder_area=1.0, rudder_arm=1.0,
           stern_area=1.0, stern_arm=1.0, **overrides):
    """Every number of the 6-DOF model by its symbol (tables A-F), as a dict.

    **Arguments:**

    - `preset`: "cfd" or "prestero", the horizontal columns (table C).
    - `neutral`: B = W (299 N) instead of 306 N.
    - `Mqq`: M_qq instead of -188 (the formula value is -9.40).
    - `fin_gain`: the gain G = rho c_La S_fin (kg/m) of both fin pairs (Prestero's 9.64), one
      fin model (S8: one G for the deflection and the angle-of-attack share): at the nominal
      fins the totals stay as tabulated, and a scaled fin's shares are taken with this G.
    - `rudder_area`, `rudder_arm`, `stern_area`, `stern_arm`: factors on S_fin and x_fin of
      the rudder pair or the stern-plane pair. The totals change by the difference of the fin
      shares (S8; the hull share is fixed): horizontal (Y_uv, Y_ur, N_uv, N_ur) share
      (-G, -G x, -G x, -G x^2), vertical (Z_uw, Z_uq, M_uw, M_uq) share (-G, +G x, +G x, -G x^2);
      the deflection gain scales with the area and the arm with the arm factor.
    - `overrides`: any key of the dict (`z_g=0`, `K_prop=0`, `B=299`, `T=...`, ...), applied
      before the fin rules; an unknown key is refused. G_r, x_r, G_s, x_s given here win.

    **Returns:** a dict with m, Ixx, Iyy, Izz, z_g, W, B, rho, a11, a22, a33, a44, a55, a66,
    a26, a35, X_uu, Y_vv, N_vv, Y_uv, N_uv, Y_rr, Y_ur, N_rr, N_ur, Z_ww, Z_qq, Z_uw, Z_uq,
    M_ww, M_qq, M_uw, M_uq, K_pp, c_La, S_fin, x_fin (the nominal fin), G_r, x_r (rudder
    deflection gain and arm), G_s, x_s (stern planes), GL_r, GL_s (the pairs' lift gains
    whose shares are inside the totals; equal to G_r, G_s), T (thrust, default -X_uu 1.5^2) and K_prop (SI units).
    """
    p = dict(_COMMON, **_HORIZONTAL[preset])
    if neutral:
        p["B"] = p["W"]
    if Mqq is not None:
        p["M_qq"] = float(Mqq)
    fins = {k: overrides.pop(k) for k in _FIN_KEYS if k in overrides}
    thrust = overrides.pop("T", None)
    unknown = set(overrides) - set(p)
    if unknown:
        raise KeyError(f"unknown parameters {sorted(unknown)}")
    p.update({k: float(v) for k, v in overrides.items()})
    g0 = p["rho"] * p["c_La"] * p["S_fin"] if fin_gain is None else float(fin_gain)
    x0, gain = p["x_fin"], g0
    g_r, x_r = g0 * rudder_area, x0 * rudder_arm
    g_s, x_s = g0 * stern_area, x0 * stern_arm
    for key, old, new in zip(("Y_uv", "Y_ur", "N_uv", "N_ur"), _horizontal_share(g0, x0), _horizontal_share(g_r, x_r)):
        p[key] = p[key] - old + new
    for key, old, new in zip(("Z_uw", "Z_uq", "M_uw", "M_uq"), _vertical_share(g0, x0), _vertical_share(g_s, x_s)):
        p[key] = p[key] - old + new
    p.update(G_r=gain * rudder_area, x_r=x_r, G_s=gain * stern_area, x_s=x_s, GL_r=g_r, GL_s=g_s)
    p.update({k: float(v) for k, v in fins.items()})
    p["T"] = -p["X_uu"] * U0_DEFAULT**2 if thrust is None else float(thrust)
    return p


def _horizontal_share(g, x):
    """The rudder pair's share of (Y_uv, Y_ur, N_uv, N_ur) (S8)."""
    return (-g, -g * x, -g * x, -g * x * x)


def _vertical_share(g, x):
    """The stern-plane pair's share of (Z_uw, Z_uq, M_uw, M_uq) (S8)."""
    return (-g, g * x, g * x, -g * x * x)


def mass_matrix(p):
    """M = M_RB + M_A of S3, entry by entry as printed (rows X..N, columns u'..r'); 6x6."""
    m, mz = p["m"], p["m"] * p["z_g"]
    return np.array([
        [m + p["a11"], 0.0, 0.0, 0.0, mz, 0.0],
        [0.0, m + p["a22"], 0.0, -mz, 0.0, p["a26"]],
        [0.0, 0.0, m + p["a33"], 0.0, p["a35"], 0.0],
        [0.0, -mz, 0.0, p["Ixx"] + p["a44"], 0.0, 0.0],
        [mz, 0.0, p["a35"], 0.0, p["Iyy"] + p["a55"], 0.0],
        [0.0, p["a26"], 0.0, 0.0, 0.0, p["Izz"] + p["a66"]],
    ])


# --- the first writing: S4-S9 term by term ---------------------------------------------------

def tau_scalar(nu, phi, theta, dr, ds, p):
    """tau of S2 as the sum of S4 (rigid body), S5 (added mass), S6 (hydrostatics),
    S7 (damping and lift), S8 (fin deflection) and S9 (propulsion), each printed term.

    **Arguments:** `nu` = (u, v, w, p, q, r) relative to the water; `phi`, `theta` (rad);
    `dr`, `ds` (rad); `p` from `params`.

    **Returns:** the 6 forces and moments (X, Y, Z, K, M, N).
    """
    u, v, w, pr, q, r = (float(c) for c in nu)
    m, zg, W, B = p["m"], p["z_g"], p["W"], p["B"]
    Ixx, Iyy, Izz = p["Ixx"], p["Iyy"], p["Izz"]
    a11, a22, a33, a44, a55, a66, a26, a35 = (p[k] for k in ("a11", "a22", "a33", "a44", "a55", "a66", "a26", "a35"))
    # S4
    X_RB = m * v * r - m * w * q - m * zg * pr * r
    Y_RB = m * w * pr - m * u * r - m * zg * q * r
    Z_RB = m * u * q - m * v * pr + m * zg * (pr**2 + q**2)
    K_RB = -(Izz - Iyy) * q * r + m * zg * (u * r - w * pr)
    M_RB = -(Ixx - Izz) * r * pr + m * zg * (v * r - w * q)
    N_RB = -(Iyy - Ixx) * pr * q
    # S5
    X_A = a22 * v * r + a26 * r**2 - a33 * w * q - a35 * q**2
    Y_A = a33 * w * pr + a35 * pr * q - a11 * u * r
    Z_A = a11 * u * q - a22 * v * pr - a26 * r * pr
    K_A = (a22 - a33) * v * w + (a26 + a35) * (w * r - v * q) + (a55 - a66) * q * r
    M_A = (a33 - a11) * u * w + a35 * u * q + a26 * v * pr + (a66 - a44) * r * pr
    N_A = -(a22 - a11) * u * v - a26 * u * r - a35 * w * pr + (a44 - a55) * pr * q
    # S6
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    X_HS = -(W - B) * st
    Y_HS = (W - B) * ct * sp
    Z_HS = (W - B) * ct * cp
    K_HS = -zg * W * ct * sp
    M_HS = -zg * W * st
    N_HS = 0.0
    # S7
    X_h = p["X_uu"] * u * abs(u)
    Y_h = p["Y_vv"] * v * abs(v) + p["Y_rr"] * r * abs(r) + p["Y_uv"] * u * v + p["Y_ur"] * u * r
    Z_h = p["Z_ww"] * w * abs(w) + p["Z_qq"] * q * abs(q) + p["Z_uw"] * u * w + p["Z_uq"] * u * q
    K_h = p["K_pp"] * pr * abs(pr)
    M_h = p["M_ww"] * w * abs(w) + p["M_qq"] * q * abs(q) + p["M_uw"] * u * w + p["M_uq"] * u * q
    N_h = p["N_vv"] * v * abs(v) + p["N_rr"] * r * abs(r) + p["N_uv"] * u * v + p["N_ur"] * u * r
    # S8 (deflection part)
    Y_f = p["G_r"] * u * abs(u) * dr
    N_f = p["G_r"] * p["x_r"] * u * abs(u) * dr
    Z_f = -p["G_s"] * u * abs(u) * ds
    M_f = p["G_s"] * p["x_s"] * u * abs(u) * ds
    # S9
    X_prop, K_prop = p["T"], p["K_prop"]
    return np.array([
        X_RB + X_A + X_HS + X_h + X_prop,
        Y_RB + Y_A + Y_HS + Y_h + Y_f,
        Z_RB + Z_A + Z_HS + Z_h + Z_f,
        K_RB + K_A + K_HS + K_h + K_prop,
        M_RB + M_A + M_HS + M_h + M_f,
        N_RB + N_A + N_HS + N_h + N_f,
    ])


# --- the second writing: 6x6 matrices and vectors ------------------------------------------

def skew(a):
    """S(a) with S(a) b = a x b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rigid_body_matrix(p):
    """M_RB = [[m I, -m S(r_g)], [m S(r_g), I_o]] with r_g = (0, 0, z_g), I_o = diag(Ixx, Iyy, Izz)."""
    S = skew(np.array([0.0, 0.0, p["z_g"]]))
    return np.block([[p["m"] * np.eye(3), -p["m"] * S], [p["m"] * S, np.diag([p["Ixx"], p["Iyy"], p["Izz"]])]])


def added_mass_matrix(p):
    """M_A: the diagonal a11..a66 and the symmetric couplings a26 (v, r) and a35 (w, q)."""
    MA = np.diag([p["a11"], p["a22"], p["a33"], p["a44"], p["a55"], p["a66"]])
    MA[1, 5] = MA[5, 1] = p["a26"]
    MA[2, 4] = MA[4, 2] = p["a35"]
    return MA


def coriolis_matrix(M6, nu):
    """C(nu) of a symmetric 6x6 inertia M6 from its momenta (P, L) = M6 nu (Kirchhoff):
    C = [[0, -S(P)], [-S(P), -S(L)]], so -C nu = (P x omega, P x v + L x omega)."""
    nu = np.asarray(nu, dtype=float)
    M6 = np.asarray(M6, dtype=float)
    momenta = M6 @ nu
    SP, SL = skew(momenta[:3]), skew(momenta[3:])
    return np.block([[np.zeros((3, 3)), -SP], [-SP, -SL]])


def rotation(phi, theta, psi):
    """R = Rz(psi) Ry(theta) Rx(phi) (S10), body to earth, composed from the three elementary rotations."""
    c, s = math.cos, math.sin
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, c(phi), -s(phi)], [0.0, s(phi), c(phi)]])
    Ry = np.array([[c(theta), 0.0, s(theta)], [0.0, 1.0, 0.0], [-s(theta), 0.0, c(theta)]])
    Rz = np.array([[c(psi), -s(psi), 0.0], [s(psi), c(psi), 0.0], [0.0, 0.0, 1.0]])
    return Rz @ Ry @ Rx


def euler_rates_matrix(phi, theta):
    """T(phi, theta) of S11: (phi, theta, psi)' = T (p, q, r)."""
    sp, cp, tt, ct = math.sin(phi), math.cos(phi), math.tan(theta), math.cos(theta)
    return np.array([[1.0, sp * tt, cp * tt], [0.0, cp, -sp], [0.0, sp / ct, cp / ct]])


def restoring(phi, theta, p):
    """tau_HS = -g(eta): the body-frame gravity W R^T e_z at r_g and buoyancy -B R^T e_z at the CB."""
    down = rotation(phi, theta, 0.0).T @ np.array([0.0, 0.0, 1.0])
    f_g, f_b = p["W"] * down, -p["B"] * down
    r_g, r_b = np.array([0.0, 0.0, p["z_g"]]), np.zeros(3)
    return np.concatenate([f_g + f_b, np.cross(r_g, f_g) + np.cross(r_b, f_b)])


def _damping_matrix(nu, p):
    """D(nu) with tau_hydro = D(nu) nu (S7 arranged by the velocity each term multiplies)."""
    u, v, w, pr, q, r = nu
    D = np.zeros((6, 6))
    D[0, 0] = p["X_uu"] * abs(u)
    D[1, 1], D[1, 5] = p["Y_vv"] * abs(v) + p["Y_uv"] * u, p["Y_rr"] * abs(r) + p["Y_ur"] * u
    D[2, 2], D[2, 4] = p["Z_ww"] * abs(w) + p["Z_uw"] * u, p["Z_qq"] * abs(q) + p["Z_uq"] * u
    D[3, 3] = p["K_pp"] * abs(pr)
    D[4, 2], D[4, 4] = p["M_ww"] * abs(w) + p["M_uw"] * u, p["M_qq"] * abs(q) + p["M_uq"] * u
    D[5, 1], D[5, 5] = p["N_vv"] * abs(v) + p["N_uv"] * u, p["N_rr"] * abs(r) + p["N_ur"] * u
    return D


def _fin_wrench(force, arm):
    """A force vector at (arm, 0, 0): (F, r x F)."""
    return np.concatenate([force, np.cross(np.array([arm, 0.0, 0.0]), force)])


def tau_matrix(nu, phi, theta, dr, ds, p):
    """tau of S2 in matrix form: -C_RB(nu) nu - C_A(nu) nu + D(nu) nu + g-vector + fin wrenches
    + (T, 0, 0, K_prop, 0, 0), C from `coriolis_matrix` of `rigid_body_matrix` and
    `added_mass_matrix`. Arguments and return as `tau_scalar`."""
    nu = np.asarray(nu, dtype=float)
    u = nu[0]
    C = coriolis_matrix(rigid_body_matrix(p), nu) + coriolis_matrix(added_mass_matrix(p), nu)
    lift = u * abs(u)
    fins = (_fin_wrench(np.array([0.0, p["G_r"] * lift * dr, 0.0]), p["x_r"])
            + _fin_wrench(np.array([0.0, 0.0, -p["G_s"] * lift * ds]), p["x_s"]))
    prop = np.array([p["T"], 0.0, 0.0, p["K_prop"], 0.0, 0.0])
    return -C @ nu + _damping_matrix(nu, p) @ nu + restoring(phi, theta, p) + fins + prop


def mass_matrix_generic(p):
    """M_RB + M_A from `rigid_body_matrix` and `added_mass_matrix` (the matrix writing's M)."""
    return rigid_body_matrix(p) + added_mass_matrix(p)


# --- the third writing: Prestero's equations with lumped coefficients ------------------------

def lumped(p):
    """The coefficients of Prestero's written-out equations implied by the model: the added-mass
    products lumped into his coefficients (X_wq = -a33, ..., M_rp = a66 - a44, N_pq = a44 - a55),
    his totals Y_ur = Y_ur - a11, Z_uq = Z_uq + a11, M_uw = M_uw + a33 - a11, M_uq = M_uq + a35,
    N_uv = N_uv - (a22 - a11), N_ur = N_ur - a26, and the fin coefficients Y_uudr = G_r,
    N_uudr = G_r x_r, Z_uuds = -G_s, M_uuds = G_s x_s. **Returns:** a dict by his names."""
    a11, a22, a33, a44, a55, a66, a26, a35 = (p[k] for k in ("a11", "a22", "a33", "a44", "a55", "a66", "a26", "a35"))
    return dict(
        X_wq=-a33, X_qq=-a35, X_vr=a22, X_rr=a26,
        Y_wp=a33, Y_pq=a35, Y_ur=p["Y_ur"] - a11,
        Z_vp=-a22, Z_rp=-a26, Z_uq=p["Z_uq"] + a11,
        M_vp=a26, M_rp=a66 - a44, M_uw=p["M_uw"] + a33 - a11, M_uq=p["M_uq"] + a35,
        N_wp=-a35, N_pq=a44 - a55, N_uv=p["N_uv"] - (a22 - a11), N_ur=p["N_ur"] - a26,
        Y_uudr=p["G_r"], N_uudr=p["G_r"] * p["x_r"], Z_uuds=-p["G_s"], M_uuds=p["G_s"] * p["x_s"],
    )


def tau_prestero(nu, phi, theta, dr, ds, p):
    """tau of S2 as Prestero writes his six equations (x_g = y_g = 0), with the lumped
    coefficients of `lumped`, the hydro-only |.| and Y_uv, Z_uw terms of `p`, and his
    rigid-body parts ((X_wq - m) w q, (Y_ur - m) u r, ...). The fin terms use u|u| for his
    u^2 (equal for u > 0). His roll equation has no added-mass velocity products: S5's K_A
    vanishes only for a22 = a33, a26 = -a35, a55 = a66 (table B), so this writing holds for
    such added masses. Arguments and return as `tau_scalar`."""
    u, v, w, pr, q, r = (float(c) for c in nu)
    c = lumped(p)
    m, zg, W, B = p["m"], p["z_g"], p["W"], p["B"]
    Ixx, Iyy, Izz = p["Ixx"], p["Iyy"], p["Izz"]
    st, ct, sp, cp = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    uu = u * abs(u)
    X = (-(W - B) * st + p["X_uu"] * u * abs(u) + (c["X_wq"] - m) * w * q + c["X_qq"] * q * q
         + (c["X_vr"] + m) * v * r + c["X_rr"] * r * r - m * zg * pr * r + p["T"])
    Y = ((W - B) * ct * sp + p["Y_vv"] * v * abs(v) + p["Y_rr"] * r * abs(r) + (c["Y_ur"] - m) * u * r
         + (c["Y_wp"] + m) * w * pr + c["Y_pq"] * pr * q + p["Y_uv"] * u * v - m * zg * q * r
         + c["Y_uudr"] * uu * dr)
    Z = ((W - B) * ct * cp + p["Z_ww"] * w * abs(w) + p["Z_qq"] * q * abs(q) + (c["Z_uq"] + m) * u * q
         + (c["Z_vp"] - m) * v * pr + c["Z_rp"] * r * pr + p["Z_uw"] * u * w + m * zg * (pr * pr + q * q)
         + c["Z_uuds"] * uu * ds)
    K = (-zg * W * ct * sp + p["K_pp"] * pr * abs(pr) - (Izz - Iyy) * q * r - m * zg * w * pr + m * zg * u * r
         + p["K_prop"])
    M = (-zg * W * st + p["M_ww"] * w * abs(w) + p["M_qq"] * q * abs(q) + c["M_uq"] * u * q + c["M_vp"] * v * pr
         + (c["M_rp"] - (Ixx - Izz)) * r * pr + m * zg * v * r - m * zg * w * q + c["M_uw"] * u * w
         + c["M_uuds"] * uu * ds)
    N = (p["N_vv"] * v * abs(v) + p["N_rr"] * r * abs(r) + c["N_ur"] * u * r + c["N_wp"] * w * pr
         + (c["N_pq"] - (Iyy - Ixx)) * pr * q + c["N_uv"] * u * v + c["N_uudr"] * uu * dr)
    return np.array([X, Y, Z, K, M, N])


# --- dynamics, kinematics, integration ------------------------------------------------------

_TAU = {"scalar": tau_scalar, "matrix": tau_matrix, "prestero": tau_prestero}


def accel(nu, phi, theta, dr, ds, p, form="scalar"):
    """nu' = M^-1 tau (S2) by numpy.linalg.solve; `form` picks the writing of tau
    ("scalar", "matrix", "prestero"). **Returns:** (u', v', w', p', q', r')."""
    return np.linalg.solve(mass_matrix(p), _TAU[form](nu, phi, theta, dr, ds, p))


def _control(c, t, x):
    return float(c(t, x)) if callable(c) else float(c)


def rhs(t, x, p, dr, ds, current=(0.0, 0.0, 0.0)):
    """The 12-state vector field with relative body velocities (S2, S10, S11, S12).

    **Arguments:** `x` the 12 states (order in the module docstring, velocities relative to
    the water); `dr`, `ds` numbers or functions of (t, x); `current` V_c = (V_N, V_E, V_D)
    in m/s, steady and uniform in the earth frame.

    **Returns:** x' (12).
    """
    x = np.asarray(x, dtype=float)
    nu, (phi, theta, psi) = x[:6], x[9:12]
    dnu = accel(nu, phi, theta, _control(dr, t, x), _control(ds, t, x), p)
    dpos = rotation(phi, theta, psi) @ nu[:3] + np.asarray(current, dtype=float)
    dang = euler_rates_matrix(phi, theta) @ nu[3:]
    return np.concatenate([dnu, dpos, dang])


def body_current(phi, theta, psi, current):
    """nu_c's linear part v_c = R^T V_c (m/s)."""
    return rotation(phi, theta, psi).T @ np.asarray(current, dtype=float)


def rhs_ground(t, x, p, dr, ds, current=(0.0, 0.0, 0.0)):
    """The 12-state vector field with ground-referenced body velocities (S12): nu_r = nu - nu_c
    in S2, nu' = nu_r' - omega x v_c, (x_N, y_E, z_D)' = R v. Arguments as `rhs`, but `x`
    (and what `dr`, `ds` receive) carries u, v, w over ground. **Returns:** x' (12)."""
    x = np.asarray(x, dtype=float)
    nu, (phi, theta, psi) = x[:6], x[9:12]
    vc = body_current(phi, theta, psi, current)
    nu_r = nu - np.concatenate([vc, np.zeros(3)])
    dnu = accel(nu_r, phi, theta, _control(dr, t, x), _control(ds, t, x), p)
    dnu[:3] -= np.cross(nu[3:], vc)
    dpos = rotation(phi, theta, psi) @ nu[:3]
    dang = euler_rates_matrix(phi, theta) @ nu[3:]
    return np.concatenate([dnu, dpos, dang])


def ground_state(x, current):
    """The relative-velocity state `x` with (u, v, w) replaced by the ground velocities nu_r + v_c."""
    x = np.array(x, dtype=float)
    x[:3] += body_current(*x[9:12], current)
    return x


def simulate(x0, t1, p, dr=0.0, ds=0.0, current=(0.0, 0.0, 0.0), rtol=1e-12, atol=1e-12, t_eval=None,
             ground=False, method="DOP853"):
    """Integrate `rhs` (or `rhs_ground` with `ground=True`) from t = 0 to `t1` with scipy's
    solve_ivp, DOP853 by default (the model is not stiff: its fastest mode is the roll
    oscillation, about 0.8 Hz).

    **Returns:** scipy's OdeResult (`t`, `y` of shape (12, len(t)), `status`, `sol` None).
    """
    fun = rhs_ground if ground else rhs
    return scipy.integrate.solve_ivp(fun, (0.0, t1), np.asarray(x0, dtype=float), method=method,
                                     t_eval=t_eval, rtol=rtol, atol=atol, args=(p, dr, ds, current))


# --- section 5: the reduction to the horizontal model ---------------------------------------

def reduced_3dof(u, v, r, dr, p):
    """(u', v', r') of the 6-DOF model held in the horizontal plane: w = p = q = 0,
    phi = theta = 0 and w' = p' = q' = 0 (the Z, K, M rows taken by the constraint); the
    X, Y, N rows of M nu' = tau solved for (u', v', r')."""
    nu = np.array([u, v, 0.0, 0.0, 0.0, r])
    rows = [0, 1, 5]
    M = mass_matrix(p)[np.ix_(rows, rows)]
    return np.linalg.solve(M, tau_scalar(nu, 0.0, 0.0, dr, 0.0, p)[rows])


def eq12_coefficients(p):
    """Li & Su's Eq. 11-12 coefficients (A, D, alpha, T', G, H, I, J, K, L, M, N) and the
    rudder's P, Q (docs/theory.md, Eq. 12 and "Rudder deflection") with x_g = 0, the 6-DOF
    dict's horizontal numbers and the rudder gain G_r, arm x_r."""
    m, a11, a22, a26, Izz, a66 = p["m"], p["a11"], p["a22"], p["a26"], p["Izz"], p["a66"]
    mxg = a26  # m x_g + a26 with x_g = 0
    A = (m + a22) / (m + a11)
    D = mxg / (m + a11)
    alpha = p["X_uu"] / (m + a11)
    Tp = p["T"] / (m + a11)
    Bc = -1.0 / A
    C = -(a22 - a11) / (Izz + a66)
    E = mxg / (m + a22)
    F = mxg / (Izz + a66)
    b1, b2, b3, b4, b5 = (x / (m + a22) for x in (p["Y_vv"], p["Y_rr"], p["Y_uv"], p["Y_ur"], p["G_r"]))
    g1, g2, g3, g4, g5 = (x / (Izz + a66) for x in (p["N_vv"], p["N_rr"], p["N_uv"], p["N_ur"], p["G_r"] * p["x_r"]))
    d = 1.0 - E * F
    return dict(
        A=A, D=D, alpha=alpha, Tp=Tp,
        G=(b3 - E * (C + g3)) / d, H=(b4 + Bc - E * (g4 - F)) / d,
        I=(C + g3 - F * b3) / d, J=(g4 - F - F * (Bc + b4)) / d,
        K=(b1 - E * g1) / d, M=(b2 - E * g2) / d, L=(g1 - F * b1) / d, N=(g2 - F * b2) / d,
        P=(b5 - E * g5) / d, Q=(g5 - F * b5) / d,
    )


def eq12_rates(u, v, r, dr, p):
    """(u', v', r') by Eq. 11-12 with the rudder terms P u|u| dr, Q u|u| dr."""
    c = eq12_coefficients(p)
    uu = u * abs(u)
    du = c["A"] * v * r + c["D"] * r * r + c["alpha"] * uu + c["Tp"]
    dv = c["G"] * u * v + c["H"] * u * r + c["K"] * v * abs(v) + c["M"] * r * abs(r) + c["P"] * uu * dr
    dr_ = c["I"] * u * v + c["J"] * u * r + c["L"] * v * abs(v) + c["N"] * r * abs(r) + c["Q"] * uu * dr
    return np.array([du, dv, dr_])


# --- section 6: the vertical plane ----------------------------------------------------------

def vertical_linear(p, U0):
    """The linear vertical-plane model about straight running at u = U0 (held), W = B,
    w = q = theta = 0, states (w, q, theta), input ds:
    Mv (w', q') = U0 [[Z_uw, Z_uq + a11 + m], [M_uw + a33 - a11, M_uq + a35]] (w, q)
    + (0, -z_g W) theta + (Z_uuds, M_uuds) U0^2 ds, theta' = q.

    **Returns:** (A (3x3), b (3,), eigenvalues of A (1/s)).
    """
    m = p["m"]
    Mv = np.array([[m + p["a33"], p["a35"]], [p["a35"], p["Iyy"] + p["a55"]]])
    F = np.array([
        [p["Z_uw"] * U0, (p["Z_uq"] + p["a11"] + m) * U0, 0.0],
        [(p["M_uw"] + p["a33"] - p["a11"]) * U0, (p["M_uq"] + p["a35"]) * U0, -p["z_g"] * p["W"]],
    ])
    fin = np.array([-p["G_s"], p["G_s"] * p["x_s"]]) * U0**2
    A = np.vstack([np.linalg.solve(Mv, F), [0.0, 1.0, 0.0]])
    b = np.concatenate([np.linalg.solve(Mv, fin), [0.0]])
    return A, b, np.linalg.eigvals(A)


def critical_pitch_speed(p, lo=0.05, hi=3.0):
    """The speed (m/s) where the largest real part of `vertical_linear`'s eigenvalues crosses
    zero (scipy brentq, xtol 1e-14): stable below, unstable above."""
    f = lambda U: np.max(vertical_linear(p, U)[2].real)  # noqa: E731
    return scipy.optimize.brentq(f, lo, hi, xtol=1e-14, rtol=1e-15)


def straight_state(p, U0=U0_DEFAULT, psi=0.0):
    """Neutral straight running at u = U0 with the roll offset phi0 = asin(K_prop/(z_g W)),
    theta = 0, all other velocities and rates zero, at the origin, heading `psi` (12 states;
    an equilibrium of the full model when W = B and T = -X_uu U0^2)."""
    x = np.zeros(12)
    x[0], x[9], x[11] = U0, math.asin(p["K_prop"] / (p["z_g"] * p["W"])), psi
    return x


# --- trim: level flight at constant depth (issue items 3-5) --------------------------------

#: The stern planes' (and rudders') maximum deflection (rad), table E.
DS_MAX = math.radians(13.6)
#: Indices of the vertical-plane states (u, w, q, theta, z_D) and of the heave-pitch block
#: (w, q, theta) in the 12-state vector.
VERTICAL = (0, 2, 4, 10, 8)
HEAVE_PITCH = (2, 4, 10)
#: Velocity states whose terms carry |.| (S7, S8): a kink at 0.
_KINK = (0, 1, 2, 3, 4, 5)


class NoTrim(ValueError):
    """No level trim: the solver did not converge, or the stern planes would exceed their
    maximum deflection. `max_buoyancy` (a dict, or None) says what the planes can hold."""

    def __init__(self, message, max_buoyancy=None):
        super().__init__(message)
        self.max_buoyancy = max_buoyancy


def trim_state(u, v, w, phi, theta, psi=0.0):
    """The 12-state vector of a trim: body velocities (u, v, w), p = q = r = 0, at the origin,
    attitude (phi, theta, psi)."""
    x = np.zeros(12)
    x[[0, 1, 2, 9, 10, 11]] = u, v, w, phi, theta, psi
    return x


def _trim_equations(z, p, U0, hold_speed, unknown):
    """Residuals of level straight running: tau = 0 (6 rows, S2 with nu' = 0 and p = q = r = 0,
    so the Euler rates S11 vanish), z_D' = 0 (S10), and with `hold_speed` the horizontal ground
    speed minus U0. z = (u, v, w, phi, theta, dr, X) [+ T], X the `unknown`: "ds" (B given),
    "B" (ds = p["_ds"] given) or "theta" (theta = p["_theta"] given: z[4] is ds, X is B)."""
    u, v, w, phi, theta, dr, other = z[:7]
    q = dict(p)
    if hold_speed:
        q["T"] = z[7]
    ds = other
    if unknown == "B":
        q["B"], ds = other, p["_ds"]
    elif unknown == "theta":
        q["B"], ds, theta = other, theta, p["_theta"]
    tau = tau_scalar([u, v, w, 0.0, 0.0, 0.0], phi, theta, dr, ds, q)
    vel = rotation(phi, theta, 0.0) @ np.array([u, v, w])
    res = list(tau) + [vel[2]]
    if hold_speed:
        res.append(math.hypot(vel[0], vel[1]) - U0)
    return np.array(res)


def _trim_thrust(p, U0, hold_speed, thrust):
    """`p` with the fixed thrust of a trim (-X_uu U0^2 or `thrust`); with `hold_speed` T is an unknown."""
    return dict(p) if hold_speed else dict(p, T=-p["X_uu"] * U0**2 if thrust is None else float(thrust))


def _trim_guess(p, U0, hold_speed, other):
    """The neutral trim as a first guess: u = U0, phi from the roll balance, the rest 0."""
    s = max(-1.0, min(1.0, p["K_prop"] / (p["z_g"] * p["W"]))) if p["z_g"] * p["W"] != 0 else 0.0
    z0 = [U0, 0.0, 0.0, math.asin(s), 0.0, 0.0, other]
    return np.array(z0 + ([-p["X_uu"] * U0**2] if hold_speed else []))


def _solve_trim(q, U0, hold_speed, unknown, z0):
    """hybr (xtol 1e-14) from z0. **Returns:** (z, the largest |residual|)."""
    # The Jacobian by central differences of absolute step 1e-7 max(1, |z_i|): MINPACK's own
    # relative step fails from a start whose entries are tiny but not 0.
    def jac(z, *args):
        h = 1e-7 * np.maximum(1.0, np.abs(z))
        return np.array([(_trim_equations(z + hi * e, *args) - _trim_equations(z - hi * e, *args)) / (2 * hi)
                         for hi, e in zip(h, np.eye(len(z)))]).T

    sol = scipy.optimize.root(_trim_equations, np.asarray(z0, dtype=float), args=(q, U0, hold_speed, unknown),
                              jac=jac, method="hybr", options=dict(xtol=1e-14, maxfev=4000))
    # (hybr often ends with 'xtol too small' at a root: the residual decides.)
    return sol.x, float(np.abs(_trim_equations(sol.x, q, U0, hold_speed, unknown)).max())


def _continue(q, U0, hold_speed, unknown, key, values, z0):
    """Solve along `values` of q[key] from the solution z0 at values[0], each step from the
    last solution, halving a failed step (down to 1/64 of it). **Returns:** the list of
    solutions at `values` (z0 first), or None if a step cannot be made."""
    path = [z0]
    for a, b in zip(values[:-1], values[1:]):
        z, lo, step = path[-1], a, b - a
        while lo != b:
            hi = b if abs(b - lo) <= abs(step) else lo + step
            znew, res = _solve_trim(dict(q, **{key: hi}), U0, hold_speed, unknown, z)
            if res < 1e-9:
                z, lo = znew, hi
            elif abs(step) > abs(b - a) / 64:
                step /= 2
            else:
                return None
        path.append(z)
    return path


def trim(p, U0=U0_DEFAULT, *, hold_speed=False, thrust=None, ds_max=DS_MAX):
    """Level straight running at constant depth (S2 with nu' = 0, S10 with z_D' = 0), calm water.

    p = q = r = 0 (straight, no turn, attitude constant); the free unknowns are
    (u, v, w, phi, theta, dr, ds), and T with `hold_speed`. Seven equations: the six rows of
    tau = 0 and z_D' = 0; with `hold_speed` also horizontal ground speed = U0. phi comes from
    the roll balance (K_prop against z_g W cos(theta) sin(phi), S6); with W != B and phi != 0
    the weight has a body-y component (W - B) cos(theta) sin(phi), which v and the rudder
    angle dr balance in Y and N (dr must be free: with dr = 0 the Y and N rows cannot both
    vanish with r = 0). psi is arbitrary (taken 0). scipy's hybr (MINPACK) with xtol 1e-14
    from the neutral trim; if that fails, continued in B from B = W (the branch through the
    neutral trim). Beyond the branch's fold in B (`max_buoyancy`) there is no trim at all.

    **Arguments:**

    - `p`: from `params`.
    - `U0`: the speed (m/s): of the default thrust T = -X_uu U0^2, or the horizontal ground
      speed held with `hold_speed`.
    - `hold_speed`: solve T so that the horizontal ground speed is U0.
    - `thrust`: the fixed thrust (N) instead of -X_uu U0^2 (ignored with `hold_speed`);
      p["T"] is not used.
    - `ds_max`: the planes' limit (rad); a trim with |ds| > ds_max raises `NoTrim` (None: no
      limit).

    **Returns:** a dict with u, v, w (m/s), phi, theta, ds, dr (rad), T (N), speed (the
    horizontal ground speed, m/s), x (the 12-state vector, psi = 0) and residual (the largest
    |component| of `rhs` at x over every state but x_N, y_E: nu', z_D', the Euler rates).

    **Raises:** `NoTrim` when the solver does not converge to a residual below 1e-9 or the
    planes exceed `ds_max` (the message gives `max_buoyancy` at U0; the exception carries it
    as `max_buoyancy`).
    """
    q = _trim_thrust(p, U0, hold_speed, thrust)
    z, res = _solve_trim(q, U0, hold_speed, "ds", _trim_guess(p, U0, hold_speed, 0.0))
    if not res < 1e-9:  # continuation in B from the neutral trim (B = W)
        path = _continue(q, U0, hold_speed, "ds", "B", list(np.linspace(p["W"], p["B"], 9)),
                         _trim_guess(p, U0, hold_speed, 0.0))
        if path is not None:
            z = path[-1]
    u, v, w, phi, theta, dr, ds = z[:7]
    if hold_speed:
        q["T"] = z[7]
    x = trim_state(u, v, w, phi, theta)
    f = rhs(0.0, x, q, dr, ds)
    residual = float(np.abs(np.delete(f, [6, 7])).max())
    out = dict(u=u, v=v, w=w, phi=phi, theta=theta, ds=ds, dr=dr, T=q["T"],
               speed=float(math.hypot(*(rotation(phi, theta, 0.0) @ x[:3])[:2])), x=x, residual=residual)
    bad = not residual < 1e-9
    if bad or (ds_max is not None and abs(ds) > ds_max):
        held = max_buoyancy(p, U0, hold_speed=hold_speed, thrust=thrust, ds_max=DS_MAX if ds_max is None else ds_max)
        why = "the solver did not converge" if bad else f"the stern planes need {math.degrees(ds):.3f} deg"
        raise NoTrim(f"no trim at U0 = {U0} m/s with B - W = {p['B'] - p['W']} N: {why}; at "
                     f"{math.degrees(held['ds_max']):.1f} deg the planes hold B - W from {-held['down']:.6g} "
                     f"to {held['up']:.6g} N", held)
    return out


def max_buoyancy(p, U0=U0_DEFAULT, *, hold_speed=False, thrust=None, ds_max=DS_MAX, step_deg=0.5, theta_max_deg=80.0):
    """The largest net buoyancy the stern planes hold in level trim at U0 (`trim`'s
    conditions) with |ds| <= ds_max, on the trim branch through the neutral trim (B = W).

    The branch is followed in pitch: the trim equations with theta given and (u, v, w, phi, dr,
    ds, B) [+ T] unknown, theta stepped from 0 by `step_deg` (each solve from the last). On it
    B - W rises with |theta| to a fold (at a fixed thrust about theta = -15 deg: the thrust's
    vertical component and the slowing vehicle) and ds grows to the limit; the answer is the
    largest |B - W| before |ds| first reaches ds_max (located by brentq, xtol 1e-13), or at the
    fold if that comes first (bounded minimize_scalar, xatol 1e-12). The trim equations are odd
    in (v, w, theta, dr, ds, W - B) (u, phi, T even), so "up" and "down" agree; both are solved.

    **Returns:** a dict with up (the largest B - W > 0 held, N), down (the largest W - B > 0
    held, N), ds_up, ds_down, theta_up, theta_down (rad, where they are reached), limit_up,
    limit_down ("planes": |ds| = ds_max there; "fold": the branch turns first), ds_max.
    **Raises:** `NoTrim` if the branch cannot be followed to either end.
    """
    q = _trim_thrust(p, U0, hold_speed, thrust)

    def solve(theta, z):
        return _solve_trim(dict(q, _theta=theta), U0, hold_speed, "theta", z)

    out = dict(ds_max=ds_max)
    z0 = _trim_guess(dict(p, B=p["W"]), U0, hold_speed, p["W"])
    h = math.radians(step_deg)
    for sign in (-1.0, 1.0):
        zs, thetas = [solve(0.0, z0)[0]], [0.0]
        while True:
            th = thetas[-1] + sign * h
            z, res = solve(th, zs[-1])
            if not res < 1e-9 or abs(th) > math.radians(theta_max_deg):
                raise NoTrim(f"max_buoyancy: the trim branch at U0 = {U0} m/s cannot be followed past theta = "
                             f"{math.degrees(thetas[-1]):.2f} deg")
            held = [abs(zz[6] - p["W"]) for zz in zs]
            if abs(z[4]) >= ds_max:  # the planes saturate between thetas[-1] and th
                sgn = math.copysign(1.0, z[4])
                prev = zs[-1]
                t_lim = scipy.optimize.brentq(lambda t: solve(t, prev)[0][4] - sgn * ds_max, thetas[-1], th,
                                              xtol=1e-13, rtol=1e-14)
                z_lim = solve(t_lim, prev)[0]
                best = (abs(z_lim[6] - p["W"]), t_lim, z_lim, "planes")
                break
            if len(zs) >= 2 and abs(z[6] - p["W"]) < held[-1]:  # past the fold: refine it
                a, b = sorted((thetas[-2], th))
                near = zs[-1]
                r = scipy.optimize.minimize_scalar(lambda t: -abs(solve(t, near)[0][6] - p["W"]), bounds=(a, b),
                                                   method="bounded", options=dict(xatol=1e-12))
                zf = solve(r.x, near)[0]
                best = (abs(zf[6] - p["W"]), r.x, zf, "fold")
                break
            zs.append(z)
            thetas.append(th)
        value, theta_at, z_at, limit = best
        key = "up" if z_at[6] > p["W"] else "down"
        out.update({key: float(value), "ds_" + key: float(z_at[4]), "theta_" + key: float(theta_at),
                    "limit_" + key: limit})
    if "up" not in out or "down" not in out:
        raise NoTrim("max_buoyancy: both pitch directions hold a buoyancy of the same sign")
    return out


# --- linearisation and the vertical-plane modes --------------------------------------------

#: The base step of `jacobian_fd` (in the state's units, scaled by max(1, |x_i|)).
FD_STEP = 1e-4


def jacobian_fd(p, x, dr, ds, step=FD_STEP, columns=None):
    """The 12x12 Jacobian d rhs / d x (calm water, constant dr, ds) by central differences
    combined as J = 3 D(h) - 3 D(2h) + D(3h), D(h) = (f(x + h e_i) - f(x - h e_i)) / (2h).

    The combination removes the h^2 error of the smooth terms and also, at a velocity state
    exactly 0, the error c h that a central difference of a kink term c v|v| makes (S7, S8;
    section 9 of the transcription: the derivative of v|v| at 0 is 0, and D(kh) = c k h there).
    So the truncation error is O(h^4) wherever every velocity state is either exactly 0 or at
    least 3h from it; a velocity within 3 h_i of 0 (but not 0) gets the step |x_i| / 4 instead.
    With h_i = `step` max(1, |x_i|) = 1e-4 the rounding error is about
    7 eps |f| / h, below 1e-10 of the largest rate: compare at 1e-8 relative to the largest entry.

    **Returns:** J (12x12), J[i, j] = d x_i' / d x_j; with `columns` (state indices) only
    those columns are computed, the others are 0.
    """
    return _fd_columns(lambda y: rhs(0.0, y, p, dr, ds), x, range(12) if columns is None else columns, step)


def _fd_columns(f, x, columns, step=FD_STEP):
    """The columns `columns` of d f / d x (12 wide, the others 0) by `jacobian_fd`'s rule."""
    x = np.asarray(x, dtype=float)
    J = None
    for j in columns:
        h = step * max(1.0, abs(x[j]))
        if j in _KINK and x[j] != 0.0:
            h = min(h, abs(x[j]) / 4.0)
        e = np.zeros(12)
        e[j] = 1.0

        def d(k):
            return (f(x + k * h * e) - f(x - k * h * e)) / (2 * k * h)

        col = 3.0 * d(1) - 3.0 * d(2) + d(3)
        if J is None:
            J = np.zeros((col.size, 12))
        J[:, j] = col
    return J


def jacobian_analytic(p, U, psi=0.0):
    """The 12x12 Jacobian d rhs / d x by hand at straight level running: u = U, heading `psi`,
    every other state 0, dr = ds = 0 (any W, B, z_g, K_prop; an equilibrium only for W = B,
    K_prop = 0). d tau / dx from S4-S9 (the |.| terms have zero derivative at 0; T, K_prop
    are constant), then nu' = M^-1 d tau / dx; the kinematic rows from S10, S11.
    The (w, q, theta) part of d tau / dx is section 6's matrix.

    **Returns:** J (12x12).
    """
    m, zg, W, B = p["m"], p["z_g"], p["W"], p["B"]
    D = np.zeros((6, 12))
    D[0, 0], D[0, 10] = 2 * p["X_uu"] * U, -(W - B)
    D[1, 1], D[1, 5], D[1, 9] = p["Y_uv"] * U, (p["Y_ur"] - m - p["a11"]) * U, W - B
    D[2, 2], D[2, 4] = p["Z_uw"] * U, (p["Z_uq"] + p["a11"] + m) * U
    D[3, 5], D[3, 9] = m * zg * U, -zg * W
    D[4, 2], D[4, 4], D[4, 10] = (p["M_uw"] + p["a33"] - p["a11"]) * U, (p["M_uq"] + p["a35"]) * U, -zg * W
    D[5, 1], D[5, 5] = (p["N_uv"] - (p["a22"] - p["a11"])) * U, (p["N_ur"] - p["a26"]) * U
    J = np.zeros((12, 12))
    J[:6] = np.linalg.solve(mass_matrix(p), D)
    c, s = math.cos(psi), math.sin(psi)
    J[6:9, :3] = rotation(0.0, 0.0, psi)
    J[8, 10] = -U  # d/d theta of R (U, 0, 0) = U (-c_psi s_theta, -s_psi s_theta, -c_theta)
    J[6, 11], J[7, 11] = -U * s, U * c
    J[9:12, 3:6] = np.eye(3)
    return J


def routh_hurwitz(A):
    """The characteristic polynomial s^3 + a2 s^2 + a1 s + a0 of a 3x3 matrix A (a2 = -trace,
    a1 = the sum of the principal 2x2 minors, a0 = -det) and its Routh-Hurwitz verdict:
    all roots in the open left half-plane iff a2 > 0, a0 > 0 and a2 a1 > a0.

    **Returns:** a dict with a2, a1, a0, hopf (a2 a1 - a0: it changes sign where a complex pair
    crosses the imaginary axis), margin (min(a2, a0, a2 a1 - a0): > 0 iff stable, continuous)
    and stable.
    """
    A = np.asarray(A, dtype=float)
    a2 = -np.trace(A)
    a1 = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0] + A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]
          + A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1])
    a0 = -np.linalg.det(A)
    hopf = a2 * a1 - a0
    margin = min(a2, a0, hopf)
    return dict(a2=a2, a1=a1, a0=a0, hopf=hopf, margin=margin, stable=bool(margin > 0))


def vertical_modes(p, U0=U0_DEFAULT, *, hold_speed=False, thrust=None):
    """The vertical-plane modes at `trim(p, U0, hold_speed=..., thrust=...)` (no deflection
    limit): the full Jacobian by `jacobian_fd`, its (u, w, q, theta, z_D) block (`VERTICAL`;
    z_D is a pure integrator: one eigenvalue 0) and its (w, q, theta) heave-pitch block
    (`HEAVE_PITCH`) with that cubic's `routh_hurwitz` coefficients.

    The heave-pitch block is the sub-block of the full Jacobian: u is free in it only through
    the mass matrix's m z_g coupling (S3), so at W = B, K_prop = 0 it is close to, but not
    exactly, section 6's u-held model (`vertical_linear`); `held` gives that model's cubic
    generalised to the trim: the Z, M rows of d tau / d(w, q, theta) solved with the 2x2
    mass block [[m + a33, a35], [a35, Iyy + a55]], theta' = q (exactly `vertical_linear`'s A
    at W = B, K_prop = 0).

    **Returns:** a dict with trim (the trim dict), J (12x12), eigenvalues (the 5-block's,
    sorted by decreasing real part), block (3x3), block_eigenvalues, rh (routh_hurwitz of
    block), held (3x3), held_eigenvalues, rh_held, max_real (the largest real part of the
    5-block's eigenvalues other than z_D's 0: of the (u, w, q, theta) block).
    """
    tr = trim(p, U0, hold_speed=hold_speed, thrust=thrust, ds_max=None)
    q = dict(p, T=tr["T"])
    J = jacobian_fd(q, tr["x"], tr["dr"], tr["ds"])
    V = J[np.ix_(VERTICAL, VERTICAL)]
    eig = np.linalg.eigvals(V)
    eig = eig[np.argsort(-eig.real)]
    block = J[np.ix_(HEAVE_PITCH, HEAVE_PITCH)]
    held = _held_block(q, tr)
    return dict(trim=tr, J=J, eigenvalues=eig, block=block, block_eigenvalues=np.linalg.eigvals(block),
                rh=routh_hurwitz(block), held=held, held_eigenvalues=np.linalg.eigvals(held),
                rh_held=routh_hurwitz(held),
                max_real=float(np.linalg.eigvals(V[:4, :4]).real.max()))


def _held_block(p, tr):
    """The u-held heave-pitch matrix at a trim (see `vertical_modes`): central differences
    (`jacobian_fd`'s rule) of tau's Z and M rows in (w, q, theta)."""
    dr, ds = tr["dr"], tr["ds"]
    F = _fd_columns(lambda y: tau_scalar(y[:6], y[9], y[10], dr, ds, p)[[2, 4]], tr["x"], HEAVE_PITCH)
    Mv = mass_matrix(p)[np.ix_((2, 4), (2, 4))]
    return np.vstack([np.linalg.solve(Mv, F[:, list(HEAVE_PITCH)]), [0.0, 1.0, 0.0]])


# --- stern-plane design ---------------------------------------------------------------------

def scale_stern_planes(p, area=1.0, arm=1.0):
    """`p` with its stern planes' area times `area` and arm times `arm` (S8's share rule, the
    hull share fixed): (Z_uw, Z_uq, M_uw, M_uq) lose the share (-G, +G x, +G x, -G x^2) of the
    present planes (G = GL_s, x = x_s) and gain that of the new ones; G_s, GL_s scale with
    `area`, x_s with `arm` (so `scale_stern_planes(params(), a, b)` is `params(stern_area=a,
    stern_arm=b)`). **Returns:** a new dict."""
    q = dict(p)
    g, x = p["GL_s"], p["x_s"]
    for key, old, new in zip(("Z_uw", "Z_uq", "M_uw", "M_uq"), _vertical_share(g, x),
                             _vertical_share(g * area, x * arm)):
        q[key] = p[key] - old + new
    q.update(G_s=p["G_s"] * area, GL_s=g * area, x_s=x * arm)
    return q


def _margin(p, U0, cubic):
    vm = vertical_modes(p, U0)
    return vm["rh" if cubic == "block" else "rh_held"]["margin"]


def hopf_speed(p, *, cubic="block", lo=0.1, hi=3.0):
    """The speed (m/s) where the heave-pitch cubic at `trim(p, U)` loses stability: scipy
    brentq (xtol 1e-13) on `routh_hurwitz`'s margin in U over [lo, hi]. `cubic`: "block" (the
    (w, q, theta) sub-block of the full Jacobian) or "held" (the u-held model, `vertical_modes`).
    Needs a trim at every speed tried (W = B, or a small W - B). **Returns:** the speed, or
    None when the margin has one sign over [lo, hi]."""
    f = lambda U: _margin(p, U, cubic)  # noqa: E731
    flo, fhi = f(lo), f(hi)
    if flo * fhi > 0:
        return None
    return scipy.optimize.brentq(f, lo, hi, xtol=1e-13, rtol=1e-14)


def critical_plane_scales(p, U0=U0_DEFAULT, *, cubic="block", area_range=(1.0, 20.0), arm_range=(1.0, 5.0)):
    """The stern-plane area scale (arm fixed) and the arm scale (area fixed) at which the
    heave-pitch cubic at `trim` at U0 becomes stable: brentq (xtol 1e-13) on the Routh-Hurwitz
    margin of `scale_stern_planes(p, s, 1)` and `scale_stern_planes(p, 1, s)` over the ranges
    (the planes of `p` are scale 1). `cubic` as in `hopf_speed`.

    **Returns:** a dict with area and arm (the scales, or None where the margin has one sign
    over the range, i.e. no crossing in it) and the ranges searched.
    """
    out = dict(area_range=area_range, arm_range=arm_range)
    for key, rng, scaled in (("area", area_range, lambda s: scale_stern_planes(p, s, 1.0)),
                             ("arm", arm_range, lambda s: scale_stern_planes(p, 1.0, s))):
        f = lambda s: _margin(scaled(s), U0, cubic)  # noqa: E731
        flo, fhi = f(rng[0]), f(rng[1])
        out[key] = None if flo * fhi > 0 else scipy.optimize.brentq(f, *rng, xtol=1e-13, rtol=1e-14)
    return out


def critical_speed_vs_scale(p, scales, *, cubic="block", lo=0.1, hi=3.0):
    """`hopf_speed` of `scale_stern_planes(p, s, 1)` for each area scale s in `scales`.
    **Returns:** a numpy array of speeds (m/s): inf where the cubic is stable at both lo and
    hi (no loss of stability in the range), NaN where it is unstable at both."""
    out = []
    for s in scales:
        q = scale_stern_planes(p, float(s), 1.0)
        U = hopf_speed(q, cubic=cubic, lo=lo, hi=hi)
        if U is None:
            U = np.inf if _margin(q, lo, cubic) > 0 else np.nan
        out.append(U)
    return np.array(out)


def heave_pitch_max_real(p, U0):
    """The largest real part (1/s) of the heave-pitch block's eigenvalues (`vertical_modes`'s
    block_eigenvalues) at `trim(p, U0)`."""
    tr = trim(p, U0, ds_max=None)
    J = jacobian_fd(dict(p, T=tr["T"]), tr["x"], tr["dr"], tr["ds"], columns=HEAVE_PITCH)
    return float(np.linalg.eigvals(J[np.ix_(HEAVE_PITCH, HEAVE_PITCH)]).real.max())


def minimal_plane_change(p, margin, U_max, *, U_min=0.5, n=8):
    """The smallest change of the stern planes (area scale a, arm scale b, the planes of `p`
    being (1, 1)) that gives the heave-pitch block a stability margin at every speed of the grid
    linspace(U_min, U_max, n): largest real part <= -margin (1/s) at each.

    Objective (a - 1)^2 + (b - 1)^2: the relative changes of area and arm weighted alike (the
    paper's rudder design measures a change relative to the nominal fin the same way). The
    constraint is on the (w, q, theta) modes, which the planes set: the surge mode
    2 X_uu U / (m + a11) and the heave-pitch damping both vanish as U -> 0, so a margin can hold
    only from some speed on; hence U_min. scipy SLSQP (ftol 1e-12, finite-difference step
    1e-6 for the gradients, bounds a, b in [0.2, 10]) from (1.5, 1.5).

    **Returns:** a dict with area, arm (the scales), objective, max_real (the largest real part
    at each grid speed at the optimum), speeds, success (SLSQP's flag and every constraint met
    within 1e-8).
    """
    speeds = np.linspace(U_min, U_max, n)

    def cons(z):
        q = scale_stern_planes(p, z[0], z[1])
        return np.array([-heave_pitch_max_real(q, U) - margin for U in speeds])

    sol = scipy.optimize.minimize(lambda z: (z[0] - 1.0) ** 2 + (z[1] - 1.0) ** 2, np.array([1.5, 1.5]),
                                  method="SLSQP", bounds=[(0.2, 10.0), (0.2, 10.0)],
                                  constraints=[dict(type="ineq", fun=cons)],
                                  options=dict(ftol=1e-12, eps=1e-6, maxiter=200))
    c = cons(sol.x)
    return dict(area=float(sol.x[0]), arm=float(sol.x[1]), objective=float(sol.fun), max_real=-(c + margin),
                speeds=speeds, success=bool(sol.success and c.min() > -1e-8))


def max_plane_margin(p, U_max, *, U_min=0.5, n=8, bounds=(0.2, 10.0), starts=((1.0, 1.0), (4.0, 4.0))):
    """The largest heave-pitch margin the stern planes can reach within `bounds` on both
    scales: max over (a, b) of min over the grid linspace(U_min, U_max, n) of
    -`heave_pitch_max_real` (1/s), as scipy SLSQP on (a, b, t): max t subject to
    -max_real(U_k) - t >= 0 (ftol 1e-12, finite-difference step 1e-6), the best of
    `starts` (each t starting at its own margin). A margin above it has no design in the
    bounds (up to a better local maximum elsewhere).

    **Returns:** a dict with area, arm (the scales), max_margin (1/s, recomputed there),
    success (SLSQP's flag at the best start).
    """
    speeds = np.linspace(U_min, U_max, n)
    seen = {}

    def margins(z):
        # SLSQP's difference quotients in t ask again for the (a, b) they have: each pair's
        # margins computed once (the same numbers, a sixth fewer trims)
        key = (float(z[0]), float(z[1]))
        if key not in seen:
            q = scale_stern_planes(p, *key)
            seen[key] = np.array([-heave_pitch_max_real(q, U) for U in speeds])
        return seen[key].copy()

    best = None
    for a, b in starts:
        z0 = np.array([a, b, margins((a, b)).min() - 1e-3])
        sol = scipy.optimize.minimize(lambda z: -z[2], z0, method="SLSQP",
                                      bounds=[bounds, bounds, (-50.0, 50.0)],
                                      constraints=[dict(type="ineq", fun=lambda z: margins(z) - z[2])],
                                      options=dict(ftol=1e-12, eps=1e-6, maxiter=200))
        top = float(margins(sol.x).min())
        if best is None or top > best["max_margin"]:
            best = dict(area=float(sol.x[0]), arm=float(sol.x[1]), max_margin=top, success=bool(sol.success))
    return best


def heave_pitch_gradient(p, U0=U0_DEFAULT, h=1e-4):
    """The heave-pitch eigenvalue of largest real part at `trim(p, U0)` and its derivatives
    with respect to the stern-plane area and arm scales (`scale_stern_planes`, the planes of
    `p` at (1, 1)), by the Richardson central difference (4 D(h) - D(2h)) / 3: truncation
    O(h^4), rounding about 1e-11 / h from `jacobian_fd`, so good to about 1e-6 at h = 1e-4.
    (Followed as the eigenvalue nearest to the unperturbed one; away from a crossing of two
    eigenvalues.)

    **Returns:** a dict with eigenvalue (complex, 1/s), d_area and d_arm (complex, 1/s per
    unit scale).
    """
    def lam(a, b, near=None):
        q = scale_stern_planes(p, a, b)
        tr = trim(q, U0, ds_max=None)
        J = jacobian_fd(dict(q, T=tr["T"]), tr["x"], tr["dr"], tr["ds"], columns=HEAVE_PITCH)
        ev = np.linalg.eigvals(J[np.ix_(HEAVE_PITCH, HEAVE_PITCH)])
        return ev[np.argmax(ev.real)] if near is None else ev[np.argmin(np.abs(ev - near))]

    lam0 = lam(1.0, 1.0)
    # (the pair's member with Im >= 0)
    lam0 = complex(lam0.real, abs(lam0.imag))
    out = dict(eigenvalue=lam0)
    for key, e in (("d_area", (1.0, 0.0)), ("d_arm", (0.0, 1.0))):
        def D(k):
            up = lam(1.0 + k * h * e[0], 1.0 + k * h * e[1], lam0)
            dn = lam(1.0 - k * h * e[0], 1.0 - k * h * e[1], lam0)
            return (up - dn) / (2 * k * h)

        out[key] = complex((4.0 * D(1) - D(2)) / 3.0)
    return out


# --- the tail designed whole (rudders and stern planes) ------------------------------------

def horizontal_margin(p, length=1.33):
    """The rudders' straight-line margin of the 3-DOF criterion: -max Re(lambda) L/U0 of
    the sway-yaw block L [[G, H], [I, J]] of Eq. 12 (`eq12_coefficients`: the dict's
    horizontal numbers and rudder fin), numpy eigenvalues; L the REMUS's length (m)."""
    c = eq12_coefficients(p)
    return float(-np.linalg.eigvals(length * np.array([[c["G"], c["H"]], [c["I"], c["J"]]])).real.max())


def _tail_params(preset, neutral, z):
    """`params` of the shared-arm tail z = (rudder area, plane area, arm) scales."""
    return params(preset, neutral=neutral, rudder_area=z[0], rudder_arm=z[2], stern_area=z[1], stern_arm=z[2])


def _tail_margins(preset, neutral, z, speeds):
    p = _tail_params(preset, neutral, z)
    return horizontal_margin(p), np.array([-heave_pitch_max_real(p, U) for U in speeds])


def minimal_tail_change(margin, vertical_margin, U_max, *, preset="cfd", neutral=True, U_min=0.5, n=8,
                        bounds=(0.25, 4.0), start=(1.5, 1.5, 1.5)):
    """The least change of the tail with one arm for both pairs, z = (rudder area, plane
    area, arm) scales, sum (z_i - 1)^2, that gives the rudders the horizontal margin
    `margin` (`horizontal_margin` >= margin) and the heave-pitch block a largest real
    part <= -vertical_margin (1/s) at every speed of linspace(U_min, U_max, n): scipy
    SLSQP (ftol 1e-12, finite-difference step 1e-6, `bounds` on every scale) from `start`.

    **Returns:** a dict with z (the three scales), objective, horizontal (the rudders'
    margin there), max_real (at each speed), success (SLSQP's flag and every constraint
    met within 1e-8).
    """
    speeds = np.linspace(U_min, U_max, n)

    def cons(z):
        h, v = _tail_margins(preset, neutral, z, speeds)
        return np.concatenate([[h - margin], v - vertical_margin])

    sol = scipy.optimize.minimize(lambda z: float(np.sum((z - 1.0) ** 2)), np.array(start, dtype=float),
                                  method="SLSQP", bounds=[bounds] * 3, constraints=[dict(type="ineq", fun=cons)],
                                  options=dict(ftol=1e-12, eps=1e-6, maxiter=200))
    c = cons(sol.x)
    return dict(z=sol.x.copy(), objective=float(sol.fun), horizontal=float(c[0] + margin),
                max_real=-(c[1:] + vertical_margin), success=bool(sol.success and c.min() > -1e-8))


def max_tail_margin(margin, U_max, *, preset="cfd", neutral=True, U_min=0.5, n=8, bounds=(0.25, 4.0),
                    starts=((1.0, 1.0, 1.0), (4.0, 4.0, 2.0))):
    """The largest heave-pitch margin (1/s) the shared-arm tail reaches within `bounds`
    with the rudders' horizontal margin >= `margin`: max over z of min over the grid of
    -`heave_pitch_max_real`, as scipy SLSQP on (z, t): max t - 1e-4 sum (z_i - 1)^2
    subject to the horizontal margin and -max_real(U_k) - t >= 0 (ftol 1e-12,
    finite-difference step 1e-6), the best of `starts` whose solution meets the horizontal
    margin. (The rudder area hardly moves the heave-pitch modes: the small pull to the
    nominal tail makes the maximum a point, not a ridge along it.)

    **Returns:** a dict with z, max_margin (recomputed there), horizontal, success.
    """
    speeds = np.linspace(U_min, U_max, n)
    best = None
    for z0 in starts:
        h0, v0 = _tail_margins(preset, neutral, z0, speeds)

        def cons(y):
            h, v = _tail_margins(preset, neutral, y[:3], speeds)
            return np.concatenate([[h - margin], v - y[3]])

        sol = scipy.optimize.minimize(lambda y: 1e-4 * float(np.sum((y[:3] - 1.0) ** 2)) - y[3],
                                      np.array([*z0, v0.min() - 1e-3]), method="SLSQP",
                                      bounds=[bounds] * 3 + [(-50.0, 50.0)], constraints=[dict(type="ineq", fun=cons)],
                                      options=dict(ftol=1e-12, eps=1e-6, maxiter=200))
        h, v = _tail_margins(preset, neutral, sol.x[:3], speeds)
        if h < margin - 1e-8:
            continue
        if best is None or v.min() > best["max_margin"]:
            best = dict(z=sol.x[:3].copy(), max_margin=float(v.min()), horizontal=h, success=bool(sol.success))
    return best
