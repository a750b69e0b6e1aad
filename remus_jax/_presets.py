"""The built-in REMUS 100 presets as numbers, without JAX: the paper's tables (Tables 5
and 6, a22 corrected), Prestero's nominal rudder pair, the 6-DOF data, the field names of
a vehicle's parts and the fin-share formula (docs/theory.md, "The rudder split").

`remus_jax._vehicle` builds its `preset` vehicles from these tables; `preset_tables`
gives the tables of a preset's vehicle file from them with numpy alone, so that
`remus-jax template --preset NAME` writes its file without starting JAX (the text is the
one writer's, `remus_jax._vehicle_file`). The arithmetic is the vehicle's: the hull's
share is the total less the nominal rudder's share, a total the hull's share plus it, in
float64 as a `Vehicle` computes them, so the text is the same to the last digit.
"""

from __future__ import annotations

import math

import numpy as np

from ._errors import ParameterError

__all__ = ["PRESETS", "check_preset", "fin_share", "preset_tables"]

#: Prestero's (2001b) maximum rudder deflection of the REMUS 100: 13.6 deg, in rad.
DEFAULT_MAX_DEFLECTION = float(np.deg2rad(13.6))

INERTIA_FIELDS = ("m", "Izz", "a11", "a22", "a26", "a66", "xg")
HYDRO_FIELDS = ("Xuu", "Yvv", "Yrr", "Yuv", "Yur", "Nvv", "Nrr", "Nuv", "Nur")
RUDDER_FIELDS = ("rho", "cl_alpha", "area", "arm")
GEOMETRY_FIELDS = ("length", "tail")
#: The 6-DOF parts of a vehicle (`VerticalHull`, docs/sixdof.md): rigid body and
#: hydrostatics, added masses, and the hull's share of the vertical-plane and roll
#: coefficients.
VERTICAL_INERTIA_FIELDS = ("Ixx", "Iyy", "a33", "a44", "a55", "a35", "zg", "W", "B", "K_prop")
VERTICAL_HYDRO_FIELDS = ("Zww", "Zqq", "Zuw", "Zuq", "Mww", "Mqq", "Muw", "Muq", "Kpp")
VERTICAL_FIELDS = VERTICAL_INERTIA_FIELDS + VERTICAL_HYDRO_FIELDS

#: The coefficients that hold a rudder share (`Rudder.share`).
RUDDER_SHARE_FIELDS = ("Yuv", "Yur", "Nuv", "Nur")
#: The coefficients that hold a stern-plane share (`Rudder.plane_share`).
PLANE_SHARE_FIELDS = ("Zuw", "Zuq", "Muw", "Muq")

#: Hull length of the REMUS 100 (Table 1), m.
REMUS_LENGTH = 1.33

#: Axial position of the REMUS 100's tail relative to the centre of buoyancy (m, negative:
#: aft). The hull is 1.33 m long (Table 1) and its centre of buoyancy lies about 0.611 m
#: aft of the nose (Prestero 2001b, hull profile), so the tail is at -(1.33 - 0.611) m.
#: The nominal rudders (xfin = -0.638 m) then sit 0.081 m forward of the tail, on the
#: tail cone; an arm beyond the tail puts them on an extension (a boom).
REMUS_TAIL = -0.719  # -(1.33 - 0.611)

# Prestero (2001b) rudder pair of the REMUS 100 (docs/theory.md, "The rudder split").
NOMINAL_RUDDER = dict(rho=1030.0, cl_alpha=3.12, area=0.00665, arm=-0.638)

# Table 6 (a22 corrected from the extracted text's -17.9 to Prestero's 35.5; docs/theory.md).
TABLE6 = dict(
    m=30.5, Izz=3.45, a11=0.93, a22=35.5, a26=-1.93, a66=4.88, xg=0.0,
    Yrr=0.632, Yur=8.62, Nrr=-94.0, Nur=-6.40,
)

# Table 5: the CFD (Li & Su) and Prestero (2001b) columns.
TABLE5 = {
    "cfd": dict(Xuu=-3.91, Yvv=-100.0, Nvv=7.38, Yuv=-17.9, Nuv=-30.0),
    "prestero": dict(Xuu=-3.87, Yvv=-131.0, Nvv=-3.18, Yuv=-28.6, Nuv=-16.9),
}

