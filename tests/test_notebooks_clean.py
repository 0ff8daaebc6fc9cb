"""Notebooks are committed clean: no code-cell outputs and no execution counts.

(Their outputs are produced when they run, e.g. with ``pytest --nbval-lax notebooks``.)
"""

from __future__ import annotations

import json

import pytest
from helpers import REPO_ROOT

NOTEBOOKS = sorted((REPO_ROOT / "notebooks").glob("*.ipynb"))
TEACHING_NOTEBOOKS = NOTEBOOKS + sorted((REPO_ROOT / "assignments").glob("**/*.ipynb"))  # the homework too


def _check_clean(path):
    notebook = json.loads(path.read_text(encoding="utf-8"))
    assert notebook.get("nbformat") == 4, f"{path.name}: not an nbformat 4 notebook"
    dirty = []
    for index, cell in enumerate(notebook["cells"]):
        if cell.get("cell_type") != "code":
            continue
        if cell.get("outputs"):
            dirty.append(f"cell {index} has {len(cell['outputs'])} output(s)")
        if cell.get("execution_count") is not None:
            dirty.append(f"cell {index} has execution_count {cell['execution_count']}")
    assert not dirty, f"{path.name} is not clean (clear all outputs before committing): " + "; ".join(dirty)


def test_the_glob_finds_the_notebooks():
    assert NOTEBOOKS
    names = {path.name for path in NOTEBOOKS}
    assert {
        "01_demonstrations.ipynb",
        "01b_mujoco_tasks.ipynb",
        "02_offline_proximity.ipynb",
        "03_online_training.ipynb",
        "03b_baselines.ipynb",
    } <= names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_committed_clean(path):
    _check_clean(path)


def test_the_clean_check_catches_outputs_and_counts(tmp_path):
    """The check itself: a notebook with an output or an execution count fails it."""
    code = {"cell_type": "code", "metadata": {}, "source": "1 + 1", "outputs": [], "execution_count": None}
    base = {"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": [code]}
    clean = tmp_path / "clean.ipynb"
    clean.write_text(json.dumps(base))
    _check_clean(clean)
    output = {"output_type": "execute_result", "data": {"text/plain": "2"}, "metadata": {}, "execution_count": 1}
    for change in ({"outputs": [output]}, {"execution_count": 3}):
        dirty = tmp_path / "dirty.ipynb"
        dirty.write_text(json.dumps({**base, "cells": [{**code, **change}]}))
        with pytest.raises(AssertionError, match="not clean"):
            _check_clean(dirty)


@pytest.mark.parametrize("path", TEACHING_NOTEBOOKS, ids=lambda p: p.name)
def test_no_number_from_a_run_is_typed_in_the_markdown(path):
    """Numbers a run or a computation gives are printed by a code cell, not typed in the text, where they
    would drift from what the notebook prints: no three-decimal number in any markdown cell."""
    import re

    typed = [
        f"cell {index}: {', '.join(found)}"
        for index, cell in enumerate(json.loads(path.read_text(encoding="utf-8"))["cells"])
        if cell["cell_type"] == "markdown"
        and (found := re.findall(r"(?<![\w.])\d+\.\d{3}(?!\d)", "".join(cell["source"])))
    ]
    assert not typed, f"{path.name} types numbers a code cell should print: " + "; ".join(typed)
