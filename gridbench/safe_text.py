"""Text from any input, made safe to show: on a terminal, in a stored reason, in a page.

A suite name, a planner's name or reason, a file name or a checkpoint's metadata may hold control
characters (ESC sequences that clear the screen or set the window title, a carriage return that
overwrites the line) or Unicode bidi controls (U+202E turns the rest of a line around, so that a
hash or a count printed after a name reads reversed). ``printable`` replaces each of them with a
visible escape (``\\x1b``, ``\\u202e``, ``\\n``); every other character, letters of right-to-left
scripts included, stays as it is. HTML pages also isolate such text in ``<bdi>``
(``gridbench.leaderboard.html``).

``excerpt`` is what an error message may quote of a file that failed to parse: a short, printable
piece of the bad line, never more.
"""

from __future__ import annotations

import re

#: Unicode's bidi embedding, override and isolate controls and the directional marks.
BIDI_CONTROLS = "\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"
#: C0 and C1 controls (tab and newline included), DEL, line and paragraph separators, the bidi
#: controls, and lone surrogates (undecodable bytes of a file name).
_UNSAFE = re.compile(f"[\\x00-\\x1f\\x7f-\\x9f\u2028\u2029{BIDI_CONTROLS}\ud800-\udfff]")
_SHORT = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}

#: Characters of a file that an error message quotes at most.
EXCERPT_CHARS = 24


def _escape(match: re.Match[str]) -> str:
    char = match.group()
    if char in _SHORT:
        return _SHORT[char]
    code = ord(char)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"


def printable(text: object, limit: int | None = None) -> str:
    """``text`` with every control, bidi control or lone surrogate replaced by a visible
    escape; cut to ``limit`` characters (ending in ``...``) where given."""
    shown = _UNSAFE.sub(_escape, str(text))
    if limit is not None and len(shown) > limit:
        shown = shown[: max(0, limit - 3)] + "..."
    return shown


def excerpt(text: str, limit: int = EXCERPT_CHARS) -> str:
    """A short, printable, quoted piece of ``text`` (a line of a file) for an error message:
    at most ``limit`` characters of it, then ``...`` if there was more, as Python's ``repr``
    shows it (every character ``str.isprintable`` refuses, controls and bidi controls
    included, escaped)."""
    return repr(text[:limit] + ("..." if len(text) > limit else ""))


def show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A ``warnings.showwarning`` that prints each line of the warning through
    :func:`printable`: libraries' warnings (torch's coloured ones, text from inputs) reach the
    terminal escaped. Installed by the CLI and by every worker process."""
    import sys
    import warnings

    text = warnings.formatwarning(message, category, filename, lineno, line)
    try:
        out = file or sys.stderr
        out.write("\n".join(printable(part, 1000) for part in text.rstrip("\n").split("\n")))
        out.write("\n")
    except (OSError, ValueError, AttributeError):
        pass  # stderr gone: a warning is not worth a traceback


def install_warning_filter() -> None:
    """Make :func:`show_warning` this process's ``warnings.showwarning``."""
    import warnings

    warnings.showwarning = show_warning
