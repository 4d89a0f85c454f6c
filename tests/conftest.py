import numpy as np
import pytest

DATA = __import__("pathlib").Path(__file__).parent / "data"


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def data_dir():
    return DATA


def dyadic(values, bits=20):
    """Round to multiples of 2**-bits so that adding 10**6 is exact in float64 (tests of translation)."""
    return np.round(np.asarray(values) * 2.0**bits) / 2.0**bits
