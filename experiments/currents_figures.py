"""The example current fields of docs/currents.md ("Example fields"): the three kinds of
`remus-jax current-example` (a tide, a vortex, a shear) as the files hold them, read
back as `GriddedCurrent`s, with drifters (water particles) through them.

    python experiments/currents_figures.py [--out DIR]

Writes DIR/currents_tidal.png, DIR/currents_vortex.png and DIR/currents_shear.png
(default DIR: docs/figures) and prints what each drifter did.
"""

import argparse
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from remus_jax import currents, plotting  # noqa: E402
from remus_jax.currents import example_dataset  # noqa: E402

#: The tide's panels: a quarter of the M2 period apart (3.1 h).
TIDE_TIMES = np.array([0.0, 0.25, 0.5, 0.75]) * currents.TIDAL_PERIODS["M2"]


def drift(current, start, t1, dt=10.0):
    """A water particle's path from `start` (x_N, y_E) (m) over [0, t1] s: classical RK4
    of x' = c(t, x) with a step of `dt` s, positions every step."""
    n = int(round(t1 / dt))

    def f(t, x):
        return current.earth_velocity(t, x)

    def step(x, k):
        t = k * dt
        k1 = f(t, x)
        k2 = f(t + dt / 2, x + dt / 2 * k1)
        k3 = f(t + dt / 2, x + dt / 2 * k2)
        k4 = f(t + dt, x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x, x

    _, xs = jax.jit(lambda x0: jax.lax.scan(step, x0, jnp.arange(n)))(jnp.asarray(start, float))
    return np.concatenate([np.asarray(start, float)[None], np.asarray(xs)])


def main(argv=None):
    ap = argparse.ArgumentParser(prog="experiments/currents_figures.py", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "docs" / "figures"),
                    help="output folder (default: docs/figures)")
    out = Path(ap.parse_args(argv).out)
    out.mkdir(parents=True, exist_ok=True)
    fields = {kind: currents.GriddedCurrent.from_dataset(example_dataset(kind))
              for kind in ("tidal", "vortex", "shear")}

    tide = fields["tidal"]
    # Over a whole period the water moves 2 a / w = 4.3 km to and fro along the major axis,
    # more than the 4 km grid: the drifter runs for half a period, from 1 km south.
    half = 0.5 * currents.TIDAL_PERIODS["M2"]
    path = drift(tide, (-1000.0, 0.0), half)
    print(f"tidal: the drifter from 1 km south of the centre is at ({path[-1, 0]:.1f}, {path[-1, 1]:.1f}) m after "
          f"{half / 3600:.2f} h, {path[:, 0].max() + 1000:.0f} m north at most (a / w = 0.3 m/s / (2 pi / 12.42 h) "
          "= 2.1 km)")
    fig = plotting.plot_current_field(tide, TIDE_TIMES, nodes=11,
                                      tracks={"drifter from 1 km south, over half a period (6.2 h)": path},
                                      title="Example field --kind tidal: an M2 tide of 0.3 m/s (minor axis 0.075 m/s), "
                                      "a quarter period apart")
    print(plotting.save(fig, out / "currents_tidal"))

    vortex = fields["vortex"]
    path = drift(vortex, (0.0, 800.0), 4 * 3600.0)
    r = np.hypot(path[:, 0], path[:, 1])
    print(f"vortex: the drifter from 800 m east stays between {r.min():.2f} and {r.max():.2f} m from the centre "
          "over 4 h (a circle in the analytic vortex; the grid's interpolation moves it)")
    fig = plotting.plot_current_field(vortex, nodes=21, tracks={"drifter from 800 m east, over 4 h": path},
                                      title="Example field --kind vortex: a Lamb-Oseen vortex, peak 0.3 m/s at 448 m "
                                      "(core radius 400 m)")
    print(plotting.save(fig, out / "currents_vortex"))

    shear = fields["shear"]
    starts = {"drifter from 1 km west, over 1 h": (-1500.0, -1000.0),
              "drifter from 1 km east, over 1 h": (-1500.0, 1000.0)}
    paths = {label: drift(shear, s, 3600.0) for label, s in starts.items()}
    for label, p in paths.items():
        print(f"shear: the {label} ran {p[-1, 0] - p[0, 0]:.0f} m north")
    fig = plotting.plot_current_field(shear, nodes=21, style="streamlines", tracks=paths,
                                      title="Example field --kind shear: 0.3 m/s north at the centre, 1e-4 1/s across")
    print(plotting.save(fig, out / "currents_shear"))


if __name__ == "__main__":
    main()
