"""Text from any input, made safe to show: on a terminal, in a stored reason, in a page.

A suite name, a planner's name or reason, a file name or a checkpoint's metadata may hold control
characters (ESC sequences that clear the screen or set the window title, a carriage return that
overwrites the line) or Unicode bidi controls (U+202E turns the rest of a line around, so that a
hash or a count printed after a name reads reversed), and invisible format characters (a
zero-width space after ``astar`` makes a second "astar"). ``printable`` replaces each of them with
a visible escape (``\\x1b``, ``\\u202e``, ``\\u200b``, ``\\n``); every other character, letters of
right-to-left scripts included, stays as it is. HTML pages also isolate such text in ``<bdi>``
(``gridbench.leaderboard.html``).

``name_problem`` says why a name (a planner's) could be taken for another: it holds invisible
characters (variation selectors and Braille blanks too, which ``printable`` leaves in text),
compatibility look-alikes (fullwidth or mathematical letters) or letters of scripts
that do not belong together (Latin ``astar`` with a Cyrillic ``а``); ``reveal`` shows such a
name with every character outside printable ASCII escaped (``\\u0430star``), so that it can
never read as another. The registry refuses such planner names (``gridbench.registry``).

``excerpt`` is what an error message may quote of a file that failed to parse: a short, printable
piece of the bad line, never more.
"""

from __future__ import annotations

import re
import unicodedata
from typing import TextIO

#: Unicode's bidi embedding, override and isolate controls and the directional marks.
BIDI_CONTROLS = "\u061c\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2066\u2067\u2068\u2069"
#: Unicode's format characters (category Cf, Unicode 15: zero-width space and joiners, word
#: joiner, byte-order mark, soft hyphen, invisible operators, tag characters, ...; the bidi
#: controls are among them) and the characters that show as nothing (combining grapheme joiner,
#: Hangul fillers, Khmer inherent vowels).
INVISIBLE = (
    "\u00ad\u0600-\u0605\u061c\u06dd\u070f\u0890\u0891\u08e2\u180e\u200b-\u200f\u202a-\u202e"
    "\u2060-\u2064\u2066-\u206f\ufeff\ufff9-\ufffb\U000110bd\U000110cd\U00013430-\U0001343f"
    "\U0001bca0-\U0001bca3\U0001d173-\U0001d17a\U000e0001\U000e0020-\U000e007f"
    "\u034f\u115f\u1160\u3164\uffa0\u17b4\u17b5"
)
#: Characters that show as nothing, or as a blank, beside a letter, and are refused in names
#: (:func:`name_problem`) though :func:`printable` leaves them in text (an emoji's variation
#: selector is no threat there): variation selectors (U+FE00-FE0F, U+E0100-E01EF), Mongolian
#: free variation selectors, the rest of Unicode's default-ignorable code points (U+E0000-E0FFF,
#: U+FFF0-FFF8) and the Braille pattern blank (U+2800).
NAME_INVISIBLE = "\u180b-\u180f\u2800\ufe00-\ufe0f\ufff0-\ufff8\U000e0000-\U000e0fff"
_NAME_HIDDEN = re.compile(f"[{NAME_INVISIBLE}]")
#: C0 and C1 controls (tab and newline included), DEL, line and paragraph separators, the bidi
#: controls and other invisible characters, and lone surrogates (undecodable bytes of a file
#: name).
_UNSAFE = re.compile(f"[\\x00-\\x1f\\x7f-\\x9f\u2028\u2029{BIDI_CONTROLS}{INVISIBLE}\ud800-\udfff]")
#: Scripts that a name may mix with Latin and with each other (Unicode's "highly restrictive"
#: profile, UTS #39: Japanese, Chinese and Korean writing with Latin).
_CJK = frozenset({"LATIN", "CJK", "HIRAGANA", "KATAKANA", "HANGUL", "BOPOMOFO"})
_NOT_ASCII = re.compile(r"[^\x20-\x7e]")
_SHORT = {"\n": "\\n", "\r": "\\r", "\t": "\\t"}

#: Characters of a file that an error message quotes at most.
EXCERPT_CHARS = 24


def _escape(match: re.Match[str]) -> str:
    char = match.group()
    if char in _SHORT:
        return _SHORT[char]
    code = ord(char)
    if code < 0x100:
        return f"\\x{code:02x}"
    return f"\\u{code:04x}" if code < 0x10000 else f"\\U{code:08x}"


def printable_lines(text: str) -> str:
    """``text`` through :func:`printable` line by line: its newlines kept (output relayed from
    code that prints), every other control character escaped."""
    return "\n".join(printable(line) for line in text.split("\n"))


def printable(text: object, limit: int | None = None) -> str:
    """``text`` with every control, bidi control or lone surrogate replaced by a visible
    escape; cut to ``limit`` characters (ending in ``...``) where given."""
    shown = _UNSAFE.sub(_escape, str(text))
    if limit is not None and len(shown) > limit:
        shown = shown[: max(0, limit - 3)] + "..."
    return shown


def _script(char: str) -> str | None:
    """The script of a letter, as the first word of its Unicode name (``LATIN``, ``CYRILLIC``,
    ``GREEK``, ``CJK``); None for digits, marks, punctuation and symbols (common to all)."""
    if not unicodedata.category(char).startswith("L"):
        return None
    return unicodedata.name(char, "UNKNOWN").split()[0]


def name_problem(name: str) -> str | None:
    """Why ``name`` could be mistaken for another name, or None: ``"name holds invisible
    characters (U+200B)"`` (controls, format characters, spaces other than the ASCII one,
    variation selectors and other characters that show as nothing (:data:`NAME_INVISIBLE`),
    unassigned or private-use code points), ``"name holds look-alike characters (U+FF41)"``
    (characters that Unicode's NFKC folds into others: fullwidth, mathematical, ligatures),
    ``"name mixes scripts (Cyrillic, Latin)"`` (letters of more than one script, except Latin
    with Han, Kana, Hangul and Bopomofo)."""
    hidden = sorted(
        {
            f"U+{ord(c):04X}"
            for c in name
            if _UNSAFE.match(c)
            or _NAME_HIDDEN.match(c)
            or (unicodedata.category(c) in ("Zs", "Zl", "Zp", "Co", "Cn", "Cs") and c != " ")
        }
    )
    if hidden:
        return f"name holds invisible characters ({', '.join(hidden[:5])})"
    folded = sorted({f"U+{ord(c):04X}" for c in name if unicodedata.normalize("NFKC", c) != c})
    if folded:
        return f"name holds look-alike characters ({', '.join(folded[:5])})"
    scripts = {s for s in map(_script, name) if s is not None}
    if len(scripts) > 1 and not scripts <= _CJK:
        return f"name mixes scripts ({', '.join(sorted(s.title() for s in scripts))})"
    return None


def reveal(name: str) -> str:
    """``name`` with every character outside printable ASCII as a visible escape
    (``\\u0430star``, ``astar\\u200b``): how a name that :func:`name_problem` refuses is shown."""
    return _NOT_ASCII.sub(_escape, name)


def excerpt(text: str, limit: int = EXCERPT_CHARS) -> str:
    """A short, printable, quoted piece of ``text`` (a line of a file) for an error message:
    at most ``limit`` characters of it, then ``...`` if there was more, as Python's ``repr``
    shows it (every character ``str.isprintable`` refuses, controls and bidi controls
    included, escaped)."""
    return repr(text[:limit] + ("..." if len(text) > limit else ""))


def show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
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
