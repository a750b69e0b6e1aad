"""An independent numpy/scipy calculation of the model, written from the model as docs/theory.md states it.

It imports nothing from remus_jax: it solves Eq. 10 with its 3x3 mass matrix directly
(numpy.linalg.solve) instead of using the reduced coefficients of Eq. 12. `fin_rates` is
the one numpy model with the rudder deflected (the tests and benchmarks/spiral.py use it);
`hermite_at` reads a continuation branch between its points.
"""

import math

import numpy as np
import scipy.optimize

# Table 6 (a22 = 35.5 kg, not the extracted text's -17.9) and Table 5, transcribed again.
TABLE6 = dict(m=30.5, Izz=3.45, a11=0.93, a22=35.5, a26=-1.93, a66=4.88, xg=0.0,
              Yrr=0.632, Yur=8.62, Nrr=-94.0, Nur=-6.40)
TABLE5 = {
    "cfd": dict(Xuu=-3.91, Yvv=-100.0, Nvv=7.38, Yuv=-17.9, Nuv=-30.0),
    "prestero": dict(Xuu=-3.87, Yvv=-131.0, Nvv=-3.18, Yuv=-28.6, Nuv=-16.9),
}
RUDDER = dict(rho=1030.0, cl_alpha=3.12, area=0.00665, arm=-0.638)


def totals(name):
    return {**TABLE6, **TABLE5[name]}


def rudder_share(rho, cl_alpha, area, arm):
    lift = rho * cl_alpha * area
    return {"Yuv": -lift, "Yur": -lift * arm, "Nuv": -lift * arm, "Nur": -lift * arm**2}


def scaled_totals(name, area_scale=1.0, arm_scale=1.0):
    """Totals of a preset with the rudder area and arm scaled: hull share kept (docs/theory.md)."""
    return scale_params(totals(name), area_scale, arm_scale)


def scale_params(p, area_scale=1.0, arm_scale=1.0):
    """Totals `p` (at the nominal rudder) with the rudder area and arm scaled."""
    p = dict(p)
    old = rudder_share(**RUDDER)
    new = rudder_share(RUDDER["rho"], RUDDER["cl_alpha"], RUDDER["area"] * area_scale, RUDDER["arm"] * arm_scale)
    for k in old:
        p[k] = p[k] - old[k] + new[k]
    return p


def eq10_rates(nu, p, T):
    """(u', v', r') from Eq. 10 by solving its mass-matrix system."""
    u, v, r = nu
    m, mxg = p["m"], p["m"] * p["xg"] + p["a26"]
    M = np.array([
        [m + p["a11"], 0.0, 0.0],
        [0.0, m + p["a22"], mxg],
        [0.0, mxg, p["Izz"] + p["a66"]],
    ])
    rhs = np.array([
        p["Xuu"] * u * abs(u) + T + (m + p["a22"]) * v * r + mxg * r**2,
        p["Yvv"] * v * abs(v) + p["Yrr"] * r * abs(r) + p["Yuv"] * u * v + p["Yur"] * u * r
        - (m + p["a11"]) * u * r,
        p["Nvv"] * v * abs(v) + p["Nrr"] * r * abs(r) + p["Nuv"] * u * v + p["Nur"] * u * r
        - (p["a22"] - p["a11"]) * u * v - mxg * u * r,
    ])
    return np.linalg.solve(M, rhs)


def full_rates(y, p, T, current_speed=0.0, current_direction=0.0):
    """(u_r, v_r, r, x, y, psi)' with Eq. 10 and Eq. 16 plus a steady uniform current."""
    ur, vr, r, _, _, psi = y
    du = eq10_rates((ur, vr, r), p, T)
    c, s = math.cos(psi), math.sin(psi)
    dx = ur * c - vr * s + current_speed * math.cos(current_direction)
    dy = ur * s + vr * c + current_speed * math.sin(current_direction)
    return np.array([*du, dx, dy, r])


def random_params(rng, name="cfd", spread=0.3):
    """A random vehicle near a preset: every total scaled by a factor in [1-spread, 1+spread]."""
    p = totals(name)
    p = {k: v * rng.uniform(1 - spread, 1 + spread) for k, v in p.items()}
    p["xg"] = rng.uniform(-0.05, 0.05)  # Table 6 has xg = 0; a random one couples sway and yaw
    return p


def sway_yaw_matrix(p, length=1.33):
    """L/U0 times the sway-yaw block of the Jacobian at x0, from Eq. 10 linearised directly.

    At x0 = (U0, 0, 0): M [v', r']^T = U0 [[Yuv, Yur - (m + a11)],
    [Nuv - (a22 - a11), Nur - (m xg + a26)]] [v, r]^T, M the sway-yaw mass matrix.
    """
    m, mxg = p["m"], p["m"] * p["xg"] + p["a26"]
    M = np.array([[m + p["a22"], mxg], [mxg, p["Izz"] + p["a66"]]])
    F = np.array([
        [p["Yuv"], p["Yur"] - (m + p["a11"])],
        [p["Nuv"] - (p["a22"] - p["a11"]), p["Nur"] - mxg],
    ])
    return length * np.linalg.solve(M, F)


