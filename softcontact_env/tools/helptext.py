"""Command-line help from a module docstring: the whole text, never a first line cut
mid-sentence, for ``argparse.RawDescriptionHelpFormatter`` (which keeps its line breaks)."""

from __future__ import annotations

import argparse
import inspect
import re

__all__ = ["help_text", "parser_for"]

# :mod:`x`, :class:`~a.b.C`, :func:`f` -> x, C, f
_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")


def help_text(doc: str | None) -> str:
    """``doc`` (a module docstring) as plain text for a terminal.

    Parameters
    ----------
    doc : str or None
        The docstring, reStructuredText as the API pages render it.

    Returns
    -------
    str
        The text dedented, Sphinx roles reduced to their target's last name
        (``:class:`~agents.vec_env.BatchedVecEnv``` -> ``BatchedVecEnv``), double backquotes
        to single and ``.. code-block::`` lines dropped; "" for no docstring.
    """
    if not doc:
        return ""
    text = inspect.cleandoc(doc)
    text = _ROLE.sub(
        lambda m: m.group(1).rsplit(".", 1)[-1] if "~" in m.group(0) else m.group(1), text
    )
    text = text.replace("``", "`")
    lines = [line for line in text.splitlines() if not line.strip().startswith(".. code-block::")]
    return re.sub(r"\n{3,}", "\n\n", "\n".join(lines)).strip()


def parser_for(prog: str, doc: str | None, **kwargs) -> argparse.ArgumentParser:
    """An ``ArgumentParser`` whose description is :func:`help_text` of ``doc``, its line
    breaks kept (``RawDescriptionHelpFormatter``); ``kwargs`` go to the parser."""
    return argparse.ArgumentParser(
        prog=prog,
        description=help_text(doc),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        **kwargs,
    )
