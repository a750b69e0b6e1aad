"""`remus-jax reproduce`: `remus_jax.reproduce.run_all`, the paper's results beside the computed values."""

from __future__ import annotations

from . import _common

#: What `--out` receives: the per-result cache (`remus_jax.reproduce.CACHE`, which `run_all`
#: reuses on a rerun), results.json, report.md and the figures.
OUTPUTS = ("cache", "results.json", "report.md", "results.json.tmp", "report.md.tmp", "*.png", "*.svg")


def add_parser(subparsers) -> None:
    rp = _common.add_command(
        subparsers, "reproduce",
        help="reproduce the paper's results: figures, results.json and a report",
        description="Runs every result of the paper (Table 5 verdicts, Eq. 15, Fig. 11, Fig. 12 with "
        "Eq. 17 and 18, Fig. 14) and the results beyond it (the minimal combined rudder change, a "
        "robust design) on the built-in REMUS presets, and writes the figures (PNG and SVG), "
        "results.json and report.md, which sets each statement of the paper beside the computed "
        "value. Results already in DIR/cache/ are reused: a rerun redoes only what is missing.",
    )
    rp.add_argument("--out", metavar="DIR", required=True,
                    help="output folder (created if needed; a previous output of remus-jax reproduce is reused, "
                    "a folder holding other files is refused)")
    rp.add_argument("--only", nargs="+", metavar="NAME", help="run only these results (see the report for names)")
    rp.add_argument("--force", action="store_true", help="recompute results already in DIR")
    rp.add_argument("--json", action="store_true", help="print results.json to stdout")
    rp.set_defaults(run=run)


def run(args) -> int:
    from remus_jax import reproduce

    _common.start_jax()
    out = _common.output_folder(args.out, "reproduce", OUTPUTS)
    results = reproduce.run_all(out, only=args.only, progress=_common.progress, force=args.force)
    if args.json:
        _common.emit_json(results)
    else:
        rows = [s for r in results.values() for s in r.get("statements", [])]
        lines = [f"[{s['verdict']:>10}] {s['paper']}\n             -> {s['computed']}" for s in rows]
        lines.append(f"wrote {out / 'report.md'} and {out / 'results.json'}")
        _common.emit("\n".join(lines))
    return 0
