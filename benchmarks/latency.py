"""Benchmark: how long a user waits for a command, cold and warm, against the floor.

    python benchmarks/latency.py [--repeat 3] [--commands analyse design manoeuvre ...] [--reproduce]

Each command is the README's example of a subcommand (`COMMANDS`), run as a user runs it:
a fresh `remus-jax` process, one at a time, what it writes (`--out`) going to a new
temporary path each run. Cold: the compilation cache folder (`REMUS_JAX_CACHE_DIR`) is new
and empty, so every XLA program is compiled; warm: the same folder again, so the programs
are read back. The floor is what any JAX program costs to start,
`python -c "import jax; jax.numpy.zeros(1)"`, measured in the same run; every time is
also given as a ratio to the floor's median. Each command also runs once with
`JAX_LOG_COMPILES=1` to count the programs it traces and compiles (or reads back):
`compilations`. `--commands` picks the commands (default: all but `reproduce`);
`reproduce` (`--commands reproduce`, or `--reproduce` beside the others) is timed cold
only, once (minutes).

Writes docs/benchmarks/latency.json (`--out DIR`), with `--json` also prints it.
`python benchmarks/render.py` puts it in the docs. The machine is noisy: the JSON keeps
every run.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _common import add_output_args, emit, metadata, payload, summarise

class Out(str):
    """Where the README's example writes (its --out, named as the README names it): a new
    path in the run's temporary folder for each run."""


#: The README's example of each subcommand.
COMMANDS = {
    "analyse": ["analyse", "--preset", "cfd"],
    "design": ["design", "--preset", "cfd", "--margin", "0.05"],
    "manoeuvre": ["manoeuvre", "--preset", "cfd"],
    "portrait": ["portrait", "--preset", "cfd", "--n", "10000", "--current-speed", "0.5"],
    "montecarlo": ["montecarlo", "--preset", "cfd", "--samples", "100000", "--current-speed-dist", "rayleigh:0.5",
                   "--current-direction-dist", "uniform:0,360", "--horizon", "300", "--arm-scale", "2.2", "--json"],
    "codesign": ["codesign", "--samples", "256", "--steps", "60", "--out", Out("codesign_out")],
    "simulate": ["simulate", "--preset", "cfd", "--rudder", "10", "--t1", "60", "--dt", "0.1", "--out", Out("run.csv")],
    "template": ["template", "--preset", "cfd", "--out", Out("my_remus.toml")],
    "reproduce": ["reproduce", "--out", Out("results")],
}
#: Timed cold only, once: minutes of work.
COLD_ONLY = ("reproduce",)
FLOOR = [sys.executable, "-c", "import jax; jax.numpy.zeros(1)"]
COMPILING = re.compile(r"^.*Compiling (\S+)", flags=re.M)


def command_line(cmd, folder: Path) -> list[str]:
    """`remus-jax` and `cmd`, each `Out` a path in `folder` (new: the folder made here)."""
    folder.mkdir(parents=True)
    return remus_jax() + [str(folder / a) if isinstance(a, Out) else a for a in cmd]


def remus_jax() -> list[str]:
    exe = shutil.which("remus-jax")
    return [exe] if exe else [sys.executable, "-m", "remus_jax"]


def timed(argv, env) -> tuple[float, subprocess.CompletedProcess]:
    t0 = time.perf_counter()
    p = subprocess.run(argv, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode:
        raise SystemExit(f"{' '.join(argv)} failed ({p.returncode}):\n{p.stderr[-3000:]}")
    return wall, p


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3, help="runs of each kind (cold, warm, floor); default 3")
    ap.add_argument("--commands", nargs="+", default=[k for k in COMMANDS if k not in COLD_ONLY],
                    choices=list(COMMANDS), help="the commands to time (default: all but reproduce)")
    ap.add_argument("--reproduce", action="store_true", help="also time `remus-jax reproduce` cold, once")
    add_output_args(ap)
    args = ap.parse_args(argv)
    log = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731

    base = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "REMUS_JAX_", "XLA_"))}
    work = Path(tempfile.mkdtemp(prefix="remus_jax_latency_"))
    timings, results = {}, {}
    try:
        floor = [timed(FLOOR, base)[0] for _ in range(args.repeat)]
        timings["floor"] = summarise(floor, items=1, devices=1)
        log(f"floor: median {statistics.median(floor):.2f} s")
        todo = {k: COMMANDS[k] for k in args.commands + (["reproduce"] if args.reproduce else [])}
        for name, cmd in todo.items():
            cold, warm, compiles = [], [], None
            for i in range(1 if name in COLD_ONLY else args.repeat):
                cache = work / f"cache_{name}_{i}"  # new and empty: cold
                env = {**base, "REMUS_JAX_CACHE_DIR": str(cache)}
                cold.append(timed(command_line(cmd, work / f"out_{name}_{i}_cold"), env)[0])
                if name in COLD_ONLY:
                    continue
                # The same cache folder, now filled.
                warm.append(timed(command_line(cmd, work / f"out_{name}_{i}_warm"), env)[0])
                if compiles is None:
                    _, p = timed(command_line(cmd, work / f"out_{name}_{i}_count"), {**env, "JAX_LOG_COMPILES": "1"})
                    names = COMPILING.findall(p.stderr)
                    compiles = {"count": len(names), "programs": sorted(set(names))}
            timings[f"{name}_cold"] = summarise(cold, items=1, devices=1)
            if warm:
                timings[f"{name}_warm"] = summarise(warm, items=1, devices=1)
            f = timings["floor"]["median_s"]
            results[name] = {
                "command": "remus-jax " + " ".join(cmd),
                "cold_vs_floor": statistics.median(cold) / f,
                **({"warm_vs_floor": statistics.median(warm) / f} if warm else {}),
                **({"compilations": compiles} if compiles else {}),
            }
            log(f"{name}: cold {statistics.median(cold):.2f} s ({results[name]['cold_vs_floor']:.1f}x the floor)"
                + (f", warm {statistics.median(warm):.2f} s ({results[name]['warm_vs_floor']:.1f}x)" if warm else "")
                + (f", {compiles['count']} compilations" if compiles else ""))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    doc = payload("latency", sizes={"repeat": args.repeat, "commands": list(todo)}, timings=timings,
                  results=results, meta=metadata(devices={"count": os.cpu_count() or 1, "platform": "cpu",
                                         "kind": "the CLI's own: one CPU device per core for portrait "
                                                 "and montecarlo, one for the others", "x64": True}))
    emit("latency", doc, args, log)


if __name__ == "__main__":
    main()
