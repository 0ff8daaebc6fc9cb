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
