"""Reproducing the paper's results, one function per result (used by `remus-jax reproduce`
and by the scripts in experiments/): orchestration and verdicts only, the computing is the
public API's.

Each result function takes an output folder, computes with the public API only, writes
its figures (PNG and SVG) and returns a JSON-able dict with `statements`: the paper's
claim beside the computed value and a verdict (agree / differ, with the reason), and
`captions`: one line per figure saying what it shows. The runner caches each result in
`DIR/cache/NAME.json`, so a rerun redoes only what is missing.

The modules: `_paper` (the paper's results), `_beyond` (the results beyond it),
`_report` (results.json, report.md, `publish`).
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Callable

from .. import ParameterError
from ._beyond import codesign_stability, manoeuvres, minimal_change, montecarlo_designs, robust_design, trade_off_front
from ._common import _statement  # noqa: F401  (the statements' one constructor, for the tests)
from ._paper import eq15_criteria, fig11, fig12_eq17_eq18, fig14, table5_verdicts
from ._report import _write_json, publish, write_report

__all__ = ["RESULTS", "CACHE", "run_all", "write_report", "publish"]

#: The folder (inside the output folder) of the per-result JSON files a rerun reuses.
CACHE = "cache"


#: The results in the order they run: name -> function(out_dir) -> dict.
RESULTS: dict[str, Callable[[Path], dict]] = {
    "table5_verdicts": table5_verdicts,
    "eq15_criteria": eq15_criteria,
    "fig11": fig11,
    "fig12_eq17_eq18": fig12_eq17_eq18,
    "fig14": fig14,
    "minimal_change": minimal_change,
    "manoeuvres": manoeuvres,
    "robust_design": robust_design,
    "trade_off_front": trade_off_front,
    "montecarlo_designs": montecarlo_designs,
    "codesign_stability": codesign_stability,
}


def run_all(out, *, only=None, progress: Callable[[str], None] | None = None, force: bool = False) -> dict:
    """Run every result (or those named in `only`) into folder `out`; cached results are reused.

    Writes `out/cache/NAME.json` per result (atomically; `CACHE` names the folder), then
    `out/results.json` and `out/report.md` (`write_report`) over every result in the
    folder. Returns them.
    """
    out = Path(out)
    names = list(RESULTS) if only is None else list(only)
    unknown = [n for n in names if n not in RESULTS]
    if unknown:
        raise ParameterError("only", f"unknown result(s) {', '.join(unknown)}; known: {', '.join(RESULTS)}")
    cache = out / CACHE
    cache.mkdir(parents=True, exist_ok=True)
    combined = {}
    for i, name in enumerate(names, 1):
        path = cache / f"{name}.json"
        if path.exists() and not force:
            try:
                combined[name] = json.loads(path.read_text())
                if progress:
                    progress(f"[{i}/{len(names)}] {name}: cached")
                continue
            except json.JSONDecodeError:
                pass  # a write cut short: redo it
        if progress:
            progress(f"[{i}/{len(names)}] {name} ...")
        start = time.perf_counter()
        result = RESULTS[name](out)
        result["wall_s"] = time.perf_counter() - start
        _write_json(path, result)
        combined[name] = result
    # The report and results.json cover every result in the folder, not only this run's.
    for name in RESULTS:
        path = cache / f"{name}.json"
        if name not in combined and path.exists():
            try:
                combined[name] = json.loads(path.read_text())
            except json.JSONDecodeError:
                continue
    combined = {name: combined[name] for name in RESULTS if name in combined}
    _write_json(out / "results.json", combined)
    write_report(combined, out / "report.md")
    return combined


def experiment_main(name: str, argv=None) -> None:
    """The command line of one script in experiments/: `python experiments/NAME.py [--out DIR]`.

    Enables float64, recomputes result `name` into DIR (default `reproduce_out`) and
    updates DIR/report.md and DIR/results.json.
    """
    import argparse

    import jax

    jax.config.update("jax_enable_x64", True)
    doc = (RESULTS[name].__doc__ or name).strip().splitlines()[0]
    ap = argparse.ArgumentParser(prog=f"experiments/{name}.py", description=doc)
    ap.add_argument("--out", default="reproduce_out", help="output folder (default: reproduce_out)")
    args = ap.parse_args(argv)
    results = run_all(args.out, only=[name], progress=print, force=True)
    for s in results[name]["statements"]:
        print(f"[{s['verdict']}] {s['paper']} -> {s['computed']}")
