"""A light scan of TOML text: key path -> 1-based line, for error messages.

tomllib gives values but no positions, so this scanner walks the text once, tracking table
headers, array-of-tables indices, dotted keys, inline tables and (multi-line) arrays, and
records where each key and each array element starts. Paths look like
``inputs.zncc.terms.low.sigma`` and ``rules.table[0].cells[2][3]``. The text is assumed to
be valid TOML (tomllib has already parsed it, and ``fuzzytune._files`` has bounded its
nesting); on anything unexpected the scanner stops and returns what it found, so it can never
make loading fail.

The scan is linear in the text: whitespace, comments, strings, keys and scalar values are
skipped with compiled regular expressions (never a Python loop per character), and line
numbers are counted lazily, only up to the places that are recorded (``str.count`` on the
stretch since the last recorded place). A 50 MB rule file is scanned in about a second.
"""

from __future__ import annotations

import re

__all__ = ["scan_lines"]

_WS_NL = re.compile(r"(?:[ \t\r\n]+|#[^\n]*)*")
_WS = re.compile(r"(?:[ \t\r]+|#[^\n]*)*")
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
_BASIC = re.compile(r'"((?:[^"\\\n]|\\.)*)"')
_LITERAL = re.compile(r"'([^'\n]*)'")
_SCALAR = re.compile(r"[^,\]}\n#]*")
# One array element that holds no nested array/table (a one-line string or a scalar), the
# whitespace/comments after it and its comma: the fast path of long arrays.
_SIMPLE_ELEMENT = re.compile(
    r'(?:"(?!"")(?:[^"\\\n]|\\.)*"|\'(?!\'\')[^\'\n]*\'|[^,\[\]{}\n#"\'\s][^,\]}\n#]*)'
    r"(?:[ \t\r\n]+|#[^\n]*)*(,?)"
)


class _Stop(Exception):
    """Internal: the scanner met something it does not understand."""


