"""The one place that reads and writes user files safely (layer 0: stdlib + ``errors`` only).

Every file fuzzytune reads from a user (rule files, tune specs, ``split.toml``,
``recording.json``, ``manifest.json``, ``steps.csv``, checkpoints, artifacts) goes through
:func:`read_bytes` / :func:`read_text`, and structured files through :func:`load_toml` /
:func:`load_json`. The checks happen *before* any parsing:

- the path holds no NUL byte and names a regular file (a FIFO, a device, a socket or a
  directory is refused without blocking: ``stat`` first, then ``open`` with ``O_NONBLOCK`` and
  ``fstat`` of the opened descriptor, so a file swapped for a pipe in between is refused too);
- the file is at most ``max_bytes`` long (at most ``max_bytes + 1`` bytes are ever read, so a
  file that grows or lies about its size cannot exhaust memory);
- text is UTF-8 (a UTF-8 byte-order mark is allowed and dropped; UTF-16/UTF-32 marks, invalid
  UTF-8 and NUL bytes are refused with the byte offset and line);
- TOML/JSON nesting (arrays, tables) is at most ``max_depth`` deep, checked by a linear scan
  of the text before the parser sees it, and ``RecursionError`` is caught as a backstop.

Every refusal is one line ``PATH: what: problem; expected ...`` raised as the ``error`` class
given (a :class:`~fuzzytune.errors.FuzzytuneError` subclass).

Writing: :func:`atomic_write` writes to a unique temporary file in the target folder
(``tempfile.mkstemp``: ``O_CREAT | O_EXCL``, so a planted file or symlink is never followed),
fsyncs it and renames it over the target (a symlink at the target is replaced, not followed).
:func:`check_output` refuses an output that would replace or land inside an input.
"""

from __future__ import annotations

import json
import math
import os
import re
import stat
import sys
import tempfile
import threading
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, BinaryIO

from fuzzytune.errors import FuzzytuneError, Issue, SpecError

__all__ = [
    "MAX_DEPTH",
    "MAX_TEXT_BYTES",
    "check_file",
    "read_bytes",
    "read_stream_bytes",
    "read_text",
    "decode_text",
    "check_depth",
    "check_parsed",
    "find_problem",
    "parse_toml",
    "load_toml",
    "parse_json",
    "load_json",
    "strict_json",
    "atomic_write",
    "atomic_write_with",
    "check_output",
    "is_inside",
    "make_error",
    "new_file_mode",
]

#: Default nesting limit of TOML/JSON documents (arrays and tables, counted together).
MAX_DEPTH = 64
#: Default size limit of small structured files (specs, metadata, manifests): 16 MiB.
MAX_TEXT_BYTES = 16 * 1024 * 1024

StrPath = str | os.PathLike[str]
ErrorType = type[FuzzytuneError]

_CHUNK = 1 << 20


def _name(path: StrPath) -> str:
    return os.fspath(path)


def _fail(
    error: ErrorType, path: StrPath | str, what: str, problem: str, line: int | None = None
) -> FuzzytuneError:
    """One-line error ``PATH[:LINE]: what: problem`` of class ``error``.

    A :class:`~fuzzytune.errors.SpecError` subclass gets the same text through an
    :class:`~fuzzytune.errors.Issue` (so ``err.issues`` carries the file and line).
    """
    where = _name(path)
    if issubclass(error, SpecError):
        return error([Issue(path="", message=f"{what}: {problem}", source=where, line=line)])
    if line is not None:
        where = f"{where}:{line}"
    return error(f"{where}: {what}: {problem}")


make_error = _fail


def _check_nul(path: StrPath, what: str, error: ErrorType) -> str:
    try:
        name = os.fspath(path)
    except TypeError:
        problem = f"expected a file path, got {type(path).__name__}"
        raise _fail(error, repr(path), what, problem) from None
    if isinstance(name, bytes):  # pragma: no cover - callers pass str paths
        name = os.fsdecode(name)
    if "\x00" in name:
        shown = name.replace("\x00", "\\x00")
        raise _fail(error, shown, what, "the path contains a NUL byte; expected a file path")
    return name


