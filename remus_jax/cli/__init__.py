"""The `remus-jax` command: `main` and `build_parser`, one module per subcommand.

Each subcommand module (`analyse`, `simulate`, `design`, `portrait`, `montecarlo`, `manoeuvre`, `codesign`,
`identify`, `reproduce`, `template`, `current_example`) has
`add_parser(subparsers)` and `run(args) -> int`, and calls only the public API
(`remus_jax`, `remus_jax.plotting`, `remus_jax.reproduce`); `_common` holds the shared
options, argparse types, output folder, progress and printing. Building the parser
imports nothing but the standard library, so `--help` does not import JAX.

Errors in the input end the command with exit status 2 and one line on stderr
(`remus-jax: error: ...`), never a traceback: argparse's own (a flag's type or domain)
and the library's `ParameterError`, `VehicleFileError` and `StoreError`.
"""

from __future__ import annotations

import sys

from . import _common, analyse, codesign, current_example, design, identify, manoeuvre, montecarlo, portrait, reproduce, simulate, template

__all__ = ["main", "build_parser"]

#: The subcommands, in the order of `remus-jax --help`.
COMMANDS = (analyse, simulate, design, portrait, montecarlo, manoeuvre, codesign, identify, reproduce, template,
            current_example)


def build_parser() -> _common.Parser:
    """The argument parser of `remus-jax` (an `argparse.ArgumentParser` whose errors are one line)."""
    parser = _common.Parser(
        prog="remus-jax",
        description="Differentiable dynamics of the REMUS 100 AUV in ocean current (Li & Su, ISOPE 2015).",
        epilog=_common.EPILOG,
    )
    parser.add_argument("--version", action=_common.Version, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _as_flag(error, args) -> str:
    """The library's message, naming the command's flag where the field is one of its
    options (`chunk: ...` -> `--chunk: ...`) or where the command's module maps the
    library's name of the field to the flag that sets it (a dict `FIELD_FLAGS` in the
    subcommand's module, such as design's `"percent": "--perturbation"`), so the user
    reads what to change."""
    from remus_jax import ParameterError, VehicleFileError

    field = getattr(error, "field", None)
    if isinstance(error, ParameterError) and isinstance(field, str):
        command = sys.modules.get(getattr(getattr(args, "run", None), "__module__", None) or "")
        flag = getattr(command, "FIELD_FLAGS", {}).get(field)
        if flag is None and field in vars(args) and field not in ("run", "command"):
            flag = f"--{field.replace('_', '-')}"
        if flag is not None and str(error).startswith(f"{field}: "):
            return f"{flag}: " + str(error)[len(field) + 2:]
    if isinstance(error, VehicleFileError) and getattr(args, "vehicle", None) is not None:
        return f"--vehicle {error}"  # the file the flag named, then where in it and what is wrong
    return str(error)


def main(argv=None) -> int:
    """Run `remus-jax` with `argv` (default `sys.argv[1:]`); returns the exit status.

    `--help` and `--version` end with `SystemExit(0)`, as argparse does. Ctrl-C prints
    `remus-jax: interrupted` and returns 130. Run as the program (`argv` None: the
    `remus-jax` console script, `python -m remus_jax`), an interrupted command then ends
    the process at once (`os._exit(130)`, stdout and stderr flushed): XLA may still be
    compiling or running in its own threads, and the interpreter's shutdown would free
    JAX's client under them (a segmentation fault). The files a command writes are
    finished or left for a rerun to redo by then (docs/usage.md, "Exit statuses"). As the
    program it also takes SIGINT with `_interrupt` (a Ctrl-C inside a garbage-collection
    callback is not lost) and holds it back while JAX is imported (`_interrupt_deferred`).
    """
    if argv is not None:  # called from a program (the tests): return, never end the process
        return _run_command(list(argv))
    import signal
    import threading

    if threading.current_thread() is threading.main_thread() and \
            signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _interrupt)
    try:
        status = _run_command(sys.argv[1:])
    except KeyboardInterrupt:  # before the command ran (importing JAX), or while the first was reported
        print("remus-jax: interrupted", file=sys.stderr)
        status = _INTERRUPTED
    if status == _INTERRUPTED:
        import os

        signal.signal(signal.SIGINT, signal.SIG_IGN)  # no third Ctrl-C half-way through the exit
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (AttributeError, OSError, ValueError):  # closed, or a reader that has gone
                pass
        # By now the command's frames are gone (its open files closed and flushed); skip
        # the interpreter's shutdown, which would destroy JAX's client under XLA's threads.
        os._exit(_INTERRUPTED)
    return status


