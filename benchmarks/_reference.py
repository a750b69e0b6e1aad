"""Independent numpy/scipy reference used by the benchmarks (no remus_jax import).

The same equations as tests/reference.py, trimmed to what the benchmarks need.
"""

import numpy as np

RUDDER = dict(rho=1030.0, cl_alpha=3.12, area=0.00665, arm=-0.638)


def rudder_share(rho, cl_alpha, area, arm):
    lift = rho * cl_alpha * area
    return {"Yuv": -lift, "Yur": -lift * arm, "Nuv": -lift * arm, "Nur": -lift * arm**2}


def scaled(p_hull_totals, a, k):
    """Totals with the rudder area x a and arm x k, from totals at the nominal rudder."""
    p = dict(p_hull_totals)
    old = rudder_share(**RUDDER)
    new = rudder_share(RUDDER["rho"], RUDDER["cl_alpha"], RUDDER["area"] * a, RUDDER["arm"] * k)
    for key in old:
        p[key] = p[key] - old[key] + new[key]
    return p


def sway_yaw_matrix(p, length=1.33):
    m, mxg = p["m"], p["m"] * p["xg"] + p["a26"]
    M = np.array([[m + p["a22"], mxg], [mxg, p["Izz"] + p["a66"]]])
    F = np.array([
        [p["Yuv"], p["Yur"] - (m + p["a11"])],
        [p["Nuv"] - (p["a22"] - p["a11"]), p["Nur"] - mxg],
    ])
    return length * np.linalg.solve(M, F)
