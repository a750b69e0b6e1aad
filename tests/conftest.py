import os
import shutil
import tempfile

# One persistent XLA compilation cache for the run, shared by the pytest-xdist workers
# (`-n 2 --dist worksteal`) and the fresh Python processes some tests start: a program that
# one process has compiled (in over 0.2 s) is read back by the others instead of compiled
# again. The controlling process makes the folder before the workers start (they, and
# their subprocesses, inherit the environment; JAX reads it when imported) and removes it
# at the end; a folder given in JAX_COMPILATION_CACHE_DIR already is used and left alone.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ and "PYTEST_XDIST_WORKER" not in os.environ:
    _XLA_CACHE = tempfile.mkdtemp(prefix="remus_jax_xla_cache_")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _XLA_CACHE
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.2")
else:
    _XLA_CACHE = None

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
if "JAX_COMPILATION_CACHE_DIR" in os.environ:  # (should JAX have been imported before the folder was made)
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
# Start the backend now, with its one CPU device: `remus-jax montecarlo` called in-process
# by the CLI tests would otherwise ask for one CPU device per core for the whole session.
# (Two devices are tested in a fresh process, tests/test_montecarlo.py.)
jax.devices()

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

import remus_jax as rj  # noqa: E402

# Property tests call jitted functions whose compilation is shared across examples:
# keep the example counts moderate and give no deadline (the first example compiles).
settings.register_profile("remus", max_examples=40, deadline=None, derandomize=True)
settings.load_profile("remus")


@pytest.fixture(scope="session")
def cfd():
    return rj.preset("cfd")


@pytest.fixture(scope="session")
def prestero():
    return rj.preset("prestero")


@pytest.fixture(scope="session")
def cfd_thrust(cfd):
    """The CFD vehicle's thrust for 1.5 m/s (`rj.thrust_for_speed`)."""
    return rj.thrust_for_speed(cfd, 1.5)


@pytest.fixture(scope="session")
def portrait(cfd):
    """The CFD vehicle's phase portrait of 300 random states (seed 1) over 100 s, in chunks
    of 128: tests/test_portrait.py checks it, tests/test_plotting.py draws it."""
    return rj.phase_portrait(cfd, 3.91 * 1.5**2, rj.sample_box(300, 1.5, seed=1), chunk=128)


@pytest.fixture(scope="session", params=["cfd", "prestero"])
def any_preset(request):
    return request.param, rj.preset(request.param)


@pytest.fixture()
def rng():
    return np.random.default_rng(20150621)


# Where the suite's time goes (it is mostly compilation): with REMUS_JAX_COMPILE_PROFILE=DIR
# each test process appends one JSON line per traced, lowered or compiled program to
# DIR/compiles-<pid>.jsonl: the test, the event (trace, lower, compile, cache hit), the
# program's name and the seconds. `python benchmarks/compile_profile.py DIR` sums them by
# program and by test file (docs/performance.md, "The test suite's compile time").
_PROFILE = os.environ.get("REMUS_JAX_COMPILE_PROFILE")
_CURRENT_TEST = [""]
if _PROFILE:
    import json as _json

    import jax.monitoring as _monitoring

    _EVENTS = {"/jax/core/compile/jaxpr_trace_duration": "trace",
               "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
               "/jax/core/compile/backend_compile_duration": "compile",
               "/jax/compilation_cache/cache_retrieval_time_sec": "cache_read"}
    os.makedirs(_PROFILE, exist_ok=True)
    _PROFILE_FILE = open(os.path.join(_PROFILE, f"compiles-{os.getpid()}.jsonl"), "a", buffering=1)

    def _record(event, duration, **kwargs):
        kind = _EVENTS.get(event)
        if kind is not None:
            _PROFILE_FILE.write(_json.dumps({"test": _CURRENT_TEST[0], "event": kind, "seconds": duration,
                                             "program": str(kwargs.get("fun_name", ""))}) + "\n")

    _monitoring.register_event_duration_secs_listener(_record)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _CURRENT_TEST[0] = item.nodeid
    yield
    _CURRENT_TEST[0] = ""
    if _PROFILE and os.path.exists("/proc/self/maps"):
        # The process's memory mappings (each compiled program keeps a few; the kernel's limit,
        # vm.max_map_count, is often 65530): a count that climbs towards it points at
        # executables that are never released.
        with open("/proc/self/maps") as f:
            maps = sum(1 for _ in f)
        _PROFILE_FILE.write(_json.dumps({"test": item.nodeid, "event": "maps", "count": maps}) + "\n")


def _map_limit() -> int | None:
    """The kernel's limit on a process's memory mappings (vm.max_map_count), or None off Linux."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read())
    except (OSError, ValueError):
        return None


_MAP_LIMIT = _map_limit()


def _memory_maps() -> int:
    with open("/proc/self/maps", "rb") as f:
        return f.read().count(b"\n")


def pytest_runtest_teardown(item, nextitem):
    """At the end of a test file, let go of the compiled programs when the process holds
    many of them.

    Every compiled XLA program keeps about three memory mappings of its machine code alive
    while JAX's caches hold it, and the kernel refuses a process more than
    vm.max_map_count of them (65530 on most Linux systems): one file such as
    tests/test_docs.py adds some 26,000, and a worker that runs half the suite would
    pass the limit, where XLA's compiler dies with a segmentation fault instead of an error.
    `jax.clear_caches()` drops them (a later file that needs a program again traces it and
    reads it back from the persistent cache, or compiles it); results held by session
    fixtures are arrays and stay. Clearing after every file would trace again, in each
    file, every program the files share (the same function at the same shapes): so the
    caches are cleared at the end of a file only once the mappings pass a third of the
    limit, which leaves room for the largest file, and after any test that takes them past
    four fifths of it. (Without /proc, as on macOS, after every file.) A cleared cache only
    costs time: a program traced again is the same program, with the same results."""
    if _MAP_LIMIT is None:
        clear = nextitem is None or nextitem.path != item.path
    else:
        maps = _memory_maps()
        clear = maps > 0.8 * _MAP_LIMIT or (
            (nextitem is None or nextitem.path != item.path) and maps > _MAP_LIMIT / 3)
    if clear:
        import gc

        jax.clear_caches()
        gc.collect()


def pytest_unconfigure(config):
    if _XLA_CACHE is not None:
        shutil.rmtree(_XLA_CACHE, ignore_errors=True)
