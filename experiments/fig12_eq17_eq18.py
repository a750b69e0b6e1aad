"""In a steady uniform current: limit cycles in (u, v), drifting turning circles (Eq. 17, 18).

    python experiments/fig12_eq17_eq18.py [--out DIR]

A thin script over the public API: it runs the result "fig12_eq17_eq18" of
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
    results = run_all(args.out, only=["fig12_eq17_eq18"], progress=print, force=True)
    for s in results["fig12_eq17_eq18"]["statements"]:
        print(f"[{s['verdict']}] {s['paper']} -> {s['computed']}")
