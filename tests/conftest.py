import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def paper():
    from dobc_mj.model.structure import paper_building

    return paper_building()


@pytest.fixture(scope="session")
def elcentro():
    from dobc_mj.model.ground_motion import load_record

    return load_record("elcentro")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
