"""The committed figures (``docs/figures/``): which there are, the ``plot`` command that draws
each, the figure itself and its reproducible bytes.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from goalprox_tutorial.artifacts import REPO_ROOT, atomic_write
from goalprox_tutorial.experiments import RESULTS_ROOT, load_curves
from goalprox_tutorial.report_tables import method_order, paper_reading, run_groups, split_method
from goalprox_tutorial.tasks import TASKS

FIGURES = REPO_ROOT / "docs" / "figures"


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
    reference = {setting: paper_reading(results.name, setting) for setting in curves} if paper else None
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
        names = sorted({n for names in groups.values() for n in names}, key=method_order)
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
