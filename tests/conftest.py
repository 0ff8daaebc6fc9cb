import pathlib

import pytest

from goalprox_tutorial import load_demos

ROOT = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def navigation_demos_25():
    return load_demos(ROOT / "data" / "demos" / "navigation_cov0.25", task="navigation")
