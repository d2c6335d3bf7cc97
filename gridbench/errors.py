"""The one error type users see, and the one "did you mean".

A ``GridbenchError`` is a problem with something the user handed us (a suite, a map, a name, an
argument): the CLI prints its one-line message and exits with code 2, without a traceback.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class GridbenchError(Exception):
    """A problem with something the user handed us; the message is one line and names the file,
    field or value at fault."""


def close_matches(word: str, known: Iterable[str], n: int = 3, quote: bool = False) -> str:
    """``"; did you mean a, b?"`` for the names in ``known`` close to ``word``, else ``""``
    (names as ``'a'`` with ``quote``)."""
    close = difflib.get_close_matches(word, list(known), n=n, cutoff=0.5)
    if quote:
        close = [repr(c) for c in close]
    return f"; did you mean {', '.join(close)}?" if close else ""


def message_line(exc: BaseException) -> str:
    """The first line of ``exc``'s message ("" where it has none); ``(message unprintable:
    Type)`` where turning it into text raises (a ``__str__`` of plugin or planner code)."""
    try:
        text = str(exc)
    except Exception as again:
        try:
            text = f"(message unprintable: {type(again).__name__})"
        except Exception:
            text = "(message unprintable)"
    return text.splitlines()[0] if text else ""
