"""Regenerate the benchmark numbers in the Markdown from docs/benchmarks/*.json.

    python benchmarks/render.py            # rewrite README.md and docs/**/*.md in place
    python benchmarks/render.py --check    # exit 1, listing the differences, if they are stale

Two kinds of marker, in README.md and any page under docs/:

    <!-- BEGIN bench:portrait -->            a table (with its caption: date, CPU, cores,
    ...                                       devices, versions, sizes, command), rewritten
    <!-- END bench:portrait -->              whole; names in BLOCKS below

    <!-- bench:portrait.rate -->...<!-- /bench -->   a number quoted in a sentence; names
                                                      in INLINE below

Everything between the markers is generated; the prose around them is not. Timings are
quoted as the median of the repeats, with the min-max range in brackets in the tables.
Imports nothing but the standard library (tests/test_benchmark_docs.py runs it in
check mode).
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BENCH_DIR = ROOT / "docs" / "benchmarks"

BLOCK_RE = re.compile(r"(<!-- BEGIN bench:([\w.]+) -->\n)(.*?)(<!-- END bench:([\w.]+) -->)", re.S)
INLINE_RE = re.compile(r"(<!-- bench:([\w.]+) -->)(.*?)(<!-- /bench -->)")
# A line that starts with an HTML comment is an HTML block to CommonMark: it would break
# the paragraph, so an inline marker must never start a line.
LINE_START_RE = re.compile(r"^ {0,3}<!-- bench:", re.M)
PACKAGES = ("jax", "jaxlib", "diffrax", "equinox", "optimistix", "optax", "numpy", "scipy")


class RenderError(Exception):
    pass


# ---------------------------------------------------------------------------- formats


def sig(x: float, digits: int = 3) -> str:
    """`x` to `digits` significant figures, thousands separated: 107512 -> '108,000'."""
    if x is None or not math.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    decimals = digits - 1 - math.floor(math.log10(abs(x)))
    x = round(x, decimals)
    decimals = digits - 1 - math.floor(math.log10(abs(x)))  # 9.98 -> 10, not 10.0
    return f"{x:,.{max(decimals, 0)}f}"


def per_s(x):
    return sig(x, 3)


def _unit(s: float):
    return (1e6, "µs") if s < 1e-3 else (1e3, "ms") if s < 0.1 else (1.0, "s")


def secs(s: float) -> str:
    scale, unit = _unit(s)
    return f"{sig(s * scale, 3)} {unit}"


def secs_range(med: float, lo: float, hi: float) -> str:
    """'0.444 s [0.432-0.483]': the range in the median's unit."""
    scale, unit = _unit(med)
    return f"{sig(med * scale, 3)} {unit} [{sig(lo * scale, 3)}-{sig(hi * scale, 3)}]"


def times(r: float) -> str:
    return f"{sig(r, 2)}x"


def err(e: float) -> str:
    return f"{e:.1e}"


def pct(x: float) -> str:
    return f"{x * 100:.0f} %"


def bracket(lo, hi, fmt=per_s) -> str:
    return f"[{fmt(lo)}-{fmt(hi)}]"


def timing(doc, name):
    try:
        return doc["timings"][name]
    except KeyError:
        raise RenderError(f"{doc['benchmark']}.json has no timing {name!r}") from None


def rate_cell(t, scale=1.0) -> str:
    r = t["per_s"]
    return f"**{per_s(r['median'] * scale)}** {bracket(r['min'] * scale, r['max'] * scale)}"


def spread(doc) -> float:
    """The largest (slowest / fastest - 1) over the file's timings."""
    return max(t["max_s"] / t["min_s"] - 1 for t in doc["timings"].values())


def caption(doc) -> str:
    m = doc["meta"]
    dev = m["devices"]
    counts = dev.get("counts_run")
    ndev = (" and ".join(map(str, counts)) if counts else str(dev["count"]))
    v = m["versions"]
    vers = ", ".join(f"{p} {v.get(p)}" for p in PACKAGES)
    g = m["git"]
    commit = "unknown commit" if not g.get("commit") else \
        f"commit {g['commit'][:7]}{' with uncommitted changes' if g.get('dirty') else ''}"
    sizes = ", ".join(f"{k} {_size(val)}" for k, val in doc["sizes"].items())
    k = repeats(doc)
    return (f"*`{doc['benchmark']}.json`, {m['date']}: {m['cpu']}, {m['cpu_count']} cores, {ndev} "
            f"{dev['platform'].upper()} device(s); Python {m['python']}, {vers}, remus_jax {v.get('remus_jax')} "
            f"({commit}). Sizes: {sizes}. Command: `{doc['command']}`. "
            f"Median of {k}; min-max in brackets (largest spread within this run: "
            f"{pct(spread(doc))}).*")


def repeats(doc, detail: bool = True) -> str:
    """'3 runs', or '3 runs (20 for remus_jax_one)' where a timing differs."""
    counts = {}
    for name, t in doc["timings"].items():
        counts.setdefault(t["repeats"], []).append(name)
    common = max(counts, key=lambda c: len(counts[c]))
    others = "; ".join(f"{c} for {', '.join(names)}" for c, names in counts.items() if c != common)
    return f"{common} runs" + (f" ({others})" if others and detail else "")


def _size(val):
    if isinstance(val, list):
        return " and ".join(map(str, val))
    if isinstance(val, float) and val.is_integer():
        return f"{int(val):,}"
    if isinstance(val, int):
        return f"{val:,}"
    return str(val)


def table(header, rows) -> str:
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- tables

PORTRAIT_ROWS = {
    "remus_jax": 'remus_jax `phase_portrait` (`rj.Lanes` at the tolerances above, its other defaults: linear tails, compaction, float64)',
    "remus_jax_1_device": "the same, on one device",
    "remus_jax_no_tail": "remus_jax, linear tails off (`tails=False`)",
    "remus_jax_no_compaction": "remus_jax, compaction off (`rj.Lanes(compaction=False)`)",
    "remus_jax_float32": 'remus_jax, `dtype=jnp.float32`',
    "remus_jax_float32_no_tail": 'remus_jax, `dtype=jnp.float32`, linear tails off',
    "remus_jax_one_system": 'remus_jax, `rj.OneSystem()`',
    "remus_jax_vmap_method": "remus_jax, `rj.Vmap()` (a vmapped `diffeqsolve` per chunk, chunks split over the devices)",
    "plain_vmap": "plain `jax.vmap(diffeqsolve)` (Tsit5), sharded with `jax.shard_map` over the devices",
    "plain_vmap_1_device": "the same, on one device",
    "one_system_written_out": "the batch as one diffrax system, written out in the benchmark (no checks)",
    "scipy_loop": "scipy `solve_ivp` RK45 loop, one process",
}

