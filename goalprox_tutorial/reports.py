"""The generated results pages: ``RESULTS.md``, ``data/results/index.csv`` and the figures in
``docs/figures/``, all written from the committed runs by ``python -m goalprox_tutorial results``.

Nothing here is typed by hand: every table is ``experiments.summary_rows`` (or
``experiments.generalisation_markdown``) of the runs under ``data/results/``, beside the paper's
numbers of ``data/paper/``; a variant (``<method>+<preset>``) is compared with the run group whose
configuration differs least from its own, and the table names the settings that differ. The
"at a glance" table marks each of the paper's claims by the rules in ``GLANCE_RULES``.
``tests/test_results.py`` checks that the committed files are what these functions write.
"""

from __future__ import annotations

import csv
import functools
import io
import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from goalprox_tutorial.artifacts import REPO_ROOT, atomic_write
from goalprox_tutorial.config import METHODS
from goalprox_tutorial.experiments import (
    FIGURE7_METHODS,
    RESULTS_ROOT,
    _setting_order,
    config_differences,
    config_from_json,
    figure7_settings,
    finished_runs,
    generalisation_markdown,
    load_curves,
    paper_generalisation,
    paper_numbers,
    read_final,
    summary_rows,
)
from goalprox_tutorial.tasks import TASKS

RESULTS_PAGE = REPO_ROOT / "RESULTS.md"
INDEX_FILE = RESULTS_ROOT / "index.csv"  # (each results root's index.csv)
FIGURES = REPO_ROOT / "docs" / "figures"
TITLES = {
    "navigation": "NAVIGATION",
    "maze2d": "MAZE2D",
    "fetch_push": "FETCH PUSH",
    "fetch_pick": "FETCH PICK",
    "ant_reach": "ANT REACH",
    "hand_rotate": "HAND ROTATE",
}
INDEX_COLUMNS = (
    "task",
    "setting",
    "method",
    "variant",
    "seed",
    "goal_completion",
    "goal_completion_deterministic",
    "train_goal_completion",
    "env_steps",
    "steps_to_95",
    "commit",
)
# settings that say how a run was computed, not what it computes: not "what a variant changes"
_NOT_PROTOCOL = ("seed", "variant", "torch_threads")
# the paper's finding for each of its ablations (a paraphrase; Figures 8-10), by preset
PAPER_FINDINGS = {
    "no-online": "lower without it on every task (Fig. 8)",
    "no-uncertainty": "lower, most on FETCH PICK and HAND ROTATE (Fig. 8)",
    "linear": "similar or slightly lower (Fig. 8)",
    "no-pretrain": "lower on most tasks (Fig. 8)",
    "ranking": "lower (Fig. 8)",
    "action-input": "no better (Fig. 8)",
    "spectral-norm": "helps GAIfO-s (Fig. 10)",
    **{f"delta{d}": "robust over a range of δ (Fig. 9)" for d in (0.8, 0.9, 0.95, 0.99)},
}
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


# --- reading the committed runs ----------------------------------------------------------------


def split_method(name: str) -> tuple[str, str]:
    """A results folder's method and variant: ``"goalprox+no-online"`` -> ``("goalprox", "no-online")``."""
    method, _, variant = name.partition("+")
    return method, variant


def _method_order(name: str) -> tuple[int, str, str]:
    method, variant = split_method(name)
    return (METHODS.index(method) if method in METHODS else len(METHODS), variant, name)


@functools.lru_cache(maxsize=None)
def run_groups(task: str, root: Path = RESULTS_ROOT) -> dict[str, list[str]]:
    """``groups[setting]``: the method folders with finished runs, named methods first (in
    ``METHODS`` order), then the variants; settings from easy to hard."""
    groups: dict[str, list[str]] = {}
    for setting_dir in sorted((d for d in (root / task).glob("*") if d.is_dir()), key=lambda d: _setting_order(d.name)):
        names = [
            d.name for d in setting_dir.glob("*") if d.is_dir() and finished_runs(task, setting_dir.name, d.name, root)
        ]
        if names:
            groups[setting_dir.name] = sorted(names, key=lambda n: ("+" in n, _method_order(n)))
    return groups


@functools.lru_cache(maxsize=None)
def _summary(task: str, root: Path) -> tuple[dict[str, Any], ...]:
    return tuple(summary_rows(task, root))


def _fresh() -> None:
    """Forget what was read: each page is written from the files as they are now."""
    for cached in (run_groups, _summary, _config, reference_of):
        cached.cache_clear()


@functools.lru_cache(maxsize=None)
def _config(task: str, setting: str, name: str, root: Path) -> Any:
    run = finished_runs(task, setting, name, root)[0]
    return config_from_json(json.loads((run / "config.json").read_text()))


