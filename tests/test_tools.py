"""``python -m jaxmca`` lists every tool, and every tool's ``--help`` ends with its example."""

import importlib
import os
import subprocess
import sys

import pytest

from jaxmca import tools

ROOT = os.path.join(os.path.dirname(__file__), "..")


def test_python_m_jaxmca_lists_every_tool():
    out = subprocess.run([sys.executable, "-m", "jaxmca"], capture_output=True, text=True, check=True, cwd=ROOT, timeout=60).stdout
    for tool in tools.TOOLS:
        assert f"python -m {tool.module} " in out and tool.summary in out


@pytest.mark.parametrize("tool", tools.TOOLS, ids=lambda t: t.module)
def test_every_tool_help_ends_with_its_example(tool, capsys):
    assert tool.example.startswith(f"python -m {tool.module} ")
    main = importlib.import_module(tool.main_module).main
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    help_text = capsys.readouterr().out
    assert f"usage: python -m {tool.module}" in help_text
    assert help_text.rstrip().endswith(tool.example)