class _Scanner:
    def __init__(self, text: str) -> None:
        self.s = text
        self.n = len(text)
        self.i = 0
        self._line = 1
        self._line_pos = 0
        self.found: dict[str, int] = {}
        self.aot_index: dict[tuple[str, ...], int] = {}

    # -- low level -------------------------------------------------------------------------
    def peek(self, k: int = 0) -> str:
        j = self.i + k
        return self.s[j] if j < self.n else ""

    def line(self) -> int:
        """1-based line of position ``i`` (counted on from the last call: linear overall)."""
        if self.i > self._line_pos:
            self._line += self.s.count("\n", self._line_pos, self.i)
            self._line_pos = self.i
        return self._line

    def skip_ws(self, newlines: bool) -> None:
        m = (_WS_NL if newlines else _WS).match(self.s, self.i)
        if m is not None:
            self.i = m.end()

    def record(self, path: str) -> None:
        if path not in self.found:
            self.found[path] = self.line()

    # -- keys and strings ------------------------------------------------------------------
    def string(self) -> str:
        quote = self.peek()
        if self.s.startswith(quote * 3, self.i):
            start = self.i + 3
            end = self.s.find(quote * 3, start)
            if end < 0:
                raise _Stop
            # A multi-line string may end with up to two extra quotes.
            while end + 3 < self.n and self.s[end + 3] == quote:
                end += 1
            self.i = end + 3
            return self.s[start:end]
        m = (_BASIC if quote == '"' else _LITERAL).match(self.s, self.i)
        if m is None:
            raise _Stop
        self.i = m.end()
        return m.group(1)

    def key(self) -> list[str]:
        parts = []
        while True:
            self.skip_ws(newlines=False)
            ch = self.peek()
            if ch in ('"', "'") and ch:
                parts.append(self.string())
            else:
                m = _BARE_KEY.match(self.s, self.i)
                if m is None:
                    raise _Stop
                parts.append(m.group())
                self.i = m.end()
            self.skip_ws(newlines=False)
            if self.peek() == ".":
                self.i += 1
                continue
            return parts

    # -- values ----------------------------------------------------------------------------
    def value(self, path: str) -> None:
        ch = self.peek()
        if ch in ('"', "'") and ch:
            self.string()
        elif ch == "[":
            self.array(path)
        elif ch == "{":
            self.inline_table(path)
        else:
            m = _SCALAR.match(self.s, self.i)
            if m is not None:
                self.i = m.end()

    def array(self, path: str) -> None:
        self.i += 1  # [
        index = 0
        text = self.s
        while True:
            self.skip_ws(newlines=True)
            ch = self.peek()
            if ch == "]":
                self.i += 1
                return
            if ch == "":
                raise _Stop
            element = f"{path}[{index}]"
            self.record(element)
            simple = _SIMPLE_ELEMENT.match(text, self.i)
            if simple is not None:
                self.i = simple.end()
                index += 1
                if not simple.group(1) and self.peek() != "]":
                    raise _Stop  # no comma and no end: not TOML we understand
                continue
            before = self.i
            self.value(element)
            index += 1
            self.skip_ws(newlines=True)
            if self.peek() == ",":
                self.i += 1
            elif self.i == before:
                raise _Stop  # no progress: not TOML we understand

    def inline_table(self, path: str) -> None:
        self.i += 1  # {
        while True:
            self.skip_ws(newlines=True)
            ch = self.peek()
            if ch == "}":
                self.i += 1
                return
            if ch == "":
                raise _Stop
            parts = self.key()
            sub = ".".join([path, *parts]) if path else ".".join(parts)
            for k in range(1, len(parts) + 1):
                self.record(".".join([path, *parts[:k]]) if path else ".".join(parts[:k]))
            if self.peek() != "=":
                raise _Stop
            self.i += 1
            self.skip_ws(newlines=False)
            self.value(sub)
            self.skip_ws(newlines=True)
            if self.peek() == ",":
                self.i += 1

    # -- statements ------------------------------------------------------------------------
    def header_prefix(self, parts: list[str], is_aot: bool) -> str:
        out: list[str] = []
        for k in range(1, len(parts) + 1):
            head = tuple(parts[:k])
            seg = parts[k - 1]
            if is_aot and k == len(parts):
                self.aot_index[head] = self.aot_index.get(head, -1) + 1
                # Nested tables of an earlier array entry start counting again.
                for other in [o for o in self.aot_index if o[:k] == head and len(o) > k]:
                    del self.aot_index[other]
            if head in self.aot_index:
                seg = f"{seg}[{self.aot_index[head]}]"
            out.append(seg)
            self.record(".".join(out))
        return ".".join(out)

    def run(self) -> dict[str, int]:
        prefix = ""
        try:
            while True:
                self.skip_ws(newlines=True)
                ch = self.peek()
                if ch == "":
                    return self.found
                if ch == "[":
                    is_aot = self.peek(1) == "["
                    self.i += 2 if is_aot else 1
                    parts = self.key()
                    prefix = self.header_prefix(parts, is_aot)
                    self.record(prefix)
                    self.i += 2 if is_aot else 1
                    continue
                parts = self.key()
                for k in range(1, len(parts) + 1):
                    self.record(".".join([p for p in (prefix, *parts[:k]) if p]))
                if self.peek() != "=":
                    raise _Stop
                self.i += 1
                self.skip_ws(newlines=False)
                self.value(".".join([p for p in (prefix, *parts) if p]))
        except (_Stop, RecursionError):
            return self.found


def scan_lines(text: str) -> dict[str, int]:
    """Return ``{key path: 1-based line}`` for every key and array element in ``text``.

    Examples
    --------
    >>> scan_lines('[inputs.x]\\nrange = [0, 1]\\n')["inputs.x.range"]
    2
    """
    return _Scanner(text).run()