PORTRAIT_RATIOS = {
    "remus_jax_vs_plain_vmap": "remus_jax / plain vmap, both on all devices",
    "remus_jax_vs_plain_vmap_1_device": "remus_jax / plain vmap, both on one device",
    "remus_jax_1_device_vs_scipy_loop": "remus_jax on one device / scipy loop in one process",
    "remus_jax_devices_vs_1_device": "remus_jax, all devices / one device",
    "plain_vmap_devices_vs_1_device": "plain vmap, all devices / one device",
    "remus_jax_vs_no_tail": "remus_jax, linear tails on / off",
    "remus_jax_vs_no_compaction": "remus_jax, compaction on / off",
    "remus_jax_float32_vs_float64": "remus_jax, float32 / float64",
    "remus_jax_float32_vs_float64_no_tail": "remus_jax, float32 / float64, linear tails off",
    "remus_jax_vs_one_system": 'remus_jax, `Lanes` / `OneSystem`',
}


def block_portrait(docs) -> str:
    d = _doc(docs, "portrait")
    errs = d["results"]["max_abs_err_vs_tight"]
    rows = []
    for name, label in PORTRAIT_ROWS.items():
        if name not in d["timings"]:
            continue
        t = d["timings"][name]
        if name == "scipy_loop":
            label += f" ({t['items']} states)"
            e = f"{err(d['results']['max_abs_err_vs_reference']['scipy_loop'])} (its states)"
        else:
            e = err(errs[name]) if name in errs else ""
        first = secs(t["first_call_s"]) if "first_call_s" in t else ""
        rows.append([label, str(t["devices"]), rate_cell(t), per_s(t["per_s_per_device"]["median"]), first, e])
    main = table(["method", "devices", "trajectories/s, all devices", "per device", "first call", "max error, all states"],
                 rows)
    ratios = table(["ratio of median rates (same device count)", ""],
                   [[label, times(d["results"]["ratios"][k])] for k, label in PORTRAIT_RATIOS.items()
                    if k in d["results"]["ratios"]])
    return f"{caption(d)}\n\n{main}\n\n{ratios}"


def block_portrait_memory(docs) -> str:
    d = _doc(docs, "portrait_memory")
    t = timing(d, "remus_jax")
    rows = [[f"{t['items']:,}", str(t["devices"]), secs(t["first_call_s"]),
             secs_range(t["median_s"], t["min_s"], t["max_s"]), rate_cell(t),
             f"{d['results']['peak_rss_mib']:.0f} MiB"]]
    return caption(d) + "\n\n" + table(
        ["states", "devices", "first call", "compiled call", "trajectories/s", "peak resident memory (process)"], rows)


def _designs_table(d, labelled) -> str:
    """The table of design timings `labelled` ((timing name, label) pairs) of the file `d`."""
    rows = []
    for name, label in labelled:
        t = timing(d, name)
        first = secs(t["first_call_s"]) if "first_call_s" in t else ""
        each = secs_range(t["median_s"] / t["items"], t["min_s"] / t["items"], t["max_s"] / t["items"])
        rows.append([label, str(t["devices"]), f"{t['items']:,}", rate_cell(t), each, first])
    return table(["method", "devices", "problems a call", "designs/s", "time a problem", "first call"], rows)


def block_design(docs) -> str:
    d = _doc(docs, "design")
    main = _designs_table(d, [("remus_jax_batch", "remus_jax `optimise_rudder` of a batch (default: KKT Newton)"),
                              ("remus_jax_batch_augmented_lagrangian",
                               'the same, `solver=rj.AugmentedLagrangian()` alone'),
                              ("scipy_slsqp_loop", "scipy SLSQP loop, one process"),
                              ("remus_jax_one", "remus_jax `optimise_rudder`, one problem")])
    r = d["results"]
    labels = {"remus_jax_batch_vs_scipy_slsqp_loop": "remus_jax batch / scipy loop (one device, one process)",
              "remus_jax_batch_vs_augmented_lagrangian": "KKT Newton / augmented Lagrangian alone"}
    ratios = table(["ratio of median rates (same device count)", ""],
                   [[labels[k], times(v)] for k, v in r["ratios"].items() if k in labels])
    facts = (f"Designs handed to the fallback: {r['batch_fallbacks_to_augmented_lagrangian']} of "
             f"{timing(d, 'remus_jax_batch')['items']:,}; largest design difference from scipy "
             f"{err(r['max_abs_design_diff'])}, from the augmented Lagrangian "
             f"{err(r['max_abs_diff_kkt_vs_augmented_lagrangian'])}.")
    return f"{caption(d)}\n\n{main}\n\n{ratios}\n\n{facts}"


def _mc_tables(d, package_label: str, scipy_label: str) -> str:
    """A Monte Carlo benchmark's timing table (each device count, then the scipy loop) and
    its ratio table: the shape both Monte Carlo benchmarks share."""
    rows = []
    for k in d["sizes"]["devices"]:
        t = timing(d, f"remus_jax_{k}_devices")
        rows.append([f"{package_label}, {k} device(s)", str(k), secs_range(t["median_s"], t["min_s"], t["max_s"]),
                     rate_cell(t), per_s(t["per_s_per_device"]["median"]), secs(t["first_call_s"])])
    t = timing(d, "scipy_loop")
    rows.append([f"{scipy_label}, one process ({t['items']} samples)", "1",
                 secs_range(t["median_s"], t["min_s"], t["max_s"]), rate_cell(t),
                 per_s(t["per_s_per_device"]["median"]), ""])
    main = table(["method", "devices", "wall time", "samples/s", "per device", "first call"], rows)
    ratios = d["results"]["ratios"]
    ratio_rows = [[f"remus_jax, {k.split('_')[2]} devices / one device", times(v)]
                  for k, v in ratios.items() if k.endswith("_vs_1_device")]
    if "remus_jax_1_devices_vs_scipy_loop" in ratios:
        ratio_rows.append(["remus_jax on one device / scipy loop in one process",
                           times(ratios["remus_jax_1_devices_vs_scipy_loop"])])
    return f"{main}\n\n{table(['ratio of median rates', ''], ratio_rows)}"


def _mc_agreement(r) -> str:
    return (f"Results identical across device counts: {'yes' if r['identical_across_devices'] else 'NO'}; "
            f"final positions agree with scipy's to {err(r['max_abs_diff_vs_scipy_m'])} m.")


def block_montecarlo(docs) -> str:
    d = _doc(docs, "montecarlo")
    tables = _mc_tables(d, "remus_jax `run_montecarlo`", "scipy `solve_ivp` RK45 loop")
    return f"{caption(d)}\n\n{tables}\n\n{_mc_agreement(d['results'])}"


