"""The README's promises that code can check: its size, and its bring-your-own example runs as written."""

from __future__ import annotations

import ast
import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_front_page_fits_in_12_kb():
    assert README.stat().st_size <= 12_000


def test_the_bring_your_own_example_runs_as_written(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert len(blocks) == 1, "the README holds one Python example"
    monkeypatch.chdir(tmp_path)  # as a newcomer runs it: outside the repo
    exec(compile(blocks[0], "README.md", "exec"), {"__name__": "__main__"})
    printed = ast.literal_eval(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed["steps"] == 20 and printed["rover"] is True
    assert (printed["N"], printed["M"], printed["mode"]) == (8, 24, "dg")
    assert printed["tick_ms"]["score"] > 0.0  # its verifier scored candidates at every tick
