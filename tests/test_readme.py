"""The README's commands are the ones CI runs."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"^pip install -r requirements\.txt && pytest[^\n`]*", readme, flags=re.M)
    assert commands, "the README must give the test command"
    assert commands[0] in (ROOT / ".ci" / "run").read_text()


def test_readme_gives_the_main_job():
    readme = (ROOT / "README.md").read_text()
    assert "pip install -r requirements.txt && jupyter lab notebooks/" in readme


def test_the_readme_quotes_the_paper_s_numbers_of_the_data_file():
    from goalprox_tutorial.experiments import paper_numbers

    readme = (ROOT / "README.md").read_text().replace("\n", " ")
    quoted = re.search(r"Paper \(Figure 5a, NAVIGATION 25%, at 5M steps\): (.*?)\. ", readme)
    assert quoted, "the README must quote Figure 5a"
    names = {"Ours": "goalprox", "BC": "bc", "BCO": "bco", "GAIL": "gail", "GAIfO": "gaifo", "GAIfO-s": "gaifo-s"}
    names["SQIL"] = "sqil"
    found = {names[name]: int(value) / 100 for name, value in re.findall(r"([\w-]+) ≈ (\d+)%", quoted[1])}
    assert found == paper_numbers("navigation", "cov0.25")


def test_the_readme_s_figure_7_tables_are_the_committed_runs():
    from goalprox_tutorial.experiments import FIGURE7_METHODS, generalisation_markdown

    readme = (ROOT / "README.md").read_text()
    for task in FIGURE7_METHODS:
        assert generalisation_markdown(task) in readme, (
            f"the README's Figure 7 table of {task} is not the committed runs': paste the output of "
            f"`python -m goalprox_tutorial summarize --task {task} --figure7`"
        )


def test_every_results_row_of_the_readme_is_summarize_s_row_of_the_committed_runs():
    from goalprox_tutorial.experiments import summary_markdown
    from goalprox_tutorial.tasks import TASKS

    summarized = {line for task in TASKS for line in summary_markdown(task).splitlines()}
    readme = (ROOT / "README.md").read_text().splitlines()
    rows = [line for line in readme if re.match(r"\| (cov|noise)[\d.]+ \| [\w+.-]+ \| [\d,]+ \|", line)]
    assert len(rows) >= 20, "the README's results tables were not found"
    stale = [row for row in rows if row not in summarized]
    assert not stale, f"README rows that are not `python -m goalprox_tutorial summarize --task T`'s: {stale}"
