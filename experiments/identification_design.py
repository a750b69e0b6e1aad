"""Which manoeuvre identifies which coefficient (docs/identification.md): the Fisher
information of candidate manoeuvres and a D-optimal choice among them and their pairs.

    python experiments/identification_design.py [--duration 60] [--rate 10] [--repeat 3] [--out DIR] [--json]

The candidates, each `--duration` s at `--rate` Hz from straight running at 1.5 m/s, of the
CFD preset (`remus_jax.identification.manoeuvre_run`): turning circles at 5, 10 and 13.6 deg
of rudder, zig-zags 5/5 and 10/10 and the full-rudder zig-zag (13.6 deg switched at +-20 deg
of heading; a 20/20 zig-zag would need 20 deg, beyond the REMUS's 13.6 deg). Their
information (`remus_jax.identification.information`) for every coefficient `rj.identify`
fits (`FITTABLE`: the nine totals and the rudder's gain Yuudr) with a steady current as a
nuisance, at a REMUS's navigation noise (0.05 m, 0.2 deg, 0.01 m/s, 0.2 deg/s); then, for the
sway-yaw four with Yv|v|, Nv|v| and the gain (`--fit`), the candidates and their pairs ranked
by log det (`rank_designs`). One information call is timed warm (`--repeat`). Writes
docs/benchmarks/identification_design.json (`--out DIR`), the source of the tables in
docs/identification.md ("Which manoeuvre identifies which coefficient"); `--json` prints it.
"""

import argparse
import math
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import remus_jax as rj  # noqa: E402
from remus_jax import identification as ri  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from _common import add_output_args, emit, payload, repeat_timing  # noqa: E402

#: (name, rudder deg, zig-zag heading deg or None for a turning circle)
CANDIDATES = (("turning circle 5 deg", 5.0, None), ("turning circle 10 deg", 10.0, None),
              ("turning circle 13.6 deg", 13.6, None), ("zig-zag 5/5", 5.0, 5.0), ("zig-zag 10/10", 10.0, 10.0),
              ("zig-zag 13.6/20", 13.6, 20.0))
SHOWN = ("Yuv", "Nuv", "Yur", "Nur", "Yvv", "Nvv", "Yuudr")


def _json(x):
    """`x` (nested dicts, lists, floats) with every non-finite float as None (strict JSON)."""
    if isinstance(x, dict):
        return {k: _json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json(v) for v in x]
    return None if isinstance(x, float) and not math.isfinite(x) else x


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--duration", type=float, default=60.0, help="length of each run (s)")
    ap.add_argument("--rate", type=float, default=10.0, help="samples per second")
    ap.add_argument("--repeat", type=int, default=3, help="warm calls of information() timed")
    ap.add_argument("--fit", default=",".join(SHOWN), help="the coefficients ranked (comma separated)")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = lambda *a: print(*a, file=sys.stderr)  # noqa: E731
    vehicle = rj.preset("cfd")
    shown = tuple(s.strip() for s in args.fit.split(","))
    runs = {name: ri.manoeuvre_run(vehicle, math.radians(dr), None if hd is None else math.radians(hd),
                                   duration=args.duration, rate=args.rate)
            for name, dr, hd in CANDIDATES}
    info = lambda run: ri.information(vehicle, run, ri.FITTABLE, current=True)  # noqa: E731
    first = next(iter(runs.values()))
    _, timing = repeat_timing(lambda: info(first).matrix, args.repeat, items=1)
    infos = {}
    for name, run in runs.items():
        infos[name] = info(run)
        log(f"{name}: log det {infos[name].subset(shown).log_det:.2f}")
    ranking = ri.rank_designs(infos, size=2, fit=shown)

    def row(name, i):
        s = i.subset(shown)
        return {"name": name, "log_det": s.log_det, "condition_number": s.condition_number,
                "relative_std": dict(zip(shown, s.relative_std.tolist())), "least_std": s.least_std,
                "least_identifiable": s.least_identifiable, "status": i.to_dict()["status"]}

    results = {
        "fit": list(shown), "nuisance": ["current_x", "current_y", "initial state"],
        "noise": dict(ri.DEFAULT_NOISE),
        "candidates": [row(name, i) for name, i in infos.items()],
        "ranking": ranking.rows(),
        "information": {name: {"parameters": list(i.parameters), "scale": i.scale.tolist(),
                               "value": i.value.tolist(), "matrix": i.matrix.tolist(),
                               "relative_std_all": dict(zip(i.fit, i.relative_std.tolist()))}
                        for name, i in infos.items()},
    }
    doc = payload("identification_design", sizes={
        "duration_s": args.duration, "rate_hz": args.rate, "samples": int(first.t.size),
        "candidates": len(CANDIDATES), "parameters": len(ri.FITTABLE) + 2}, timings={"information": timing},
        results=_json(results))
    emit("identification_design", doc, args, log)


if __name__ == "__main__":
    main()
