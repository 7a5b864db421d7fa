"""A light scan of TOML text: key path -> 1-based line, for error messages.

tomllib gives values but no positions, so this scanner walks the text once, tracking table
headers, array-of-tables indices, dotted keys, inline tables and (multi-line) arrays, and
records where each key and each array element starts. Paths look like
``inputs.zncc.terms.low.sigma`` and ``rules.table[0].cells[2][3]``. The text is assumed to
be valid TOML (tomllib has already parsed it); on anything unexpected the scanner stops
and returns what it found, so it can never make loading fail.
"""

from __future__ import annotations

__all__ = ["scan_lines"]

_BARE = set("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_-")


class _Stop(Exception):
    """Internal: the scanner met something it does not understand."""


class _Scanner:
    def __init__(self, text: str) -> None:
        self.s = text
        self.i = 0
        self.line = 1
        self.found: dict[str, int] = {}
        self.aot_index: dict[tuple[str, ...], int] = {}

    # -- low level -------------------------------------------------------------------------
    def peek(self, k: int = 0) -> str:
        j = self.i + k
        return self.s[j] if j < len(self.s) else ""

    def advance(self, k: int = 1) -> None:
        for _ in range(k):
            if self.i < len(self.s):
                if self.s[self.i] == "\n":
                    self.line += 1
                self.i += 1

    def skip_ws(self, newlines: bool) -> None:
        while True:
            ch = self.peek()
            if ch in " \t\r" and ch:
                self.advance()
            elif ch == "\n" and newlines:
                self.advance()
            elif ch == "#":
                while self.peek() not in ("\n", ""):
                    self.advance()
            else:
                return

    def record(self, path: str) -> None:
        self.found.setdefault(path, self.line)

    # -- keys and strings ------------------------------------------------------------------
    def string(self) -> str:
        quote = self.peek()
        if self.s.startswith(quote * 3, self.i):
            self.advance(3)
            end = self.s.find(quote * 3, self.i)
            if end < 0:
                raise _Stop
            # A multi-line string may end with up to two extra quotes.
            while end + 3 < len(self.s) and self.s[end + 3] == quote:
                end += 1
            value = self.s[self.i : end]
            self.advance(end + 3 - self.i)
            return value
        self.advance()
        out = []
        while True:
            ch = self.peek()
            if ch in ("", "\n"):
                raise _Stop
            if ch == quote:
                self.advance()
                return "".join(out)
            if ch == "\\" and quote == '"':
                out.append(self.s[self.i : self.i + 2])
                self.advance(2)
                continue
            out.append(ch)
            self.advance()

    def key(self) -> list[str]:
        parts = []
        while True:
            self.skip_ws(newlines=False)
            ch = self.peek()
            if ch in ('"', "'"):
                parts.append(self.string())
            else:
                start = self.i
                while self.peek() in _BARE and self.peek():
                    self.advance()
                if self.i == start:
                    raise _Stop
                parts.append(self.s[start : self.i])
            self.skip_ws(newlines=False)
            if self.peek() == ".":
                self.advance()
                continue
            return parts

    # -- values ----------------------------------------------------------------------------
    def value(self, path: str) -> None:
        ch = self.peek()
        if ch in ('"', "'"):
            self.string()
        elif ch == "[":
            self.array(path)
        elif ch == "{":
            self.inline_table(path)
        else:
            while self.peek() not in (",", "]", "}", "\n", "#", "") and self.peek():
                self.advance()

    def array(self, path: str) -> None:
        self.advance()  # [
        index = 0
        while True:
            self.skip_ws(newlines=True)
            if self.peek() == "]":
                self.advance()
                return
            if self.peek() == "":
                raise _Stop
            element = f"{path}[{index}]"
            self.record(element)
            self.value(element)
            index += 1
            self.skip_ws(newlines=True)
            if self.peek() == ",":
                self.advance()

    def inline_table(self, path: str) -> None:
        self.advance()  # {
        while True:
            self.skip_ws(newlines=True)
            if self.peek() == "}":
                self.advance()
                return
            if self.peek() == "":
                raise _Stop
            parts = self.key()
            sub = ".".join([path, *parts]) if path else ".".join(parts)
            for k in range(1, len(parts) + 1):
                self.record(".".join([path, *parts[:k]]) if path else ".".join(parts[:k]))
            if self.peek() != "=":
                raise _Stop
            self.advance()
            self.skip_ws(newlines=False)
            self.value(sub)
            self.skip_ws(newlines=True)
            if self.peek() == ",":
                self.advance()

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
                    self.advance(2 if is_aot else 1)
                    parts = self.key()
                    prefix = self.header_prefix(parts, is_aot)
                    self.record(prefix)
                    self.advance(2 if is_aot else 1)
                    continue
                parts = self.key()
                for k in range(1, len(parts) + 1):
                    self.record(".".join([p for p in (prefix, *parts[:k]) if p]))
                if self.peek() != "=":
                    raise _Stop
                self.advance()
                self.skip_ws(newlines=False)
                self.value(".".join([p for p in (prefix, *parts) if p]))
        except _Stop:
            return self.found


def scan_lines(text: str) -> dict[str, int]:
    """Return ``{key path: 1-based line}`` for every key and array element in ``text``.

    Examples
    --------
    >>> scan_lines('[inputs.x]\\nrange = [0, 1]\\n')["inputs.x.range"]
    2
    """
    return _Scanner(text).run()
