"""What the engine accepts as inputs and counts, and its input policies (NaN, out of range).

Inputs are numbers: Python ``int``/``float``, NumPy integer and floating scalars, and arrays
of those. Booleans, strings (also numeric ones: ``"0.5"``, ``np.array(["0.5"])``), ``None``,
complex numbers and object arrays are refused in one line naming the input
(:class:`~fuzzytune.errors.EngineError`): ``True`` is not a disparity, and a silently parsed
string hides a bug upstream. Counts (``threads``) take any integer, NumPy's included, but
not a boolean.
"""

from __future__ import annotations

import math
import numbers
import sys
from collections.abc import Mapping
from typing import Any

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.errors import EngineError

__all__ = ["InputPolicies", "as_count", "from_matrix", "to_matrix"]

# dtype kinds of numbers: signed/unsigned integers and floats (no bool, str, object, complex)
_NUMERIC_KINDS = "iuf"


def as_count(what: str, value: object, *, minimum: int = 0, hint: str = "") -> int:
    """``value`` as a Python int when it is an integer (``int`` or a NumPy integer, never a
    boolean) ``>= minimum``, else :class:`EngineError` naming ``what``."""
    ok = (
        isinstance(value, numbers.Integral)
        and not isinstance(value, (bool, np.bool_))
        and int(value) >= minimum
    )
    if not ok:
        raise EngineError(f"{what} must be an integer >= {minimum}{hint}, got {value!r}")
    return int(value)  # type: ignore[call-overload]


def _describe(value: object) -> str:
    return f"{value!r:.60} ({type(value).__name__})"