def block_montecarlo_control(docs) -> str:
    d = _doc(docs, "montecarlo_control")
    tables = _mc_tables(d, "remus_jax `run_montecarlo(..., controller=...)`",
                        "scipy `solve_ivp` DOP853 closed loop")
    r = d["results"]
    c = r["control"]
    load = d["meta"].get("load_average_at_start")
    facts = (f"{_mc_agreement(r)} Under control: "
             f"{_mc_control_corridor(docs)}; mean cross-track RMS {c['cross_track_rms_mean_m']:.3g} m, mean rudder "
             f"RMS {c['rudder_rms_deg_mean']:.3g} deg."
             + (f" Load average at the start (1, 5, 15 min): {', '.join(f'{x:g}' for x in load)}." if load else "")
             + (f" At the end: {', '.join(f'{x:g}' for x in end)}." if (end := d['meta'].get('load_average_at_end'))
                else ""))
    return f"{caption(d)}\n\n{tables}\n\n{facts}"


def _mc_control_corridor(docs) -> str:
    d = _doc(docs, "montecarlo_control")
    c, n = d["results"]["control"], d["sizes"]["samples"]
    text = (f"{c['corridor_fraction'] * 100:.3f} % of {n:,} samples stayed within the {c['corridor_half_width']:g} m "
            f"corridor ({c['outside_corridor']} outside), the largest cross-track error "
            f"{c['cross_track_max_largest_m']:.2f} m, 95 % of the samples below {c['cross_track_max_q95_m']:.2f} m")
    if c.get("outside_corridor"):
        text += (f"; those outside had currents across the track of {c['outside_corridor_least_cross_current_m_s']:.2f} "
                 f"m/s or more, near the vehicle's 1.5 m/s; below 0.9 U0 across "
                 f"({c['cross_current_below_0_9_U0_fraction'] * 100:.2f} % of the samples) the largest error was "
                 f"{c['cross_current_below_0_9_U0_cross_track_max_largest_m']:.2f} m")
    return text


MC_CURRENT_RUNS = {"uniform": "a uniform current (0.3 m/s, any direction)",
                   "field": "the gridded example tide (time and space, Eq. 2 terms), each sample its own phase"}


def block_montecarlo_current(docs) -> str:
    d = _doc(docs, "montecarlo_current")
    rows = []
    for name, label in MC_CURRENT_RUNS.items():
        t = timing(d, name)
        rows.append([label, secs_range(t["median_s"], t["min_s"], t["max_s"]), rate_cell(t),
                     secs(t["first_call_s"])])
    r = d["results"]
    ratio, goal = r["field_over_uniform"], r["goal_at_most"]
    load = d["meta"].get("load_average_at_start")
    counts = "; ".join(f"{name}: " + ", ".join(f"{k} {v:,}" for k, v in c.items()) for name, c in
                       r["status_counts"].items())
    cpu = r.get("field_over_uniform_cpu")
    facts = (f"Time in the field / time in the uniform current: **{ratio:.2f}** (goal at most {goal:g}: "
             f"{'met' if ratio <= goal else 'not met'})"
             + (f"; in this process's CPU time, less moved by the machine's other jobs: {cpu:.2f}" if cpu else "")
             + f". Statuses: {counts}. Mean cross-track RMS: "
             + ", ".join(f"{name} {v:.3g} m" for name, v in r["cross_track_rms_mean_m"].items()) + "."
             + (f" Load average at the start (1, 5, 15 min): {', '.join(f'{x:g}' for x in load)}." if load else "")
             + (f" At the end: {', '.join(f'{x:g}' for x in end)}." if (end := d['meta'].get('load_average_at_end'))
                else ""))
    return (f"{caption(d)}\n\n{table(['run', 'wall time', 'samples/s', 'first call'], rows)}\n\n{facts}")


def block_spiral(docs) -> str:
    d = _doc(docs, "spiral")
    s, r = d["sizes"], d["results"]
    rows = []
    for name, label in [("remus_jax_spiral_curve", "remus_jax `spiral_curve` (continuation, folds located)"),
                        ("remus_jax_spiral_curve_batch", f"remus_jax `spiral_curve` of a batch, {s['batch']} designs a call"),
                        ("scipy_grid", f"scipy `fsolve` grid: {s['grid']} rudder angles x {s['starts_per_angle']} "
                                       "starts, one process")]:
        t = timing(d, name)
        each = secs_range(t["median_s"] / t["items"], t["min_s"] / t["items"], t["max_s"] / t["items"])
        first = secs(t["first_call_s"]) if "first_call_s" in t else ""
        rows.append([label, each, first])
    main = table(["method", "time a curve", "first call (compilation)"], rows)
    facts = (f"One curve by continuation / the scipy grid: {times(r['ratios']['remus_jax_spiral_curve_vs_scipy_grid'])} "
             f"(median rates). The continuation's folds: {', '.join(f'{x:.10f}' for x in r['folds_deg'])} deg "
             f"(smallest singular value of the Jacobian there at most {err(r['fold_sigma_min'])}); the grid "
             f"brackets them only to its spacing, {r['grid_spacing_deg']:.3g} deg (its last angle with three "
             f"turns is {r['grid_fold_bracket_error_deg']:.3g} deg short of the fold). The grid's "
             f"{r['grid_roots']} roots lie on the curve's cubic Hermite interpolation to "
             f"{err(r['max_abs_diff_grid_vs_curve'])}; roots the curve misses or has in excess: "
             f"{r['grid_roots_not_matched']}.")
    return f"{caption(d)}\n\n{main}\n\n{facts}"


def block_manoeuvre(docs) -> str:
    d = _doc(docs, "manoeuvre")
    r = d["results"]
    errs = r["max_rel_err_vs_reference"]
    rows = []
    for name, label in [("remus_jax", "remus_jax `turning_test` (one compiled integration; lanes, events on the dense output)"),
                        ("remus_jax_all_devices", "the same, its chunks split across all devices"),
                        ("plain_vmap_events", "plain `jax.vmap` of `diffeqsolve` with `diffrax.Event` (no polish)"),
                        ("scipy_loop", "scipy `solve_ivp` RK45 loop with terminal events, one process")]:
        if name not in d["timings"]:
            continue
        t = d["timings"][name]
        if name == "scipy_loop":
            label += f" ({t['items']} items)"
        first = secs(t["first_call_s"]) if "first_call_s" in t else ""
        error = "the same circles, bitwise" if name == "remus_jax_all_devices" else err(errs[name])
        rows.append([label, str(t["devices"]), f"{t['items']:,}", rate_cell(t), first, error])
    main = table(["method", "devices", "turning circles a call", "turning circles/s", "first call",
                  "max relative error"], rows)
    labels = {"remus_jax_vs_scipy_loop": "remus_jax / scipy loop (one device, one process)",
              "remus_jax_all_devices_vs_scipy_loop": (f"remus_jax on {d['sizes']['devices']} devices / scipy loop in one "
                                                      f"process ({d['sizes']['devices']} cores against one)"),
              "remus_jax_all_devices_vs_one": f"remus_jax, {d['sizes']['devices']} devices / one",
              "remus_jax_vs_plain_vmap_events": "remus_jax / plain vmap with events (one device)"}
    ratios = table(["ratio of median rates", ""], [[labels[k], times(v)] for k, v in r["ratios"].items() if k in labels])
    facts = (f"Errors of {', '.join(r['quantities'])} against {r['reference']}; items that did not finish: "
             f"{r['failed']} of {d['sizes']['n']:,}.")
    return f"{caption(d)}\n\n{main}\n\n{ratios}\n\n{facts}"


