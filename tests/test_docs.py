"""Every relative link in the Markdown pages resolves: the file exists, and so does the anchor in it.

An anchor is a heading's GitHub slug or an explicit ``<a id="...">``. Links to web pages
(``https:``, ``mailto:``) are not followed.
"""

from __future__ import annotations

import pathlib
import re
from urllib.parse import unquote

ROOT = pathlib.Path(__file__).resolve().parents[1]

FENCE = re.compile(r"^ {0,3}(```|~~~).*?^ {0,3}\1[^\n]*$", re.S | re.M)
INLINE_CODE = re.compile(r"(`+)(?!`).*?(?<!`)\1(?!`)", re.S)
INLINE_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+\"[^\"]*\")?\s*\)")
REFERENCE_DEFINITION = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s+\"[^\"]*\")?\s*$", re.M)
HEADING = re.compile(r"^ {0,3}#{1,6}[ \t]+(.*?)(?:[ \t]+#+)?[ \t]*$", re.M)
EXPLICIT_ANCHOR = re.compile(r"<a\s+(?:id|name)=\"([^\"]+)\"", re.I)
SCHEME = re.compile(r"^[a-z][a-z0-9+.-]*:", re.I)


def pages() -> list[pathlib.Path]:
    """The pages whose links must resolve: the README, ARCHITECTURE.md, benchmarks/README.md, docs/**."""
    return [ROOT / "README.md", ROOT / "ARCHITECTURE.md", ROOT / "benchmarks" / "README.md",
            *sorted((ROOT / "docs").rglob("*.md"))]


def prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code spans (links in code are not links)."""
    return INLINE_CODE.sub("", FENCE.sub("", text))


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: its rendered text, lower case, punctuation dropped, spaces as hyphens."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link renders as its text
    text = re.sub(r"<[^>]+>", "", text).replace("`", "")
    text = re.sub(r"(\*+|_{2,})(.+?)\1", r"\2", text)  # emphasis markers
    return re.sub(r"[^\w\- ]", "", text.strip().lower()).replace(" ", "-")


def anchors(page: pathlib.Path) -> set[str]:
    """Every anchor of a Markdown page: heading slugs (a repeated slug gets -1, -2, ...) and explicit ids."""
    text = page.read_text(encoding="utf-8")
    found: set[str] = set(EXPLICIT_ANCHOR.findall(text))
    seen: dict[str, int] = {}
    for heading in HEADING.findall(FENCE.sub("", text)):
        base = slug(heading)
        count = seen.get(base, 0)
        seen[base] = count + 1
        found.add(base if count == 0 else f"{base}-{count}")
    return found


def links(page: pathlib.Path) -> list[str]:
    """The relative link targets of a page (inline links, images and reference definitions)."""
    text = prose(page.read_text(encoding="utf-8"))
    targets = INLINE_LINK.findall(text) + REFERENCE_DEFINITION.findall(text)
    return [t for t in targets if t and not SCHEME.match(t)]


def broken_links(files: list[pathlib.Path]) -> list[str]:
    """``"page: target (reason)"`` for every relative link in ``files`` that does not resolve."""
    broken = []
    for page in files:
        for target in links(page):
            path, _, anchor = target.partition("#")
            resolved = (page.parent / unquote(path)).resolve() if path else page
            name = f"{page.relative_to(ROOT) if page.is_relative_to(ROOT) else page}: {target}"
            if not resolved.exists():
                broken.append(f"{name} (no such file)")
            elif anchor and (resolved.suffix != ".md" or unquote(anchor) not in anchors(resolved)):
                broken.append(f"{name} (no such anchor)")
    return broken


def test_every_relative_link_and_anchor_resolves():
    files = pages()
    assert all(p.exists() for p in files)
    assert sum(len(links(p)) for p in files) >= 50, "the link scan found almost no links"
    broken = broken_links(files)
    assert not broken, "links that do not resolve:\n" + "\n".join(broken)


def test_the_readme_links_every_docs_page():
    readme_links = {(ROOT / unquote(t.partition("#")[0])).resolve() for t in links(ROOT / "README.md")}
    top_level_pages = {p.resolve() for p in (ROOT / "docs").glob("*.md")}
    assert not top_level_pages - readme_links, f"docs pages the README does not link: {top_level_pages - readme_links}"


def test_slugs_follow_github():
    assert slug("Set up and run") == "set-up-and-run"
    assert slug("Eq. 3.1: the theorem's command brackets") == "eq-31-the-theorems-command-brackets"
    assert slug("The posterior Cramér-Rao bound") == "the-posterior-cramér-rao-bound"
    assert slug("`train.py`'s options -- in *short*") == "trainpys-options----in-short"
    assert slug("Links [in](x.md) headings") == "links-in-headings"


def test_a_broken_link_and_a_broken_anchor_are_found(tmp_path):
    (tmp_path / "other.md").write_text('# A heading\n\n## Twice\n\n## Twice\n\n<a id="explicit"></a>\n')
    page = tmp_path / "page.md"
    page.write_text(
        "# Page\n\n"
        "[fine](other.md) [fine](other.md#a-heading) [fine](other.md#twice-1) [fine](other.md#explicit)\n"
        "[fine](#page) ![fine](other.md) [web](https://example.org/missing.md)\n"
        "`[in code](missing.md)`\n\n```\n[in a block](missing.md)\n```\n\n"
        "[bad file](missing.md) [bad anchor](other.md#nowhere) [bad local](#nowhere) [dup](other.md#twice-2)\n"
        "[ref]: missing_too.md\n"
    )
    broken = broken_links([page])
    assert [b.split(": ", 1)[1] for b in broken] == [
        "missing.md (no such file)", "other.md#nowhere (no such anchor)", "#nowhere (no such anchor)",
        "other.md#twice-2 (no such anchor)", "missing_too.md (no such file)"]