#: The exit status of a command interrupted by Ctrl-C (128 + SIGINT, as a shell reports it).
_INTERRUPTED = 130


def _interrupt(signum, frame):
    """The program's SIGINT handler: KeyboardInterrupt, as Python's own raises, except inside
    a garbage-collection callback (JAX has one, run at every collection), where Python would
    print the exception as ignored and the command would go on as if no Ctrl-C had come:
    there the signal is delivered again a moment later, outside the callback."""
    import gc

    callbacks = {getattr(cb, "__code__", None) for cb in gc.callbacks}
    f = frame
    while f is not None:
        if f.f_code in callbacks:
            import _thread
            import threading

            again = threading.Timer(0.01, _thread.interrupt_main)
            again.daemon = True
            again.start()
            return
        f = f.f_back
    raise KeyboardInterrupt


class _interrupt_deferred:
    """Ctrl-C held back while the block runs, then raised as KeyboardInterrupt at its end:
    for JAX's import, which a Ctrl-C interrupts badly (numpy and jaxlib report it as an
    ImportError with a traceback, one in a garbage-collection callback is lost, and one
    inside jaxlib's initialisation has crashed the process). Only in the main thread with
    Python's SIGINT handler or `_interrupt` in place; elsewhere a no-op."""

    def __enter__(self):
        import signal
        import threading

        self.caught, self.previous = False, None
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGINT) in (signal.default_int_handler, _interrupt):
            self.previous = signal.signal(signal.SIGINT, self._note)
        return self

    def _note(self, signum, frame):
        self.caught = True

    def __exit__(self, *exc):
        import signal

        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)
            if self.caught and exc[0] is None:
                raise KeyboardInterrupt
        return False


def _run_command(argv: list[str]) -> int:
    """`main`'s work: parse `argv`, run the subcommand, turn its errors into exit statuses."""
    try:
        args = build_parser().parse_args(_common.join_negative_values(argv))
    except _common.UsageError as e:  # already reported in one line
        return e.code
    # Every command starts JAX (but one whose parser says, with a `needs_jax(args)` default,
    # that these arguments need none: `template --preset`): imported here with Ctrl-C held
    # back to its end (see `_interrupt_deferred`); its backends start later, in the command
    # (`_common.start_jax`).
    with _interrupt_deferred():
        if getattr(args, "needs_jax", lambda a: True)(args):
            import jax  # noqa: F401

        from remus_jax import ParameterError, StoreError, VehicleFileError

    import warnings

    # The library's warnings (a damaged store chunk recomputed, an old vehicle file) in one
    # line each, like the errors, not as source locations.
    warnings.showwarning = lambda message, *a, **k: print(f"remus-jax: warning: {' '.join(str(message).split())}",
                                                          file=sys.stderr)
    try:
        return args.run(args)
    except (ParameterError, VehicleFileError, StoreError) as e:
        print(f"remus-jax: error: {' '.join(_as_flag(e, args).split())}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # `remus-jax ... | head`: the reader has gone; end quietly
        _common.silence_stdout()
        return 141
    except KeyboardInterrupt:
        print("remus-jax: interrupted", file=sys.stderr)
        return _INTERRUPTED
