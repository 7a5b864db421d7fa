"""Machine-readable output of the command line: strict JSON on stdout.

``--json`` documents must parse with any JSON reader (``jq``, JavaScript), so NaN and
infinities, which Python's ``json`` would write as the non-standard ``NaN``/``Infinity``,
become ``null``; numpy scalars and arrays become numbers and lists, paths strings.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

__all__ = ["strict", "dumps"]


def strict(value: Any) -> Any:
    """A copy of ``value`` that ``json.dumps(..., allow_nan=False)`` accepts."""
    if isinstance(value, bool) or value is None or isinstance(value, str | int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): strict(v) for k, v in value.items()}
    if isinstance(value, list | tuple | set | frozenset):
        return [strict(v) for v in value]
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if hasattr(value, "tolist"):  # numpy scalars and arrays
        return strict(value.tolist())
    return str(value)


def dumps(value: Any, *, indent: int | None = 2) -> str:
    """Strict JSON text of ``value`` (see :func:`strict`)."""
    return json.dumps(strict(value), indent=indent, allow_nan=False)