def block_design_turning(docs) -> str:
    d = _doc(docs, "design_turning")
    s, r = d["sizes"], d["results"]
    rows = []
    for name, label in [("remus_jax_batch", "remus_jax `optimise_rudder` of a batch with `max_turning_diameter` (KKT Newton)"),
                        ("scipy_slsqp_loop", "scipy SLSQP loop (fsolve for the turn, central differences), one process")]:
        t = timing(d, name)
        first = secs(t["first_call_s"]) if "first_call_s" in t else ""
        each = secs_range(t["median_s"] / t["items"], t["min_s"] / t["items"], t["max_s"] / t["items"])
        rows.append([label, str(t["devices"]), f"{t['items']:,}", rate_cell(t), each, first])
    main = table(["method", "devices", "problems a call", "designs/s", "time a problem", "first call"], rows)
    ratios = table(["ratio of median rates", ""],
                   [["remus_jax batch / scipy loop (one device, one process)",
                     times(r["ratios"]["remus_jax_batch_vs_scipy_slsqp_loop"])]])
    methods = ", ".join(f"{k} {v:,}" for k, v in r["batch_methods"].items())
    facts = (f"Margin {s['margin']:g}, steady turning diameter at full rudder at most {s['max_turning_diameter']:g} L. "
             f"Designs by method: {methods}; the diameter active in {r['batch_turning_active_fraction']:.0%} of them; "
             f"converged {r['batch_converged_fraction']:.1%}. Largest design difference from scipy "
             f"{err(r['max_abs_design_diff'])} (scipy successful in {r['scipy_success_fraction']:.0%}).")
    return f"{caption(d)}\n\n{main}\n\n{ratios}\n\n{facts}"


def block_codesign(docs) -> str:
    d = _doc(docs, "codesign")
    s, r = d["sizes"], d["results"]
    rows = []
    for name, label in [("value_and_grad", f"`jax.jit(jax.value_and_grad(...))` of `closed_loop_cost`, "
                                           f"{s['parameters']} parameters"),
                        ("cost_only", "the cost alone (`jax.jit`)")]:
        t = timing(d, name)
        rows.append([label, f"{t['items']:,}", secs_range(t["median_s"], t["min_s"], t["max_s"]),
                     secs(t["first_call_s"])])
    main = table(["call", "sampled currents", "wall time", "first call (compilation)"], rows)
    load = ", ".join(f"{x:.1f}" for x in r["load_average_before"])
    facts = (f"Goal {r['goal_s']:g} s for the gradient: {'met' if r['meets_goal'] else 'NOT met'}. The gradient "
             f"costs {r['gradient_over_cost_time']:.1f} times the cost alone; failed samples "
             f"{r['failed_samples']}. Load average of the machine before the run (1, 5, 15 min): {load}, on "
             f"{d['meta']['cpu_count']} cores: the machine was shared, so these are upper bounds.")
    return f"{caption(d)}\n\n{main}\n\n{facts}"


def _sixdof_rows(d):
    """(timing name, label, error key) of the 6-DOF benchmark's table, those in the file."""
    m = d["sizes"]["compare_n"]
    rows = [("sixdof_lanes", "remus_jax `Lanes`, 6-DOF (`SixDofField`), the batch split across the devices", "lanes"),
            ("threedof_lanes", "remus_jax `Lanes`, 3-DOF (Eq. 11), the same batch's u, v, r, split the same way",
             None)]
    for key, label in (("lanes", "`Lanes`"), ("vmap", "`Vmap`"), ("one_system", "`OneSystem`")):
        rows.append((f"sixdof_{key}_{m}", f"remus_jax {label}, 6-DOF, the first {m:,} runs", f"{key}_{m}"))
    rows += [("sixdof_simulate6_1_device", "remus_jax `simulate6` (`Lanes`), 6-DOF, one device", "simulate6"),
             ("scipy_loop", "scipy `solve_ivp` RK45 loop on tests/sixdof_reference.py's `rhs`, one process",
              "scipy_loop")]
    return [r for r in rows if r[0] in d["timings"]]


SIXDOF_RATIOS = {
    "sixdof_lanes_vs_scipy_loop": "6-DOF `Lanes` on {D} devices / scipy loop in one process ({D} cores against one)",
    "sixdof_lanes_{m}_vs_vmap_{m}": "6-DOF `Lanes` / `Vmap` ({m:,} runs, same devices)",
    "sixdof_lanes_{m}_vs_one_system_{m}": "6-DOF `Lanes` / `OneSystem` ({m:,} runs, same devices)",
    "sixdof_simulate6_1_device_vs_scipy_loop": "`simulate6` on one device / scipy loop in one process",
    "sixdof_lanes_vs_threedof_lanes": "6-DOF / 3-DOF runs per second (`Lanes`, same devices)",
    "sixdof_lane_steps_vs_threedof": "6-DOF / 3-DOF lane-steps per second per core",
}


# Issue 22's goal for the 6-DOF batch against the scipy loop (median rates).
SIXDOF_TARGET_VS_SCIPY = 500.0


def _sixdof_goal(docs) -> str:
    """The goal, met or not in the file (so that the verdict cannot go stale)."""
    r = _doc(docs, "sixdof")["results"]["ratios"]["sixdof_lanes_vs_scipy_loop"]
    return f"{times(SIXDOF_TARGET_VS_SCIPY)}: {'met' if r >= SIXDOF_TARGET_VS_SCIPY else 'not met'} ({times(r)})"