def protocol_differences(task: str, setting: str, a: str, b: str, root: Path = RESULTS_ROOT) -> dict[str, tuple]:
    """The settings in which run groups ``a`` and ``b`` differ (their first finished runs' configs),
    leaving out seed, variant name and thread count."""
    differences = config_differences(_config(task, setting, a, root), _config(task, setting, b, root))
    return {key: value for key, value in differences.items() if key not in _NOT_PROTOCOL}


def preset_fields(preset: str) -> set[str]:
    """The settings a preset sets, by dotted name (``{"proximity.online_update"}``); empty for a
    name ``PRESETS`` does not know."""
    from goalprox_tutorial.presets import PRESETS

    fields = set()
    for key, value in PRESETS.get(preset, {}).items():
        fields |= {f"{key}.{inner}" for inner in value} if isinstance(value, dict) else {key}
    return fields


@functools.lru_cache(maxsize=None)
def reference_of(task: str, setting: str, name: str, root: Path = RESULTS_ROOT) -> tuple[str | None, dict[str, tuple]]:
    """The run group a variant is compared with: of the same method, the one whose configuration
    differs from the variant's in the fewest settings besides its preset's own (the plain method
    first among equals, then the fewest settings in all), and the settings that differ."""
    method, preset = split_method(name)
    if not preset:
        return None, {}  # a plain method is what variants are compared with
    own = preset_fields(preset)
    candidates = [n for n in run_groups(task, root).get(setting, []) if n != name and split_method(n)[0] == method]
    best, best_key = None, None
    for candidate in candidates:
        differences = protocol_differences(task, setting, name, candidate, root)
        key = (len(set(differences) - own), "+" in candidate, len(differences), candidate)
        if best_key is None or key < best_key:
            best, best_key = (candidate, differences), key
    return best or (None, {})


def index_rows(root: Path = RESULTS_ROOT) -> list[dict[str, Any]]:
    """One row per finished run under ``root`` (``INDEX_COLUMNS``), by task, setting, method, seed."""
    rows = []
    for task in TASKS:
        for setting, names in run_groups(task, root).items():
            for name in sorted(names, key=_method_order):
                method, variant = split_method(name)
                for run in finished_runs(task, setting, name, root):
                    final = read_final(run)
                    rows.append(
                        {
                            "task": task,
                            "setting": setting,
                            "method": method,
                            "variant": variant,
                            "seed": final["seed"],
                            "goal_completion": final["goal_completion"],
                            "goal_completion_deterministic": final["goal_completion_deterministic"],
                            "train_goal_completion": final.get("train_goal_completion"),
                            "env_steps": final["env_steps"],
                            "steps_to_95": final.get("steps_to_95"),
                            "commit": final.get("commit", ""),
                        }
                    )
    return rows


def index_csv(root: Path = RESULTS_ROOT) -> str:
    """``data/results/index.csv``: every finished run, one line each (empty cells: not logged)."""
    _fresh()
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=INDEX_COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in index_rows(root):
        writer.writerow({k: "" if v is None else v for k, v in row.items()})
    return buffer.getvalue()


# --- tables --------------------------------------------------------------------------------------


def _paper(task: str, setting: str) -> dict[str, float]:
    """The paper's goal completion at 5M steps: Figure 5 for its setting, Figure 7 for the others."""
    return paper_numbers(task, setting) or paper_generalisation(task, 5_000_000).get(setting, {})


def _mean_std(row: dict[str, Any], key: str = "goal_completion") -> str:
    if row[f"{key}_mean"] is None:
        return "-"
    return f"{row[f'{key}_mean']:.3f} ± {row[f'{key}_std']:.3f}"


def _cells(row: dict[str, Any]) -> list[str]:
    return [
        ",".join(map(str, row["seeds"])),
        _mean_std(row),
        f"{row['goal_completion_deterministic_mean']:.3f}",
        _mean_std(row, "train_goal_completion"),
        f"{row['env_steps']:,}",
        ", ".join("-" if s is None else f"{s:,}" for s in row["steps_to_95"]),
        ", ".join(map(str, row["wall_minutes"])),
    ]


_COLUMNS = "seeds | goal completion | deterministic | last 100 training episodes | env steps | steps to 95% | minutes"


