"""The 6-DOF figures of README.md and docs/sixdof.md ("Figures"): the vertical stability
map over speed and stern-plane area with the Hopf curve, the -5 deg stern-plane step's
depth and pitch, and the 13.6 deg turning circle's track in 3-D.

    python experiments/sixdof_figures.py [--out DIR]

Writes DIR/sixdof_stability_map.png, DIR/sixdof_step.png and DIR/sixdof_track.png
(default DIR: docs/figures) and prints the Hopf speeds drawn.
"""

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax import plotting  # noqa: E402
from remus_jax import sixdof  # noqa: E402

SPEEDS = np.linspace(0.1, 3.0, 30)  # the Hopf speed's default grid (critical_speed_vs_scale)
AREAS = np.linspace(0.25, 2.5, 19)
RUDDER = np.deg2rad(13.6)  # the turning circle of docs/sixdof.md, "3-D manoeuvres"


def main(argv=None):
    ap = argparse.ArgumentParser(prog="experiments/sixdof_figures.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "figures"),
                    help="output folder (default: docs/figures)")
    out = Path(ap.parse_args(argv).out)
    out.mkdir(parents=True, exist_ok=True)
    vehicles = {"cfd, B = 306 N": rj.preset("cfd", dof=6),
                "cfd, neutral (B = W)": rj.preset("cfd", dof=6, neutral=True)}
    neutral = vehicles["cfd, neutral (B = W)"]

    # The map needs a level trim at every speed: the neutral vehicle (with B = 306 N the
    # trim branch folds below about 0.89 m/s, docs/sixdof.md, "Trim").
    smap = sixdof.vertical_stability_map(neutral, SPEEDS, AREAS)
    hopf = sixdof.critical_speed_vs_scale(neutral, AREAS)
    for a, U in zip(AREAS, hopf):
        print(f"area x{a:.3f}: Hopf speed {U:.4f} m/s")
    fig = plotting.plot_vertical_stability_map(
        smap, hopf, title="Heave-pitch stability of the neutral cfd vehicle at its level trim")
    print(plotting.save(fig, out / "sixdof_stability_map"))

    steps = [(name, sixdof.stern_plane_step(v)) for name, v in vehicles.items()]
    fig = plotting.plot_depth_pitch(steps, title="Stern-plane step of -5 deg from the level trim at 1.5 m/s")
    print(plotting.save(fig, out / "sixdof_step"))

    runs = {}
    for name, v in vehicles.items():
        tr = sixdof.trim(v, 1.5)
        runs[name] = sixdof.simulate6(v, 15.0, np.asarray(tr.state), rudder=RUDDER, planes=float(tr.stern_plane),
                                      ts=np.linspace(0.0, 15.0, 301))
    fig = plotting.plot_track3d(runs, title="13.6 deg rudder step from the level trim at 1.5 m/s, 15 s")
    print(plotting.save(fig, out / "sixdof_track"))


if __name__ == "__main__":
    main()