def block_sixdof(docs) -> str:
    d = _doc(docs, "sixdof")
    s, r = d["sizes"], d["results"]
    errs = r["agreement"]["errors"]
    rows = []
    for name, label, ekey in _sixdof_rows(d):
        t = d["timings"][name]
        if name == "scipy_loop":
            label += f" ({t['items']} runs)"
        first = secs(t["first_call_s"]) if "first_call_s" in t else ""
        each = secs_range(t["median_s"] / t["items"], t["min_s"] / t["items"], t["max_s"] / t["items"])
        e = f"{errs[ekey]['max_err_over_tolerance']:.3g}" if ekey in errs else ""
        rows.append([label, str(t["devices"]), f"{t['items']:,}", rate_cell(t), each, first, e])
    main = table(["method", "devices", "runs a call", "runs/s", "time a run", "first call",
                  "largest error / (atol + rtol abs(y))"], rows)
    n = s["n"]
    steps = table(["model", "lane-steps a run (mean)", "lane-steps/s per core"],
                  [[f"{dof}, {n:,} runs on {timing(d, key)['devices']} devices", f"{r['lane_steps'][short] / n:.0f}",
                    per_s(r["lane_steps_per_s_per_core"][key])]
                   for dof, key, short in (("6-DOF", "sixdof_lanes", "sixdof"), ("3-DOF", "threedof_lanes", "threedof"))])
    fmt = {"D": s["devices"], "m": s["compare_n"]}
    ratios = table(["ratio of median rates", ""],
                   [[label.format(**fmt), times(r["ratios"][key.format(**fmt)])] for key, label in SIXDOF_RATIOS.items()
                    if key.format(**fmt) in r["ratios"]])
    a, sc = r["agreement"], r["scipy"]
    statuses = ", ".join(f"{k} {v:,}" for k, v in r["status_counts"].items())
    lo, hi = r["heading_change_deg_range"]
    load = d["meta"].get("load_average_at_start")
    facts = (f"Rudder {s['rudder_deg']:g} deg for {_size(s['t1'])} s: the nominal run turns 180 deg at "
             f"{r['nominal_time_to_180_deg_s']:.2f} s (tight scipy reference); the batch's heading changes "
             f"{lo:.0f} to {hi:.0f} deg; 6-DOF statuses: {statuses}; 3-DOF runs that did not finish: "
             f"{r['threedof_failed']}. Final states against {a['reference']}: "
             f"{'agree' if a['agree'] else '**do not agree**'} (every component within {a['factor']:g} (atol + rtol "
             f"abs(y)); the largest ratio in the table's last column). The scipy loop: {sc['rhs_calls_per_run']:.0f} "
             f"`rhs` calls a run at {sc['rhs_call_us']:.0f} µs each."
             + (f" Load average at the start (1, 5, 15 min): {', '.join(f'{x:g}' for x in load)}, on "
                f"{d['meta']['cpu_count']} cores: a loaded machine, every rate here is low." if load else "")
             + _sixdof_loads(r))
    return f"{caption(d)}\n\n{main}\n\n{steps}\n\n{ratios}\n\n{facts}"


def _sixdof_loads(r) -> str:
    loads = r.get("load_average_1_min_at_each_timing")
    if not loads:
        return ""
    each = ", ".join(f"{k} {v:g}" for k, v in loads.items())
    return f" The 1-minute load average as each timing started: {each}."


# Issue 22's goal for the stern-plane design batch against the SLSQP loop (median rates).
SIXDOF_DESIGN_TARGET_VS_SCIPY = 100.0


def block_sixdof_design(docs) -> str:
    d = _doc(docs, "sixdof_design")
    r = d["results"]
    main = _designs_table(d, [("optimise_planes", "remus_jax `sixdof.optimise_planes` of a batch (SQP)"),
                              ("scipy_loop", "scipy SLSQP loop on tests/sixdof_reference.py, one process")])
    ratio = r["speedup_vs_scipy_loop"]
    statuses = ", ".join(f"{k} {v:,}" for k, v in r["status_counts"].items())
    facts = (f"The SLSQP loop's time for the whole batch: {timing(d, 'scipy_loop')['scaled_from']}. Batch / loop "
             f"(median): {times(ratio)} (goal {times(SIXDOF_DESIGN_TARGET_VS_SCIPY)}: "
             f"{'met' if ratio >= SIXDOF_DESIGN_TARGET_VS_SCIPY else 'not met'}). Statuses: {statuses}; "
             f"SQP iterations at most {r['sqp_iterations_max']}"
             + (f" (median {r['sqp_iterations_median']:g})" if "sqp_iterations_median" in r else "")
             + f"; largest scale difference from SLSQP {err(r['max_scale_difference_vs_slsqp'])}.")
    m = d["meta"]
    if "load_average_at_start" in m:
        loads = " and ".join(f"{when} {', '.join(f'{x:g}' for x in m[key])}"
                             for when, key in (("at the start", "load_average_at_start"),
                                               ("at the end", "load_average_at_end")) if key in m)
        facts += f" Load averages (1, 5, 15 min) {loads}" + (f": {m['note']}." if m.get("note") else ".")
    return f"{caption(d)}\n\n{main}\n\n{facts}"


# Issue 21's latency goals, as ratios to the floor: (warm, cold); None where none is set.
LATENCY_GOALS = {"analyse": (1.5, 2.0), "design": (2.0, 4.0), "manoeuvre": (3.0, 10.0), "reproduce": (None, 50.0)}


def block_latency(docs) -> str:
    d = _doc(docs, "latency")
    f = timing(d, "floor")
    rows = [["the floor, `python -c \"import jax; jax.numpy.zeros(1)\"`",
             secs_range(f["median_s"], f["min_s"], f["max_s"]), "1x", "", "", "", ""]]
    for name, r in d["results"].items():
        cold = timing(d, f"{name}_cold")
        warm = d["timings"].get(f"{name}_warm")
        goal_warm, goal_cold = LATENCY_GOALS.get(name, (None, None))

        def verdict(ratio, goal):
            return "" if goal is None else f"<= {goal:g}x: {'met' if ratio <= goal else '**not met**'}"

        goals = "; ".join(g for g in (verdict(r.get("warm_vs_floor", 0.0), goal_warm) if warm else "",
                                     verdict(r["cold_vs_floor"], goal_cold)) if g)
        rows.append([f"`{r['command']}`", secs_range(cold["median_s"], cold["min_s"], cold["max_s"]),
                     f"{r['cold_vs_floor']:.1f}x",
                     secs_range(warm["median_s"], warm["min_s"], warm["max_s"]) if warm else "-",
                     f"{r['warm_vs_floor']:.1f}x" if warm else "-",
                     str(r["compilations"]["count"]) if "compilations" in r else "-", goals or "-"])
    main = table(["command", "cold (empty cache)", "x floor", "warm (cache filled)", "x floor",
                  "programs compiled", "goal (warm; cold)"], rows)
    return f"{caption(d)}\n\n{main}"


BLOCKS = {
    "latency": block_latency,
    "portrait": block_portrait,
    "portrait_memory": block_portrait_memory,
    "design": block_design,
    "design_turning": block_design_turning,
    "montecarlo": block_montecarlo,
    "montecarlo_control": block_montecarlo_control,
    "montecarlo_current": block_montecarlo_current,
    "spiral": block_spiral,
    "manoeuvre": block_manoeuvre,
    "codesign": block_codesign,
    "sixdof": block_sixdof,
    "sixdof_design": block_sixdof_design,
}

# ---------------------------------------------------------------------------- inline


def _doc(docs, name):
    if name not in docs:
        raise RenderError(f"docs/benchmarks/{name}.json is missing")
    return docs[name]


