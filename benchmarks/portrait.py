"""Benchmark: a phase portrait of 10^4 initial states over 100 s, several ways, in one run
on the same devices.

    python benchmarks/portrait.py --devices 2 [--n 10000] [--t1 100] [--rtol 1e-6] [--scipy-n 40] [--repeat 5]
    python benchmarks/portrait.py --devices 2 --memory 100000   # peak memory of remus_jax for N = 10^5

(a) `remus_jax.phase_portrait` (its defaults: "lanes", linear tails, float64), its chunks
split across `--devices` CPU devices, and the same on one device; on all devices also
without the linear tails, with method="one_system", with dtype=jnp.float32 and with
float32 and no tails (the variants are in VARIANTS below); (b) a loop of scipy.integrate.solve_ivp (RK45) over the
first `--scipy-n` states, one process; (c) a plain
`jax.vmap(lambda y0: diffrax.diffeqsolve(...))`, sharded with `jax.shard_map` over the
same devices (each device vmaps its share) and on one device; (d) the whole batch as one
diffrax system written out here (what "one_system" does, without its checks), one device.
Same tolerances (rtol, atol = rtol / 100) everywhere. Every timing is a first call
(compilation and a run) and then `--repeat` calls, all kept. Every method's error is
measured against tight references: scipy DOP853 (rtol 1e-13) on the scipy subset, and
diffrax Dopri8 (rtol 1e-12) on every state.

Writes docs/benchmarks/portrait.json (portrait_memory.json with --memory; `--out DIR`),
with `--json` also prints it. `python benchmarks/render.py` puts it in the docs.
"""

from __future__ import annotations

import argparse
import resource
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
from jax.sharding import Mesh, NamedSharding, PartitionSpec  # noqa: E402

import remus_jax as rj  # noqa: E402
from remus_jax._fields import eq11  # noqa: E402
from _common import add_output_args, emit, payload, repeat_timing, summarise  # noqa: E402

# How each remus_jax variant is selected: the integration method is a value holding its
# tolerances (`rj.Lanes`, `rj.OneSystem`, `rj.Vmap`), named here by `METHODS`' keys.
# DEFAULT: phase_portrait's defaults; each variant is applied on top of it (and of --chunk).
DEFAULT = {}
VARIANTS = {
    "remus_jax_no_tail": {"tails": False},
    "remus_jax_no_compaction": {"compaction": False},
    "remus_jax_one_system": {"method": "one_system"},
    "remus_jax_vmap_method": {"method": "vmap"},
    "remus_jax_float32": {"dtype": jnp.float32},
    "remus_jax_float32_no_tail": {"dtype": jnp.float32, "tails": False},
}


def with_method(kw, rtol, atol):
    """`kw` with its method name (default "lanes") made a method value at rtol, atol."""
    kw = dict(kw)
    extra = {"compaction": kw.pop("compaction")} if "compaction" in kw else {}
    kw["method"] = rj.tables.METHODS[kw.get("method", "lanes")](rtol=rtol, atol=atol, **extra)
    return kw


def sharded_vmap(solve_one, devices):
    """`jit(shard_map(vmap(solve_one)))` over a 1-D mesh of `devices`: each device vmaps
    its share of the batch (padded to a multiple of the device count); numpy out."""
    mesh = Mesh(np.array(devices), ("batch",))
    spec = PartitionSpec("batch")
    # check_vma=False: diffrax's loops mix replicated constants and per-device values.
    f = jax.jit(jax.shard_map(jax.vmap(solve_one), mesh=mesh, in_specs=spec, out_specs=spec, check_vma=False))
    sharding = NamedSharding(mesh, spec)

    def run(y0):
        n, pad = len(y0), (-len(y0)) % len(devices)
        y = np.concatenate([y0, np.repeat(y0[-1:], pad, axis=0)]) if pad else y0
        return np.asarray(f(jax.device_put(jnp.asarray(y), sharding)))[:n]

    return run


