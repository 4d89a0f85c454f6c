import importlib.util
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

# The property tests draw the same examples on every run (derandomised from each test's name, no example
# database), so a CI run is as repeatable as the rest of the suite; HYPOTHESIS_PROFILE=explore draws afresh
# (and remembers failures in .hypothesis/) for a search beyond the fixed examples.
settings.register_profile("deterministic", derandomize=True, database=None)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))

DATA = Path(__file__).parent / "data"


def load_script(relative: str):
    """A script of the repo's benchmarks/ or experiments/ (not a package), loaded as a module."""
    path = Path(__file__).resolve().parents[1] / relative
    spec = importlib.util.spec_from_file_location("script_" + path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session", autouse=True)
def terrain_cache(tmp_path_factory):
    """The envs' disk cache of terrains in a folder of this test session (never the user's ~/.cache); worker
    processes the tests spawn inherit it."""
    from terrain_rl.sim.terrain_store import CACHE_ENV

    old = os.environ.get(CACHE_ENV)
    os.environ[CACHE_ENV] = str(tmp_path_factory.mktemp("terrains"))
    yield os.environ[CACHE_ENV]
    if old is None:
        os.environ.pop(CACHE_ENV, None)
    else:
        os.environ[CACHE_ENV] = old


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def data_dir():
    return DATA


def dyadic(values, bits=20):
    """Round to multiples of 2**-bits so that adding 10**6 is exact in float64 (tests of translation)."""
    return np.round(np.asarray(values) * 2.0**bits) / 2.0**bits