SOURCE_SIZES = {
    "latency": lambda s: f"{s['repeat']} cold and warm runs of each command",
    "portrait": lambda s: f"{s['n']:,} states over {_size(s['t1'])} s at rtol {s['rtol']:g}",
    "portrait_memory": lambda s: f"{s['n']:,} states over {_size(s['t1'])} s at rtol {s['rtol']:g}",
    "design": lambda s: f"{s['n']:,} problems",
    "design_turning": lambda s: f"{s['n']:,} turning-constrained problems",
    "montecarlo": lambda s: f"{s['samples']:,} samples over {_size(s['horizon'])} s",
    "montecarlo_control": lambda s: f"{s['samples']:,} samples over {_size(s['horizon'])} s under control",
    "montecarlo_current": lambda s: f"{s['samples']:,} samples over {_size(s['horizon'])} s under control in a "
                                    "gridded tide",
    "spiral": lambda s: f"a grid of {s['grid']} rudder angles",
    "manoeuvre": lambda s: f"{s['n']:,} turning circles ({s['designs']} designs x {s['angles']} rudder angles)",
    "codesign": lambda s: f"{s['n']:,} sampled currents over {_size(s['t1'])} s",
    "sixdof": lambda s: f"{s['n']:,} 6-DOF turning circles over {_size(s['t1'])} s",
    "identify": lambda s: f"a {_size(s['duration_s'])} s run at {_size(s['rate_hz'])} Hz",
}


def _source(docs, name) -> str:
    """Where a quoted number comes from: size, runs, date, cores."""
    d = _doc(docs, name)
    m = d["meta"]
    return (f"{SOURCE_SIZES[name](d['sizes'])}, median of {repeats(d, detail=False)}, {m['date'][:10]}, "
            f"{m['cpu_count']} cores")


def _ratio(docs, name, key):
    return times(_doc(docs, name)["results"]["ratios"][key])


def _pt(docs, key):
    return timing(_doc(docs, "portrait"), key)


# The redesign issue's goals for `benchmarks/portrait.py --devices 2` (medians).
PORTRAIT_TARGETS = (("with the linear tails", "remus_jax", 200_000), ("without them", "remus_jax_no_tail", 60_000))
PORTRAIT_TARGET_VS_PLAIN_VMAP = 30.0


def _portrait_targets(docs) -> str:
    """Each goal, met or not in the file, from its medians (so the verdict cannot go stale)."""
    parts = []
    for what, key, goal in PORTRAIT_TARGETS:
        got = _pt(docs, key)["per_s"]["median"]
        parts.append(f"{per_s(goal)}/s {what}: {'met' if got >= goal else 'not met'} ({per_s(got)}/s)")
    r = _doc(docs, "portrait")["results"]["ratios"]["remus_jax_vs_plain_vmap"]
    parts.append(f"{times(PORTRAIT_TARGET_VS_PLAIN_VMAP)} the plain vmap on the same devices: "
                 f"{'met' if r >= PORTRAIT_TARGET_VS_PLAIN_VMAP else 'not met'} ({times(r)})")
    return "; ".join(parts)


def _mc_most(docs):
    """The Monte Carlo timing on the most devices."""
    d = _doc(docs, "montecarlo")
    return timing(d, f"remus_jax_{max(d['sizes']['devices'])}_devices")


def _mcc_most(docs):
    """The Monte Carlo under control's timing on the most devices."""
    d = _doc(docs, "montecarlo_control")
    return timing(d, f"remus_jax_{max(d['sizes']['devices'])}_devices")


def _mc_rate(docs):
    d = _doc(docs, "montecarlo")
    ks = d["sizes"]["devices"]
    hi = timing(d, f"remus_jax_{max(ks)}_devices")
    text = f"{per_s(hi['per_s']['median'])} samples/s on {max(ks)} CPU device(s)"
    if min(ks) != max(ks):
        lo = timing(d, f"remus_jax_{min(ks)}_devices")
        text += f" ({per_s(lo['per_s']['median'])} on {min(ks)})"
    return text


def _identify(docs):
    return _doc(docs, "identify")


def _identify_single(docs) -> str:
    """One fit against scipy's least_squares, from identify.json."""
    d = _identify(docs)
    r, s = d["results"], d["sizes"]
    t, sc = timing(d, "identify"), timing(d, "scipy_least_squares")
    return (f"{s['parameters']} parameters and {s['residuals']:,} residuals, takes {secs(t['first_call_s'])} for the "
            f"first call (compilation) and {secs(t['median_s'])} warm in {r['iterations']} Levenberg-Marquardt "
            f"iterations; scipy's `least_squares` (MINPACK's Levenberg-Marquardt with 2-point finite differences) on "
            f"the same residuals from the same start takes {secs(sc['median_s'])} "
            f"({r['scipy']['residual_evaluations']:,} residual evaluations) and lands on the same coefficients "
            f"(within {r['max_difference_in_std']:.2g} standard errors): {times(r['speedup_warm'])} slower"
            + ("" if r.get("machine", "quiet") == "quiet" else f"; the machine was {r['machine']}"))


def _identify_coverage(docs) -> str:
    c = _identify(docs)["results"].get("coverage")
    if not c:
        return "not measured in this file (`--coverage N`)"
    return (f"over {c['fits']} noise seeds (fitted one by one), {c['within_2_std'] * 100:.1f} % of the "
            f"{4 * c['fits']} coefficient estimates lie within 2 stated standard errors of the truth and "
            f"{c['within_3_std'] * 100:.1f} % within 3")


def _identify_batch(docs) -> str:
    d = _identify(docs)
    b = d["results"].get("batch")
    if not b:
        return "batch is not measured in this file (`--batch N`)"
    t, loop = timing(d, "identify_batch"), timing(d, "identify_loop")
    return (f"{b['fits']:,} noise seeds fitted in one call take {secs(t['median_s'])} warm "
            f"({secs(t['first_call_s'])} the first call) on {t['devices']} CPU device(s), a loop of "
            f"{b['loop_fits']} single fits {secs(loop['median_s'])}, {secs(b['loop_scaled_s'])} scaled to "
            f"{b['fits']:,}: the batch is {times(b['speedup_vs_loop'])} faster. Its fits agree with the loop's "
            f"within {b['max_difference_vs_loop_in_std']:.2g} standard errors, {b['converged']:,} of "
            f"{b['fits']:,} converged, and {b['within_2_std'] * 100:.1f} % of the coefficients lie within 2 stated "
            f"standard errors of the truth ({b['within_3_std'] * 100:.1f} % within 3)")


