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


def pytest_unconfigure(config):
    if _XLA_CACHE is not None:
        shutil.rmtree(_XLA_CACHE, ignore_errors=True)
