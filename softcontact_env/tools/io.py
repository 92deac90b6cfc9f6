"""Atomic file output: a reader never sees a half-written file, an interrupted writer leaves
the previous version in place.

Everything is written to a temporary file in the destination's folder (same file system),
then renamed over the destination with :func:`os.replace`, which is atomic on POSIX and
Windows.
"""

from __future__ import annotations

import contextlib
import os
import shlex
from collections.abc import Iterator
from pathlib import Path

__all__ = ["atomic_output", "write_text_atomic", "shell_join", "code_span"]


@contextlib.contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """A temporary path to write ``path``'s new content to; renamed over ``path`` when the
    block ends without an exception, removed otherwise. Creates the parent folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # keep the suffix: writers such as matplotlib pick the format from it
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` to ``path`` atomically (see the module docstring)."""
    with atomic_output(path) as tmp:
        tmp.write_text(text)


def shell_join(args: list[str]) -> str:
    """A command line that a POSIX shell reads back as exactly ``args``, on one line.

    Each argument is quoted by :func:`shlex.quote` (an empty one is ``''``), except one
    holding a control character (a newline, a tab), which is written in ``$'...'`` form with
    escapes: the line never breaks, and a recorded command pasted into a shell runs what
    was typed, nothing more (a backtick or ``;`` inside an argument stays quoted)."""
    out = []
    for a in args:
        if any(ord(c) < 32 or ord(c) == 127 for c in a):
            body = "".join(
                {"\\": "\\\\", "'": "\\'", "\n": "\\n", "\t": "\\t", "\r": "\\r"}.get(c)
                or (f"\\x{ord(c):02x}" if ord(c) < 32 or ord(c) == 127 else c)
                for c in a
            )
            out.append(f"$'{body}'")
        else:
            out.append(shlex.quote(a))
    return " ".join(out)


def code_span(text: str) -> str:
    """``text`` as a Markdown inline code span that no backtick inside it can end early (the
    fence is one backtick longer than the longest run inside, CommonMark 6.1); line breaks
    become spaces."""
    text = " ".join(text.splitlines())
    longest = run = 0
    for c in text:
        run = run + 1 if c == "`" else 0
        longest = max(longest, run)
    fence = "`" * (longest + 1)
    pad = " " if text.startswith("`") or text.endswith("`") else ""
    return f"{fence}{pad}{text}{pad}{fence}"
