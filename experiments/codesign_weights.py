"""The co-design at several prices of the rudder effort: the table of docs/codesign.md.

    python experiments/codesign_weights.py

The problem of remus_jax.reproduce.codesign_stability (the CFD vehicle, 16 Rayleigh(0.3
m/s) currents of any direction with the Monte Carlo's initial disturbances, 40 s, 20
Adam steps per run at learning rate 0.15) for integral line-of-sight path following and
for a heading autopilot, at several weights; prints the table's rows (Markdown).
"""

import jax

jax.config.update("jax_enable_x64", True)

import optax  # noqa: E402

import remus_jax as rj  # noqa: E402

WEIGHTS = {"line of sight": (0.0, 10.0, 100.0, 1000.0), "heading": (0.1, 1.0, 10.0)}


def main():
    v = rj.preset("cfd")
    T = rj.thrust_for_speed(v, rj.tables.DEFAULT_SPEED)
    currents = rj.sample_currents(0, 16, rj.Rayleigh(0.3), rj.Uniform(0, 360))
    disturbances = rj.sample_disturbances(0, 16, rj.tables.DEFAULT_SPEED)
    for name, weights in WEIGHTS.items():
        controller = rj.LineOfSight(ki=0.3) if name == "line of sight" else rj.HeadingAutopilot()
        for w in weights:
            r = rj.codesign(v, T, controller, currents, t1=40.0, weight=w, steps=20, optimiser=optax.adam(0.15),
                            disturbances=disturbances)
            g, p, c = r.gains_only, r.passive_stable, r.codesign
            stable = "" if c.straight_line_stable else " (unstable)"
            print(f"| {name} | {w:g} | {float(g.cost.cost):.4g} | {float(p.cost.cost):.4g} | {r.saving:.0%} | "
                  f"x{c.params['area_scale']:.2f}, x{c.params['arm_scale']:.2f} | {float(c.cost.cost):.4g} | "
                  f"{c.stability_margin:+.2f}{stable} |", flush=True)


if __name__ == "__main__":
    main()
