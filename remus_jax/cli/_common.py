"""What the subcommands share: the parser (one-line errors), argparse types, the vehicle
and operating-point options, the output folder, progress on stderr, output on stdout,
and starting JAX.

Nothing here imports JAX, numpy or the library at module level: `remus-jax --help` and
`remus-jax COMMAND --help` build the whole parser from the standard library alone. The
library is imported inside the functions a command runs (`import remus_jax as rj`).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import math
import os
import re
import sys
from pathlib import Path

EPILOG = (
    "Float64 is enabled for every computation. Exit status: 0 success, 1 a result that is not what was asked, "
    "still written (remus-jax design: infeasible, the closest design reported as what it is, its JSON with "
    "feasible false; remus-jax simulate: the integration stopped, the rows before it written), 2 invalid input "
    "(one line on stderr: 'remus-jax: error: ...'), 130 interrupted (Ctrl-C), 141 output closed early (a broken pipe)."
)


class UsageError(SystemExit):
    """A bad command line, already reported on stderr in one line (exit status 2)."""

    def __init__(self):
        super().__init__(2)


class Parser(argparse.ArgumentParser):
    """argparse with the library's error format: one line `remus-jax: error: --flag: rule`,
    no usage block (subparsers are made of this class too)."""

    def parse_known_args(self, args=None, namespace=None):
        self._argv = list(sys.argv[1:] if args is None else args)  # (for `error`: the flag as typed)
        return super().parse_known_args(args, namespace)

    def error(self, message):
        m = re.fullmatch(r"argument ([^:]+): (.*)", message, flags=re.S)
        if m:  # "--speed: must be > 0", as the library's errors name their field
            names = m[1].split("/")  # a flag with an alias ("--n/--samples"): the one typed
            typed = [n for n in names if any(t == n or t.startswith(n + "=") for t in getattr(self, "_argv", ()))]
            message = f"{(typed or names)[0]}: {m[2]}"
        print(f"remus-jax: error: {' '.join(message.split())}", file=sys.stderr)
        raise UsageError()


class Version(argparse.Action):
    """`--version`, importing the package (and so JAX) only when asked."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        from remus_jax import __version__

        print(f"remus-jax {__version__}")
        parser.exit()


# ---------------------------------------------------------------- argparse types
# The domain of a flag (a number, finite, positive, ...); rules between flags or about
# the physics are the library's, whose ParameterError reaches the same one-line error.


#: The flags whose text is a current's distribution or variation, by the field the parsers
#: (`remus_jax.cli._distributions`) name in their errors: a command's `FIELD_FLAGS`.
DISTRIBUTION_FLAGS = {"current speed distribution": "--current-speed-dist",
                      "current direction distribution": "--current-direction-dist",
                      "current variation": "--current-variation"}


def finite_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number (got {text!r})") from None
    if not math.isfinite(x):
        raise argparse.ArgumentTypeError(f"must be finite (got {text!r})")
    return x


def positive_float(text: str) -> float:
    x = finite_float(text)
    if not x > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 (got {x!r})")
    return x


def nonnegative_float(text: str) -> float:
    x = finite_float(text)
    if not x >= 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {x!r})")
    return x


def integer(text: str) -> int:
    """A whole number, as the library's counts take it (`remus_jax._validate.check_count`):
    `100000`, `1e5` or `100000.0`; a fraction (`1.5`) is refused, never rounded."""
    try:
        return int(text)
    except ValueError:
        pass
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number (got {text!r})") from None
    if not (math.isfinite(x) and x.is_integer()):
        raise argparse.ArgumentTypeError(f"not a whole number (a count is not rounded; got {text!r})")
    return int(x)


def at_least(minimum: int):
    """An integer type refusing values below `minimum`."""

    def parse(text: str) -> int:
        n = integer(text)
        if n < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum} (got {n})")
        return n

    parse.__name__ = f"integer >= {minimum}"
    return parse


