import jax

jax.config.update("jax_enable_x64", True)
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
def cfd_portrait(cfd):
    """The CFD vehicle's phase portrait of 300 random states (seed 1) over 100 s, in chunks
    of 128: tests/test_portrait.py checks it, tests/test_plotting.py draws it."""
    return rj.phase_portrait(cfd, 3.91 * 1.5**2, rj.sample_box(300, 1.5, seed=1), chunk=128)


@pytest.fixture(scope="session", params=["cfd", "prestero"])
def any_preset(request):
    return request.param, rj.preset(request.param)


@pytest.fixture()
def rng():
    return np.random.default_rng(20150621)
