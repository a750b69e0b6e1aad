"""What every benchmark shares: the machine's description, timings that keep every
repeat, and the JSON file the documentation is rendered from (`benchmarks/render.py`).

Nothing here starts JAX's backend: `metadata()` asks for the devices only when it is
called, after the script has set `jax_num_cpu_devices`.
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = ROOT / "docs" / "benchmarks"
SCHEMA = 1
PACKAGES = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "optax", "numpy", "scipy")
# The keys every benchmark JSON carries (tests/test_benchmark_docs.py checks them).
META_KEYS = ("date", "cpu", "cpu_count", "devices", "python", "versions", "git", "platform")
TOP_KEYS = ("benchmark", "schema", "command", "meta", "sizes", "timings", "results")
TIMING_KEYS = ("wall_s", "repeats", "min_s", "median_s", "max_s", "items", "devices")


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else what `platform` says."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def versions() -> dict:
    out = {}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    # The checkout being measured, not whichever copy pip installed.
    try:
        import remus_jax

        out["remus_jax"] = remus_jax.__version__
    except Exception:  # noqa: BLE001 - the metadata must not fail a benchmark
        out["remus_jax"] = None
    return out


def git_state() -> dict:
    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, timeout=10)

    try:
        head = git("rev-parse", "HEAD")
        if head.returncode:
            return {"commit": None, "dirty": None}
        # Changes to the rendered outputs do not make the measured code dirty.
        status = git("status", "--porcelain", "--", ".", ":(exclude)docs", ":(exclude)README.md")
        return {"commit": head.stdout.strip(), "dirty": bool(status.stdout.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def device_info() -> dict:
    """JAX's devices as the script configured them (this starts the backend)."""
    import jax

    devs = jax.devices()
    return {"count": len(devs), "platform": devs[0].platform, "kind": devs[0].device_kind,
            "x64": bool(jax.config.jax_enable_x64)}


def metadata(devices: dict | None = None) -> dict:
    """Date, machine, devices (queried from JAX unless given), Python and package versions,
    git commit: what a reader needs to judge a number."""
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).astimezone().isoformat(timespec="seconds"),
        "cpu": cpu_model(),
        "cpu_count": os.cpu_count(),
        "devices": device_info() if devices is None else devices,
        "python": platform.python_version(),
        "versions": versions(),
        "git": git_state(),
        "platform": platform.platform(),
    }


def summarise(walls, *, items: int, devices: int, first_call_s: float | None = None) -> dict:
    """A timing record: every wall time, their min, median and max, and the rates they give
    (`items` per second; quote the median, the machine is noisy)."""
    walls = [float(w) for w in walls]
    med = statistics.median(walls)
    rec = {
        "wall_s": walls, "repeats": len(walls),
        "min_s": min(walls), "median_s": med, "max_s": max(walls),
        "items": int(items), "devices": int(devices),
        "per_s": {"median": items / med, "min": items / max(walls), "max": items / min(walls)},
        "per_s_per_device": {"median": items / med / devices},
    }
    if first_call_s is not None:
        rec["first_call_s"] = float(first_call_s)
    return rec


def _ready(out):
    if "jax" in sys.modules:
        import jax

        return jax.block_until_ready(out)
    return out


def repeat_timing(fn, repeat: int, *, items: int, devices: int = 1, warm: bool = True):
    """Call `fn()` once (compilation and a run: `first_call_s`) unless `warm` is False,
    then `repeat` times, each waited on; returns the last result and `summarise(...)`
    of all `repeat` wall times."""
    first = None
    if warm:
        t0 = time.perf_counter()
        _ready(fn())
        first = time.perf_counter() - t0
    walls, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = _ready(fn())
        walls.append(time.perf_counter() - t0)
    return out, summarise(walls, items=items, devices=devices, first_call_s=first)


def payload(name: str, *, sizes: dict, timings: dict, results: dict, meta: dict | None = None,
            argv=None) -> dict:
    """The document a benchmark writes (schema in docs/performance.md)."""
    argv = sys.argv if argv is None else argv
    script = os.path.relpath(os.path.abspath(argv[0]), ROOT)
    return {
        "benchmark": name,
        "schema": SCHEMA,
        "command": " ".join(["python", script, *argv[1:]]),
        "meta": metadata() if meta is None else meta,
        "sizes": sizes,
        "timings": timings,
        "results": results,
    }


def write_json(name: str, payload: dict, out_dir=OUT_DIR) -> Path:
    """Write `payload` to `out_dir/<name>.json` (relative `out_dir`s from the current
    directory) and return the path."""
    path = Path(out_dir) / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=1) + "\n")
    return path


def emit(name: str, doc: dict, args, log) -> None:
    """Write the JSON file (unless `--out ''`), and print the document with `--json`."""
    if args.out:
        log(f"wrote {write_json(name, doc, args.out)}")
    if args.json:
        print(json.dumps(doc))


def add_output_args(ap) -> None:
    ap.add_argument("--out", default=str(OUT_DIR),
                    help="folder for <name>.json (default docs/benchmarks; '' writes nothing)")
    ap.add_argument("--json", action="store_true", help="also print the JSON document on stdout")


# ----------------------------------------------------------------- Monte Carlo benchmarks
# benchmarks/montecarlo.py and montecarlo_control.py: one fresh process per device count
# (the CPU device count is fixed when JAX starts), the same timing and the same ratios.


def time_montecarlo(run, samples: int, chunk: int, repeat: int, devices: int):
    """`run(n, seed)` once on one chunk (compilation, warm-up), then `repeat` timed calls on
    all `samples`. **Returns:** (the last result, its timing with `first_call_s`)."""
    t0 = time.perf_counter()
    run(min(samples, chunk), 99)
    first = time.perf_counter() - t0
    r, timing = repeat_timing(lambda: run(samples, 0), repeat, items=samples, devices=devices, warm=False)
    timing["first_call_s"] = first
    return r, timing


def run_device_workers(script, devices, worker_argv, log, what: str) -> dict:
    """`python SCRIPT --worker K *worker_argv` for each device count K, each printing its
    JSON last; logs each median. **Returns:** {K: that JSON}."""
    runs = {}
    for k in devices:
        log(f"remus_jax on {k} CPU device(s): {what} ...")
        p = subprocess.run([sys.executable, str(script), "--worker", str(k), *worker_argv], capture_output=True,
                           text=True, env=dict(os.environ))
        if p.returncode:
            raise SystemExit(p.stderr[-3000:])
        runs[k] = json.loads(p.stdout.strip().splitlines()[-1])
        t = runs[k]["timing"]
        log(f"  median {t['median_s']:.2f} s, {t['per_s']['median']:.0f} samples/s "
            f"[{t['per_s']['min']:.0f}-{t['per_s']['max']:.0f}] (first call {t['first_call_s']:.1f} s)")
    return runs


def device_ratios(runs: dict, scipy_timing: dict) -> dict:
    """Each device count's median rate over one device's, and one device's over the scipy
    loop (which runs in one process, so it is compared with one device only)."""
    rate = {k: r["timing"]["per_s"]["median"] for k, r in runs.items()}
    ratios = {f"remus_jax_{k}_devices_vs_1_device": rate[k] / rate[1] for k in rate if 1 in rate and k != 1}
    if 1 in rate:
        ratios["remus_jax_1_devices_vs_scipy_loop"] = rate[1] / scipy_timing["per_s"]["median"]
    return ratios
