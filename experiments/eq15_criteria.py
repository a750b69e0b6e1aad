"""The two quantities of Eq. 15 for both presets.

    python experiments/eq15_criteria.py [--out DIR]

A thin script over the public API: it runs the result "eq15_criteria" of
remus_jax.reproduce (always recomputed) and updates DIR/report.md and DIR/results.json.
"""

import argparse

import jax

jax.config.update("jax_enable_x64", True)

from remus_jax.reproduce import run_all  # noqa: E402

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="reproduce_out", help="output folder (default: reproduce_out)")
    args = ap.parse_args()
    results = run_all(args.out, only=["eq15_criteria"], progress=print, force=True)
    for s in results["eq15_criteria"]["statements"]:
        print(f"[{s['verdict']}] {s['paper']} -> {s['computed']}")
