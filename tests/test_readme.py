"""The README's Python examples run as written (so they cannot go stale)."""

import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parent.parent / "README.md"
EXAMPLES = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_python_examples():
    assert len(EXAMPLES) >= 2


@pytest.mark.parametrize("index", range(len(EXAMPLES)))
def test_readme_python_example_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(README.parent)  # the examples use paths relative to the repository
    exec(compile(EXAMPLES[index], f"README.md python example {index + 1}", "exec"), {"__name__": "readme_example"})
