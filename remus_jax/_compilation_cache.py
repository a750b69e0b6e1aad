"""JAX's persistent compilation cache where remus_jax keeps it: `enable_compilation_cache`.

A computation's arithmetic takes milliseconds; compiling its XLA programs takes seconds.
The cache keeps each compiled program on disk, so a later process that needs it reads it
back instead of compiling it again (docs/usage.md, "Compilation and its cache"):

- where: `$XDG_CACHE_HOME/remus_jax/xla` (default `~/.cache/remus_jax/xla`; on macOS
  `~/Library/Caches/remus_jax/xla`, on Windows `%LOCALAPPDATA%/remus_jax/xla`);
- `REMUS_JAX_CACHE_DIR=PATH` moves it; `REMUS_JAX_CACHE_DIR=off` (or empty, `0`, `none`)
  switches it off; JAX's own `JAX_COMPILATION_CACHE_DIR`, when set, is used as it is.

The cache is JAX's (`jax_compilation_cache_dir`): keyed by the program, the JAX and XLA
versions and the machine, so a stale entry is never used; deleting the folder is always
safe. `remus-jax` enables it for every command. Beside JAX's entries, its `aot/` folder
keeps the main programs exported (`remus_jax._aot`: a later process calls them without
tracing their Python again), keyed by remus_jax's source, the libraries' versions and the
arguments' shapes; switched on and off with the cache.
"""


import os
import sys
from pathlib import Path

__all__ = ["enable_compilation_cache", "cache_dir", "default_cache_dir", "CACHE_ENV"]

#: The environment variable that moves (or, set to one of `OFF`, switches off) the cache.
CACHE_ENV = "REMUS_JAX_CACHE_DIR"
OFF = frozenset({"", "0", "off", "none", "false", "no"})
def default_cache_dir() -> Path:
    """The platform's user cache folder, `remus_jax/xla` in it."""
    if sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    elif os.name == "nt":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "remus_jax" / "xla"


def cache_dir(environ=os.environ) -> Path | None:
    """The cache folder `remus-jax` uses: `REMUS_JAX_CACHE_DIR`, or the default; None when
    switched off."""
    value = environ.get(CACHE_ENV)
    if value is None:
        return default_cache_dir()
    if value.strip().lower() in OFF:
        return None
    return Path(value).expanduser()


def enable_compilation_cache(path=None, *, progress=None) -> str | None:
    """Switch on JAX's persistent compilation cache in remus_jax's folder, as `remus-jax`
    does for every command: later processes read compiled programs back instead of
    compiling them again. Call it once, before the first computation.

    **Arguments:** `path` the folder (default: `REMUS_JAX_CACHE_DIR`, else the user's cache
    folder, `~/.cache/remus_jax/xla` on Linux); `progress(message)` receives the one line
    saying why the cache stays off (default: a `RuntimeWarning`).

    **Returns:** the folder in use, or None when the cache is off
    (`REMUS_JAX_CACHE_DIR=off`, or a folder that cannot be written). A folder JAX has
    already (`JAX_COMPILATION_CACHE_DIR`, or `jax_compilation_cache_dir` set by the
    caller) is kept and returned.
    """
    import jax

    if os.environ.get("JAX_COMPILATION_CACHE_DIR") or jax.config.jax_compilation_cache_dir:
        return jax.config.jax_compilation_cache_dir or os.environ.get("JAX_COMPILATION_CACHE_DIR")
    d = cache_dir() if path is None else Path(path).expanduser()
    if d is None:
        return None
    if progress is None:
        import warnings

        progress = lambda msg: warnings.warn(msg, RuntimeWarning, stacklevel=3)  # noqa: E731
    try:
        d.mkdir(parents=True, exist_ok=True)
        probe = d / f".remus-jax-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        progress(f"compilation cache off: cannot write to {str(d)!r} ({e.strerror or e}); "
                 f"set {CACHE_ENV} to another folder, or to 'off'")
        return None
    jax.config.update("jax_compilation_cache_dir", str(d))
    # Every program, however quick to compile: a command compiles dozens of small ones,
    # and reading one back costs less than compiling it.
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    # The command's main programs exported beside it (remus_jax._aot): a warm run calls
    # them without tracing their Python again.
    from . import _aot

    _aot.enable(d)
    return str(d)