def methods_table(task: str, setting: str, root: Path = RESULTS_ROOT) -> str:
    """The named methods of one setting, each beside the paper's number at 5M steps."""
    paper = _paper(task, setting)
    rows = [r for r in _summary(task, root) if r["setting"] == setting and "+" not in r["method"]]
    lines = [f"| method | {_COLUMNS} | paper |", "|---" * 9 + "|"]
    for row in rows:
        reading = paper.get(row["method"])
        cells = [row["method"], *_cells(row), "-" if reading is None else f"≈ {reading:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def variants_table(task: str, setting: str, root: Path = RESULTS_ROOT) -> str:
    """The variants of one setting: what each changes against the run group it is compared with
    (``reference_of``), its results, and the paper's finding for the ablations it ran."""
    rows = [r for r in _summary(task, root) if r["setting"] == setting and "+" in r["method"]]
    lines = [f"| variant | what it changes (against) | {_COLUMNS} | the paper |", "|---" * 10 + "|"]
    for row in rows:
        reference, differences = reference_of(task, setting, row["method"], root)
        changes = "; ".join(f"{key} {_value(ours)} ({_value(theirs)})" for key, (ours, theirs) in differences.items())
        against = f"{changes or 'nothing'} (against {reference})" if reference else "-"
        finding = PAPER_FINDINGS.get(split_method(row["method"])[1], "-")
        lines.append("| " + " | ".join([row["method"], against, *_cells(row), finding]) + " |")
    return "\n".join(lines)


# --- at a glance ---------------------------------------------------------------------------------


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^a-z0-9 _-]", "", heading.lower()).replace(" ", "-")


def setting_title(task: str, setting: str) -> str:
    """``"coverage 25%"``, FETCH's ``"noise 1.75x"`` (a factor), ``"noise 0.05"`` elsewhere."""
    value = float(re.sub(r"^[a-z]+", "", setting))
    if TASKS[task].knob == "coverage":
        return f"coverage {value:.0%}"
    return f"noise {value:g}x" if task.startswith("fetch") else f"noise {value:g}"


def _setting_heading(task: str, setting: str) -> str:
    return f"{TITLES[task]}, {setting_title(task, setting)}"


def _means(task: str, setting: str, root: Path) -> dict[str, float]:
    return {r["method"]: r["goal_completion_mean"] for r in _summary(task, root) if r["setting"] == setting}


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
            anchor = f"[table]({link}#{_slug(_setting_heading(task, setting))})"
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
            anchor = f"[table]({link}#{_slug(_setting_heading(task, setting) + ': variants')})"
            where = _setting_heading(task, setting)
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
                values.setdefault(_value(_config(task, setting, reference, root).proximity.delta), deltas[0][3])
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
    _fresh()
    return _glance_table(root, link)


