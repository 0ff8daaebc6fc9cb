"""The README is the front door: short, its commands the ones CI runs, its results table the
generated one, its links alive; and neither it nor the package's comments and docstrings carry a
commit hash (their evidence is cited by folder in REPRODUCTION.md)."""

import ast
import io
import re
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
# a commit hash: 7 to 40 hex digits with at least one letter and one digit (not 2000000, not "defaced")
COMMIT_HASH = re.compile(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b")
SCREEN = 60  # lines of a screen


def test_ci_runs_the_readme_test_command():
    commands = re.findall(r"^pip install -r requirements\.txt && pytest[^\n`]*", README, flags=re.M)
    assert commands, "the README must give the test command"
    assert commands[0] in (ROOT / ".ci" / "run").read_text()


def test_readme_gives_the_main_job():
    assert "pip install -r requirements.txt && jupyter lab notebooks/" in README


def test_the_readme_is_short():
    assert len(README.splitlines()) <= 250, "README.md is a front door: details go to RESULTS.md, REPRODUCTION.md"


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^a-z0-9 _-]", "", heading.lower()).replace(" ", "-")


def _sections() -> dict[str, str]:
    """The README's ``##`` and ``###`` sections by anchor: the text up to the next heading of any level."""
    parts = re.split(r"^(#{2,3} .+)$", README, flags=re.M)
    return {_slug(heading.lstrip("#").strip()): body for heading, body in zip(parts[1::2], parts[2::2])}


def test_install_first_notebook_equation_2_and_results_are_a_screen_or_a_link_from_the_top():
    top = "\n".join(README.splitlines()[:SCREEN])
    assert "pip install -r requirements.txt && jupyter lab notebooks/" in top
    assert "notebooks/01_demonstrations.ipynb" in top
    sections = _sections()
    linked = set(re.findall(r"\]\(#([\w-]+)\)", top))
    assert linked <= set(sections), f"links to missing sections: {linked - set(sections)}"
    assert any("online_loss" in sections[a] for a in linked), "a link at the top must lead to Eq. 2's code"
    assert any("| fig. | the paper's claim |" in sections[a] for a in linked), (
        "a link at the top must lead to the results at a glance"
    )


def test_the_readme_s_results_at_a_glance_are_the_generated_table():
    from goalprox_tutorial.reports import glance_markdown

    assert glance_markdown() in README, (
        "the README's table at a glance is not the committed runs': paste "
        "`python -c 'from goalprox_tutorial import reports; print(reports.glance_markdown())'`"
    )


def test_the_readme_s_links_to_files_resolve():
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", README):
        if "://" in target:
            continue
        assert (ROOT / target).exists(), f"the README links to {target}, which does not exist"


def _comments_and_docstrings(path: Path):
    text = path.read_text()
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type == tokenize.COMMENT:
            yield token.start[0], token.string
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            docstring = ast.get_docstring(node, clean=False)
            if docstring:
                yield node.body[0].lineno, docstring


def test_no_commit_hash_in_the_readme_or_in_the_package_s_comments_and_docstrings():
    found = [f"README.md: {m}" for m in COMMIT_HASH.findall(README)]
    for path in sorted((ROOT / "goalprox_tutorial").rglob("*.py")):
        for line, text in _comments_and_docstrings(path):
            found += [f"{path.relative_to(ROOT)}:{line}: {m}" for m in COMMIT_HASH.findall(text)]
    assert not found, f"commit hashes (cite the evidence folder instead, REPRODUCTION.md): {found}"
