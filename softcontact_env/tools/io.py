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
from collections.abc import Iterable, Iterator
from pathlib import Path

__all__ = [
    "hold_folder",
    "atomic_output",
    "write_text_atomic",
    "shell_join",
    "code_span",
    "folder_problem",
    "file_problem",
    "MAX_INPUT_BYTES",
    "MAX_NESTING",
    "read_bounded",
    "nesting_depth",
    "load_json_bounded",
]

#: the largest file the tools read as a setting (a scenario or benchmark YAML, a run
#: folder's config.yaml or train.json), in bytes: more is refused, never read to the end
MAX_INPUT_BYTES = 16 * 1024 * 1024

#: the deepest nesting of lists and mappings a settings file may hold
MAX_NESTING = 64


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


def read_bounded(
    path: str | os.PathLike, field_name: str = "file", max_bytes: int = MAX_INPUT_BYTES
) -> bytes:
    """The bytes of the file ``path``, at most ``max_bytes`` of them: a larger file (or a
    device such as ``/dev/zero`` that never ends) is a ``ValueError`` naming ``field_name``
    and the limit, after reading ``max_bytes + 1`` bytes, never more.

    Parameters
    ----------
    path : str or PathLike
        The file.
    field_name : str
        The option or field that named it, for the message.
    max_bytes : int
        The limit, in bytes.

    Raises
    ------
    ValueError
        The file is larger than ``max_bytes``.
    OSError
        It cannot be opened or read.
    """
    with open(path, "rb") as f:
        data = f.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise ValueError(
            f"{field_name}={str(path)!r}: larger than {max_bytes} bytes (the limit for a "
            "settings file)"
        )
    return data


def nesting_depth(obj, limit: int = MAX_NESTING) -> int:
    """How deeply lists, tuples and mappings nest in ``obj`` (a scalar: 0, ``[1]``: 1),
    counted without recursion and up to ``limit + 1`` (a deeper object stops the count)."""
    depth, stack = 0, [(obj, 0)]
    while stack:
        item, d = stack.pop()
        children: Iterable
        if isinstance(item, dict):
            children = item.values()
        elif isinstance(item, (list, tuple)):
            children = item
        else:
            continue
        depth = max(depth, d + 1)
        if depth > limit:
            return depth
        stack.extend((c, d + 1) for c in children)
    return depth


def load_json_bounded(text: str | bytes, source: str, max_depth: int = MAX_NESTING):
    """``json.loads(text)``, with nesting deeper than ``max_depth`` a ``ValueError`` naming
    ``source`` (never a ``RecursionError``); invalid JSON raises ``json.JSONDecodeError``
    (a ``ValueError``) as ``json.loads`` does."""
    import json

    try:
        obj = json.loads(text)
    except RecursionError:
        obj = None
        deep = True
    else:
        deep = nesting_depth(obj, max_depth) > max_depth
    if deep:
        raise ValueError(f"{source}: nested deeper than {max_depth} levels")
    return obj


def folder_problem(folder: str | os.PathLike) -> str | None:
    """Why files cannot be created in ``folder`` (made, with its parents, if missing), or
    None if they can: a preflight check before a run's work, so a bad output is found before
    any of it is done.

    Parameters
    ----------
    folder : str or PathLike
        The output folder.

    Returns
    -------
    str or None
        ``"<folder>: not writable (<reason>)"``, or None.
    """
    import tempfile

    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".softcontact-write-test-"):
            pass
    except OSError as exc:
        return f"{folder}: not writable ({exc.strerror or exc})"
    return None


def file_problem(path: str | os.PathLike) -> str | None:
    """Why the file ``path`` cannot be written (a folder in its place, an existing file that
    is read-only, a parent folder that cannot be made or written), or None if it can.

    Parameters
    ----------
    path : str or PathLike
        The output file.

    Returns
    -------
    str or None
        One line naming ``path``, or None.
    """
    path = Path(path)
    if path.is_dir():
        return f"{path}: is a folder, not a file"
    if path.exists() and not os.access(path, os.W_OK):
        return f"{path}: not writable (an existing read-only file)"
    return folder_problem(path.parent)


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


def hold_folder(folder: str | os.PathLike, tool: str, command: str = ""):
    """An exclusive lock on the output folder ``folder`` for one run of ``tool`` (a
    ``filelock.FileLock`` on ``folder/.lock``, held until :meth:`release` or the process
    ends; the holder's pid, start time and command in ``folder/.lock.owner``). A folder
    another run holds raises ``ValueError`` naming that run. Creates the folder."""
    import datetime
    import getpass

    import filelock

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lock = filelock.FileLock(str(folder / ".lock"), timeout=0)
    owner = folder / ".lock.owner"
    try:
        lock.acquire()
    except filelock.Timeout:
        try:
            holder = owner.read_text(encoding="utf-8").strip() or "unknown"
        except OSError:
            holder = "unknown"
        raise ValueError(
            f"--out={str(folder)!r}: another run writes into it ({holder}); wait for it to "
            "finish or choose another --out"
        ) from None
    started = datetime.datetime.now().isoformat(timespec="seconds")
    try:
        user = getpass.getuser()
    except (KeyError, OSError):  # pragma: no cover - no user name in some containers
        user = "?"
    write_text_atomic(owner, f"{tool}, pid {os.getpid()} of {user}, since {started}: {command}")
    return lock


def write_marked_block(path: str | os.PathLike, begin: str, end: str, block: str) -> None:
    """Replace the text between the markers ``begin`` and ``end`` in the file ``path`` with
    ``block`` (one newline after ``begin`` and before ``end``), atomically; ``ValueError``
    naming the file when a marker is missing. The generated sections of README.md and
    docs/paper.md."""
    path = Path(path)
    text = path.read_text()
    if begin not in text or end not in text:
        raise ValueError(f"{path}: has no {begin} ... {end} block")
    head, rest = text.split(begin, 1)
    _, tail = rest.split(end, 1)
    write_text_atomic(path, f"{head}{begin}\n{block}\n{end}{tail}")