def _kind_of(mode: int) -> str | None:
    """Describe a non-regular file type, or ``None`` for a regular file."""
    if stat.S_ISREG(mode):
        return None
    if stat.S_ISDIR(mode):
        return "is a directory"
    if stat.S_ISFIFO(mode):
        return "is a named pipe (FIFO)"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "is a device"
    if stat.S_ISSOCK(mode):
        return "is a socket"
    return "is not a regular file"


def _os_problem(err: OSError) -> str:
    if isinstance(err, FileNotFoundError):
        return "no such file"
    if isinstance(err, PermissionError):
        return "permission denied"
    if isinstance(err, IsADirectoryError):
        return "is a directory"
    if isinstance(err, NotADirectoryError):
        return "a parent of the path is not a directory"
    return err.strerror or type(err).__name__


def _size_problem(size: int | None, max_bytes: int) -> str:
    shown = f"{size} bytes" if size is not None else f"more than {max_bytes} bytes"
    return f"the file is {shown}; expected at most {max_bytes} bytes"


def check_file(
    path: StrPath,
    *,
    what: str,
    max_bytes: int,
    error: ErrorType = FuzzytuneError,
) -> int:
    """Check without reading that ``path`` is a regular file of at most ``max_bytes`` bytes.

    For files that another library opens itself (a pre-flight of :func:`read_bytes`'s
    checks). Returns the size in bytes.
    """
    name = _check_nul(path, what, error)
    try:
        st = os.stat(name)
    except OSError as err:
        raise _fail(error, name, what, _os_problem(err)) from None
    kind = _kind_of(st.st_mode)
    if kind is not None:
        raise _fail(error, name, what, f"{kind}; expected a regular file")
    if st.st_size > max_bytes:
        raise _fail(error, name, what, _size_problem(st.st_size, max_bytes))
    if not os.access(name, os.R_OK):
        raise _fail(error, name, what, "permission denied")
    return int(st.st_size)


