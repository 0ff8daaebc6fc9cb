"""The grader's setup: which homework it grades (``GOALPROX_HOMEWORK``, the path of a
``goalprox_homework.py``), imported from its file as ``homework``; its markers."""

from __future__ import annotations

import importlib.util
import os
import pathlib
import types

import pytest
import torch

KIT = pathlib.Path(__file__).resolve().parents[1]


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "algorithm1: a check that trains with the homework's reward source")
    config.addinivalue_line("markers", "fast_target: the fast-mode training run and its target (minutes)")


@pytest.fixture(scope="session")
def homework() -> types.ModuleType:
    """The module at ``$GOALPROX_HOMEWORK`` (a student's ``goalprox_homework.py``, or the solution's)."""
    torch.set_num_threads(1)  # the same numbers on every machine; training runs set their own (one)
    path = os.environ.get("GOALPROX_HOMEWORK")
    if not path:
        pytest.fail(
            "set GOALPROX_HOMEWORK to the goalprox_homework.py to grade, e.g. "
            f"GOALPROX_HOMEWORK={KIT / 'solution' / 'goalprox_homework.py'}",
            pytrace=False,
        )
    spec = importlib.util.spec_from_file_location("goalprox_homework_graded", pathlib.Path(path).resolve())
    if spec is None or spec.loader is None:
        pytest.fail(f"cannot import {path}", pytrace=False)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