INLINE = {
    "portrait.rate": lambda docs: (
        f"{per_s(_pt(docs, 'remus_jax')['per_s']['median'])} trajectories/s on {_pt(docs, 'remus_jax')['devices']} "
        f"CPU device(s) ({per_s(_pt(docs, 'remus_jax')['per_s_per_device']['median'])} per device)"),
    "portrait.rate_1_device": lambda docs: per_s(
        _pt(docs, "remus_jax_1_device" if "remus_jax_1_device" in docs["portrait"]["timings"] else "remus_jax")[
            "per_s"]["median"]),
    "portrait.targets": _portrait_targets,
    "portrait.no_tail_rate": lambda docs: per_s(_pt(docs, "remus_jax_no_tail")["per_s"]["median"]),
    "portrait.devices": lambda docs: str(_pt(docs, "remus_jax")["devices"]),
    "portrait.vs_plain_vmap": lambda docs: _ratio(docs, "portrait", "remus_jax_vs_plain_vmap"),
    "portrait.vs_plain_vmap_1_device": lambda docs: _ratio(docs, "portrait", "remus_jax_vs_plain_vmap_1_device"),
    "portrait.vs_scipy": lambda docs: _ratio(docs, "portrait", "remus_jax_1_device_vs_scipy_loop"),
    "portrait.vs_no_tail": lambda docs: _ratio(docs, "portrait", "remus_jax_vs_no_tail"),
    "portrait.vs_one_system": lambda docs: _ratio(docs, "portrait", "remus_jax_vs_one_system"),
    "portrait.float32": lambda docs: _ratio(docs, "portrait", "remus_jax_float32_vs_float64"),
    "portrait.float32_no_tail": lambda docs: _ratio(docs, "portrait", "remus_jax_float32_vs_float64_no_tail"),
    "portrait.devices_vs_1_device": lambda docs: _ratio(docs, "portrait", "remus_jax_devices_vs_1_device"),
    "portrait.plain_vmap_rate": lambda docs: per_s(_pt(docs, "plain_vmap")["per_s"]["median"]),
    "portrait.first_call": lambda docs: secs(_pt(docs, "remus_jax")["first_call_s"]),
    "portrait.first_call_no_tail": lambda docs: secs(_pt(docs, "remus_jax_no_tail")["first_call_s"]),
    "portrait.first_call_no_compaction": lambda docs: secs(_pt(docs, "remus_jax_no_compaction")["first_call_s"]),
    "portrait.err": lambda docs: err(_doc(docs, "portrait")["results"]["max_abs_err_vs_tight"]["remus_jax"]),
    "portrait.err_plain_vmap": lambda docs: err(_doc(docs, "portrait")["results"]["max_abs_err_vs_tight"]["plain_vmap"]),
    "portrait.n": lambda docs: f"{_doc(docs, 'portrait')['sizes']['n']:,}",
    "portrait.source": lambda docs: _source(docs, "portrait"),
    "portrait_memory.peak": lambda docs: f"{_doc(docs, 'portrait_memory')['results']['peak_rss_mib']:.0f} MiB",
    "portrait_memory.n": lambda docs: f"{_doc(docs, 'portrait_memory')['sizes']['n']:,}",
    "design.batch": lambda docs: (
        f"{secs(timing(_doc(docs, 'design'), 'remus_jax_batch')['median_s'])} for "
        f"{timing(_doc(docs, 'design'), 'remus_jax_batch')['items']:,} problems "
        f"({per_s(timing(_doc(docs, 'design'), 'remus_jax_batch')['per_s']['median'])} designs/s)"),
    "design.vs_scipy": lambda docs: _ratio(docs, "design", "remus_jax_batch_vs_scipy_slsqp_loop"),
    "design.vs_augmented_lagrangian": lambda docs: _ratio(docs, "design", "remus_jax_batch_vs_augmented_lagrangian"),
    "design.rates": lambda docs: (
        f"{per_s(timing(_doc(docs, 'design'), 'remus_jax_batch')['per_s']['median'])} against "
        f"{per_s(timing(_doc(docs, 'design'), 'remus_jax_batch_augmented_lagrangian')['per_s']['median'])} designs/s"),
    "design.one": lambda docs: secs(timing(_doc(docs, "design"), "remus_jax_one")["median_s"]),
    "design.source": lambda docs: _source(docs, "design"),
    "design_turning.batch": lambda docs: (
        f"{secs(timing(_doc(docs, 'design_turning'), 'remus_jax_batch')['median_s'])} for "
        f"{timing(_doc(docs, 'design_turning'), 'remus_jax_batch')['items']:,} problems "
        f"({per_s(timing(_doc(docs, 'design_turning'), 'remus_jax_batch')['per_s']['median'])} designs/s)"),
    "design_turning.vs_scipy": lambda docs: _ratio(docs, "design_turning", "remus_jax_batch_vs_scipy_slsqp_loop"),
    "design_turning.source": lambda docs: _source(docs, "design_turning"),
    "montecarlo.rate": _mc_rate,
    "montecarlo.rate_1_device": lambda docs: per_s(timing(_doc(docs, "montecarlo"), "remus_jax_1_devices")[
        "per_s"]["median"]),
    "montecarlo.vs_scipy": lambda docs: _ratio(docs, "montecarlo", "remus_jax_1_devices_vs_scipy_loop"),
    "montecarlo.wall": lambda docs: (
        f"{secs(_mc_most(docs)['median_s'])} for {_mc_most(docs)['items']:,} samples over "
        f"{_size(docs['montecarlo']['sizes']['horizon'])} s on {_mc_most(docs)['devices']} CPU device(s)"),
    "montecarlo.source": lambda docs: _source(docs, "montecarlo"),
    "montecarlo_control.wall": lambda docs: (
        f"{secs(_mcc_most(docs)['median_s'])} for {_mcc_most(docs)['items']:,} samples over "
        f"{_size(docs['montecarlo_control']['sizes']['horizon'])} s on {_mcc_most(docs)['devices']} CPU device(s)"),
    "montecarlo_control.rate": lambda docs: (
        f"{per_s(_mcc_most(docs)['per_s']['median'])} samples/s on {_mcc_most(docs)['devices']} CPU device(s)"),
    "montecarlo_control.corridor": _mc_control_corridor,
    "montecarlo_control.source": lambda docs: _source(docs, "montecarlo_control"),
    "manoeuvre.rate": lambda docs: (
        f"{per_s(timing(_doc(docs, 'manoeuvre'), 'remus_jax')['per_s']['median'])} turning circles/s on one CPU "
        f"device"),
    "manoeuvre.vs_scipy": lambda docs: _ratio(docs, "manoeuvre", "remus_jax_vs_scipy_loop"),
    "manoeuvre.vs_scipy_all_devices": lambda docs: _ratio(docs, "manoeuvre", "remus_jax_all_devices_vs_scipy_loop"),
    "manoeuvre.rate_all_devices": lambda docs: (
        f"{per_s(timing(_doc(docs, 'manoeuvre'), 'remus_jax_all_devices')['per_s']['median'])} turning circles/s on "
        f"{_doc(docs, 'manoeuvre')['sizes']['devices']} CPU devices"),
    "manoeuvre.vs_plain_vmap": lambda docs: _ratio(docs, "manoeuvre", "remus_jax_vs_plain_vmap_events"),
    "manoeuvre.source": lambda docs: _source(docs, "manoeuvre"),
    "codesign.gradient": lambda docs: (
        f"{secs(timing(_doc(docs, 'codesign'), 'value_and_grad')['median_s'])} for "
        f"{timing(_doc(docs, 'codesign'), 'value_and_grad')['items']:,} sampled currents"),
    "codesign.source": lambda docs: _source(docs, "codesign"),
    "sixdof.vs_scipy": lambda docs: _ratio(docs, "sixdof", "sixdof_lanes_vs_scipy_loop"),
    "sixdof.goal": _sixdof_goal,
    "sixdof.lane_steps_vs_threedof": lambda docs: _ratio(docs, "sixdof", "sixdof_lane_steps_vs_threedof"),
    "sixdof.source": lambda docs: _source(docs, "sixdof"),
    "identify.single": _identify_single,
    "identify.coverage": _identify_coverage,
    "identify.batch": _identify_batch,
    "identify.source": lambda docs: _source(docs, "identify"),
}

