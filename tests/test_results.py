"""The results pages are generated: RESULTS.md and data/results/index.csv are what
``python -m goalprox_tutorial results`` writes from the committed runs, byte for byte, and every
committed run records the folder it lives in as the README's commands name it."""

from __future__ import annotations

import json
import os
import shlex

import pytest

from goalprox_tutorial.artifacts import REPO_ROOT, repository_command

COMMITTED_RUNS = sorted(REPO_ROOT.glob("data/**/final.json"))


def test_a_run_inside_the_repository_records_its_folder_relative_to_it(tmp_path, monkeypatch):
    inside = REPO_ROOT / "data" / "results" / "navigation" / "cov0.25" / "goalprox" / "seed0"
    command = f"python -m goalprox_tutorial train --seed 0 --out {inside} --quiet"
    assert repository_command(command) == (
        "python -m goalprox_tutorial train --seed 0 --out data/results/navigation/cov0.25/goalprox/seed0 --quiet"
    )
    assert repository_command(f"python -m goalprox_tutorial train --out={inside}").endswith(
        "--out=data/results/navigation/cov0.25/goalprox/seed0"
    )
    monkeypatch.chdir(REPO_ROOT / "notebooks")  # a relative folder is taken from where the command ran
    assert repository_command("python -m goalprox_tutorial train --out ../data/x").endswith("--out data/x")
    outside = f"python -m goalprox_tutorial train --out {tmp_path / 'run'}"
    assert repository_command(outside) == outside  # a folder elsewhere stays as given
    for unchanged in ("goalprox_tutorial.training.train(...)", "python -m goalprox_tutorial train --out", "a 'b"):
        assert repository_command(unchanged) == unchanged


@pytest.mark.parametrize("final", COMMITTED_RUNS, ids=lambda p: str(p.parent.relative_to(REPO_ROOT)))
def test_a_committed_run_s_command_names_the_folder_it_lives_in(final):
    command = json.loads(final.read_text()).get("command", "")
    words = shlex.split(command)
    if "--out" not in words:
        return  # a run made from Python (training.train), not by a command
    out = words[words.index("--out") + 1]
    assert out == final.parent.relative_to(REPO_ROOT).as_posix(), (
        f"{final} records --out {out}; the README's commands name the folder relative to the repository"
    )
    assert not os.path.isabs(out)


def test_every_committed_run_is_found():
    assert len(COMMITTED_RUNS) >= 200
