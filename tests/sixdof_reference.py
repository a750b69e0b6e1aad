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


def params(preset="cfd", *, neutral=False, Mqq=None, fin_gain=None, rudder_area=1.0, rudder_arm=1.0,
           stern_area=1.0, stern_arm=1.0, **overrides):
    """Every number of the 6-DOF model by its symbol (tables A-F), as a dict.

    **Arguments:**

    - `preset`: "cfd" or "prestero", the horizontal columns (table C).
    - `neutral`: B = W (299 N) instead of 306 N.
    - `Mqq`: M_qq instead of -188 (the formula value is -9.40).
    - `fin_gain`: the deflection gain G (kg/m) of both fin pairs instead of rho c_La S_fin
      (Prestero's 9.64); the angle-of-attack shares inside the totals are unchanged.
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
    deflection gain and arm), G_s, x_s (stern planes), T (thrust, default -X_uu 1.5^2) and
    K_prop (SI units).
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
    g0, x0 = p["rho"] * p["c_La"] * p["S_fin"], p["x_fin"]
    gain = g0 if fin_gain is None else float(fin_gain)
    g_r, x_r = g0 * rudder_area, x0 * rudder_arm
    g_s, x_s = g0 * stern_area, x0 * stern_arm
    for key, old, new in zip(("Y_uv", "Y_ur", "N_uv", "N_ur"), _horizontal_share(g0, x0), _horizontal_share(g_r, x_r)):
        p[key] = p[key] - old + new
    for key, old, new in zip(("Z_uw", "Z_uq", "M_uw", "M_uq"), _vertical_share(g0, x0), _vertical_share(g_s, x_s)):
        p[key] = p[key] - old + new
    p.update(G_r=gain * rudder_area, x_r=x_r, G_s=gain * stern_area, x_s=x_s)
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
