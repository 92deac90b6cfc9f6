"""mkdocs hook: pages whose text is a file at the repository's root.

README.md, LEADERBOARD.md, CHANGELOG.md and CONTRIBUTING.md live at the root (GitHub and
``softcontact-bench`` write and show them there); the site renders each as a page. Their links
are written from the root (``docs/physics.md``, ``docs/leaderboard/score.png``,
``LEADERBOARD.md``): this hook rewrites them to the site's pages before mkdocs validates them,
so ``mkdocs build --strict`` still fails on a link that resolves nowhere.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path

# site page (under docs/) -> the root file it renders
ROOT_PAGES = {
    "index.md": "README.md",
    "leaderboard-table.md": "LEADERBOARD.md",
    "changelog.md": "CHANGELOG.md",
    "contributing.md": "CONTRIBUTING.md",
}
_PAGE_OF = {root: page for page, root in ROOT_PAGES.items()}
# the target of a markdown link or image: ](target) or ](target "title")
_LINK = re.compile(r"\]\(([^)\s]+)((?:\s+\"[^\"]*\")?)\)")


def _relink(target: str) -> str:
    if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith(("#", "/")):
        return target
    path, sep, anchor = target.partition("#")
    if path.startswith("docs/"):
        path = path[len("docs/") :]
    elif path in _PAGE_OF:
        path = _PAGE_OF[path]
    return path + sep + anchor


# Docstrings griffe misreads, known and reported: (file:line, words it takes for parameters).
# Rollout's docstring has a paragraph after its Parameters section without a header, so the
# numpy parser reads "After" and "still" as parameters. Remove the entry once the docstring
# has a "Notes" header; every other docstring warning still fails the strict build.
KNOWN_DOCSTRING_WARNINGS = {("softcontact_env/rollout.py:109", ("'After'", "'still'"))}


class _KnownDocstringWarnings(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        return not any(
            where in message and any(word in message for word in words)
            for where, words in KNOWN_DOCSTRING_WARNINGS
        )


def on_startup(command, dirty):
    # griffe logs through mkdocstrings' logger of that name (griffe.patch_loggers)
    for name in ("griffe", "mkdocs.plugins.griffe"):
        logging.getLogger(name).addFilter(_KnownDocstringWarnings())


def on_page_markdown(markdown, page, config, files):
    root_file = ROOT_PAGES.get(page.file.src_uri)
    if root_file is None:
        return markdown
    text = (Path(config.config_file_path).parent / root_file).read_text(encoding="utf-8")
    return _LINK.sub(lambda m: f"]({_relink(m.group(1))}{m.group(2)})", text)