# ---------------------------------------------------------------------------- driver


def load(bench_dir=BENCH_DIR) -> dict:
    docs = {}
    for path in sorted(Path(bench_dir).glob("*.json")):
        try:
            d = json.loads(path.read_text())
        except json.JSONDecodeError as e:
            raise RenderError(f"{path}: not JSON ({e})") from None
        if d.get("benchmark") != path.stem:
            raise RenderError(f"{path}: 'benchmark' is {d.get('benchmark')!r}, not {path.stem!r}")
        docs[path.stem] = d
    return docs


def markdown_files(root=ROOT) -> list[Path]:
    root = Path(root)
    return [root / "README.md", *sorted((root / "docs").rglob("*.md"))]


def render_text(text: str, docs: dict, where: str = "") -> str:
    """`text` with every marker's content regenerated from `docs`."""
    ends = [m.group(1) for m in re.finditer(r"<!-- (BEGIN|END) bench:", text)]
    if ends.count("BEGIN") != ends.count("END"):
        raise RenderError(f"{where}: unbalanced BEGIN/END bench markers")
    for m in LINE_START_RE.finditer(text):
        line = text.count("\n", 0, m.start()) + 1
        raise RenderError(f"{where}:{line}: an inline bench marker starts the line (Markdown would end the "
                          "paragraph there); move a word in front of it")

    def block(m):
        name, end = m.group(2), m.group(5)
        if name != end:
            raise RenderError(f"{where}: BEGIN bench:{name} closed by END bench:{end}")
        if name not in BLOCKS:
            raise RenderError(f"{where}: unknown table bench:{name} (known: {', '.join(BLOCKS)})")
        return f"{m.group(1)}{BLOCKS[name](docs)}\n{m.group(4)}"

    def inline(m):
        name = m.group(2)
        if name not in INLINE:
            raise RenderError(f"{where}: unknown number bench:{name}")
        try:
            value = INLINE[name](docs)
        except KeyError as e:
            raise RenderError(f"{where}: bench:{name} needs {e} in the JSON") from None
        return f"{m.group(1)}{value}{m.group(4)}"

    return INLINE_RE.sub(inline, BLOCK_RE.sub(block, text))


def render(root=ROOT, bench_dir=None, check: bool = False) -> list[str]:
    """Regenerate every Markdown file under `root` (README.md, docs/**/*.md) from the JSON
    files; with `check`, write nothing. Returns the differences, one string per file
    that is (or was) stale."""
    root = Path(root)
    docs = load(root / "docs" / "benchmarks" if bench_dir is None else bench_dir)
    problems = []
    for path in markdown_files(root):
        if not path.exists():
            continue
        old = path.read_text()
        where = str(path.relative_to(root))
        new = render_text(old, docs, where)
        if new != old:
            diff = "".join(difflib.unified_diff(old.splitlines(True), new.splitlines(True),
                                                f"{where} (in the repository)", f"{where} (from the JSON)", n=0))
            problems.append(diff)
            if not check:
                path.write_text(new)
    return problems


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if any Markdown is stale")
    ap.add_argument("--root", default=str(ROOT), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    try:
        problems = render(args.root, check=args.check)
    except RenderError as e:
        print(f"render.py: {e}", file=sys.stderr)
        return 1 if args.check else 2
    if args.check:
        if problems:
            print("The benchmark numbers in the Markdown differ from docs/benchmarks/*.json "
                  "(run `python benchmarks/render.py`):\n", file=sys.stderr)
            print("\n".join(problems), file=sys.stderr)
            return 1
        print("Markdown matches docs/benchmarks/*.json")
        return 0
    for p in problems:
        print(p.splitlines()[0].removeprefix("--- ").removesuffix(" (in the repository)"), "updated")
    return 0


# ---------------------------------------------------------------------------- identification design


def _std_cell(x) -> str:
    """A predicted standard error (a fraction of the value) in %, 2 figures."""
    return sig(100.0 * x, 2) if x is not None else "n/a"


def _log_det_cell(x) -> str:
    """log det F to one decimal (null in the JSON: singular, "-inf")."""
    return "-inf" if x is None else f"{x:.1f}"


def _combination(c: dict) -> str:
    """A least determined combination, its components of at least 0.2 (the largest 1)."""
    return " ".join(f"{'+' if v > 0 else '-'} {abs(v):.2g} {k}" for k, v in c.items() if abs(v) >= 0.2).lstrip("+ ")


def block_identification_design(docs) -> str:
    """The Fisher information of the candidate manoeuvres (docs/identification.md, "Which
    manoeuvre identifies which coefficient"): each candidate's predicted standard errors
    (% of each value), log det, condition number and least determined combination; then
    the best experiments of one or two runs by log det, and the worst; then each
    candidate's predicted errors with every fittable coefficient fitted at once."""
    d = _doc(docs, "identification_design")
    r = d["results"]
    fit = r["fit"]
    rows = [[c["name"], _log_det_cell(c["log_det"]), sig(c["condition_number"]),
             *[_std_cell(c["relative_std"][k]) for k in fit],
             f"{_combination(c['least_identifiable'])} ({_std_cell(c['least_std'])} %)"] for c in r["candidates"]]
    t1 = table(["candidate", "log det F", "condition", *[f"{k} (%)" for k in fit], "least determined (its std)"], rows)
    ranked = list(enumerate(r["ranking"], 1))
    shown = ranked[:5] + ([ranked[-1]] if len(ranked) > 5 else [])
    rows2 = [[str(i), " + ".join(e["design"]), _log_det_cell(e["log_det"]),
              " / ".join(f"{k} {_std_cell(e['relative_std'][k])}" for k in fit)] for i, e in shown]
    t2 = table(["rank", "experiment", "log det F", "predicted std (%)"], rows2)
    every = r["information"]
    names = list(next(iter(every.values()))["relative_std_all"])
    rows3 = [[name, *[_std_cell(i["relative_std_all"][k]) for k in names]] for name, i in every.items()]
    t3 = table(["every coefficient fitted (%)", *names], rows3)
    return f"{t1}\n\n{t2}\n\n{t3}\n\n{caption(d)}"


BLOCKS["identification_design"] = block_identification_design

if __name__ == "__main__":
    sys.exit(main())
