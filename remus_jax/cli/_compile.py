"""What `remus-jax` does about XLA's compilation: JAX's persistent compilation cache, on
by default (`remus_jax._compilation_cache`: where it is, `REMUS_JAX_CACHE_DIR` to move it
or switch it off), and a line on stderr while a program takes long to compile. Nothing
here imports JAX at module level.
"""

from __future__ import annotations

import threading

from .._compilation_cache import enable_compilation_cache

#: Seconds a program may compile before the command says what it is compiling.
NOTICE_AFTER = 3.0

_BACKEND_COMPILE = "/jax/core/compile/backend_compile_duration"


def enable_cache(progress) -> str | None:
    """The library's `enable_compilation_cache`, its one line of trouble through `progress`."""
    return enable_compilation_cache(progress=progress)


class CompileNotice:
    """Says, through `progress`, which program is compiling once a compilation has taken
    `after` seconds (once per program name), so that the wait is not silent; counts the
    programs compiled (or read back from the cache) in `count`."""

    def __init__(self, progress, after: float = NOTICE_AFTER):
        self.progress = progress
        self.after = after
        self.count = 0
        self._timers: dict[str, threading.Timer] = {}
        self._said: set[str] = set()
        self._lock = threading.Lock()

    def start(self, event: str, value: float, **kwargs) -> None:
        if event != _BACKEND_COMPILE:
            return
        name = str(kwargs.get("fun_name", "a program"))
        with self._lock:
            self.count += 1
            if name in self._said or name in self._timers:
                return
            timer = threading.Timer(self.after, self._say, args=(name,))
            timer.daemon = True
            self._timers[name] = timer
        timer.start()

    def finish(self, event: str, duration: float, **kwargs) -> None:
        if event != _BACKEND_COMPILE:
            return
        with self._lock:
            timer = self._timers.pop(str(kwargs.get("fun_name", "a program")), None)
        if timer is not None:
            timer.cancel()

    def _say(self, name: str) -> None:
        with self._lock:
            if self._timers.pop(name, None) is None:
                return
            self._said.add(name)
        cached = "compiled programs are cached for the next run" if _cache_on() else "the compilation cache is off"
        self.progress(f"compiling {name} (XLA, a first run's cost; {cached})")


def _cache_on() -> bool:
    import jax

    return bool(jax.config.jax_compilation_cache_dir)


_notice: CompileNotice | None = None


def watch_compilations(progress, after: float = NOTICE_AFTER) -> CompileNotice:
    """Install the `CompileNotice` (once per process; later calls return it)."""
    global _notice
    if _notice is None:
        from jax import monitoring

        _notice = CompileNotice(progress, after)
        monitoring.register_scalar_listener(_notice.start)
        monitoring.register_event_duration_secs_listener(_notice.finish)
    return _notice
