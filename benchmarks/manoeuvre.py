"""Benchmark: a batch of turning circles over a grid of designs and rudder angles, in one
compiled call, against a loop of scipy.

    python benchmarks/manoeuvre.py [--devices 2] [--designs 100] [--angles 100] [--scipy-n 20] [--repeat 3] [--rtol 1e-8]

The batch is `--designs` rudder arms (factors 1 to 3 of the CFD preset's) times
`--angles` rudder angles (2 deg to the maximum deflection), each a turning circle from
straight running at 1.5 m/s: the heading change followed to 90 and 180 deg (located on
the dense output), and the steady turn: the relative state settled on from 180 deg (until
it stops changing), polished by Newton's method.

(a) `remus_jax.turning_test` (lanes integrator, its defaults but rtol `--rtol`, atol
rtol/100), on one device, and with `--devices` D > 1 also on all D CPU devices (its
chunks split across them); (b) the same written as a plain `jax.vmap` of three
`diffrax.diffeqsolve` (two with a `diffrax.Event` and a Newton root finder, one settling
the relative state for the whole 100 L/U0; no polish), one device; (c) a loop of
`scipy.integrate.solve_ivp` (RK45, same tolerances; terminal events for 90 and 180 deg;
the relative state settled on its own from there until it stops changing (at most 100
L/U0), a terminal event, then
`scipy.optimize.fsolve`, as remus_jax does) over `--scipy-n` items spread evenly over
the grid, one process, on Eq. 11 in plain Python floats with the package's Eq. 12
coefficients. Every result is compared with a tight scipy reference (DOP853, rtol 1e-12)
on the scipy items. Every timing is a first call (compilation and a run) and then
`--repeat` calls, all kept.

Writes docs/benchmarks/manoeuvre.json (`--out DIR`), with `--json` also prints it.
`python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import jax

jax.config.update("jax_enable_x64", True)
if "--devices" in sys.argv:  # before JAX starts its backend
    jax.config.update("jax_num_cpu_devices", int(sys.argv[sys.argv.index("--devices") + 1]))

import diffrax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
import optimistix as optx  # noqa: E402
import scipy.integrate  # noqa: E402
import scipy.optimize  # noqa: E402

import remus_jax as rj  # noqa: E402
from _common import add_output_args, emit, payload, repeat_timing, summarise  # noqa: E402

QUANTITIES = ("advance", "transfer", "tactical_diameter", "steady_diameter")


def coefficients(vehicle):
    c = rj.reduced_coefficients(vehicle)
    return {k: float(getattr(c, k)) for k in ("A", "D", "alpha", "inv_m11", "G", "H", "K", "M", "I", "J", "L", "N",
                                               "P", "Q")}


def _nu_rates_np(y, c, T, dr):
    # Eq. 11 with the rudder term, in plain Python floats (the fairest fast right-hand side).
    u, v, r = y[0], y[1], y[2]
    uu = u * abs(u)
    return [c["A"] * v * r + c["D"] * r * r + c["alpha"] * uu + T * c["inv_m11"],
            c["G"] * u * v + c["H"] * u * r + c["K"] * v * abs(v) + c["M"] * r * abs(r) + c["P"] * uu * dr,
            c["I"] * u * v + c["J"] * u * r + c["L"] * v * abs(v) + c["N"] * r * abs(r) + c["Q"] * uu * dr]


def _rates_np(y, c, T, dr):
    u, v, r, _, _, psi = y
    return _nu_rates_np(y, c, T, dr) + [u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi),
                                        r]


def scipy_turning(c, T, dr, settle, method="RK45", rtol=1e-8, atol=1e-10, L=1.33, settle_rate=1e-7):
    """One turning circle with scipy, as remus_jax computes it: the heading change to 90
    and 180 deg (6 states, terminal events), then the relative state settled on from there
    (3 states) and polished by fsolve. Returns (advance, transfer, tactical diameter,
    steady diameter)."""
    f = lambda t, y: _rates_np(y, c, T, dr)  # noqa: E731
    y0 = [math.sqrt(T * c["inv_m11"] / -c["alpha"]), 0.0, 0.0, 0.0, 0.0, 0.0]
    y, t, at = y0, 0.0, []
    for level in (math.pi / 2, math.pi):
        ev = lambda t, y, level=level: abs(y[5]) - level  # noqa: E731
        ev.terminal = True
        s = scipy.integrate.solve_ivp(f, (t, t + 1000.0), y, method=method, rtol=rtol, atol=atol, events=ev)
        t, y = s.t_events[0][0], s.y_events[0][0]
        at.append(y)
    # Settled once |(u', v', r' L)| L/U0^2 < settle_rate, as remus_jax's default (0.1 settle_tol).
    U0 = y0[0]

    def rest(t, y):
        d = _nu_rates_np(y, c, T, dr)
        return (d[0] ** 2 + d[1] ** 2 + (d[2] * L) ** 2) * (L / U0**2) ** 2 - settle_rate**2

    rest.terminal, rest.direction = True, -1
    s = scipy.integrate.solve_ivp(lambda t, y: _nu_rates_np(y, c, T, dr), (0.0, settle), at[1][:3], method=method,
                                  rtol=rtol, atol=atol, events=rest)
    nu, *_ = scipy.optimize.fsolve(lambda x: _nu_rates_np(x, c, T, dr), s.y[:, -1], xtol=1e-13, full_output=True)
    return at[0][3], abs(at[0][4]), abs(at[1][4]), 2 * math.hypot(nu[0], nu[1]) / abs(nu[2])


def plain_vmap(model_of, settle, rtol, atol):
    """The batch as a plain vmap of diffeqsolve with diffrax Events (no polish)."""
    from remus_jax._fields import vector_field

    def solve(model, y0, t0, t1, dr, level):
        cond = None if level is None else (lambda t, y, args, **kw: jnp.abs(y[5]) - level)
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(vector_field), diffrax.Tsit5(), t0, t1, None, y0, args=(model, rj.CalmWater(), dr),
            saveat=diffrax.SaveAt(t1=True), stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
            event=None if cond is None else diffrax.Event(cond, root_finder=optx.Newton(rtol=1e-12, atol=1e-12)),
            max_steps=100_000, throw=False)
        return sol.ts[-1], sol.ys[-1]

    def one(model, dr):
        y0 = jnp.stack([model.U0, 0.0, 0.0, 0.0, 0.0, 0.0])
        t90, y90 = solve(model, y0, 0.0, 1000.0, dr, jnp.pi / 2)
        t180, y180 = solve(model, y90, t90, t90 + 1000.0, dr, jnp.pi)
        _, yend = solve(model, y0[:3], 0.0, settle, dr, None)
        return jnp.stack([y90[3], jnp.abs(y90[4]), jnp.abs(y180[4]),
                          2 * jnp.hypot(yend[0], yend[1]) / jnp.abs(yend[2])])

    return jax.jit(jax.vmap(one))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--designs", type=int, default=100, help="rudder arm factors, 1 to 3")
    ap.add_argument("--angles", type=int, default=100, help="rudder angles, 2 deg to the maximum deflection")
    ap.add_argument("--scipy-n", type=int, default=20,
                    help="items of the batch run by the scipy loop (spread evenly over the grid)")
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--devices", type=int, default=1, help="CPU devices: remus_jax also runs on all of them when > 1")
    ap.add_argument("--repeat", type=int, default=3, help="timed calls of each method after its first call")
    ap.add_argument("--no-plain-vmap", action="store_true", help="skip (b)")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    rtol, atol, k = args.rtol, args.rtol / 100, args.repeat

    base = rj.preset("cfd")
    T = float(rj.thrust_for_speed(base, 1.5))
    arms = np.linspace(1.0, 3.0, args.designs)
    designs = [rj.scale_rudder(base, arm_scale=a) for a in arms]
    batch = rj.stack_vehicles(designs)
    angles = np.linspace(math.radians(2.0), float(base.rudder.max_deflection), args.angles)
    n = args.designs * args.angles
    settle = 100 * base.hull.length / 1.5
    timings = {}

    def record(name, fn, items, devices=1):
        out, timings[name] = repeat_timing(fn, k, items=items, devices=devices)
        t = timings[name]
        log(f"{name} on {devices} device(s): median {t['per_s']['median']:.1f} turning circles/s "
            f"[{t['per_s']['min']:.1f}-{t['per_s']['max']:.1f}], first call {t['first_call_s']:.2f} s")
        return out

    # (a) the package, one compiled call for the whole grid
    method = rj.Lanes(rtol=rtol, atol=atol)
    devs = jax.devices()
    res = record("remus_jax", lambda: rj.turning_test(batch, T, angles, method=method, devices=devs[:1]), n)
    if len(devs) > 1 and n <= 1024 * len(devs) // 2:
        log(f"{n} circles are fewer than one chunk of 1,024 per device: not run on all devices")
        devs = devs[:1]
    if len(devs) > 1:
        every = record("remus_jax_all_devices", lambda: rj.turning_test(batch, T, angles, method=method, devices=devs),
                       n, len(devs))
        # The render says "the same circles, bitwise" for this row: checked here.
        assert all(np.array_equal(getattr(every, q), getattr(res, q), equal_nan=True) for q in QUANTITIES)
    got = np.stack([getattr(res, q) for q in QUANTITIES], axis=-1).reshape(n, 4)

    # (b) a plain vmap of diffeqsolve with events
    if not args.no_plain_vmap:
        models = rj.compile_model(batch, jnp.full(args.designs, T))
        lane_models = jax.tree.map(lambda a: jnp.repeat(a, args.angles), models)
        drs = jnp.tile(jnp.asarray(angles), args.designs)
        f = plain_vmap(None, settle, rtol, atol)
        plain = np.asarray(record("plain_vmap_events", lambda: f(lane_models, drs), n))

    # (c) scipy loop over items spread evenly over the grid (slow turns and fast), one process
    m = min(args.scipy_n, n)
    picks = np.unique(np.linspace(0, n - 1, m).round().astype(int))
    m = picks.size
    items = [(i // args.angles, i % args.angles) for i in picks]
    coeffs = [coefficients(d) for d in designs]
    walls = []
    for _ in range(k):
        t0 = time.perf_counter()
        sc = np.array([scipy_turning(coeffs[i], T, angles[j], settle, rtol=rtol, atol=atol) for i, j in items])
        walls.append(time.perf_counter() - t0)
    timings["scipy_loop"] = summarise(walls, items=m, devices=1)
    log(f"scipy_loop: median {timings['scipy_loop']['per_s']['median']:.1f} turning circles/s ({m} items)")
    ref = np.array([scipy_turning(coeffs[i], T, angles[j], settle, method="DOP853", rtol=1e-12, atol=1e-12)
                    for i, j in items])

    def rel_err(a):
        return float(np.max(np.abs(a[picks] - ref) / np.abs(ref)))

    errors = {"remus_jax": rel_err(got), "scipy_loop": float(np.max(np.abs(sc - ref) / np.abs(ref)))}
    if not args.no_plain_vmap:
        errors["plain_vmap_events"] = rel_err(plain)
    log("max relative error vs tight reference: " + ", ".join(f"{a} {e:.1e}" for a, e in errors.items()))

    def ratio(a, b):
        return timings[a]["per_s"]["median"] / timings[b]["per_s"]["median"]

    ratios = {"remus_jax_vs_scipy_loop": ratio("remus_jax", "scipy_loop")}
    if len(devs) > 1:
        ratios["remus_jax_all_devices_vs_scipy_loop"] = ratio("remus_jax_all_devices", "scipy_loop")
        ratios["remus_jax_all_devices_vs_one"] = ratio("remus_jax_all_devices", "remus_jax")
    if not args.no_plain_vmap:
        ratios["remus_jax_vs_plain_vmap_events"] = ratio("remus_jax", "plain_vmap_events")
    log(", ".join(f"{a} {r:.1f}x" for a, r in ratios.items()))
    results = {
        "ratios": ratios,
        "max_rel_err_vs_reference": errors,
        "reference": f"scipy DOP853 rtol 1e-12 on {m} items spread evenly over the grid",
        "quantities": list(QUANTITIES),
        "failed": int(np.sum(~res.ok)),
        "status_counts": {rj.Status(int(s)).name: int(c) for s, c in
                          zip(*np.unique(res.status, return_counts=True))},
        "tactical_diameter_m_range": [float(np.nanmin(res.tactical_diameter)), float(np.nanmax(res.tactical_diameter))],
    }
    doc = payload("manoeuvre", sizes={"designs": args.designs, "angles": args.angles, "n": n, "rtol": rtol,
                                      "atol": atol, "scipy_n": m, "repeat": k, "devices": len(devs)},
                  timings=timings, results=results)
    emit("manoeuvre", doc, args, log)


if __name__ == "__main__":
    main()
