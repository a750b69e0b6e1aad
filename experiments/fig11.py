"""The calm-water phase portrait (CFD preset).

    python experiments/fig11.py [--out DIR]

A thin script over the public API: it runs the result "fig11" of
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
    results = run_all(args.out, only=["fig11"], progress=print, force=True)
    for s in results["fig11"]["statements"]:
        print(f"[{s['verdict']}] {s['paper']} -> {s['computed']}")
