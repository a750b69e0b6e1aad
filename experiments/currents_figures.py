"""The example current fields of docs/currents.md ("Example fields"): the three kinds of
`remus-jax current-example` (a tide, a vortex, a shear) as the files hold them, read
back as `GriddedCurrent`s: the tide with closed-loop vehicle tracks through it (a few
samples of a Monte Carlo run over tidal phases, `rj.run_montecarlo(...,
current_field=...)` under line of sight), the vortex and the shear with drifters (water
particles).

    python experiments/currents_figures.py [--out DIR]

Writes DIR/currents_tidal.png, DIR/currents_vortex.png and DIR/currents_shear.png
(default DIR: docs/figures), DIR/currents_tidal.json (the drawn samples' numbers, which
the caption in docs/currents.md quotes) and prints what each vehicle and drifter did.
"""

import argparse
import json
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax import currents, plotting  # noqa: E402
from remus_jax.currents import example_dataset  # noqa: E402

#: The tide's Monte Carlo: samples, horizon (s), and the seed; the figure draws the
#: `TIDE_PANELS` samples whose tidal phases lie nearest a quarter period apart.
TIDE_SAMPLES, TIDE_HORIZON, TIDE_SEED, TIDE_PANELS = 8, 600.0, 0, 4
#: The area drawn around the tracks ((north), (east)) (m).
TIDE_EXTENT = ((-200.0, 1300.0), (-500.0, 500.0))


def tide_tracks(tide):
    """A closed-loop Monte Carlo in the example tide (the CLI's `--autopilot los`: integral
    line of sight along the earth x axis, north, with the heading autopilot) from the
    grid's centre, each sample at its own tidal phase (a time offset uniform over one M2
    period): the result, with every sample's track kept."""
    v = rj.preset("cfd")
    los = rj.LineOfSight(ki=0.4, autopilot=rj.HeadingAutopilot())
    return rj.run_montecarlo(v, rj.thrust_for_speed(v, 1.5), TIDE_SAMPLES, speed=0.0, horizon=TIDE_HORIZON,
                             seed=TIDE_SEED, controller=los, current_field=tide, keep_tracks=TIDE_SAMPLES,
                             field_variation={"time_offset": rj.Uniform(0.0, currents.TIDAL_PERIODS["M2"])})


def tide_panels(r) -> np.ndarray:
    """The samples drawn: for each of `TIDE_PANELS` phases a quarter period apart, the
    sample whose time offset lies nearest it (each sample once), in time order."""
    period = currents.TIDAL_PERIODS["M2"]
    left, chosen = list(range(len(r.field_time_offset))), []
    for target in np.arange(TIDE_PANELS) * period / TIDE_PANELS:
        gap = [abs((r.field_time_offset[i] - target + period / 2) % period - period / 2) for i in left]
        chosen.append(left.pop(int(np.argmin(gap))))
    return np.array(sorted(chosen, key=lambda i: r.field_time_offset[i]))


def tide_figure(tide, r):
    """One panel per drawn sample (`tide_panels`): the tide at that sample's start (its
    time offset) and its earth-frame track over the horizon, the intended track (the x
    axis) dashed."""
    order = tide_panels(r)
    starts = r.field_time_offset[order]
    fig = plotting.plot_current_field(tide, starts, nodes=6, extent=TIDE_EXTENT,
                                      title=f"Example field --kind tidal (M2, 0.3 m/s): {len(order)} of "
                                      f"{TIDE_SAMPLES} closed-loop Monte Carlo samples over {TIDE_HORIZON:g} s "
                                      "(line of sight along north), each at its own tidal phase")
    panels = fig.axes[:len(order)]  # (the panels first, then the colour bar)
    for ax, i, t0 in zip(panels, order, starts):
        track = r.tracks[i]
        c = np.asarray(tide.earth_velocity(t0, np.zeros(2)))
        ax.axvline(0.0, color="white", lw=1, ls="--", label="intended track")
        ax.plot(track[:, 1], track[:, 0], color="tab:red", lw=2, label=f"vehicle: {track[-1, 0]:.0f} m north")
        ax.plot(track[:1, 1], track[:1, 0], "o", color="tab:red", mfc="none")
        ax.set_title(f"start t0 = {t0 / 3600:.2f} h\ntide ({c[0]:+.2f}, {c[1]:+.2f}) m/s (north, east)", fontsize=9,
                     pad=16)
        ax.legend(loc="upper center", fontsize=7, framealpha=0.85)
    return fig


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
    r = tide_tracks(tide)
    rows = []
    for i in tide_panels(r):
        c = np.asarray(tide.earth_velocity(r.field_time_offset[i], np.zeros(2)), float)
        rows.append({"sample": int(i), "time_offset_h": float(r.field_time_offset[i] / 3600),
                     "tide_north_m_s": float(c[0]), "tide_east_m_s": float(c[1]), "final_x_m": float(r.final_x[i]),
                     "water_x_m": float(r.water_x[i]), "cross_track_max_m": float(r.cross_track[i]),
                     "status": rj.Status(int(r.status[i])).name})
        print(f"tidal: sample {i} from t0 = {rows[-1]['time_offset_h']:.2f} h: {r.final_x[i]:.1f} m north, "
              f"{r.water_x[i]:.1f} m through the water, largest |cross-track| {r.cross_track[i]:.3f} m "
              f"(status {rows[-1]['status']})")
    (out / "currents_tidal.json").write_text(json.dumps(
        {"samples": TIDE_SAMPLES, "horizon_s": TIDE_HORIZON, "seed": TIDE_SEED, "controller": r.controller,
         "drawn": rows}, indent=1) + "\n")
    print(plotting.save(tide_figure(tide, r), out / "currents_tidal"))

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
