"""Where the test suite's time goes: sum the compile profile that tests/conftest.py writes.

Run the suite with `REMUS_JAX_COMPILE_PROFILE=DIR` (each test process appends one JSON
line per traced, lowered or compiled program to DIR/compiles-<pid>.jsonl), then

    python benchmarks/compile_profile.py DIR [--top 30] [--json]

prints the seconds spent tracing, lowering and compiling, by program and by test file,
and how many times each program was compiled (a program compiled many times with other
shapes or static arguments is the first thing to share). Processes the tests start
(`subprocess`) are not profiled. A development aid: nothing here is a benchmark result.
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import sys


def load(folder: str) -> list[dict]:
    """Every record of the profile files in `folder`."""
    files = sorted(glob.glob(os.path.join(folder, "compiles-*.jsonl")))
    if not files:
        raise SystemExit(f"compile_profile: no compiles-*.jsonl in {folder}")
    records = []
    for path in files:
        with open(path) as f:
            for line in f:
                line = line.strip()
                if line:
                    records.append({"pid": os.path.basename(path), **json.loads(line)})
    return records


def program_name(name: str) -> str:
    """One name for a program's trace (`f`) and its compilation (`jit(f)`)."""
    return name[4:-1] if name.startswith("jit(") and name.endswith(")") else name


def summarise(records: list[dict], top: int = 30) -> dict:
    """Seconds and counts by event; by program (with its compile count); by test file; by test."""
    by_event = collections.Counter()
    events = collections.Counter()
    by_program = collections.defaultdict(lambda: collections.Counter())
    by_file = collections.Counter()
    by_test = collections.Counter()
    maps = {}
    for r in records:
        if r["event"] == "maps":  # the memory mappings of a test process after a test
            maps[r["pid"]] = max(maps.get(r["pid"], 0), r["count"])
            continue
        by_event[r["event"]] += r["seconds"]
        events[r["event"]] += 1
        p = by_program[program_name(r["program"])]
        p[r["event"]] += r["seconds"]
        p[r["event"] + "_count"] += 1
        f = r["test"].split("::")[0] or "(outside a test)"
        by_file[f] += r["seconds"]
        by_test[r["test"] or "(outside a test)"] += r["seconds"]

    def total(c):
        return c["trace"] + c["lower"] + c["compile"]

    programs = sorted(by_program.items(), key=lambda kv: -total(kv[1]))[:top]
    return {
        "seconds": dict(by_event),
        "counts": dict(events),
        "programs": [{"program": name, "seconds": round(total(c), 3), "compile_s": round(c["compile"], 3),
                      "compiles": c["compile_count"], "traces": c["trace_count"],
                      "cache_reads": c["cache_read_count"]} for name, c in programs],
        "files": [{"file": f, "seconds": round(s, 3)} for f, s in by_file.most_common(top)],
        "tests": [{"test": t, "seconds": round(s, 3)} for t, s in by_test.most_common(top)],
        "max_memory_maps": maps,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", help="the REMUS_JAX_COMPILE_PROFILE folder")
    parser.add_argument("--top", type=int, default=30, help="rows of each table (default 30)")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    args = parser.parse_args(argv)
    s = summarise(load(args.folder), args.top)
    if args.json:
        json.dump(s, sys.stdout, indent=1)
        print()
        return 0
    print("seconds by event: " + ", ".join(f"{k} {v:.1f}" for k, v in sorted(s["seconds"].items())))
    print("events: " + ", ".join(f"{k} {v}" for k, v in sorted(s["counts"].items())))
    print("\nprograms (trace + lower + compile s, compiles, traces, cache reads):")
    for p in s["programs"]:
        print(f"  {p['seconds']:8.1f}  {p['compiles']:4d} {p['traces']:4d} {p['cache_reads']:4d}  {p['program']}")
    print("\nmost memory mappings of each test process: "
          + ", ".join(f"{k} {v}" for k, v in sorted(s["max_memory_maps"].items())))
    print("\ntest files (s):")
    for f in s["files"]:
        print(f"  {f['seconds']:8.1f}  {f['file']}")
    print("\ntests (s):")
    for t in s["tests"]:
        print(f"  {t['seconds']:8.1f}  {t['test']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