def margin(p, length=1.33):
    """-max Re(lambda) L/U0 of the sway-yaw eigenvalues (numpy)."""
    return -np.max(np.linalg.eigvals(sway_yaw_matrix(p, length)).real)


def fin_rates(nu, p, T, dr, rudder=RUDDER, stall_angle=math.inf):
    """Eq. 10 with the rudder deflected by dr (docs/theory.md, "Rudder deflection"), written as
    the hull's share of the totals `p` (whose rudder is `rudder`) plus the fin force
    rho cLa Sfin u^2 alpha at xfin, alpha = dr - (v + xfin r)/u the fin's effective angle
    of attack, held within +-stall_angle (its lift stays flat beyond: stall). The force is
    written rho cLa Sfin u clip(|u| dr - (v + xfin r), +-stall_angle |u|), the same for
    u > 0 and defined for any u (a trial stage of an integrator may step past u = 0).
    With no stall this is Eq. 10's totals plus Y = rho cLa Sfin u|u| dr,
    N = rho cLa Sfin xfin u|u| dr, solved with Eq. 10's mass matrix."""
    u, v, r = nu
    share = rudder_share(**rudder)
    hull = {k: (x - share[k] if k in share else x) for k, x in p.items()}
    lift = rudder["rho"] * rudder["cl_alpha"] * rudder["area"]
    a = abs(u) * dr - (v + rudder["arm"] * r)  # u alpha for u > 0
    cap = stall_angle * abs(u)
    force = lift * u * min(max(a, -cap), cap)
    m, mxg = p["m"], p["m"] * p["xg"] + p["a26"]
    M = np.array([[m + p["a22"], mxg], [mxg, p["Izz"] + p["a66"]]])
    dv, dr_ = np.linalg.solve(M, [force, rudder["arm"] * force])
    return eq10_rates(nu, hull, T) + np.array([0.0, dv, dr_])


def fin_jacobian(nu, p, T, dr, rudder=RUDDER):
    """The Jacobian d(u', v', r')/d(u, v, r) of `fin_rates` without stall (u > 0): Eq. 10's
    right-hand side with the rudder term, differentiated by hand, solved with its mass matrix."""
    u, v, r = nu
    m, mxg = p["m"], p["m"] * p["xg"] + p["a26"]
    lift = rudder["rho"] * rudder["cl_alpha"] * rudder["area"]
    yd, nd = lift, lift * rudder["arm"]
    M = np.array([
        [m + p["a11"], 0.0, 0.0],
        [0.0, m + p["a22"], mxg],
        [0.0, mxg, p["Izz"] + p["a66"]],
    ])
    D = np.array([
        [2 * p["Xuu"] * abs(u), (m + p["a22"]) * r, (m + p["a22"]) * v + 2 * mxg * r],
        [p["Yuv"] * v + (p["Yur"] - (m + p["a11"])) * r + 2 * yd * abs(u) * dr,
         2 * p["Yvv"] * abs(v) + p["Yuv"] * u,
         2 * p["Yrr"] * abs(r) + (p["Yur"] - (m + p["a11"])) * u],
        [(p["Nuv"] - (p["a22"] - p["a11"])) * v + (p["Nur"] - mxg) * r + 2 * nd * abs(u) * dr,
         2 * p["Nvv"] * abs(v) + (p["Nuv"] - (p["a22"] - p["a11"])) * u,
         2 * p["Nrr"] * abs(r) + (p["Nur"] - mxg) * u],
    ])
    return np.linalg.solve(M, D)


def hermite_at(branch, p_target):
    """The states x where a continuation branch's piecewise cubic Hermite curve (its points
    and unit tangents, in the chord length of each step) crosses p = p_target: one x per
    crossing, by scipy's brentq on each step (a point exactly at p_target counts once).
    `branch` has `x` (m, n), `p` (m,) and `tangent` (m, n + 1), as `remus_jax.results.Branch`."""
    y = np.concatenate([branch.x, branch.p[:, None]], axis=1)
    out = []
    for i in range(len(branch) - 1):
        a, b = y[i], y[i + 1]
        h = np.linalg.norm(b - a)
        ta, tb = branch.tangent[i] * h, branch.tangent[i + 1] * h

        def curve(s):
            h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
            return h00 * a + h10 * ta + h01 * b + h11 * tb

        g = lambda s: curve(s)[-1] - p_target  # noqa: E731
        if g(0.0) == 0.0:
            out.append(a[:-1])
        elif g(0.0) * g(1.0) < 0:
            out.append(curve(scipy.optimize.brentq(g, 0.0, 1.0, xtol=1e-15))[:-1])
    return out
