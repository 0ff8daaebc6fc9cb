import pathlib

import pytest
import torch

from goalprox_tutorial import load_demos

ROOT = pathlib.Path(__file__).resolve().parents[1]

# One torch thread in the test process: on a busy machine oversubscribed threads turn a test of
# seconds into minutes. (Training runs set their own thread count from TrainConfig.torch_threads.)
torch.set_num_threads(1)


@pytest.fixture(scope="session")
def navigation_demos_25():
    return load_demos(ROOT / "data" / "demos" / "navigation_cov0.25", task="navigation")
