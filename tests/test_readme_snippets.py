"""The README's library snippets ("Using the library", "A closed loop from the library") run as written."""

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SECTION = "## A closed loop from the library"


def python_blocks(text: str, heading: str) -> list[str]:
    """The ```python blocks of the README section that starts at ``heading`` (to the next ``## ``)."""
    start = text.index(heading)
    end = text.find("\n## ", start + len(heading))
    body = text[start : end if end >= 0 else len(text)]
    return re.findall(r"```python\n(.*?)```", body, flags=re.S)


def test_the_section_has_one_snippet():
    assert len(python_blocks(README.read_text(encoding="utf-8"), SECTION)) == 1


def test_block_extraction_stops_at_the_next_section():
    text = "## A\n```python\na = 1\n```\n## B\n```python\nb = 2\n```\n"
    assert python_blocks(text, "## A") == ["a = 1\n"]


@pytest.mark.slow
def test_closed_loop_snippet_runs(tmp_path, monkeypatch):
    [code] = python_blocks(README.read_text(encoding="utf-8"), SECTION)
    monkeypatch.chdir(tmp_path)  # the snippet writes nothing; if it did, not into the repository
    namespace: dict = {}
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md:closed-loop", "exec"), namespace)
    lines = out.getvalue().splitlines()
    assert len(lines) == 10 and all(line.startswith("t=") for line in lines)
    command, arm = namespace["command"], namespace["arm"]
    assert np.all(np.isfinite(command.acceleration)) and command.acceleration.shape == (7,)
    assert np.isfinite(command.cost) and not command.stopped
    assert namespace["ik_error"] < 0.01  # the arm starts where the task wants it (metres)
    assert np.all(np.isfinite(arm.q)) and list(tmp_path.iterdir()) == []


def test_forecasting_snippet_runs(tmp_path, monkeypatch):
    [code] = python_blocks(README.read_text(encoding="utf-8"), "## Using the library")
    monkeypatch.chdir(tmp_path)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README.md:using-the-library", "exec"), {})
    match = re.fullmatch(r"(\d+) windows, CVM all-joints FDE at 1 s: (\d+) mm", out.getvalue().strip())
    assert match, out.getvalue()
    assert int(match.group(1)) > 100 and 10 < int(match.group(2)) < 1000