def memory(args, v, T, rtol, atol, base):
    y0 = rj.sample_box(args.memory, 1.5, seed=0)
    run = lambda: rj.phase_portrait(v, T, y0, t1=args.t1, **with_method(base, rtol, atol))  # noqa: E731
    t0 = time.perf_counter()
    p = run()
    first = time.perf_counter() - t0
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    _, t = repeat_timing(run, args.repeat, items=args.memory, devices=len(jax.devices()), warm=False)
    t["first_call_s"] = first
    return payload("portrait_memory",
                   sizes={"n": args.memory, "t1": args.t1, "rtol": rtol, "atol": atol, "repeat": args.repeat,
                          "devices": len(jax.devices()), "chunk": args.chunk or "default"},
                   timings={"remus_jax": t},
                   results={"peak_rss_mib_after_first_call": peak_mib,
                            "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                            "failed": int(p.failed)})


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=10_000)
    ap.add_argument("--t1", type=float, default=100.0)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--scipy-n", type=int, default=40)
    ap.add_argument("--memory", type=int, default=0, help="only measure peak memory and time of remus_jax for this N")
    ap.add_argument("--devices", type=int, default=1, help="CPU devices for every method that can use them")
    ap.add_argument("--chunk", type=int, default=None,
                    help="states per chunk of remus_jax (default: phase_portrait's); chunks are what is split across devices")
    ap.add_argument("--repeat", type=int, default=5, help="timed calls of each method after its first call")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    rtol, atol = args.rtol, args.rtol / 100
    base = DEFAULT | ({} if args.chunk is None else {"chunk": args.chunk})
    v = rj.preset("cfd")
    T = float(rj.thrust_for_speed(v, 1.5))
    if args.memory:
        doc = memory(args, v, T, rtol, atol, base)
        log(f"N = {args.memory}: peak RSS {doc['results']['peak_rss_mib']:.0f} MiB, "
            f"{doc['timings']['remus_jax']['per_s']['median']:.0f} trajectories/s (median)")
        emit("portrait_memory", doc, args, log)
        return

    n, k = args.n, args.repeat
    y0 = rj.sample_box(n, 1.5, seed=0)
    devs = jax.devices()
    D = len(devs)
    timings, finals = {}, {}

    def record(name, fn, devices):
        out, timings[name] = repeat_timing(fn, k, items=n, devices=devices)
        t = timings[name]
        log(f"{name} on {devices} device(s): median {t['per_s']['median']:.0f} trajectories/s "
            f"[{t['per_s']['min']:.0f}-{t['per_s']['max']:.0f}], first call {t['first_call_s']:.2f} s")
        return out

    def portrait(**kw):
        return lambda: rj.phase_portrait(v, T, y0, t1=args.t1, **with_method(base | kw, rtol, atol))

    # (a) the package
    pa = record("remus_jax", portrait(), D)
    if D > 1:
        p1 = record("remus_jax_1_device", portrait(devices=devs[:1]), 1)
    ports = {name: record(name, portrait(**kw), D) for name, kw in VARIANTS.items()}
    finals["remus_jax"] = pa.final
    finals.update({name: p.final for name, p in ports.items()})

    # (c) plain vmap over diffeqsolve, sharded over the same devices, and on one
    model = rj.compile_model(v, T)
    term = diffrax.ODETerm(lambda t, y, a: rj.rates(model, y))

    def solve(solver, rt, at):
        return lambda y: diffrax.diffeqsolve(
            term, solver, 0.0, args.t1, None, y,
            stepsize_controller=diffrax.PIDController(rtol=rt, atol=at), max_steps=100_000).ys[-1]

    plain = sharded_vmap(solve(diffrax.Tsit5(), rtol, atol), devs)
    finals["plain_vmap"] = record("plain_vmap", lambda: plain(y0), D)
    if D > 1:
        plain1 = sharded_vmap(solve(diffrax.Tsit5(), rtol, atol), devs[:1])
        yc1 = record("plain_vmap_1_device", lambda: plain1(y0), 1)

    # A tight reference for every state (Dopri8, rtol 1e-12, atol 1e-14): the error of
    # each method over the whole batch, not only the scipy subset.
    yt = sharded_vmap(solve(diffrax.Dopri8(), 1e-12, 1e-14), devs)(y0)

    # (d) one system, structure of arrays, max-norm step control, one device
    c = rj.reduced_coefficients(v)

    def soa(t, y, a):
        d = eq11(jnp.stack(y, axis=-1), c, T)
        return (d[:, 0], d[:, 1], d[:, 2])

    @jax.jit
    def one_system(y0):
        return diffrax.diffeqsolve(
            diffrax.ODETerm(soa), diffrax.Tsit5(), 0.0, args.t1, None, tuple(y0.T),
            stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol, norm=optx.max_norm), max_steps=1_000_000,
        ).ys

    yd = record("one_system_written_out", lambda: one_system(jnp.asarray(y0)), 1)
    yd = np.stack([np.asarray(x)[-1] for x in yd], axis=-1)

    # (b) scipy loop over a subset, one process
    n_s = min(args.scipy_n, n)
    cf = {key: float(getattr(c, key)) for key in ("A", "D", "alpha", "inv_m11", "G", "H", "K", "M", "I", "J", "L", "N")}

    def scipy_loop(method="RK45", rt=rtol, at=atol):
        return np.array([scipy.integrate.solve_ivp(lambda t, x: _rates_np(x, cf, T), (0.0, args.t1), y,
                                                   method=method, rtol=rt, atol=at).y[:, -1] for y in y0[:n_s]])

    walls = []
    for _ in range(k):
        t0 = time.perf_counter()
        ys = scipy_loop()
        walls.append(time.perf_counter() - t0)
    timings["scipy_loop"] = summarise(walls, items=n_s, devices=1)
    log(f"scipy_loop: median {timings['scipy_loop']['per_s']['median']:.1f} trajectories/s ({n_s} states)")
    finals["scipy_loop"] = ys
    ref = scipy_loop("DOP853", 1e-13, 1e-14)  # a tight reference on the subset

    err_all = {name: float(np.max(np.abs(np.asarray(f) - yt))) for name, f in finals.items() if name != "scipy_loop"}
    err_sub = {name: float(np.max(np.abs(np.asarray(f)[:n_s] - ref))) for name, f in finals.items()}
    log("max |final - tight reference| over all states: " + ", ".join(f"{a} {e:.1e}" for a, e in err_all.items()))

    def ratio(a, b):
        assert timings[a]["devices"] == timings[b]["devices"], (a, b)  # like with like
        return timings[a]["per_s"]["median"] / timings[b]["per_s"]["median"]

    one = "_1_device" if D > 1 else ""
    ratios = {
        "remus_jax_vs_plain_vmap": ratio("remus_jax", "plain_vmap"),
        "remus_jax_vs_plain_vmap_1_device": ratio("remus_jax" + one, "plain_vmap" + one),
        "remus_jax_1_device_vs_scipy_loop": ratio("remus_jax" + one, "scipy_loop"),
        "remus_jax_vs_no_tail": ratio("remus_jax", "remus_jax_no_tail"),
        "remus_jax_vs_no_compaction": ratio("remus_jax", "remus_jax_no_compaction"),
        "remus_jax_vs_one_system": ratio("remus_jax", "remus_jax_one_system"),
        "remus_jax_float32_vs_float64": ratio("remus_jax_float32", "remus_jax"),
        "remus_jax_float32_vs_float64_no_tail": ratio("remus_jax_float32_no_tail", "remus_jax_no_tail"),
    }
    if D > 1:
        ratios["remus_jax_devices_vs_1_device"] = timings["remus_jax"]["per_s"]["median"] / timings[
            "remus_jax_1_device"]["per_s"]["median"]
        ratios["plain_vmap_devices_vs_1_device"] = timings["plain_vmap"]["per_s"]["median"] / timings[
            "plain_vmap_1_device"]["per_s"]["median"]
    p32 = ports["remus_jax_float32"]
    results = {
        "ratios": ratios,
        "max_abs_err_vs_tight": err_all, "tight": "diffrax Dopri8 rtol 1e-12, atol 1e-14, every state",
        "max_abs_err_vs_reference": err_sub, "reference": f"scipy DOP853 rtol 1e-13 on the first {n_s} states",
        "max_abs_diff_plain_vmap": float(np.max(np.abs(pa.final - finals["plain_vmap"]))),
        "max_abs_diff_one_system_written_out": float(np.max(np.abs(pa.final - yd))),
        "max_abs_diff_lanes_vs_one_system": float(np.max(np.abs(pa.final - ports["remus_jax_one_system"].final))),
        "max_abs_diff_float32_vs_float64": float(np.max(np.abs(pa.final - p32.final))),
        "max_abs_diff_no_compaction": float(np.max(np.abs(pa.final - ports["remus_jax_no_compaction"].final))),
        "float32_same_fates": bool(np.array_equal(pa.fate, p32.fate)),
        "failed": int(pa.failed),
        "settling_s": pa.settling,
        "basin_fractions": pa.basin_fractions,
    }
    if D > 1:
        results["max_abs_diff_1_device"] = float(np.max(np.abs(pa.final - p1.final)))
        results["max_abs_diff_plain_vmap_1_device"] = float(np.max(np.abs(finals["plain_vmap"] - yc1)))
    doc = payload("portrait", sizes={"n": n, "t1": args.t1, "rtol": rtol, "atol": atol, "scipy_n": n_s,
                                     "repeat": k, "devices": D, "chunk": args.chunk or "default"},
                  timings=timings, results=results)
    emit("portrait", doc, args, log)


def _rates_np(x, c, T):
    # The scipy loop evaluates Eq. 11 in plain Python floats with the package's Eq. 12
    # coefficients (the fairest fast right-hand side for solve_ivp).
    u, v, r = x
    return np.array([
        c["A"] * v * r + c["D"] * r * r + c["alpha"] * u * abs(u) + T * c["inv_m11"],
        c["G"] * u * v + c["H"] * u * r + c["K"] * v * abs(v) + c["M"] * r * abs(r),
        c["I"] * u * v + c["J"] * u * r + c["L"] * v * abs(v) + c["N"] * r * abs(r),
    ])


if __name__ == "__main__":
    main()