#: Names of the built-in presets.
PRESETS = tuple(TABLE5)

# The 6-DOF parts, the same for both presets (docs/sixdof.md, "Data": tables A, B, D, F):
# rigid body and hydrostatics, added masses, and Prestero's vertical totals converted to
# hydro-only (Zuq = -5.22 - a11, Muw = 24.0 - (a33 - a11), Muq = -2.00 - a35).
VERTICAL_TOTALS = dict(
    Ixx=0.177, Iyy=3.45, a33=35.5, a44=0.0704, a55=4.88, a35=1.93, zg=0.0196, W=299.0, B=306.0, K_prop=-0.543,
    Zww=-131.0, Zqq=-0.632, Zuw=-28.6, Zuq=-6.15, Mww=3.18, Mqq=-188.0, Muw=-10.57, Muq=-3.93, Kpp=-0.130,
)


def check_preset(name) -> str:
    """`name` if it is one of `PRESETS`; otherwise a `ParameterError` naming `preset`."""
    if name not in TABLE5:
        raise ParameterError("preset", f"must be one of {', '.join(PRESETS)}", name)
    return name


def fin_share(rho, cl_alpha, area, arm, names, cross: float) -> dict:
    """A fin pair's share of four coefficients (docs/theory.md, "The rudder split";
    docs/sixdof.md, "Control fins"), of numbers, numpy or JAX arrays alike.

    One fin model for both pairs: a lift G = rho cLa Sfin at xfin gives -G in the
    force-velocity term, `cross` G xfin in the force-rate and moment-velocity terms (-1
    for the rudders, +1 for the stern planes, whose z axis points down) and -G xfin^2 in
    the moment-rate term.

    **Arguments:** the fins' `rho` (kg/m^3), `cl_alpha` (1/rad), `area` (m^2) and `arm`
    (m); `names` the four coefficients in that order; `cross` -1.0 or +1.0.

    **Returns:** a dict of the four shares by name.
    """
    lift = rho * cl_alpha * area
    arm_term = -lift * arm if cross < 0 else lift * arm
    return dict(zip(names, (-lift, arm_term, arm_term, -lift * arm**2)))


def preset_tables(name: str, basis: str = "totals") -> dict:
    """The tables of a 3-DOF preset's vehicle file (docs/usage.md, "Vehicle files
    (TOML)"), as `Vehicle.to_toml` writes them for `preset(name)`, computed with numpy.

    **Arguments:** `name` one of `PRESETS`; `basis` "totals" or "hull" (checked by the
    writer).

    **Returns:** a dict of tables (`inertia`, `geometry`, `hydrodynamics`, `rudder`, and
    with "totals" `totals_rudder`), each a dict of floats by key; `rudder` also holds its
    control-surface fields `max_deflection`, `rate_limit`, `stall_angle` (rad, rad/s).
    """
    totals = {**TABLE6, **TABLE5[check_preset(name)]}
    # 0-d float64 arrays, as `Vehicle.from_totals` computes the hull's share (numpy).
    fin = {k: np.asarray(v) for k, v in NOMINAL_RUDDER.items()}
    share = fin_share(**fin, names=RUDDER_SHARE_FIELDS, cross=-1.0)
    hull = {k: np.asarray(totals[k]) - share[k] if k in share else totals[k] for k in HYDRO_FIELDS}
    hydro = {k: hull[k] + share[k] if k in share else hull[k] for k in HYDRO_FIELDS} if basis == "totals" else hull
    tables = {
        "inertia": {k: float(totals[k]) for k in INERTIA_FIELDS},
        "geometry": {"length": REMUS_LENGTH, "tail": REMUS_TAIL},
        "hydrodynamics": {k: float(v) for k, v in hydro.items()},
        "rudder": {**NOMINAL_RUDDER, "max_deflection": DEFAULT_MAX_DEFLECTION, "rate_limit": math.inf,
                   "stall_angle": math.inf},
    }
    if basis == "totals":
        tables["totals_rudder"] = dict(NOMINAL_RUDDER)
    return tables
