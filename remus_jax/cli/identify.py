"""`remus-jax identify`: total coefficients (and a current) fitted to logged runs
(`rj.identify`; docs/identification.md), as JSON or a table; `--out` writes the fitted
vehicle as a TOML file every other command loads (`--vehicle`) and the result as JSON.
With `--dof 6` the 6-DOF vehicle's coefficients, the vertical-plane ones among them, are
fitted to 6-DOF logs (docs/identification.md, "The vertical plane (6-DOF)").
"""

import argparse
import re

from . import _common

#: The channels `--noise` sets (the library's `CHANNELS`, checked again there), and
#: those of a 6-DOF fit besides (`--dof 6`; the library refuses them in a 3-DOF fit).
NOISE_KEYS = ("x", "y", "psi", "u", "v", "r")
NOISE_KEYS6 = ("z", "phi", "theta", "w", "p", "q")
#: What --out writes.
OUTPUTS = ("vehicle.toml", "identification.json", "fit.png")
#: The library's names of the fields, as this command's flags.
FIELD_FLAGS = {"fit": "--fit", "noise": "--noise", "segment": "--segment", "runs": "RUN"}


def names(text: str) -> tuple[str, ...]:
    """`--fit`: coefficient names separated by commas (the library checks each name)."""
    parts = tuple(p.strip() for p in text.split(","))
    if not parts or any(not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", p) for p in parts):
        raise argparse.ArgumentTypeError(f"expected coefficient names separated by commas, e.g. Yuv,Nuv,Yur,Nur "
                                         f"(got {text!r})")
    return parts


def noise(text: str) -> dict:
    """`--noise`: CHANNEL=SIGMA pairs separated by commas, SI units."""
    out = {}
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key = key.strip()
        if not sep or key not in NOISE_KEYS + NOISE_KEYS6:
            raise argparse.ArgumentTypeError(f"expected CHANNEL=SIGMA pairs separated by commas, the channels "
                                             f"{', '.join(NOISE_KEYS)} (with --dof 6 also "
                                             f"{', '.join(NOISE_KEYS6)}) (got {part!r})")
        out[key] = _common.positive_float(value)
    return out


def add_parser(subparsers) -> None:
    p = _common.add_command(
        subparsers, "identify", vehicle=dict(rudder_scaling=False, current=False),
        help="fit coefficients (and a current) to logged runs: values, standard errors, identifiability",
        description="Fits total hydrodynamic coefficients (Table 5/6 names) of the vehicle, optionally a steady "
        "current and a heading bias, to logged runs by multiple shooting: each --segment seconds of a run "
        "starts from a free state, the segments are joined by the fit, and the residuals are weighted by each "
        "channel's noise (docs/identification.md). A run is a CSV file with a header line: t (s), x, y (m), psi "
        "(rad) required; u, v (m/s, body-frame velocity over ground, a DVL's), r (rad/s), rudder_deg (deg, "
        "positive turns to port) optional; `remus-jax simulate` writes this format. With --dof 6 a 6-DOF log: z (m, "
        "depth) and theta (rad) required, phi (rad), w (m/s), p, q (rad/s), plane_deg (deg, the stern planes) "
        "optional. The vehicle given is the start of the fit and holds everything not fitted; the thrust (of "
        "--speed or --thrust) is held fixed.",
    )
    p.add_argument("runs", nargs="+", metavar="RUN.csv", help="logged runs (CSV, or NetCDF .nc)")
    g = p.add_argument_group("fit")
    g.add_argument("--fit", type=names, default=("Yuv", "Nuv", "Yur", "Nur"), metavar="NAMES",
                   help="the total coefficients to fit, separated by commas, among Xuu, Yvv, Yrr, Yuv, Yur, Nvv, "
                   "Nrr, Nuv, Nur, and the rudder's gain Yuudr (rho cLa Sfin; Nuudr follows with the arm); "
                   "with --dof 6 also Zww, Zqq, Zuw, Zuq, Mww, Mqq, Muw, Muq, Kpp and the stern planes' gain "
                   "Zuuds (-rho cLa Sfin). Default Yuv,Nuv,Yur,Nur.")
    g.add_argument("--current", action="store_true", help="also fit a steady uniform current (speed, direction)")
    g.add_argument("--heading-bias", action="store_true", help="also fit a constant offset of the logged heading")
    g.add_argument("--noise", type=noise, default=None, metavar="CH=SIGMA,...",
                   help="the channels' noise (standard deviations, SI units: x, y m; psi rad; u, v m/s; r rad/s); "
                   "with --dof 6 also z m; phi, theta rad; w m/s; p, q rad/s); channels not given keep the "
                   "defaults 0.05 m, 0.2 deg, 0.01 m/s, 0.2 deg/s.")
    g.add_argument("--segment", type=_common.positive_float, default=10.0, metavar="SECONDS",
                   help="length of a shooting segment (s, > 0). Default 10.")
    _common.add_six_dof_options(p, "6: fit the 6-DOF model (the preset's 6-DOF vehicle, or a vehicle file with "
                                "[vertical] and [planes]) to 6-DOF logs: the vertical-plane coefficients "
                                "become fittable (docs/identification.md, \"The vertical plane (6-DOF)\")")
    o = p.add_argument_group("output")
    o.add_argument("--out", metavar="DIR", help="write vehicle.toml (the fitted vehicle, totals basis: loadable by "
                   "--vehicle), identification.json and the figure fit.png (and .svg: the logged track, heading and "
                   "yaw rate, with --dof 6 also depth and pitch, against the fitted model's) into this folder")
    o.add_argument("--json", action="store_true", help="print one JSON object instead of a table")
    # (no rudder scaling here: `_common.vehicle6` finds the scales at 1)
    p.set_defaults(run=run, area_scale=1.0, arm_scale=1.0)


def run(args) -> int:
    folder = _common.output_folder(args.out, "identify", OUTPUTS) if args.out else None
    _common.start_jax()
    import remus_jax as rj

    vehicle, label = _common.base_vehicle(args)
    _common.refuse_six_dof_options(args, [("--neutral", "neutral")])
    six_only = [k for k in (args.noise or {}) if k in NOISE_KEYS6]
    if args.dof != 6 and six_only:
        raise rj.ParameterError("--noise", f"expected CHANNEL=SIGMA pairs separated by commas, the channels "
                                f"{', '.join(NOISE_KEYS)}: {', '.join(six_only)} only with --dof 6")
    if args.dof == 6:
        vehicle = _common.vehicle6(args, vehicle)
    runs = [rj.read_run(path) for path in args.runs]
    result = rj.identify(vehicle, runs, args.fit, current=args.current, heading_bias=args.heading_bias,
                         noise=args.noise, segment=args.segment, speed=args.speed, thrust=args.thrust)
    out = _common.identity(args, label)
    out["runs"] = list(args.runs)
    out.update(result.to_dict())
    if folder is not None:
        toml = folder / "vehicle.toml"
        toml.write_text(result.vehicle.to_toml(name=f"identified from {', '.join(args.runs)} (start: {label})"))
        captions: dict = {}
        what = "heading, yaw rate, depth and pitch" if args.dof == 6 else "heading and yaw rate"
        figures = _common.save_figure(figure(result), folder / "fit", f"the logged track, {what} (dots) against the "
                                      "fitted model's, segment by segment (lines)", captions)
        out["files"] = [str(toml), str(folder / "identification.json")]
        out["figures"], out["captions"] = figures, captions
        (folder / "identification.json").write_text(_common.json_text(out) + "\n")
    if args.json:
        _common.emit_json(out)
    else:
        _common.emit(format_table(out))
    return 0 if result.converged else 1


def format_table(d: dict) -> str:
    lines = [f"vehicle (start)  {d['vehicle']}", f"runs             {', '.join(d['runs'])}", "",
             f"{'coefficient':<12} {'value':>14} {'std':>12} {'std %':>7} {'start':>12}"]
    for k, c in d["coefficients"].items():
        rel = 100 * c["std"] / abs(c["value"]) if c["value"] else float("inf")
        lines.append(f"{k:<12} {c['value']:14.6g} {c['std']:12.4g} {rel:7.3g} {c['start']:12.6g}")
    cur = d.get("current")
    if cur:
        lines.append(f"current          {cur['speed']:.4f} +- {cur['speed_std']:.4f} m/s towards "
                     f"{cur['direction_deg']:.2f} deg")
    if "heading_bias_deg" in d:
        lines.append(f"heading bias     {d['heading_bias_deg']:+.4f} +- {d['heading_bias_std_deg']:.4f} deg")
    rms = ", ".join(f"{k} {v:.4g}" for k, v in d["residual_rms"].items())
    lines += ["", f"residual RMS     {rms}  (SI units)", f"noise scale      {d['noise_scale']:.4g}  (1: the noise "
              "as stated)", f"condition number {d['condition_number']:.4g}",
              f"status           {d['status']} after {d['iterations']} iterations"]
    lines += [f"warning: {w}" for w in d["warnings"]]
    lines += [f"wrote {f}" for f in d.get("files", [])]
    lines += _common.figure_lines(d)
    return "\n".join(lines)


#: The time-series panels of the figure: (channel, axis label, title, unit shown: "deg" for
#: an angle or rate logged in rad, else the factor).
PANELS = (("psi", "psi (deg)", "heading", "deg"), ("r", "r (deg/s)", "yaw rate", "deg"))
#: A 6-DOF fit's further panels.
PANELS6 = (("z", "z (m, down)", "depth", 1.0), ("theta", "theta (deg)", "pitch", "deg"))


def figure(result):
    """The logged track, heading and yaw rate (and, of a 6-DOF fit, depth and pitch)
    (dots) against the fitted model's (a line per segment)."""
    import math

    import numpy as np

    from remus_jax.plotting import _plt

    plt = _plt()
    panels = PANELS + (PANELS6 if "theta" in result.channels else ())
    fig, axes = plt.subplots(1, 1 + len(panels), figsize=(4.7 * (1 + len(panels)), 4.2))
    t, z, p, ok = result.times, result.measured, result.predicted, result.logged
    ix, iy = result.channels.index("x"), result.channels.index("y")
    for k in range(t.shape[0]):
        m = ok[k, :, ix]
        axes[0].plot(z[k, m, iy], z[k, m, ix], ".", color="0.6", ms=2)
        axes[0].plot(p[k, m, iy], p[k, m, ix], "-", color="C0", lw=1)
        for ax, (channel, _, _, unit) in zip(axes[1:], panels):
            i = result.channels.index(channel)
            scale = math.degrees(1) if unit == "deg" else unit
            mi = ok[k, :, i]
            ax.plot(t[k, mi], scale * z[k, mi, i], ".", color="0.6", ms=2)
            ax.plot(t[k, mi], scale * p[k, mi, i], "-", color="C0", lw=1)
    axes[0].set(xlabel="y (m)", ylabel="x (m)", title="track", aspect="equal")
    for ax, (channel, label, title, _) in zip(axes[1:], panels):
        logged = np.any(ok[..., result.channels.index(channel)])
        ax.set(xlabel="t (s)", ylabel=label, title=title if logged else f"{title} (not logged)")
        if channel == "z":
            ax.invert_yaxis()
    fig.tight_layout()
    return fig