def _numeric(name: str, value: object) -> np.ndarray:
    """One mapping value as a float64 scalar or array; refuses non-numbers naming ``name``."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raw = np.asarray(None)
    if raw.dtype.kind not in _NUMERIC_KINDS:
        raise EngineError(
            f"input {name!r} must be numeric (a number or an array of numbers), "
            f"got {_describe(value)}"
        )
    return raw.astype(np.float64, copy=False)


def from_matrix(y: FloatArray, names: tuple[str, ...], form: str, index: Any) -> Any:
    """``Y (n, m)`` -> the output form :func:`to_matrix` reported for the inputs: ``scalar``
    (name -> float), ``frame`` (a DataFrame on ``index``) or ``dict`` (name -> 1-D array)."""
    if form == "scalar":
        return {name: float(y[0, o]) for o, name in enumerate(names)}
    if form == "frame":
        import pandas as pd

        return pd.DataFrame(y, index=index, columns=list(names))
    return {name: y[:, o] for o, name in enumerate(names)}


def to_matrix(inputs: object, names: tuple[str, ...], where: str) -> tuple[FloatArray, str, Any]:
    """Inputs in any accepted form -> (X (n, k) float64, output form, DataFrame index).

    Forms: a mapping name -> number or 1-D array (scalars broadcast; output form ``scalar``
    when every value is a scalar, else ``dict``), a 2-D array ``(n, k)`` in ``names`` order
    (``dict``), or a DataFrame with those columns (``frame``, others ignored).
    """
    pd = sys.modules.get("pandas")
    if pd is not None and isinstance(inputs, pd.DataFrame):
        missing = [c for c in names if c not in inputs.columns]
        if missing:
            raise EngineError(
                f"DataFrame lacks input column(s) {', '.join(missing)} needed by "
                f"{where} (inputs: {', '.join(names)})"
            )
        types = pd.api.types
        for c in names:
            dtype = inputs[c].dtype
            if not types.is_numeric_dtype(dtype) or types.is_bool_dtype(dtype):
                raise EngineError(
                    f"DataFrame input column {c!r} must be numeric, got dtype {inputs[c].dtype}"
                )
        return inputs.loc[:, list(names)].to_numpy(dtype=np.float64), "frame", inputs.index
    if isinstance(inputs, Mapping):
        unknown = [str(key) for key in inputs if key not in names]
        missing = [c for c in names if c not in inputs]
        if unknown or missing:
            parts = []
            if missing:
                parts.append(f"missing input(s) {', '.join(missing)}")
            if unknown:
                parts.append(f"unknown input(s) {', '.join(unknown)}")
            raise EngineError(f"{'; '.join(parts)} for {where}; inputs: {', '.join(names)}")
        values = [inputs[c] for c in names]
        if all(type(val) in (float, int) for val in values):
            return np.array([values], dtype=np.float64), "scalar", None
        arrays = [_numeric(c, val) for c, val in zip(names, values)]
        for c, arr in zip(names, arrays):
            if arr.ndim > 1:
                raise EngineError(
                    f"input {c!r} must be a scalar or 1-D array, got shape {arr.shape}"
                )
        scalar = all(arr.ndim == 0 for arr in arrays)
        try:
            cols = np.broadcast_arrays(*(np.atleast_1d(arr) for arr in arrays))
        except ValueError:
            shapes = ", ".join(f"{c}: {arr.shape}" for c, arr in zip(names, arrays))
            raise EngineError(f"input arrays have different lengths ({shapes})") from None
        return np.stack(cols, axis=1), "scalar" if scalar else "dict", None
    return (
        as_array(inputs, names, "inputs must be a mapping, a 2-D array or a DataFrame"),
        "dict",
        None,
    )


def as_array(x: object, names: tuple[str, ...], what: str) -> FloatArray:
    """A numeric ``(n, k)`` array (k = len(names)) as float64, or one line saying why not."""
    try:
        raw = np.asarray(x)
    except (TypeError, ValueError):
        raise EngineError(f"{what}, got {type(x).__name__}") from None
    if raw.dtype.kind not in _NUMERIC_KINDS:
        raise EngineError(
            f"{what} (columns {', '.join(names)}), got {type(x).__name__} of dtype "
            f"{raw.dtype} (strings, booleans and objects are not inputs)"
        )
    arr = raw.astype(np.float64, copy=False)
    if arr.ndim != 2 or arr.shape[1] != len(names):
        raise EngineError(
            f"array input must have shape (n, {len(names)}) with columns "
            f"{', '.join(names)}; got shape {arr.shape}"
        )
    return arr


class InputPolicies:
    """NaN/inf refused; out-of-range values clipped (counted) or refused, per the rule base's
    ``out_of_range`` policy. ``lo``/``hi`` are the input ranges in ``names`` order."""

    def __init__(
        self, names: tuple[str, ...], lo: FloatArray, hi: FloatArray, raise_out: bool
    ) -> None:
        self.names, self.lo, self.hi = names, lo, hi
        self.lo_list, self.hi_list = lo.tolist(), hi.tolist()
        self.raise_out = raise_out
        self.no_clip = np.zeros(len(names), dtype=np.int64)
        self.no_clip.flags.writeable = False

    def apply(self, x: FloatArray, where: str) -> tuple[FloatArray, np.ndarray]:
        """Return (X, clipped count per input (k,)), or raise naming the input and row."""
        if x.shape[0] == 1:
            # one point (the controller's case): plain Python is cheaper than six ufunc calls
            row = x[0].tolist()
            if all(lo <= v <= hi for v, lo, hi in zip(row, self.lo_list, self.hi_list)):
                return x, self.no_clip
        if not math.isfinite(float(x.sum())) and not np.isfinite(x).all():
            bad = ~np.isfinite(x)
            row, col = (int(i) for i in np.argwhere(bad)[0])
            total = int(bad.sum())
            more = f" ({total - 1} more non-finite values)" if total > 1 else ""
            raise EngineError(
                f"input {self.names[col]!r} is {x[row, col]} at row {row}{more}; "
                f"{where} needs finite inputs"
            )
        clipped = np.minimum(np.maximum(x, self.lo), self.hi)
        out = clipped != x
        if not out.any():
            return x, self.no_clip
        if self.raise_out:
            row, col = (int(i) for i in np.argwhere(out)[0])
            total = int(out.sum())
            more = f" ({total - 1} more out-of-range values)" if total > 1 else ""
            raise EngineError(
                f"input {self.names[col]!r} = {x[row, col]:g} at row {row} is outside "
                f"its range [{self.lo[col]:g}, {self.hi[col]:g}]{more}; "
                f"{where} has out_of_range = 'error'"
            )
        return clipped, out.sum(axis=0)
