"""The README's example runs as printed (the front door must not rot)."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_example_runs(capsys):
    blocks = python_blocks()
    assert blocks, "README lost its example"
    exec(compile(blocks[0], "README.md", "exec"), {})
    printed = capsys.readouterr().out
    distances = [float(x) for x in re.findall(r"'chaser_\d': ([0-9.]+)", printed)]
    assert len(distances) == 3 and max(distances) < 5.0  # the scripted policy ends near its slots


def test_readme_commands_match_ci():
    ci = (README.parent / ".ci" / "run").read_text()
    text = README.read_text()
    sections = re.findall(r'README, section "([^"]+)"', ci)
    assert sections, ".ci/run no longer says which README section it follows"
    headings = re.findall(r"^#+ (.+)$", text, flags=re.M)
    assert all(s in headings for s in sections), f".ci/run names README sections {sections}; README has {headings}"
    for line in ci.splitlines():
        if line.startswith(("python3 -m venv", "python -m pytest")):
            assert line in text, f".ci/run line not in README: {line}"
