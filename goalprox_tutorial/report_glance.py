"""The "at a glance" table: one row per figure or claim of the paper, the paper's number, ours,
and a mark by the rules in ``GLANCE_RULES`` (README.md and RESULTS.md show it).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path

from goalprox_tutorial.artifacts import REPO_ROOT
from goalprox_tutorial.experiments import FIGURE7_METHODS, RESULTS_ROOT, figure7_settings, paper_generalisation
from goalprox_tutorial.report_tables import (
    TITLES,
    forget_reads,
    format_value,
    reference_of,
    run_config,
    run_groups,
    setting_heading,
    split_method,
    summary,
)
from goalprox_tutorial.tasks import TASKS

FIGURE8_ABLATIONS = ("no-uncertainty", "linear", "no-pretrain", "ranking", "action-input")
LEVEL = 0.10  # ours "at the paper's level": within this of its number (read off its curves, +-0.05)
TIE = 0.05  # two means closer than this are level (about the reading error of the paper's curves)
GLANCE_RULES = (
    f"✓ the claim holds here, ≈ it holds in part, ✗ it does not, - runs missing. Figure 5: ✓ where "
    f"goal proximity is within {LEVEL:.2f} of the paper's number and ranks against the best other "
    f"method as in the paper (two means within {TIE:.2f} count as level), ≈ where one of the two holds. "
    f"Figure 7: ✓ where goal proximity is ahead of the best other method, or level, at every setting "
    f"where the paper's is, ≈ at half of them or more. Figures 8 and 10: ✓ where the variant is more than {TIE:.2f} "
    f"below (Figure 10: above) the run it is compared with, ≈ within {TIE:.2f}; the other ablations of "
    f"Figure 8: ✓ where every one is below or level, ≈ half or more. Figure 9: ✓ where the means over δ "
    f"span at most {LEVEL:.2f}, ≈ at most {2 * LEVEL:.2f}."
)


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^a-z0-9 _-]", "", heading.lower()).replace(" ", "-")


def _means(task: str, setting: str, root: Path) -> dict[str, float]:
    return {r["method"]: r["goal_completion_mean"] for r in summary(task, root) if r["setting"] == setting}


def _best_other(values: dict[str, float], among: Sequence[str]) -> tuple[str, float] | None:
    others = [(m, values[m]) for m in among if m != "goalprox" and m in values]
    return max(others, key=lambda item: item[1]) if others else None


def _sign(difference: float) -> int:
    return 0 if abs(difference) < TIE else (1 if difference > 0 else -1)


def _mark(score: float | None) -> str:
    """1 -> ✓, at least 0.5 -> ≈, less -> ✗, None (runs missing) -> -."""
    if score is None:
        return "-"
    return "✓" if score >= 1 else ("≈" if score >= 0.5 else "✗")


def glance_rows(root: Path = RESULTS_ROOT, link: str = "RESULTS.md") -> list[list[str]]:
    """One row per figure or claim of the paper: figure, claim, the paper's number, ours, the mark,
    a link to the table it comes from."""
    rows = []
    for task in TASKS:  # Figure 5: each task's main setting
        for setting, paper in json.loads((REPO_ROOT / "data/paper/figure5.json").read_text())["goal_completion"][
            task
        ].items():
            ours = {m: v for m, v in _means(task, setting, root).items() if "+" not in m}
            anchor = f"[table]({link}#{_slug(setting_heading(task, setting))})"
            paper_best = _best_other(paper, [m for m in paper if m in ours])
            ours_best = _best_other(ours, list(paper))
            claim = (
                "goal proximity ahead of the baselines"
                if paper_best and paper["goalprox"] > paper_best[1]
                else (f"goal proximity behind {paper_best[0] if paper_best else '-'}")
            )
            paper_text = f"goalprox {paper['goalprox']:.2f}" + (
                f", {paper_best[0]} {paper_best[1]:.2f}" if paper_best else ""
            )
            if "goalprox" not in ours or not ours_best or not paper_best:
                ours_text = "-" if "goalprox" not in ours else f"goalprox {ours['goalprox']:.3f}"
                rows.append(["5", f"{TITLES[task]}: {claim}", paper_text, ours_text, "-", anchor])
                continue
            level = abs(ours["goalprox"] - paper["goalprox"]) <= LEVEL
            order = _sign(ours["goalprox"] - ours_best[1]) == _sign(paper["goalprox"] - paper_best[1])
            ours_text = f"goalprox {ours['goalprox']:.3f}, {ours_best[0]} {ours_best[1]:.3f}"
            rows.append(["5", f"{TITLES[task]}: {claim}", paper_text, ours_text, _mark((level + order) / 2), anchor])
    for task, methods in FIGURE7_METHODS.items():  # Figure 7: the ranking at every setting
        paper = paper_generalisation(task)
        settings = figure7_settings(task)
        paper_ahead, ahead, agree, counted = 0, 0, 0, 0
        for setting in settings:
            ours, paper_best = _means(task, setting, root), _best_other(paper[setting], methods)
            paper_sign = _sign(paper[setting]["goalprox"] - paper_best[1])
            paper_ahead += paper_sign >= 0
            ours_best = _best_other(ours, methods)
            if "goalprox" in ours and ours_best:
                counted += 1
                ahead += _sign(ours["goalprox"] - ours_best[1]) >= 0
                agree += (_sign(ours["goalprox"] - ours_best[1]) >= 0) == (paper_sign >= 0)
        knob = "coverages" if TASKS[task].knob == "coverage" else "noise factors"
        anchor = f"[table]({link}#{_slug(f'{TITLES[task]} across {knob} (Figure 7)')})"
        ours_text = f"ahead or level at {ahead} of {counted}"
        rows.append(
            [
                "7",
                f"{TITLES[task]}: goal proximity generalises across {knob}",
                f"ahead or level at {paper_ahead} of {len(settings)} (2M steps)",
                ours_text if counted == len(settings) else f"{counted} of {len(settings)} settings run",
                _mark(agree / counted if counted == len(settings) else None),
                anchor,
            ]
        )
    rows += _ablation_rows(root, link)
    return rows


def _variant_rows(task: str, setting: str, root: Path, preset: str) -> list[tuple[str, float, str, float]]:
    """(variant, its mean, reference, the reference's mean) of the run group of ``preset`` at ``setting``."""
    means = _means(task, setting, root)
    found = []
    for name in run_groups(task, root).get(setting, []):
        if split_method(name)[1] == preset:
            reference, _ = reference_of(task, setting, name, root)
            if reference is not None:
                found.append((name, means[name], reference, means[reference]))
    return found


def _ablation_rows(root: Path, link: str) -> list[list[str]]:
    """Figures 8-10: the online update, the other ablations, the labels' discount, spectral norm."""
    rows = []
    for task in TASKS:
        for setting in run_groups(task, root):
            anchor = f"[table]({link}#{_slug(setting_heading(task, setting) + ': variants')})"
            where = setting_heading(task, setting)
            for _, mean, reference, reference_mean in _variant_rows(task, setting, root, "no-online"):
                score = {1: 0.0, 0: 0.5, -1: 1.0}[_sign(mean - reference_mean)]
                ours = f"{mean:.3f} without, {reference_mean:.3f} with ({reference})"
                rows.append(
                    ["8", f"{where}: the online update (Eq. 2) helps", "lower without", ours, _mark(score), anchor]
                )
            ablations = [v for p in FIGURE8_ABLATIONS for v in _variant_rows(task, setting, root, p)]
            if ablations:
                below = sum(_sign(mean - reference_mean) <= 0 for _, mean, _, reference_mean in ablations)
                listed = ", ".join(f"{split_method(name)[1]} {mean:.3f}" for name, mean, _, _ in ablations)
                ours = f"{below} of {len(ablations)} below or level ({listed}; {ablations[0][2]} {ablations[0][3]:.3f})"
                claim = f"{where}: each other ablation costs"
                rows.append(["8", claim, "lower or level", ours, _mark(below / len(ablations)), anchor])
            deltas = [v for d in (0.8, 0.9, 0.95, 0.99) for v in _variant_rows(task, setting, root, f"delta{d}")]
            if deltas:
                reference = deltas[0][2]
                values = {split_method(name)[1].removeprefix("delta"): mean for name, mean, _, _ in deltas}
                values.setdefault(
                    format_value(run_config(task, setting, reference, root).proximity.delta), deltas[0][3]
                )
                spread = max(values.values()) - min(values.values())
                ours = ", ".join(f"δ {d} {v:.3f}" for d, v in sorted(values.items())) + f": spread {spread:.2f}"
                score = 1.0 if spread <= LEVEL else (0.5 if spread <= 2 * LEVEL else 0.0)
                rows.append(["9", f"{where}: robust to the labels' δ", "level over δ", ours, _mark(score), anchor])
            for _, mean, reference, reference_mean in _variant_rows(task, setting, root, "spectral-norm"):
                score = {1: 1.0, 0: 0.5, -1: 0.0}[_sign(mean - reference_mean)]
                ours = f"{mean:.3f} with, {reference_mean:.3f} without ({reference})"
                rows.append(["10", f"{where}: spectral norm helps GAIfO-s", "higher with", ours, _mark(score), anchor])
    return rows


def glance_markdown(root: Path = RESULTS_ROOT, link: str = "RESULTS.md") -> str:
    """The at-a-glance table (the README's and RESULTS.md's), links to ``link``'s sections."""
    forget_reads()
    return glance_table(root, link)


def glance_table(root: Path, link: str) -> str:
    """The at-a-glance table of the runs under ``root`` as last read (``glance_markdown`` reads afresh)."""
    lines = ["| fig. | the paper's claim | paper | ours | | |", "|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in glance_rows(root, link)]
    return "\n".join(lines)
