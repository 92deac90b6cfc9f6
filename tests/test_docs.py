"""The documentation's links: every relative link and image resolves to a file in the tree.

README.md and CONTRIBUTING.md link from the repository's root, the pages of docs/ from docs/
(as GitHub shows them; ``make docs`` checks the site's own links with ``mkdocs build --strict``).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *sorted((ROOT / "docs").glob("*.md"))]
README_MAX_LINES = 260

# [text](target) and ![alt](target "title"); the target ends at whitespace or ")"
_LINK = re.compile(r"!?\[[^\]]*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_FENCE = re.compile(r"^\s*(```|~~~)")


def relative_links(path: Path) -> list[tuple[int, str]]:
    """(line number, target) of every relative link or image of a markdown file, code left out.

    Parameters
    ----------
    path : Path
        The markdown file.

    Returns
    -------
    list of (int, str)
        The 1-based line and the link's target without its ``#anchor``; external links
        (``https:``, ``mailto:``) and in-page anchors are left out.
    """
    links, in_code = [], False
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if _FENCE.match(line):
            in_code = not in_code
            continue
        if in_code:
            continue
        line = re.sub(r"`[^`]*`", "", line)  # inline code is not a link
        for target in _LINK.findall(line):
            if re.match(r"^[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith("#"):
                continue
            target = target.split("#", 1)[0]
            if target:
                links.append((number, target))
    return links


def test_the_link_finder_sees_links_and_images_but_not_code(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        '[a](x.md) and ![b](img/y.png "title") [c](https://e.invalid) [d](#here)\n'
        "`[e](not_a_link.md)`\n```\n[f](in_code.md)\n```\n[g](z.md#anchor)\n"
    )
    assert relative_links(page) == [(1, "x.md"), (1, "img/y.png"), (6, "z.md")]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_and_image_resolves_to_a_file(path):
    missing = [
        f"{path.relative_to(ROOT)}:{number}: {target}"
        for number, target in relative_links(path)
        if not (path.parent / target).exists()
    ]
    assert not missing, "links to nothing:\n" + "\n".join(missing)


def test_the_readme_is_a_front_door_not_a_notebook():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").count("\n")
    assert lines <= README_MAX_LINES, f"README.md has {lines} lines: at most {README_MAX_LINES}"
