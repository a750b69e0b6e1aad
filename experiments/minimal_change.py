"""Beyond the paper: the smallest combined change of area and arm, at two margins.

    python experiments/minimal_change.py [--out DIR]

A thin script over the public API: it runs the result "minimal_change" of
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
    results = run_all(args.out, only=["minimal_change"], progress=print, force=True)
    for s in results["minimal_change"]["statements"]:
        print(f"[{s['verdict']}] {s['paper']} -> {s['computed']}")