def one_of(names: tuple[str, ...]):
    """A word among `names` (the library's names of the values a flag picks), refused as
    the command line is read (before JAX starts)."""

    def parse(text: str) -> str:
        if text not in names:
            raise argparse.ArgumentTypeError(f"must be one of {', '.join(names)} (got {text!r})")
        return text

    parse.__name__ = f"one of {', '.join(names)}"
    return parse


def pair(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected two numbers separated by a comma (got {text!r})")
    return tuple(finite_float(x) for x in parts)


def box(text: str):
    parts = text.split(",")
    if len(parts) != 6:
        raise argparse.ArgumentTypeError(f"expected six numbers umin,umax,vmin,vmax,rmin,rmax (got {text!r})")
    x = [finite_float(p) for p in parts]
    return ((x[0], x[1]), (x[2], x[3]), (x[4], x[5]))


_UNSIGNED = r"(?:(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|inf|infinity|nan)"
_NEGATIVE_VALUE = re.compile(rf"-{_UNSIGNED}(?:,[-+]?{_UNSIGNED})*", flags=re.I)


def join_negative_values(argv: list[str]) -> list[str]:
    """`--box -1,1,...` as `--box=-1,1,...`: argparse takes a value starting with '-'
    for an option unless it is a plain negative number, so a negative-leading list (or
    -1e-3, -inf) after an option is joined to it. Nothing after `--` is touched."""
    out: list[str] = []
    for i, tok in enumerate(argv):
        if tok == "--":
            return out + list(argv[i:])
        prev = out[-1] if out else ""
        if _NEGATIVE_VALUE.fullmatch(tok) and prev.startswith("--") and "=" not in prev and len(prev) > 2:
            out[-1] = f"{prev}={tok}"
        else:
            out.append(tok)
    return out


# ---------------------------------------------------------------- vehicle and operating point


def add_command(subparsers, name: str, *, vehicle: dict | None = None, **options) -> argparse.ArgumentParser:
    """A subcommand's parser: `options` (help, description, aliases) with the common
    epilog, and with `vehicle` (`add_vehicle_options`'s keywords, {} for its defaults) the
    vehicle options first."""
    p = subparsers.add_parser(name, epilog=EPILOG, **options)
    if vehicle is not None:
        add_vehicle_options(p, **vehicle)
    return p


def add_six_dof_options(p: argparse.ArgumentParser, dof_help: str,
                        title: str = "six degrees of freedom (docs/sixdof.md)") -> argparse._ArgumentGroup:
    """The 6-DOF group of a command: --dof (3 or 6, default 3; `dof_help` says what 6 does
    there) and --neutral; returns the group, for the command's further 6-DOF options."""
    six = p.add_argument_group(title)
    six.add_argument("--dof", type=int, choices=(3, 6), default=3, help=dof_help)
    six.add_argument("--neutral", action="store_true", help="with --dof 6: neutral buoyancy, B = W")
    return six


def refuse_six_dof_options(args, options) -> None:
    """Without --dof 6, a ParameterError naming the first of `options` ((flag, attribute)
    pairs, the command's 6-DOF options) that was given (not None, not False)."""
    from remus_jax import ParameterError

    if args.dof == 6:
        return
    for flag, name in options:
        if getattr(args, name) not in (None, False):
            raise ParameterError(flag, "is a 6-DOF option: give --dof 6 with it")


def vehicle6(args, vehicle):
    """The 6-DOF vehicle of --dof 6: the preset's 6-DOF version (with --neutral), or the
    vehicle file's, which must have the [vertical] and [planes] tables; the rudder scaled
    as the command's --area-scale and --arm-scale say."""
    import equinox as eqx

    import remus_jax as rj

    if args.vehicle is None:
        v = rj.preset(args.preset or "cfd", dof=6, neutral=args.neutral)
    else:
        v = vehicle  # (the file's vehicle, rudder already scaled)
        if not v.six_dof:
            raise rj.ParameterError("--vehicle", f"{args.vehicle}: --dof 6 needs the [vertical] table (and "
                                    "[planes]); this is a 3-DOF vehicle file")
        if args.neutral:
            v = eqx.tree_at(lambda x: x.vertical.B, v, v.vertical.W)
        return v
    return scaled(v, args)


def no_trim(args, v, error):
    """The one wording of a 6-DOF vehicle `v` with no level trim (`error`, the library's
    ParameterError naming vertical.B): which B of which vehicle, the library's rule (with
    the largest |B - W| the planes hold) and the way out. Other errors come back as they are."""
    import remus_jax as rj

    if error.field != "vertical.B":
        return error
    whose = f"preset {args.preset or 'cfd'}" if args.vehicle is None else f"[vertical] of {args.vehicle}"
    return rj.ParameterError(f"B = {float(v.vertical.B):.6g} N of {whose}", f"{error.rule}; try --neutral (B = W)")


def check_trim6(args, v, speed, *, hold_speed: bool = False):
    """Refuse at once (`no_trim`'s wording) a 6-DOF vehicle with no level trim at the
    command's operating point, before any other work."""
    import remus_jax as rj
    from remus_jax import sixdof

    try:
        sixdof.trim(v, speed, hold_speed=hold_speed, thrust=args.thrust)
    except rj.ParameterError as e:
        raise no_trim(args, v, e) from None


def add_vehicle_options(p: argparse.ArgumentParser, *, rudder_scaling: bool = True, current: bool = True,
                        operating_point: bool = True) -> None:
    """--preset or --vehicle; with `rudder_scaling` --area-scale and --arm-scale; with
    `operating_point` --speed or --thrust and, with `current`, --current-speed and
    --current-direction."""
    g = p.add_argument_group("vehicle")
    src = g.add_mutually_exclusive_group()
    src.add_argument(
        "--preset",
        default=None,
        metavar="NAME",
        help="built-in REMUS 100 coefficients: 'cfd' (Li & Su CFD, Table 5) or 'prestero' "
        "(Prestero 2001b); both with Table 6 (a22 = 35.5 kg). Default: cfd.",
    )
    src.add_argument("--vehicle", metavar="FILE.toml", help="a vehicle TOML file (format: docs/usage.md)")
    if rudder_scaling:
        g.add_argument("--area-scale", type=nonnegative_float, default=1.0, metavar="K",
                       help="multiply the rudder planform area Sfin by K (>= 0; 0: no rudder; hull share kept). "
                       "Default 1.")
        g.add_argument("--arm-scale", type=positive_float, default=1.0, metavar="K",
                       help="multiply the rudder arm xfin by K (> 0; the paper's kappa). Default 1.")
    if not operating_point:
        return
    op = p.add_argument_group("operating point")
    prop = op.add_mutually_exclusive_group()
    prop.add_argument("--speed", type=positive_float, default=None, metavar="U0",
                      help="straight-running surge speed U0 (m/s, > 0); sets T = -Xu|u| U0^2. Default 1.5.")
    prop.add_argument("--thrust", type=positive_float, default=None, metavar="T", help="propeller thrust T (N, > 0)")
    if current:
        op.add_argument("--current-speed", type=nonnegative_float, default=0.0, metavar="UC",
                        help="speed of a steady uniform current (m/s, >= 0). Default 0 (calm water).")
        op.add_argument("--current-direction", type=finite_float, default=0.0, metavar="DEG",
                        help="direction the current flows towards, degrees from the earth x axis. Default 0.")


def start(args, *, cpu_devices: int | None = None):
    """JAX started (`start_jax`), then the vehicle of the options, its label and the
    thrust of --speed or --thrust: (vehicle, label, thrust)."""
    start_jax(cpu_devices=cpu_devices)
    v, label = vehicle(args)
    return v, label, thrust(args, v)


def json_needs_out(args, out: str, what: str) -> None:
    """A command that writes `what` to stdout without --out prints JSON only with --out `out`."""
    if args.json and args.out is None:
        from remus_jax import ParameterError

        raise ParameterError("--json", f"needs --out {out} (without --out the {what} itself goes to stdout)")


def base_vehicle(args):
    """The vehicle of --preset or --vehicle, before any rudder scaling, and its label."""
    import remus_jax as rj

    if args.vehicle is not None:
        return rj.load_vehicle(args.vehicle), args.vehicle
    label = args.preset or "cfd"
    return rj.preset(label), label


def scaled(vehicle, args):
    """`vehicle` with the rudder of --area-scale and --arm-scale."""
    import remus_jax as rj

    if args.area_scale == 1.0 and args.arm_scale == 1.0:
        return vehicle
    return rj.scale_rudder(vehicle, area_scale=args.area_scale, arm_scale=args.arm_scale)


def vehicle(args):
    """The vehicle of the options (rudder scaled where the command has those options), and its label."""
    v, label = base_vehicle(args)
    return (scaled(v, args) if hasattr(args, "arm_scale") else v), label


def default_speed() -> float:
    """`rj.tables.DEFAULT_SPEED`, read where it is defined: `remus_jax.tables` imports every
    subpackage's tables (diffrax, optax and scipy with them), which a command such as
    `analyse` does not otherwise need."""
    from remus_jax._vehicle import DEFAULT_SPEED

    return DEFAULT_SPEED


def thrust(args, vehicle) -> float:
    """--thrust, or the thrust of --speed (default `rj.tables.DEFAULT_SPEED`)."""
    import remus_jax as rj

    if args.thrust is not None:
        return args.thrust
    return float(rj.thrust_for_speed(vehicle, default_speed() if args.speed is None else args.speed))


def speed(args, vehicle, thrust) -> float:
    """The straight-running speed U0 to report: the speed asked for (--speed, default
    `rj.tables.DEFAULT_SPEED`), of which the thrust is T = -Xu|u| U0^2 (the model's
    sqrt(-T/Xu|u|) returns it only to rounding: 1.4999999999999998); with --thrust, the
    straight-running speed of that thrust."""
    import remus_jax as rj

    if args.thrust is not None:
        return float(rj.forward_speed(vehicle, thrust))
    return float(default_speed() if args.speed is None else args.speed)


def current(args):
    """The steady current of --current-speed and --current-direction; None in calm water."""
    import remus_jax as rj

    if args.current_speed == 0:
        return None
    return rj.Current.from_degrees(args.current_speed, args.current_direction)


def identity(args, label: str) -> dict:
    """The `preset` (null for a vehicle file) and `vehicle` keys of every JSON object."""
    return {"preset": label if args.vehicle is None else None, "vehicle": label}


# ---------------------------------------------------------------- output


def output_folder(path, command: str, outputs: tuple[str, ...]) -> Path:
    """The --out folder: created if needed, or reused when it holds only what `command`
    writes (`outputs`, glob patterns of the names at its top level: a previous output is
    overwritten; a figure `NAME.png` stands for its SVG twin `NAME.svg` too, as
    `save_figure` writes both). A folder holding anything else, or one that cannot be
    written, is refused before any computation. Hidden entries (.name) are ignored."""
    from remus_jax import ParameterError

    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ParameterError("--out", f"{str(p)!r} is a file, not a folder")
    patterns = tuple(outputs) + tuple(pat[:-4] + ".svg" for pat in outputs if pat.endswith(".png"))
    try:
        foreign = sorted(e.name for e in p.iterdir() if not e.name.startswith(".")
                         and not any(fnmatch.fnmatchcase(e.name, pat) for pat in patterns)) if p.is_dir() else []
    except OSError as e:
        raise ParameterError("--out", f"cannot read {str(p)!r}: {e.strerror or e}") from None
    if foreign:
        # A figure's SVG twin is not named beside its PNG (the count is of every file).
        named = [f for f in foreign if not (f.endswith(".svg") and f[:-4] + ".png" in foreign)]
        shown = ", ".join(named[:3]) + (f", ... ({len(foreign)} in all)" if len(foreign) > 3 else "")
        raise ParameterError("--out", f"{str(p)!r} holds files that remus-jax {command} does not write ({shown}): "
                             f"give a new or empty folder, or a previous output of remus-jax {command}")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParameterError("--out", f"cannot write to {str(p)!r}: {e.strerror or e}") from None
    _check_writable(p)
    return p


def _check_writable(folder: Path) -> None:
    """A ParameterError for --out unless a file can be written into `folder` (a probe,
    removed again)."""
    from remus_jax import ParameterError

    try:
        probe = folder / f".remus-jax-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ParameterError("--out", f"cannot write to {str(folder)!r}: {e.strerror or e}") from None


def output_file(path, *, force: bool, suffix: str) -> Path:
    """The --out file of a command that writes one file (`simulate`, `template`),
    checked before any computation: not a folder, its folder present and writable, and
    not an existing file unless `force` (--force). `suffix` (".csv") is only suggested."""
    from remus_jax import ParameterError

    p = Path(path)
    if p.is_dir():
        raise ParameterError("--out", f"{str(p)!r} is a folder: give a file name (such as {str(p / ('run' + suffix))!r})")
    if p.exists() and not force:
        raise ParameterError("--out", f"{str(p)!r} exists: give --force to replace it, or another file name")
    folder = p.parent
    if not folder.is_dir():
        raise ParameterError("--out", f"the folder {str(folder)!r} does not exist")
    _check_writable(folder)
    return p


def write_file(path: Path, chunks) -> None:
    """Write the text `chunks` (an iterable of str) to `path` through a hidden temporary
    file in its folder, renamed over `path` at the end: an interrupted write leaves no
    half file."""
    from remus_jax import ParameterError

    tmp = path.parent / f".{path.name}.remus-jax-{os.getpid()}.tmp"
    try:
        with open(tmp, "w", encoding="utf-8", newline="") as f:
            for chunk in chunks:
                f.write(chunk)
        os.replace(tmp, path)
    except OSError as e:
        raise ParameterError("--out", f"cannot write {str(path)!r}: {e.strerror or e}") from None
    finally:
        if tmp.exists():
            tmp.unlink()


# ---------------------------------------------------------------- figures

#: The formats of every figure a command writes into --out (as remus-jax reproduce).
FIGURE_FORMATS = ("png", "svg")


def save_figure(fig, path, caption: str, captions: dict) -> list[str]:
    """Save the matplotlib figure `fig` as PATH.png and PATH.svg
    (`remus_jax.plotting.save`) and record its one-line `caption` in `captions` under
    the figure's name (PATH's stem), as `remus-jax reproduce` records its figures; returns
    the paths written (for the JSON's `figures`)."""
    from remus_jax import plotting

    files = plotting.save(fig, path, formats=FIGURE_FORMATS)
    captions[Path(path).name] = " ".join(caption.split())
    return files


def figure_lines(out: dict) -> list[str]:
    """One line per figure of `out` (its `figures` and `captions`): `wrote A.png, A.svg: caption`."""
    stems: dict[str, list[str]] = {}
    for f in out.get("figures", []):
        stems.setdefault(str(Path(f).with_suffix("")), []).append(f)
    captions = out.get("captions", {})
    lines = []
    for stem, files in stems.items():
        caption = captions.get(Path(stem).name)
        lines.append(f"wrote {', '.join(files)}" + (f": {caption}" if caption else ""))
    return lines


def progress(msg: str) -> None:
    """A progress line on stderr (stdout holds only the result)."""
    print(f"remus-jax: {msg}", file=sys.stderr, flush=True)


def emit(text: str) -> None:
    """The result on stdout, flushed now so that a closed pipe is seen inside `main`."""
    sys.stdout.write(text + "\n")
    sys.stdout.flush()


def emit_json(obj) -> None:
    """`obj` on stdout as strict JSON (`json_text`)."""
    emit(json_text(obj))


def json_text(obj) -> str:
    """`obj` as strict JSON (RFC 8259), for stdout and for every JSON file a command writes: NaN and +-inf, which JSON has no number
    for, become null (a value not computed, or none: an inf rudder rate is a step),
    recursively through dicts, lists and tuples; numpy (and jax) scalars and arrays become
    numbers and lists first. Anything else non-finite left over is an error, not bare
    `NaN` (`allow_nan=False`)."""

    def strict(x):
        if isinstance(x, dict):
            return {k: strict(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [strict(v) for v in x]
        if hasattr(x, "tolist") and hasattr(x, "dtype"):  # numpy / jax scalar or array
            return strict(x.tolist())
        if isinstance(x, float):
            return float(x) if math.isfinite(x) else None
        return x

    return json.dumps(strict(obj), indent=2, allow_nan=False)


# ---------------------------------------------------------------- JAX


def default_cpu_devices() -> int:
    return os.cpu_count() or 1


def start_jax(*, cpu_devices: int | None = None) -> None:
    """Float64 on, the persistent compilation cache on (`_compile.enable_cache`) and long
    compilations announced on stderr; with `cpu_devices`, JAX's CPU backend gets that many devices. The count
    takes effect only before JAX starts its backends (as in a fresh `remus-jax` process);
    `devices` reports when it could not."""
    import jax

    from . import _compile

    jax.config.update("jax_enable_x64", True)
    if cpu_devices is not None:
        try:
            jax.config.update("jax_num_cpu_devices", int(cpu_devices))
        except RuntimeError:  # the backends already started (remus-jax called in-process)
            pass
    # JAX's persistent compilation cache (REMUS_JAX_CACHE_DIR; remus_jax/cli/_compile.py),
    # and a line on stderr while a program compiles for long.
    _compile.enable_cache(progress)
    _compile.watch_compilations(progress)


def start_distributed(args) -> None:
    """`jax.distributed.initialize` for --distributed (before any other JAX call)."""
    import jax

    from remus_jax import ParameterError

    try:
        # CPU devices of several processes talk through gloo (harmless on GPUs).
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(coordinator_address=args.coordinator, num_processes=args.num_processes,
                                   process_id=args.process_id)
    except Exception as e:  # a cluster set-up problem: one line, not a traceback
        raise ParameterError("--distributed", f"jax.distributed.initialize() failed: {e}") from None


def devices(n: int | None, *, every_process: bool = False) -> list:
    """The devices to split work across: all of them, or the first `n` (--devices).

    On a CPU `start_jax(cpu_devices=n)` made `n` devices, unless JAX had started before
    (in-process); on a GPU `n` cannot exceed the GPUs present. With several processes
    (`every_process`) --devices counts each process's CPU devices and all are used."""
    import jax

    from remus_jax import ParameterError

    found = jax.devices()
    if n is None or (every_process and jax.process_count() > 1):
        return found
    if n > len(found):
        platform = found[0].platform
        if platform == "cpu":
            raise ParameterError("--devices", f"JAX had started in this process with {len(found)} CPU device(s) "
                                 "before this command; another count needs a fresh remus-jax process", n)
        raise ParameterError("--devices", f"only {len(found)} {platform} device(s) here", n)
    return found[:n]


def devices_help(what: str) -> str:
    return (f"the number of devices to split {what} across (>= 1). On a CPU any N: JAX starts with N CPU "
            "devices (more than the cores gives no speed-up); on a GPU at most the GPUs present. "
            "Default: one CPU device per core, or every GPU.")


def prng_key(seed: int):
    """A `jax.random` key (for the library functions that take one)."""
    import jax

    return jax.random.key(seed)


def process() -> tuple[int, int]:
    """(this process's index, the number of processes): 0, 1 without jax.distributed."""
    import jax

    return jax.process_index(), jax.process_count()


def silence_stdout() -> None:
    """Point stdout at /dev/null after a broken pipe, so that the interpreter's last flush
    at exit does not report the closed pipe again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (AttributeError, OSError, ValueError):  # stdout is no file (e.g. captured in-process)
        pass


#: The gridded field's edge rules `--edge` offers (`remus_jax.currents.GriddedCurrent`'s `edge`).
EDGE_RULES = ("refuse", "clamp")
#: How a command's error tells the reader to switch to the clamping rule.
EDGE_CLAMP = "--edge clamp"


def add_edge_option(group) -> None:
    """`--edge refuse|clamp`, the --current-file field's edge rule (docs/currents.md, "Times,
    edges and land")."""
    group.add_argument("--edge", choices=EDGE_RULES, default=None,
                       help="with --current-file: the grid's edge rule, in space and time: 'refuse' (a point outside "
                       "the grid has no velocity: a track stops at the edge with the status left_grid, and the run's "
                       "times must lie within the file's) or 'clamp' (the velocity at the nearest edge, the first and "
                       "last times' before and after the file's times). Default refuse.")


def open_field(args, *, time_field: str, t_start: float, t_end: float, start=None, start_field: str = "--current-file"):
    """The --current-file field read with the --edge rule (`remus_jax.currents.open_current`),
    its times checked against the run's [t_start, t_end] (`check_time_span`, the error
    naming `time_field` and --edge); --edge without --current-file is refused. With
    `start` (north, east) (m), a start outside a refusing grid or on land is refused before
    anything compiles (the error naming `start_field` and the grid's extent)."""
    import remus_jax as rj
    from remus_jax import currents

    if args.current_file is None:
        if args.edge is not None:
            raise rj.ParameterError("--edge", "sets the edge rule of a --current-file field: give --current-file",
                                    args.edge)
        return None
    field = currents.open_current(args.current_file, edge=args.edge or "refuse", field="current_file")
    currents.check_time_span(field, t_start, t_end, field=time_field, clamp=EDGE_CLAMP)
    if start is not None:
        import numpy as np

        at = np.asarray(start, dtype=float)
        where = f"({at[0]:g}, {at[1]:g}) m (north, east)"
        extent = (f"the grid spans north {float(field.north[0]):g} to {float(field.north[-1]):g} m, east "
                  f"{float(field.east[0]):g} to {float(field.east[-1]):g} m")
        inside, wet = (bool(b) for b in _start_flags(field, float(t_start), at))
        if field.edge == "refuse" and not inside:
            raise rj.ParameterError(start_field, f"every sample starts at {where}, outside the field's grid ({extent}"
                                    "): give a field whose grid holds the start (north, east measured from its "
                                    f"origin), or {EDGE_CLAMP}", str(args.current_file))
        if not wet:
            raise rj.ParameterError(start_field, f"every sample starts at {where}, on land (a NaN cell of the field; "
                                    f"{extent})", str(args.current_file))
    return field


def _start_flags(field, t, at):
    """Whether the point `at` lies inside `field`'s grid at time `t`, and whether it is wet:
    one compiled program, not the eager operations of the two calls."""
    import jax

    global _START_FLAGS
    if _START_FLAGS is None:
        _START_FLAGS = jax.jit(lambda f, t, p: (f.inside(t, p), f.wet(t, p)))
    return _START_FLAGS(field, t, at)


_START_FLAGS = None


def file_identity(path) -> dict:
    """What identifies a --current-file field's file in a command's JSON: its path, its
    format, its data variables and dimensions, its title and kind where it says them
    (`remus-jax current-example` writes `title` and `example_kind`) and a SHA-256 of its bytes (a Zarr store's:
    of every file's relative path and bytes, in sorted order)."""
    import hashlib

    import xarray as xr

    p = Path(path)
    h = hashlib.sha256()
    files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    zarr = p.suffix.lower() == ".zarr" or p.is_dir()
    with (xr.open_zarr(p) if zarr else xr.open_dataset(p)) as ds:
        variables = sorted(str(v) for v in ds.data_vars)
        dims = {str(k): int(v) for k, v in ds.sizes.items()}
        title, kind = ds.attrs.get("title"), ds.attrs.get("example_kind")
    return {"path": str(p), "format": "zarr" if zarr else "netcdf", "variables": variables, "dims": dims,
            "title": None if title is None else str(title), "kind": None if kind is None else str(kind),
            "sha256": h.hexdigest()}
