"""The README's example runs as printed (the front door must not rot)."""

import contextlib
import io
import pathlib
import re

import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
README_LINES = 200
NUMBER = re.compile(r"-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def shown_output() -> str:
    """The ```text block that follows the README's first python block (what the example prints)."""
    match = re.search(r"```python\n.*?```\n((?:(?!```).)*?)```text\n(.*?)```", README.read_text(), flags=re.S)
    assert match, "README does not show its example's output in a ```text block after the example"
    return match.group(2)


def half_unit(number: str) -> float:
    """Half a unit in the last digit of a number as written (``"0.35"`` -> 0.005, ``"1.3e-10"`` -> 5e-12)."""
    mantissa, _, exponent = number.lower().partition("e")
    return 0.5 * 10.0 ** (int(exponent or 0) - len(mantissa.partition(".")[2]))


def matches_to_shown_precision(printed: str, shown: str) -> bool:
    """Whether ``printed`` is ``shown`` with every number equal to the shown one at its shown precision."""
    if NUMBER.sub("#", printed.strip()) != NUMBER.sub("#", shown.strip()):
        return False
    return all(abs(float(p) - float(s)) <= half_unit(s) * (1 + 1e-9)
               for p, s in zip(NUMBER.findall(printed), NUMBER.findall(shown)))


@pytest.fixture(scope="module")
def printed() -> str:
    blocks = python_blocks()
    assert blocks, "README lost its example"
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(blocks[0], "README.md", "exec"), {})
    return out.getvalue()


def test_readme_example_runs(printed):
    distances = [float(x) for x in re.findall(r"'chaser_\d': ([0-9.]+)", printed)]
    assert len(distances) == 3 and max(distances) < 5.0  # the scripted policy ends near its slots


def test_readme_shows_what_the_example_prints(printed):
    shown = shown_output()
    assert matches_to_shown_precision(printed, shown), f"the example prints\n{printed}\nthe README shows\n{shown}"


def test_output_is_compared_to_the_shown_precision():
    assert matches_to_shown_precision("{'a': 0.35, 'b': 0.45}\n", "{'a': 0.35, 'b': 0.45}")
    assert matches_to_shown_precision("{'a': 0.3528}", "{'a': 0.35}")
    assert not matches_to_shown_precision("{'a': 0.36}", "{'a': 0.35}")
    assert not matches_to_shown_precision("{'a': 0.35}", "{'b': 0.35}")
    assert not matches_to_shown_precision("{'a': 0.35}", "{'a': 0.35, 'b': 0.45}")
    assert not matches_to_shown_precision("{'a': 12}", "{'a': 10}")
    assert matches_to_shown_precision("1.34e-10", "1.3e-10") and not matches_to_shown_precision("1.4e-10", "1.3e-10")


def test_readme_is_a_front_door():
    lines = len(README.read_text().splitlines())
    assert lines < README_LINES, f"README has {lines} lines; the reference belongs in docs/ (under {README_LINES})"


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
