"""The results pages are generated: RESULTS.md and data/results/index.csv are what
``python -m goalprox_tutorial results`` writes from the committed runs, byte for byte, and every
committed run records the folder it lives in as the README's commands name it."""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil

import numpy as np
import pytest

from goalprox_tutorial import experiments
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


def test_results_md_and_the_index_are_what_the_results_command_writes():
    from goalprox_tutorial import reports

    regenerate = "run `python -m goalprox_tutorial results` and commit what it writes"
    assert (REPO_ROOT / "RESULTS.md").read_text() == reports.results_markdown(), f"RESULTS.md is stale: {regenerate}"
    index = (REPO_ROOT / "data" / "results" / "index.csv").read_text()
    assert index == reports.index_csv(), f"data/results/index.csv is stale: {regenerate}"


def test_the_figures_results_md_shows_are_committed_pngs():
    from goalprox_tutorial import reports

    shown = re.findall(r"!\[[^]]*\]\((docs/figures/[\w.+-]+\.png)\)", (REPO_ROOT / "RESULTS.md").read_text())
    assert shown == [f"docs/figures/{name}" for *_, name in reports.figure_specs()]
    for path in shown:  # drawn by matplotlib, whose bytes vary by version: present and a PNG, not compared
        assert (REPO_ROOT / path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path


def _copy_runs(root, task, setting, names_seeds):
    for name, seeds in names_seeds.items():
        for seed in seeds:
            source = REPO_ROOT / "data" / "results" / task / setting / name / f"seed{seed}"
            target = root / task / setting / name / f"seed{seed}"
            target.mkdir(parents=True)
            for file in ("config.json", "final.json", "metrics.csv"):
                shutil.copy(source / file, target / file)


def test_a_variant_is_compared_with_the_run_group_it_varies_and_the_claims_are_marked(tmp_path):
    from goalprox_tutorial import report_glance, report_tables, reports
    from goalprox_tutorial.__main__ import main

    runs = {"goalprox+no-online": [0], "goalprox+delta0.8": [0], "gaifo-s": [0], "gaifo-s+spectral-norm": [0]}
    _copy_runs(tmp_path, "navigation", "cov0.25", runs)
    # the ablations' base: the no-online run with the online update back on (and its own final.json)
    base = tmp_path / "navigation/cov0.25/goalprox+authors-online/seed0"
    shutil.copytree(tmp_path / "navigation/cov0.25/goalprox+no-online/seed0", base)
    config = json.loads((base / "config.json").read_text())
    config["proximity"]["online_update"], config["variant"] = True, ""
    (base / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    final = json.loads((base / "final.json").read_text())
    final.update(goal_completion=0.5, config_sha256=experiments.config_sha256(base))
    (base / "final.json").write_text(json.dumps(final, indent=2) + "\n")
    runs["goalprox+authors-online"] = [0]
    mean = {
        name: np.mean(
            [
                json.loads((tmp_path / f"navigation/cov0.25/{name}/seed{s}/final.json").read_text())["goal_completion"]
                for s in seeds
            ]
        )
        for name, seeds in runs.items()
    }
    # the group that differs least besides the preset's own settings: the previous default, not the plain method
    assert report_tables.reference_of("navigation", "cov0.25", "goalprox+no-online", tmp_path) == (
        "goalprox+authors-online",
        {"proximity.online_update": (False, True)},
    )
    assert (
        report_tables.reference_of("navigation", "cov0.25", "goalprox+delta0.8", tmp_path)[0]
        == "goalprox+authors-online"
    )
    assert report_tables.reference_of("navigation", "cov0.25", "gaifo-s+spectral-norm", tmp_path)[0] == "gaifo-s"
    assert report_tables.reference_of("navigation", "cov0.25", "gaifo-s", tmp_path) == (None, {})
    table = report_tables.variants_table("navigation", "cov0.25", tmp_path)
    assert (
        "| goalprox+no-online | proximity.online_update False (True) (against goalprox+authors-online) | 0 |" in table
    )
    rows = {row[1]: row for row in report_glance.glance_rows(tmp_path)}
    online = rows["NAVIGATION, coverage 25%: the online update (Eq. 2) helps"]
    difference = mean["goalprox+no-online"] - mean["goalprox+authors-online"]
    assert online[4] == ("✗" if difference > report_glance.TIE else "✓" if difference < -report_glance.TIE else "≈")
    assert rows["NAVIGATION: goal proximity ahead of the baselines"][4] == "-"  # no plain goalprox runs here
    # the CLI writes the page and the index of any results root
    page = tmp_path / "RESULTS.md"
    main(["results", "--results", str(tmp_path), "--page", str(page), "--no-figures"])
    assert page.read_text() == reports.results_markdown(tmp_path)
    lines = (tmp_path / "index.csv").read_text().splitlines()
    assert lines[0].split(",") == list(report_tables.INDEX_COLUMNS) and len(lines) == 1 + sum(map(len, runs.values()))
    assert lines[1].startswith("navigation,cov0.25,goalprox,authors-online,0,0.5,")
    # plot draws what the page's figures are: chosen results folders at chosen settings
    main(
        [
            "plot",
            "--results",
            str(tmp_path / "navigation"),
            "--methods",
            "gaifo-s",
            "--settings",
            "cov0.25",
            "--out",
            str(tmp_path / "figure.png"),
        ]
    )
    assert (tmp_path / "figure.png").read_bytes()[:4] == b"\x89PNG"