def _glance_table(root: Path, link: str) -> str:
    lines = ["| fig. | the paper's claim | paper | ours | | |", "|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in glance_rows(root, link)]
    return "\n".join(lines)


# --- figures -------------------------------------------------------------------------------------


def sweep_figure(
    results: Path,
    key: str = "goal_completion",
    methods: Sequence[str] | None = None,
    paper: bool = True,
    settings: Sequence[str] | None = None,
) -> Any:
    """``plot``'s figure: one panel per setting of a task's results folder (of ``settings`` only if
    given), mean ± std over seeds of each results folder (of ``methods`` only if given), each method
    its colour in every figure, the paper's numbers at 5M steps marked."""
    import matplotlib

    matplotlib.use("Agg")  # files only, no display needed
    from goalprox_tutorial.plotting import plot_sweep

    results = Path(results)
    curves = {s: c for s, c in load_curves(results, methods).items() if settings is None or s in settings}
    if not curves:
        raise FileNotFoundError(f"no finished runs (with a final.json) under {results}")
    reference = {setting: _paper(results.name, setting) for setting in curves} if paper else None
    title = f"{results.name}: {key.replace('_', ' ')}, mean ± std over seeds"
    return plot_sweep(curves, key, title=title, reference=reference)  # plotting's palette: one colour per method


def save_figure(figure: Any, path: Path, dpi: int = 120) -> None:
    """Write ``figure`` (format from the suffix) without a creation date or software version, so
    the same runs draw the same bytes with the same matplotlib."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fmt = Path(path).suffix.lstrip(".") or "png"
    metadata = {"Software": None} if fmt == "png" else {"Creator": None, "Producer": None, "CreationDate": None}
    figure.savefig(buffer, format=fmt, dpi=dpi, metadata=metadata if fmt in ("png", "pdf") else None)
    plt.close(figure)
    atomic_write(path, buffer.getvalue())


def figure_specs(root: Path = RESULTS_ROOT) -> list[tuple[str, list[str], list[str] | None, str]]:
    """The committed figures: (task, methods, settings or None for all, file name): each task's
    named methods at every setting, and where a task has variants, at the settings that have them,
    every run group of the methods that have variants."""
    specs = []
    for task in TASKS:
        groups = run_groups(task, root)
        if not groups:
            continue
        names = sorted({n for names in groups.values() for n in names}, key=_method_order)
        specs.append((task, [n for n in names if "+" not in n], None, f"{task}.png"))
        varied = {split_method(n)[0] for n in names if "+" in n}
        if varied:
            settings = [s for s, found in groups.items() if any("+" in n for n in found)]
            methods = [n for n in names if split_method(n)[0] in varied]
            specs.append((task, methods, settings, f"{task}_variants.png"))
    return specs


def plot_command(task: str, methods: Sequence[str], settings: Sequence[str] | None, name: str) -> str:
    """The ``plot`` command that draws a committed figure."""
    only = f" --settings {','.join(settings)}" if settings else ""
    return (
        f"python -m goalprox_tutorial plot --results data/results/{task} --methods {','.join(methods)}{only} "
        f"--out docs/figures/{name}"
    )


# --- the page ------------------------------------------------------------------------------------


def results_markdown(root: Path = RESULTS_ROOT) -> str:
    """RESULTS.md: the at-a-glance table, then per task its figures, a table per setting (the named
    methods beside the paper's numbers, then the variants) and Figure 7's table."""
    _fresh()
    out = [
        "# Results",
        "",
        "<!-- Generated by `python -m goalprox_tutorial results` from data/results/; do not edit by hand. -->",
        "",
        "Every committed run, summarised by the package's own code (`goalprox_tutorial/reports.py` on",
        "`experiments.summary_rows`) beside the paper's numbers (`data/paper/`, read off its figures).",
        "One row per run: [`data/results/index.csv`](data/results/index.csv). How our protocol differs",
        "from the paper's and from the authors' code, and the evidence for each difference:",
        "[REPRODUCTION.md](REPRODUCTION.md).",
        "",
        "**Reading the tables.** *Goal completion* is ours: the stochastic policy on 200 fixed evaluation",
        "episodes at the end of the run, mean ± std over seeds (ddof 0); *deterministic* the same with the",
        "mean action; *last 100 training episodes* is the authors' logged measure, the one the paper's",
        "curves show. *Paper* is the paper's curve read at 5M steps (Figure 5 for a task's main setting,",
        "Figure 7 for the others; ± 0.05), while our runs stop at the *env steps* shown (the budget that",
        "fits a 2-core machine; PPO's learning rate decays over the paper's 5M steps all the same).",
        "*Steps to 95%*: the first evaluation at 0.95 or more, per seed. *Minutes*: wall-clock per seed,",
        "with other runs sharing the machine. A variant `<method>+<preset>` is compared with the run",
        "group whose configuration differs least from its own; the table names each setting that differs,",
        "the variant's value first.",
        "",
        "## At a glance",
        "",
        _glance_table(root, link=""),
        "",
        GLANCE_RULES,
    ]
    figures = {}
    for task, methods, settings, name in figure_specs(root):
        figures.setdefault(task, []).append((methods, settings, name))
    for task in TASKS:
        groups = run_groups(task, root)
        if not groups:
            continue
        out += ["", f"## {TITLES[task]}"]
        for methods, settings, name in figures.get(task, []):
            out += [
                "",
                f"![{TITLES[task]}: goal completion during training](docs/figures/{name})",
                "",
                f"`{plot_command(task, methods, settings, name)}`",
            ]
        main = [s for s in groups if paper_numbers(task, s)]
        for setting in main + [s for s in groups if s not in main]:
            if setting not in main and task in FIGURE7_METHODS and setting == [s for s in groups if s not in main][0]:
                knob = "coverages" if TASKS[task].knob == "coverage" else "noise factors"
                out += [
                    "",
                    f"### {TITLES[task]} across {knob} (Figure 7)",
                    "",
                    "Ours at the end of the run (seeds in brackets) · the paper's Figure 7 read at 2M steps (± 0.1).",
                    "",
                    generalisation_markdown(task, root),
                ]
            names = groups[setting]
            out += ["", f"### {_setting_heading(task, setting)}{' (Figure 5)' if setting in main else ''}"]
            if any("+" not in n for n in names):
                out += ["", methods_table(task, setting, root)]
            if any("+" in n for n in names):
                out += [
                    "",
                    f"#### {_setting_heading(task, setting)}: variants",
                    "",
                    variants_table(task, setting, root),
                ]
    return "\n".join(out).rstrip("\n") + "\n"


def write_results(
    root: Path = RESULTS_ROOT, page: Path = RESULTS_PAGE, figures_dir: Path | None = FIGURES, dpi: int = 100
) -> list[Path]:
    """Write the results page (``page``), ``<root>/index.csv`` and, unless ``figures_dir`` is None,
    the figures; returns the paths written."""
    root = Path(root)
    written = [Path(page), root / "index.csv"]
    atomic_write(written[0], results_markdown(root))
    atomic_write(written[1], index_csv(root))
    if figures_dir is not None:
        Path(figures_dir).mkdir(parents=True, exist_ok=True)
        for task, methods, settings, name in figure_specs(root):
            figure = sweep_figure(root / task, methods=methods, settings=settings)
            save_figure(figure, Path(figures_dir) / name, dpi=dpi)
            written.append(Path(figures_dir) / name)
    return written
