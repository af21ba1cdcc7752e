"""The README and the manual: their Python examples run as written, the manual builds with
``mkdocs build --strict`` (a broken link or a page missing from the nav fails), and the README's and the
model card's tables agree with the committed reports."""

import os
import pathlib
import re
import runpy
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
EXAMPLES = [(page, i, code) for page in PAGES for i, code in enumerate(re.findall(r"```python\n(.*?)```", page.read_text(), flags=re.S))]


def test_the_readme_and_the_manual_have_python_examples():
    assert any(page.name == "README.md" for page, _, _ in EXAMPLES)
    assert len({page for page, _, _ in EXAMPLES}) >= 5


@pytest.mark.parametrize("page, index, code", EXAMPLES, ids=[f"{p.relative_to(ROOT)}:{i + 1}" for p, i, _ in EXAMPLES])
def test_python_example_runs(page, index, code, monkeypatch):
    monkeypatch.chdir(ROOT)  # the examples use paths relative to the repository
    exec(compile(code, f"{page.relative_to(ROOT)} python example {index + 1}", "exec"), {"__name__": "docs_example"})


def test_the_manual_builds_strictly(tmp_path):
    done = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
                          capture_output=True, text=True, env=os.environ | {"NO_MKDOCS_2_WARNING": "1"})
    assert done.returncode == 0, done.stdout + done.stderr
    assert (tmp_path / "site" / "api" / "index.html").read_text().count("step_jerk") > 0  # the API pages come from the docstrings


def test_tables_agree_with_the_reports():
    tables = runpy.run_path(str(ROOT / "scripts" / "report_tables.py"))
    assert tables["stale"]() == []


def test_a_stale_table_is_caught():
    tables = runpy.run_path(str(ROOT / "scripts" / "report_tables.py"))
    text = tables["replaced"]("a\n<!-- headline:start -->\nold\n<!-- headline:end -->\nb\n", "headline", "new", "README.md")
    assert text == "a\n<!-- headline:start -->\nnew\n<!-- headline:end -->\nb\n"
    with pytest.raises(ValueError, match="README.md: expected one"):
        tables["replaced"]("no markers", "headline", "new", "README.md")


def test_the_readme_links_resolve():
    targets = re.findall(r"\]\(([^)#]+)\)", (ROOT / "README.md").read_text())
    assert targets
    missing = [t for t in targets if "://" not in t and not (ROOT / t).exists()]
    assert missing == []


def test_the_readme_stays_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 200
