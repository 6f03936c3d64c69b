"""A strict JSON reader that remembers the line of every value.

``json.loads`` turns ``1e400`` into infinity, reports no position once the document is parsed, and
takes the last of two equal keys. This reader follows RFC 8259 and additionally refuses numbers
that overflow float64, repeated keys and nesting deeper than :data:`MAX_DEPTH`; it records where
each value starts so a reader's later checks can name ``file:line``.
"""

from __future__ import annotations

import bisect
import json.decoder
import math
import re

from . import ParseError

__all__ = ["JSONDocument", "MAX_DEPTH"]

#: deeper nesting than any camera file has; refused before Python's recursion limit is reached
MAX_DEPTH = 32
_WS = re.compile(r"[ \t\n\r]*")
_NUMBER = re.compile(r"-?(?:0|[1-9][0-9]*)(\.[0-9]+)?([eE][-+]?[0-9]+)?")
_LITERALS = {"true": True, "false": False, "null": None}
_MAX_NUMBER_CHARS = 400


class JSONDocument:
    """``JSONDocument(path, text).root`` is the parsed value; :meth:`line` gives a value's line.

    Lines are kept for every container (``line(obj)``) and for every member of one
    (``line(obj, key_or_index)``).
    """

    def __init__(self, path, text: str):
        self.path, self.text = path, text
        self._newlines = [m.start() for m in re.finditer("\n", text)]
        self._where: dict = {}
        end, self.root = self._value(0, 0)
        end = _WS.match(text, end).end()
        if end != len(text):
            self._fail(end, "extra data after the JSON value")

    def line(self, obj, key=None) -> int | None:
        return self._where.get((id(obj), key))

    # -- parsing --------------------------------------------------------------------------------

    def _line_at(self, pos: int) -> int:
        return bisect.bisect_right(self._newlines, pos - 1) + 1

    def _fail(self, pos: int, message: str):
        raise ParseError(self.path, self._line_at(pos), f"not valid JSON: {message}")

    def _value(self, pos: int, depth: int):
        pos = _WS.match(self.text, pos).end()
        ch = self.text[pos:pos + 1]
        if ch == "{":
            return self._container(pos, depth, {}, "}")
        if ch == "[":
            return self._container(pos, depth, [], "]")
        if ch == '"':
            try:
                s, end = json.decoder.scanstring(self.text, pos + 1, True)
            except json.JSONDecodeError as exc:
                self._fail(exc.pos, exc.msg)
            return end, s
        m = _NUMBER.match(self.text, pos)
        if m and m.end() > pos:
            token = m.group()
            if len(token) > _MAX_NUMBER_CHARS:
                self._fail(pos, f"number of {len(token)} characters")
            if m.group(1) or m.group(2):
                value = float(token)
                if not math.isfinite(value):
                    self._fail(pos, f"{token[:40]} overflows float64 (not finite)")
            else:
                value = int(token)
                if abs(value) > 1e308:  # would overflow on any conversion to float
                    self._fail(pos, f"integer {token[:40]} overflows float64")
            return m.end(), value
        for word, value in _LITERALS.items():
            if self.text.startswith(word, pos):
                return pos + len(word), value
        self._fail(pos, "expecting a value" if ch else "file ends where a value was expected")

    def _container(self, pos: int, depth: int, out, close: str):
        if depth >= MAX_DEPTH:
            self._fail(pos, f"nested deeper than {MAX_DEPTH} levels")
        self._where[(id(out), None)] = self._line_at(pos)
        pos = _WS.match(self.text, pos + 1).end()
        if self.text.startswith(close, pos):
            return pos + 1, out
        while True:
            pos = _WS.match(self.text, pos).end()
            if isinstance(out, dict):
                if not self.text.startswith('"', pos):
                    self._fail(pos, "expecting a property name in double quotes")
                key_pos = pos
                pos, key = self._value(pos, depth + 1)
                if key in out:
                    self._fail(key_pos, f"key {key[:40]!r} repeats")
                pos = _WS.match(self.text, pos).end()
                if not self.text.startswith(":", pos):
                    self._fail(pos, "expecting ':' delimiter")
                pos = _WS.match(self.text, pos + 1).end()
                self._where[(id(out), key)] = self._line_at(pos)
                pos, out[key] = self._value(pos, depth + 1)
            else:
                self._where[(id(out), len(out))] = self._line_at(pos)
                pos, value = self._value(pos, depth + 1)
                out.append(value)
            pos = _WS.match(self.text, pos).end()
            ch = self.text[pos:pos + 1]
            if ch == close:
                return pos + 1, out
            if ch != ",":
                self._fail(pos, f"expecting ',' or {close!r}")
            pos += 1
