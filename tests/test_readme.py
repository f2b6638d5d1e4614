"""The README's Python block runs as written (it used a name it never defined)."""

import os
import re

README = os.path.join(os.path.dirname(__file__), "..", "README.md")


def test_the_readme_python_block_runs(monkeypatch):
    with open(README) as fh:
        text = fh.read()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "README has no python block"
    monkeypatch.chdir(os.path.dirname(README))  # its paths are relative to the repository
    for code in blocks:
        scope = {}
        exec(compile(code, "README.md", "exec"), scope)
    assert scope["crit"]["I_s"].shape == (20, 1, 27)