def read_bytes(
    path: StrPath,
    *,
    what: str,
    max_bytes: int,
    error: ErrorType = FuzzytuneError,
) -> bytes:
    """Read a regular file of at most ``max_bytes`` bytes.

    Parameters
    ----------
    path : str or PathLike
        The file.
    what : str
        What the file is, for messages (``"rule file"``, ``"tune spec"``).
    max_bytes : int
        Size limit; larger files are refused (at most ``max_bytes + 1`` bytes are read).
    error : type
        The :class:`~fuzzytune.errors.FuzzytuneError` subclass to raise.

    Returns
    -------
    bytes
        The content.

    Raises
    ------
    FuzzytuneError
        (``error``) one line ``PATH: what: problem`` for a NUL in the path, a missing or
        unreadable file, a directory/FIFO/device/socket, or a file over the limit.
    """
    name = _check_nul(path, what, error)
    try:
        st = os.stat(name)
    except OSError as err:
        raise _fail(error, name, what, _os_problem(err)) from None
    except ValueError as err:  # e.g. embedded NUL on exotic platforms
        raise _fail(error, name, what, str(err)) from None
    kind = _kind_of(st.st_mode)
    if kind is not None:
        raise _fail(error, name, what, f"{kind}; expected a regular file")
    if st.st_size > max_bytes:
        raise _fail(error, name, what, _size_problem(st.st_size, max_bytes))
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(name, flags)
    except OSError as err:
        raise _fail(error, name, what, _os_problem(err)) from None
    try:
        st = os.fstat(fd)
        kind = _kind_of(st.st_mode)
        if kind is not None:  # swapped between stat and open
            raise _fail(error, name, what, f"{kind}; expected a regular file")
        chunks: list[bytes] = []
        total = 0
        while total <= max_bytes:
            chunk = os.read(fd, min(_CHUNK, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as err:
        raise _fail(error, name, what, _os_problem(err)) from None
    finally:
        os.close(fd)
    if total > max_bytes:
        raise _fail(error, name, what, _size_problem(None, max_bytes))
    return b"".join(chunks)


def read_stream_bytes(
    stream: BinaryIO,
    *,
    what: str,
    max_bytes: int,
    source: str = "<stdin>",
    error: ErrorType = FuzzytuneError,
) -> bytes:
    """Read at most ``max_bytes`` bytes from a binary stream (``sys.stdin.buffer``).

    Used for ``-`` on the command line. More than ``max_bytes`` bytes is refused as in
    :func:`read_bytes`, naming ``source``.
    """
    chunks: list[bytes] = []
    total = 0
    try:
        while total <= max_bytes:
            chunk = stream.read(min(_CHUNK, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
    except OSError as err:
        raise _fail(error, source, what, _os_problem(err)) from None
    if total > max_bytes:
        raise _fail(error, source, what, f"more than {max_bytes} bytes; expected at most that")
    return b"".join(chunks)


_BOMS = (
    (b"\x00\x00\xfe\xff", "UTF-32-BE"),
    (b"\xff\xfe\x00\x00", "UTF-32-LE"),  # before UTF-16-LE: same first two bytes
    (b"\xfe\xff", "UTF-16-BE"),
    (b"\xff\xfe", "UTF-16-LE"),
)
_UTF8_BOM = b"\xef\xbb\xbf"


def _line_of(data: bytes, offset: int) -> int:
    return data.count(b"\n", 0, offset) + 1


def decode_text(
    data: bytes,
    *,
    source: str,
    what: str,
    error: ErrorType = FuzzytuneError,
    allow_nul: bool = False,
) -> str:
    """Decode UTF-8 bytes (optional UTF-8 BOM dropped) or raise one line naming the place.

    UTF-16/UTF-32 byte-order marks, invalid UTF-8 and (unless ``allow_nul``) NUL bytes are
    refused with the byte offset (0-based) and the line (1-based).
    """
    for bom, encoding in _BOMS:
        if data.startswith(bom):
            raise _fail(
                error,
                source,
                what,
                f"the file is {encoding} (byte-order mark at byte 0); expected UTF-8 text",
            )
    skip = len(_UTF8_BOM) if data.startswith(_UTF8_BOM) else 0
    try:
        text = data[skip:].decode("utf-8")
    except UnicodeDecodeError as err:
        offset = err.start + skip
        raise _fail(
            error,
            source,
            what,
            f"invalid UTF-8 at byte {offset} (line {_line_of(data, offset)}); expected UTF-8 text",
        ) from None
    if not allow_nul:
        nul = data.find(b"\x00", skip)
        if nul >= 0:
            raise _fail(
                error,
                source,
                what,
                f"NUL byte at byte {nul} (line {_line_of(data, nul)}); expected UTF-8 text "
                "(is it UTF-16 without a byte-order mark, or a binary file?)",
            )
    return text


def read_text(
    path: StrPath,
    *,
    what: str,
    max_bytes: int,
    error: ErrorType = FuzzytuneError,
    allow_nul: bool = False,
) -> str:
    """Read a UTF-8 text file with the checks of :func:`read_bytes` and :func:`decode_text`."""
    data = read_bytes(path, what=what, max_bytes=max_bytes, error=error)
    return decode_text(data, source=_name(path), what=what, error=error, allow_nul=allow_nul)


# ---------------------------------------------------------------------------------------------
# nesting depth, measured linearly before parsing
# ---------------------------------------------------------------------------------------------

# Tokens that matter for bracket depth: strings and comments (skipped whole) and brackets.
_TOML_TOKENS = re.compile(
    r'"""(?:[^"\\]|\\.|"(?!""))*"{3,5}'  # multi-line basic string
    r"|'''.*?'{3,5}"  # multi-line literal string
    r'|"(?:[^"\\\n]|\\.)*"'  # basic string
    r"|'[^'\n]*'"  # literal string
    r"|#[^\n]*"  # comment
    r"|[\[\]{}]",
    re.DOTALL,
)
_JSON_TOKENS = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', re.DOTALL)
_OPEN = frozenset("[{")


def _bracket_depth(text: str, tokens: re.Pattern[str], limit: int) -> tuple[int, int]:
    """Return ``(max_depth, offset)`` of the first place deeper than ``limit`` (or the max)."""
    # Quick exit: a document with at most `limit` opening brackets cannot nest deeper.
    if text.count("[") + text.count("{") <= limit:
        return 0, -1
    depth = 0
    deepest = 0
    for match in tokens.finditer(text):
        tok = match.group()
        if len(tok) != 1:
            continue
        if tok in _OPEN:
            depth += 1
            if depth > limit:
                return depth, match.start()
            deepest = max(deepest, depth)
        elif depth > 0:
            depth -= 1
    return deepest, -1


def _structure_depth(value: Any, limit: int) -> bool:
    """True when the parsed value nests deeper than ``limit`` (iterative, no recursion)."""
    return _first_problem(value, limit, None) is not None


def _key_path(parts: tuple[str | int, ...]) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _first_problem(value: Any, limit: int, int_bits: int | None) -> tuple[str, str, Any] | None:
    """``(key path, problem)`` of the first value nested deeper than ``limit`` or, with
    ``int_bits``, the first integer outside the signed ``int_bits`` range; iterative."""
    bound = None if int_bits is None else 2 ** (int_bits - 1)
    stack: list[tuple[Any, tuple[str | int, ...]]] = [(value, ())]
    while stack:
        item, path = stack.pop()
        if isinstance(item, dict):
            if len(path) > limit:
                return _key_path(path), "depth", None
            stack.extend((child, (*path, str(k))) for k, child in item.items())
        elif isinstance(item, list):
            if len(path) > limit:
                return _key_path(path), "depth", None
            stack.extend((child, (*path, i)) for i, child in enumerate(item))
        elif (
            bound is not None
            and isinstance(item, int)
            and not isinstance(item, bool)
            and not -bound <= item < bound
        ):
            return _key_path(path), "int", item
    return None


def _int_text(value: int) -> str:
    if abs(value) < 10**30:
        return str(value)
    digits = len(str(abs(value))) if abs(value) < 10**4000 else "thousands of"
    return f"an integer of {digits} digits"


def check_parsed(
    data: Any,
    *,
    source: str,
    what: str,
    max_depth: int = MAX_DEPTH,
    int_bits: int | None = 64,
    error: ErrorType = FuzzytuneError,
) -> None:
    """Refuse parsed TOML/JSON nesting deeper than ``max_depth`` (dotted keys build depth the
    bracket scan cannot see) or holding an integer outside the signed ``int_bits`` range
    (TOML integers are 64-bit; a larger one would overflow float conversion or an int64
    column later). Iterative; the message names the key path."""
    found = find_problem(data, max_depth=max_depth, int_bits=int_bits)
    if found is None:
        return
    path, message = found
    where = f"{path}: " if path else ""
    raise _fail(error, source, what, f"{where}{message}")


def find_problem(
    data: Any, *, max_depth: int = MAX_DEPTH, int_bits: int | None = 64
) -> tuple[str, str] | None:
    """``(key path, message)`` of what :func:`check_parsed` would refuse, or ``None``.

    For callers that attach their own line numbers (the rule-file reader).
    """
    found = _first_problem(data, max_depth, int_bits)
    if found is None:
        return None
    path, kind, value = found
    if kind == "depth":
        return path, (
            f"tables/arrays nested more than {max_depth} levels deep "
            f"(dotted keys or table headers); expected at most {max_depth}"
        )
    bits = int(int_bits or 64)
    return path, (
        f"expected an integer from -2**{bits - 1} to 2**{bits - 1} - 1 (or a float), "
        f"got {_int_text(value)}"
    )


def check_depth(
    text: str,
    *,
    syntax: str,
    source: str,
    what: str,
    max_depth: int = MAX_DEPTH,
    error: ErrorType = FuzzytuneError,
) -> None:
    """Refuse ``text`` (``syntax`` ``"toml"`` or ``"json"``) nesting deeper than ``max_depth``.

    A linear scan of the brackets outside strings and comments, so that a parser never
    recurses past the limit. Raises ``error``: ``SOURCE:LINE: what: ... (column C)``.
    """
    tokens = _TOML_TOKENS if syntax == "toml" else _JSON_TOKENS
    depth, offset = _bracket_depth(text, tokens, max_depth)
    if offset >= 0:
        line = text.count("\n", 0, offset) + 1
        col = offset - (text.rfind("\n", 0, offset) + 1) + 1
        raise _fail(
            error,
            source,
            what,
            f"arrays/tables nested more than {max_depth} levels deep (column {col}); "
            f"expected at most {max_depth}",
            line,
        )


_TOML_POS = re.compile(r"\s*\(at line (\d+), column (\d+)\)\s*$")
_TOML_EOF = re.compile(r"\s*\(at end of document\)\s*$")


def toml_error_position(err: tomllib.TOMLDecodeError, text: str) -> tuple[int, int, str]:
    """``(line, column, message)`` of a tomllib error (line/column 1-based)."""
    message = str(err)
    match = _TOML_POS.search(message)
    if match:
        return int(match.group(1)), int(match.group(2)), message[: match.start()]
    match = _TOML_EOF.search(message)
    if match:
        lines = text.splitlines() or [""]
        return len(lines), len(lines[-1]) + 1, message[: match.start()]
    return 1, 1, message


_LONG_DIGITS = re.compile(r"[0-9_]{4000,}")


def long_number_problem(text: str) -> tuple[str, int | None]:
    """``(problem, line)`` for a number too long to convert (tomllib raises ValueError)."""
    match = _LONG_DIGITS.search(text)
    line = text.count("\n", 0, match.start()) + 1 if match else None
    return "a number has thousands of digits; expected a 64-bit integer or a float", line


def parse_toml(
    text: str,
    *,
    source: str,
    what: str = "TOML file",
    max_depth: int = MAX_DEPTH,
    error: ErrorType = FuzzytuneError,
) -> dict[str, Any]:
    """Parse TOML text after checking its nesting depth.

    Raises ``error`` with one line: ``SOURCE:LINE:COL: what: message`` for syntax errors and
    nesting beyond ``max_depth`` (brackets, inline tables, and dotted keys / table headers
    that build deep tables, checked after parsing without recursion).
    """
    check_depth(text, syntax="toml", source=source, what=what, max_depth=max_depth, error=error)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        line, col, message = toml_error_position(err, text)
        raise _fail(
            error, source, what, f"TOML syntax error: {message} (column {col})", line
        ) from None
    except RecursionError:
        raise _fail(
            error, source, what, f"nested too deeply to parse; expected at most {max_depth} levels"
        ) from None
    except ValueError:  # an integer too long for Python's int conversion limit
        raise _fail(error, source, what, *long_number_problem(text)) from None
    check_parsed(data, source=source, what=what, max_depth=max_depth, int_bits=64, error=error)
    return data


def load_toml(
    path: StrPath,
    *,
    what: str = "TOML file",
    max_bytes: int = MAX_TEXT_BYTES,
    max_depth: int = MAX_DEPTH,
    error: ErrorType = FuzzytuneError,
) -> dict[str, Any]:
    """Read and parse a TOML file with every check of :func:`read_text` and :func:`parse_toml`."""
    text = read_text(path, what=what, max_bytes=max_bytes, error=error)
    return parse_toml(text, source=_name(path), what=what, max_depth=max_depth, error=error)


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not valid JSON")


def parse_json(
    text: str,
    *,
    source: str,
    what: str = "JSON file",
    max_depth: int = MAX_DEPTH,
    allow_nan: bool = True,
    int_bits: int | None = None,
    error: ErrorType = FuzzytuneError,
) -> Any:
    """Parse JSON text after checking its nesting depth.

    Syntax errors name line and column; integers too long for Python's int conversion limit,
    (with ``int_bits``) integers outside the signed ``int_bits`` range and (with
    ``allow_nan=False``) ``NaN``/``Infinity`` are refused; ``RecursionError`` is caught as a
    backstop. One line each, raised as ``error``.
    """
    check_depth(text, syntax="json", source=source, what=what, max_depth=max_depth, error=error)
    hook: Callable[[str], Any] | None = None if allow_nan else _refuse_constant
    try:
        data = json.loads(text) if hook is None else json.loads(text, parse_constant=hook)
    except json.JSONDecodeError as err:
        raise _fail(
            error, source, what, f"JSON syntax error: {err.msg} (column {err.colno})", err.lineno
        ) from None
    except RecursionError:
        raise _fail(
            error, source, what, f"nested too deeply to parse; expected at most {max_depth} levels"
        ) from None
    except ValueError as err:  # int too long to convert, refused constant
        msg = str(err).split(";")[0]
        raise _fail(error, source, what, f"invalid JSON: {msg}") from None
    if int_bits is not None:
        check_parsed(
            data, source=source, what=what, max_depth=max_depth, int_bits=int_bits, error=error
        )
    return data


def load_json(
    path: StrPath,
    *,
    what: str = "JSON file",
    max_bytes: int = MAX_TEXT_BYTES,
    max_depth: int = MAX_DEPTH,
    allow_nan: bool = True,
    int_bits: int | None = None,
    error: ErrorType = FuzzytuneError,
) -> Any:
    """Read and parse a JSON file with every check of :func:`read_text` and :func:`parse_json`."""
    text = read_text(path, what=what, max_bytes=max_bytes, error=error)
    return parse_json(
        text,
        source=_name(path),
        what=what,
        max_depth=max_depth,
        allow_nan=allow_nan,
        int_bits=int_bits,
        error=error,
    )


# ---------------------------------------------------------------------------------------------
# writing
# ---------------------------------------------------------------------------------------------

_umask_lock = threading.Lock()
_umask: int | None = None


def _current_umask() -> int:
    """The process umask: read from ``/proc/self/status`` (Linux, no side effect), else set
    and restore once under a lock and cached (``os.umask`` has no read-only form)."""
    global _umask
    try:
        with open("/proc/self/status", encoding="ascii", errors="replace") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    with _umask_lock:
        if _umask is None:
            old = os.umask(0o022)
            os.umask(old)
            _umask = old
        return _umask


def new_file_mode() -> int:
    """The permissions a new file gets from ``open()``: ``0o666 & ~umask``."""
    return 0o666 & ~_current_umask()


def strict_json(value: Any) -> Any:
    """A copy of ``value`` that ``json.dumps(..., allow_nan=False)`` accepts.

    NaN and infinities (which Python's ``json`` writes as the non-standard ``NaN``/``Infinity``)
    become ``None``; numpy scalars and arrays become numbers and lists, paths strings, anything
    else its ``str``. For every JSON document we write for other programs to read.
    """
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): strict_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [strict_json(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return strict_json(value.tolist())
    return str(value)


def atomic_write(
    path: StrPath,
    data: bytes | str,
    *,
    what: str = "output file",
    fsync: bool = True,
    error: ErrorType = FuzzytuneError,
) -> Path:
    """Write ``data`` to ``path`` atomically: unique temp file in the same folder, fsync, rename.

    The temporary file ``.NAME.<random>.tmp`` is created with ``O_CREAT | O_EXCL``
    (``tempfile.mkstemp``), so nothing planted in the folder is followed or overwritten (and
    readers that skip ``*.tmp`` leftovers of a killed writer skip it); ``os.replace``
    then swaps it in (a symlink at ``path`` is replaced, its target untouched). Readers see
    the old or the new content, never a torn file. ``str`` data is written as UTF-8. The new
    file gets the usual ``0o666 & ~umask`` permissions.

    Returns
    -------
    Path
        ``path``.
    """
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    return atomic_write_with(
        path, lambda fh: fh.write(payload), what=what, fsync=fsync, error=error
    )


def atomic_write_with(
    path: StrPath,
    write: Callable[[BinaryIO], object],
    *,
    what: str = "output file",
    fsync: bool = True,
    error: ErrorType = FuzzytuneError,
) -> Path:
    """Like :func:`atomic_write`, but ``write(fh)`` fills the temporary file itself.

    For writers that stream into a binary file object (``DataFrame.to_parquet``,
    ``Figure.savefig``) without holding the whole content first. Any ``OSError`` while writing
    (a full disk, ``ulimit -f``: "File too large") is reported naming ``path`` — never the
    temporary name — and the temporary file is removed: ``path`` keeps its old content or
    does not exist. Other exceptions (``KeyboardInterrupt`` included) remove the temporary file
    and propagate.
    """
    name = _check_nul(path, what, error)
    target = Path(name)
    folder = target.parent
    if target.is_dir() and not target.is_symlink():
        raise _fail(error, name, what, "is a directory; expected a file path")
    if not folder.is_dir():
        raise _fail(error, name, what, f"the folder {str(folder)!r} does not exist")
    held = _hold_signals()  # a Ctrl-C between creating the file and arming its removal
    try:
        fd, tmp = tempfile.mkstemp(dir=folder, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as err:
        _release_signals(held)
        raise _fail(error, name, what, f"cannot create a file here: {_os_problem(err)}") from None
    try:
        _release_signals(held)  # a signal held back lands here, where the file is removed
        try:
            os.fchmod(fd, 0o666 & ~_current_umask())
            fh = os.fdopen(fd, "wb")
        except BaseException:
            os.close(fd)
            raise
        with fh:
            write(fh)
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.replace(tmp, name)
    except OSError as err:
        _unlink_quietly(tmp)
        raise _fail(error, name, what, f"cannot write: {_os_problem(err)}") from None
    except BaseException:
        _unlink_quietly(tmp)
        raise
    if fsync:
        _fsync_dir(folder)
    return target


def _hold_signals() -> Any:
    """Block SIGINT/SIGTERM in the main thread (the one their Python handlers run in); the
    previous mask, or None where nothing was blocked."""
    import signal

    if not hasattr(signal, "pthread_sigmask"):  # pragma: no cover - Windows
        return None
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})


def _release_signals(held: Any) -> None:
    """Restore the mask of :func:`_hold_signals`; a signal that came meanwhile is handled now."""
    if held is not None:
        import signal

        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _unlink_quietly(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _fsync_dir(folder: Path) -> None:
    if sys.platform.startswith("win"):  # pragma: no cover
        return
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _real(path: StrPath) -> Path:
    return Path(os.path.realpath(os.fspath(path)))


def is_inside(child: StrPath, parent: StrPath) -> bool:
    """True when ``child`` is ``parent`` or lies below it (symlinks resolved)."""
    c, p = _real(child), _real(parent)
    return c == p or p in c.parents


def _same_file(a: StrPath, b: StrPath) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_output(
    out: StrPath,
    *,
    inputs: Sequence[StrPath],
    force: bool,
    what: str = "output",
    folder: bool = False,
    error: ErrorType = FuzzytuneError,
) -> Path:
    """Refuse an output path that would replace or land among the inputs.

    Refused, one line each: ``out`` is an input (same path after resolving symlinks, or the
    same file through a hard link), lies inside an input folder, or contains an input (a
    folder output around the inputs); and, for a file output (``folder=False``), an existing
    file unless ``force``. A folder output (``folder=True``) may exist as a folder (the files
    written into it are checked one by one by the caller) but not as a file.

    Returns
    -------
    Path
        ``Path(out)``.
    """
    name = _check_nul(out, what, error)
    for raw in inputs:
        src = os.fspath(raw)
        if "\x00" in src:
            continue
        if _real(name) == _real(src) or _same_file(name, src):
            raise _fail(error, name, what, f"is an input ({src}); choose another output path")
        if Path(src).is_dir() and is_inside(name, src):
            raise _fail(
                error,
                name,
                what,
                f"is inside the input folder {src}; choose an output outside it",
            )
        if is_inside(src, name):
            raise _fail(
                error, name, what, f"contains the input {src}; choose an output that does not"
            )
    target = Path(name)
    if folder:
        if target.exists() and not target.is_dir():
            raise _fail(error, name, what, "exists and is not a folder; expected a folder")
    elif target.is_dir():
        raise _fail(error, name, what, "is a folder; expected a file path")
    elif (target.exists() or target.is_symlink()) and not force:
        raise _fail(error, name, what, "exists; pass --force to replace it")
    return target


_STAGE_TAG = ".fuzzytune-stage-"


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    errno_ = ctypes.get_errno()
    if errno_ in (22, 38, 95):  # EINVAL, ENOSYS, EOPNOTSUPP: this file system cannot swap
        return False
    raise OSError(errno_, os.strerror(errno_), os.fspath(b))


def _remove_stale_stages(parent: Path, name: str) -> None:
    """Remove staging folders of ``name`` left by a killed run (their process is gone)."""
    import shutil

    prefix = f".{name}{_STAGE_TAG}"
    try:
        entries = list(parent.iterdir())
    except OSError:
        return
    for entry in entries:
        if not entry.name.startswith(prefix) or entry.is_symlink() or not entry.is_dir():
            continue
        pid = entry.name[len(prefix) :].split("-", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid():
            try:
                os.kill(int(pid), 0)
                continue  # that run is still going
            except ProcessLookupError:
                pass
            except PermissionError:
                continue
        shutil.rmtree(entry, ignore_errors=True)


class StagedFolder:
    """A folder output built beside its place and swapped in whole when it is complete.

    Used as a context manager by commands that write a whole folder (the demo): the body
    writes into :attr:`path` (a hidden sibling of ``out``); on a normal exit the new folder
    takes ``out``'s place in one step (Linux ``RENAME_EXCHANGE``; elsewhere two renames) and
    the earlier folder is removed, its symbolic links as links. On any exception, a signal
    included, the staging folder is removed and ``out`` is left exactly as it was; after
    SIGKILL the staging folder stays hidden and the next run removes it.

    ``owned`` names the entries a command writes: an existing ``out`` holding anything else
    is refused before anything is computed (the swap would remove it).
    """

    def __init__(
        self,
        out: StrPath,
        *,
        owned: Sequence[str],
        what: str = "--out",
        error: ErrorType = FuzzytuneError,
    ) -> None:
        given = os.fspath(out)
        self.out = Path(os.path.abspath(given))
        if self.out.is_symlink():  # the link stays; its folder is the one replaced
            self.out = _real(self.out)
        self.what = what
        self._error = error
        if is_inside(os.getcwd(), self.out):
            raise _fail(
                error, given, what, "is the current folder or holds it; choose another folder"
            )
        if self.out.exists():
            if not self.out.is_dir():
                raise _fail(error, given, what, "exists and is not a folder; expected a folder")
            foreign = sorted(p.name for p in self.out.iterdir() if p.name not in set(owned))
            if foreign:
                shown = ", ".join(foreign[:5]) + (", ..." if len(foreign) > 5 else "")
                raise _fail(
                    error,
                    given,
                    what,
                    f"holds entries this command does not write ({shown}); the folder is "
                    "replaced as a whole: choose a new folder or an earlier run's",
                )
        self.path = self.out.parent / (
            f".{self.out.name}{_STAGE_TAG}{os.getpid()}-{os.urandom(3).hex()}"
        )

    def __enter__(self) -> Path:
        import shutil

        try:
            self.out.parent.mkdir(parents=True, exist_ok=True)
            _remove_stale_stages(self.out.parent, self.out.name)
            self.path.mkdir()
        except OSError as err:
            shutil.rmtree(self.path, ignore_errors=True)
            raise _fail(self._error, str(self.out), self.what, _os_problem(err)) from None
        return self.path

    def __exit__(self, kind: Any, value: Any, tb: Any) -> None:
        import shutil

        if kind is not None:
            shutil.rmtree(self.path, ignore_errors=True)
            return
        try:
            if not self.out.exists():
                os.rename(self.path, self.out)
            elif _exchange(self.path, self.out):
                shutil.rmtree(self.path, ignore_errors=True)  # now the earlier folder
            else:
                old = self.path.with_name(self.path.name + "-old")
                os.rename(self.out, old)
                os.rename(self.path, self.out)
                shutil.rmtree(old, ignore_errors=True)
            _fsync_dir(self.out.parent)
        except OSError as err:
            shutil.rmtree(self.path, ignore_errors=True)
            raise _fail(self._error, str(self.out), self.what, _os_problem(err)) from None
