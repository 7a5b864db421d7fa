"""Machine-readable output of the command line: strict JSON on stdout.

``--json`` documents must parse with any JSON reader (``jq``, JavaScript), so NaN and
infinities, which Python's ``json`` would write as the non-standard ``NaN``/``Infinity``,
become ``null``; numpy scalars and arrays become numbers and lists, paths strings.
"""

from __future__ import annotations

import json
from typing import Any

from fuzzytune._files import strict_json as strict

__all__ = ["strict", "dumps"]


def dumps(value: Any, *, indent: int | None = 2) -> str:
    """Strict JSON text of ``value`` (see :func:`strict`)."""
    return json.dumps(strict(value), indent=indent, allow_nan=False)
