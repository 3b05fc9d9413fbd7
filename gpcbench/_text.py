r"""Text taken from files or users, made safe to show: one line, no control or escape sequences.

A name, a gate label or an error message can hold anything a file held: newlines that would forge
a row of a Markdown table, ANSI escape sequences that would rewrite the terminal, bidi overrides.
:func:`printable` shows every non-printable character as its Python escape (``\x1b``, ``\n``);
:func:`markdown_cell` also escapes what would end or format a Markdown table cell.

Examples
--------
>>> printable("ok\x1b[2J\nPASS")
'ok\\x1b[2J\\nPASS'
>>> markdown_cell("a | b\n| PASS |")
'a \\| b\\n\\| PASS \\|'
"""

from __future__ import annotations

import re

__all__ = ["markdown_cell", "printable"]

_MARKDOWN_SPECIAL = "\\|`"
#: ``<`` that would open an HTML tag, comment or declaration.
_HTML_OPEN = re.compile(r"<(?=[A-Za-z/!?])")


def printable(text: object) -> str:
    """Return ``str(text)`` with every non-printable character (except space) shown as its escape."""
    s = str(text)
    if s.isprintable():
        return s
    return "".join(ch if ch.isprintable() else repr(ch)[1:-1] for ch in s)


def markdown_cell(text: object, code: bool = False) -> str:
    """Return :func:`printable` text that stays inside one Markdown table cell.

    Backslash, pipe and backtick are backslash-escaped and a ``<`` that would open an HTML tag
    becomes ``&lt;``, so the text can neither end its cell nor inject markup; with ``code`` the text
    becomes a code span (backticks in it become ``'``, ``|`` is escaped as GitHub tables require
    even inside code spans).
    """
    if code:
        return "`" + printable(str(text)).replace("`", "'").replace("|", "\\|") + "`"
    escaped = "".join("\\" + ch if ch in _MARKDOWN_SPECIAL else ch for ch in str(text))
    return printable(_HTML_OPEN.sub("&lt;", escaped))
