import numpy as np
import pytest

from softcontact_env.config import load_scenario


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def cubes():
    return load_scenario("static_cubes")
