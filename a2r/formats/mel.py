"""MEL statements of a Maya ASCII file: split at ``;`` outside strings, with the line each starts on.

A ``.ma`` file is a MEL script of a few commands (``createNode``, ``setAttr``, ``connectAttr``...).
Statements span lines, strings are double-quoted with backslash escapes and may hold ``;`` or
``//``, and ``//`` starts a comment elsewhere. Splitting runs on compiled regexes (possessive, so
a bad file cannot make them backtrack), and only the statements a reader asks for are tokenized.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from a2r.formats.errors import ParseError

_STRING = r'"[^"\\\n]*+(?:\\.[^"\\\n]*+)*+"'  # one line, backslash escapes
# Whitespace and comments between statements.
_SKIP = re.compile(r"(?:\s++|//[^\n]*+)*+")
# A statement body: plain text, complete strings, comments, single slashes.
_BODY = re.compile(rf'(?:[^";/]++|{_STRING}|//[^\n]*+|/)*+')
# Inside a body: a string (kept with its quotes), a comment (dropped) or a word.
_TOKEN = re.compile(rf'{_STRING}|//[^\n]*+|(?:[^\s"/]|/(?!/))++')
_COMMAND = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_ESCAPE = re.compile(r"\\(.)")
_UNESCAPE = {"n": "\n", "t": "\t", "r": "\r"}
_BOOL = {"yes": True, "on": True, "true": True, "1": True, "no": False, "off": False, "false": False, "0": False}


@dataclass(frozen=True, slots=True)
class Statement:
    """One MEL statement: its command word, its text without the ``;``, and where it starts."""

    command: str
    body: str
    line: int
    path: Path

    def tokens(self) -> list[str]:
        """Words and strings after the command; strings keep their quotes (see ``is_string``)."""
        return [t for t in _TOKEN.findall(self.body) if not t.startswith("//")][1:]

    def error(self, message: str) -> ParseError:
        """A ParseError at this statement's first line."""
        return ParseError(self.path, self.line, message)

    def integer(self, token: str, what: str) -> int:
        """An integer literal; ParseError naming ``what`` otherwise."""
        try:
            return int(token)
        except ValueError:
            raise self.error(f"bad {what} {token!r}: expected an integer") from None

    def floats(self, tokens: list[str], what: str) -> list[float]:
        """Finite number literals; ParseError naming the first bad one otherwise."""
        try:
            numbers = [float(t) for t in tokens]
        except ValueError:
            bad = next(t for t in tokens if not _is_float(t))
            raise self.error(f"bad number {bad!r} in {what}: expected a decimal number") from None
        if not all(map(math.isfinite, numbers)):
            bad = next(t for t, x in zip(tokens, numbers) if not math.isfinite(x))
            raise self.error(f"non-finite number {bad!r} in {what}: expected a finite value")
        return numbers

    def boolean(self, token: str) -> bool:
        """``yes``/``no`` (also on/off, true/false, 1/0)."""
        value = _BOOL.get(token.lower())
        if value is None:
            raise self.error(f"bad boolean {token!r}: expected yes or no")
        return value


def _is_float(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def is_string(token: str) -> bool:
    """Whether a token is a quoted string (words never start with a quote)."""
    return token.startswith('"')


def unquote(token: str) -> str:
    """The text of a string token, escapes resolved; a word is returned as it is."""
    if not token.startswith('"'):
        return token
    return _ESCAPE.sub(lambda m: _UNESCAPE.get(m.group(1), m.group(1)), token[1:-1])


def quote(text: str) -> str:
    """A MEL string literal for ``text``."""
    escaped = text.replace("\\", "\\\\").replace('"', '\\"')
    return '"' + escaped.replace("\n", "\\n").replace("\t", "\\t").replace("\r", "\\r") + '"'


def statements(text: str, path: str | Path) -> Iterator[Statement]:
    """The statements of a MEL text, in order; ParseError on an unterminated string or statement."""
    path = Path(path)
    pos, line, counted, end = 0, 1, 0, len(text)
    while True:
        pos = _SKIP.match(text, pos).end()
        if pos >= end:
            return
        line += text.count("\n", counted, pos)
        counted = pos
        stop = _BODY.match(text, pos).end()
        if stop < end and text[stop] == '"':
            where = line + text.count("\n", pos, stop)
            raise ParseError(path, where, "unterminated string: expected a closing '\"' on the same line")
        if stop >= end:
            raise ParseError(path, line, "statement does not end: expected ';'")
        body = text[pos:stop]
        command = _COMMAND.match(body)
        yield Statement(command.group(0) if command else "", body, line, path)
        pos = stop + 1
