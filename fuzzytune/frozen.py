"""Numpy-only runtime of a frozen controller artifact (verify, then interpolate a lookup table).

A frozen controller is one JSON file written by :func:`fuzzytune.export.freeze.freeze`: a
dense lookup table over the controller's inputs, sampled from the live engine, with its
measured maximum error, a SHA-256 of its content and golden test vectors. This module loads it
without scikit-fuzzy, the rule parser or anything but numpy and the standard library, so it can
be copied next to a robot's control loop (``fuzzytune/frozen.py`` + ``fuzzytune/errors.py``).

Loading refuses, with one :class:`~fuzzytune.errors.ExportError` line, a file that is not a
frozen controller, an unknown format version, a content hash mismatch (any edit or
corruption), a malformed field, or golden vectors the table does not reproduce.

Evaluation is multilinear interpolation on the table grid (any number of inputs, knots per axis
possibly non-uniform). Inputs outside the table range are clipped to it and counted
(``clip_counts``) under the ``clip`` policy (``+inf``/``-inf`` clip to the top/bottom, which is
how an infinite depth at zero vergence is handled), or refused under ``error``; NaN is always
refused (fail safe). :meth:`FrozenController.step` is a hand-specialised pure-Python path for
two and for three inputs (about 1 µs per call); :meth:`FrozenController.evaluate` is the
vectorized path for batches. The artifact format is documented in ``docs/frozen.md``.

Examples
--------
>>> ctrl = load("vergence.frozen.json")                      # doctest: +SKIP
>>> ctrl.step(zncc=0.62, depth=1.3)                          # doctest: +SKIP
-4.71
"""

from __future__ import annotations

import base64
import hashlib
import json
import math
import numbers
import os
import stat
from array import array
from bisect import bisect_right
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune.errors import EngineError, ExportError

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "SUPPORTED_VERSIONS",
    "FrozenController",
    "RuleBaseController",
    "RULEBASE_VERSION",
    "load",
    "loads",
    "from_document",
    "canonical_json",
    "content_sha256",
    "encode_table",
    "decode_table",
    "interpolate",
]

FORMAT_NAME = "fuzzytune-frozen-controller"
FORMAT_VERSION = 1
#: Version of a rule-base artifact (``content.evaluator == "rulebase"``): the membership
#: functions and rules themselves, evaluated exactly (docs/frozen.md).
RULEBASE_VERSION = 3
#: Rule-base versions this runtime reads: 2 (min/prod, max/probor, the parametric kinds) and
#: 3 (also fuzzylite's norms, mom_first, Tsukamoto, conclusion hedges, hedged and fuzzylite
#: input terms; docs/frozen.md). freeze writes 2 when the artifact needs nothing of 3.
RULEBASE_VERSIONS = (2, 3)
SUPPORTED_VERSIONS = (1, 2, 3)
OUT_OF_RANGE_POLICIES = ("clip", "error")

#: Relative tolerance (of each output's range span) for reproducing the stored table values
#: of the golden vectors; the table is evaluated in float64, so this only absorbs rounding.
GOLDEN_RTOL = 1e-9
#: Largest artifact file read (checked before reading). A 1,000,000-point one-output table
#: is ~11 MB of JSON; the limit leaves room for 16x larger tables.
MAX_ARTIFACT_BYTES = 256 * 1024 * 1024
#: Deepest nesting of JSON arrays/objects accepted (an artifact needs ~10 for its rule
#: description); deeper documents are refused before any recursive processing.
MAX_NESTING_DEPTH = 200


# --------------------------------------------------------------------------- scalar inputs


def _scalar(value: Any) -> float:
    """A real number as a float; ``TypeError`` for anything else.

    Accepted: ``float``, ``int`` and other :class:`numbers.Real` (numpy float and integer
    scalars included). Refused: ``str`` and ``bytes`` (``float("0.5")`` would parse them),
    ``bool`` (a flag is not a measurement), ``None``, complex numbers, arrays and sequences
    (also 0-d arrays: a scalar is expected).
    """
    if type(value) is float:
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(type(value).__name__)
    try:
        return float(value)
    except OverflowError:  # an int beyond float range
        return math.copysign(math.inf, value)


# --------------------------------------------------------------------------- canonical form


def canonical_json(content: Any) -> bytes:
    """Serialise ``content`` the one way its hash is computed on.

    Keys sorted, no whitespace, ASCII only, no NaN/inf (floats are written with ``repr``, which
    round-trips float64 exactly, so parse → serialise gives the same bytes).
    """
    return json.dumps(
        content, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False
    ).encode("ascii")


def content_sha256(content: Any) -> str:
    """Hex SHA-256 of :func:`canonical_json` of ``content``."""
    return hashlib.sha256(canonical_json(content)).hexdigest()


def encode_table(values: np.ndarray) -> dict[str, Any]:
    """Encode a float64 array as the artifact's ``table`` object (base64 of little-endian bytes).

    Parameters
    ----------
    values : ndarray, shape (n_1, ..., n_k, m)
        Table values at the grid knots, one trailing column per output.
    """
    arr = np.ascontiguousarray(values, dtype="<f8")
    return {
        "shape": [int(s) for s in arr.shape],
        "dtype": "<f8",
        "order": "C",
        "encoding": "base64",
        "data": base64.b64encode(arr.tobytes(order="C")).decode("ascii"),
    }


def decode_table(table: Mapping[str, Any], *, where: str = "content.table") -> np.ndarray:
    """Decode a ``table`` object written by :func:`encode_table`; raise ExportError if malformed."""
    if not isinstance(table, Mapping):
        raise ExportError(f"{where}: expected an object, got {type(table).__name__}")
    for key, expected in (("dtype", "<f8"), ("order", "C"), ("encoding", "base64")):
        if table.get(key) != expected:
            raise ExportError(f"{where}.{key}: expected {expected!r}, got {table.get(key)!r}")
    shape = table.get("shape")
    if (
        not isinstance(shape, list)
        or not shape
        or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 1 for s in shape)
    ):
        raise ExportError(f"{where}.shape: expected a list of positive integers, got {shape!r}")
    data = table.get("data")
    if not isinstance(data, str):
        raise ExportError(f"{where}.data: expected a base64 string, got {type(data).__name__}")
    try:
        raw = base64.b64decode(data.encode("ascii"), validate=True)
    except (ValueError, UnicodeEncodeError) as err:
        raise ExportError(f"{where}.data: not valid base64 ({err})") from None
    expected_bytes = 8 * math.prod(shape)
    if len(raw) != expected_bytes:
        raise ExportError(
            f"{where}.data: expected {expected_bytes} bytes for shape {shape}, got {len(raw)}"
        )
    values = np.frombuffer(raw, dtype="<f8").astype(np.float64).reshape(shape)
    if not np.all(np.isfinite(values)):
        bad = np.argwhere(~np.isfinite(values))[0]
        raise ExportError(f"{where}.data: non-finite value at index {tuple(int(i) for i in bad)}")
    return values


# --------------------------------------------------------------------------- interpolation


def _locate(knots: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval index and fraction of each ``x`` (already inside the knot range)."""
    i = np.searchsorted(knots, x, side="right") - 1
    np.clip(i, 0, knots.size - 2, out=i)
    lo = knots[i]
    t = (x - lo) / (knots[i + 1] - lo)
    return i, t


def interpolate(knots: Sequence[np.ndarray], values: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of a tensor-grid table (the vectorized path).

    Parameters
    ----------
    knots : sequence of k ndarray
        Strictly increasing knots of each axis, at least two each.
    values : ndarray, shape (n_1, ..., n_k, m)
        Table values at the knots.
    X : ndarray, shape (n, k)
        Points, already clipped to the knot ranges.

    Returns
    -------
    ndarray, shape (n, m)
    """
    k = len(knots)
    n = X.shape[0]
    m = values.shape[-1]
    grid = values.shape[:-1]
    flat = values.reshape(-1, m)
    strides = [math.prod(grid[a + 1 :]) for a in range(k)]
    base = np.zeros(n, dtype=np.intp)
    fracs = []
    for a in range(k):
        i, t = _locate(knots[a], np.ascontiguousarray(X[:, a]))
        base += i * strides[a]
        fracs.append(t)
    out = np.zeros((n, m))
    for corner in range(1 << k):
        w = np.ones(n)
        offset = 0
        for a in range(k):
            if corner >> (k - 1 - a) & 1:
                w *= fracs[a]
                offset += strides[a]
            else:
                w *= 1.0 - fracs[a]
        out += w[:, None] * flat[base + offset]
    return out


# --------------------------------------------------------------------------- validation


def _require(cond: bool, message: str) -> None:
    if not cond:
        raise ExportError(message)


def _number(value: Any, where: str) -> float:
    _require(
        isinstance(value, int | float) and not isinstance(value, bool),
        f"{where}: expected a number, got {value!r}",
    )
    f = float(value)
    _require(math.isfinite(f), f"{where}: expected a finite number, got {value!r}")
    return f


def _name(value: Any, where: str) -> str:
    _require(isinstance(value, str) and value != "", f"{where}: expected a name, got {value!r}")
    return value


def _matrix(value: Any, cols: int, where: str) -> np.ndarray:
    _require(isinstance(value, list), f"{where}: expected a list of rows, got {value!r:.60}")
    for r, row in enumerate(value):
        _require(
            isinstance(row, list) and len(row) == cols,
            f"{where}[{r}]: expected a list of {cols} numbers, got {row!r:.60}",
        )
        for c, v in enumerate(row):
            _number(v, f"{where}[{r}][{c}]")
    return np.array(value, dtype=np.float64).reshape(len(value), cols)


class _Content:
    """The validated, decoded fields of an artifact's ``content`` object."""

    def __init__(self, content: Any, where: str) -> None:
        _require(isinstance(content, dict), f"{where}: expected an object")
        self.raw = content
        inputs = content.get("inputs")
        _require(
            isinstance(inputs, list) and len(inputs) >= 1,
            f"{where}.inputs: expected a non-empty list of input objects",
        )
        outputs = content.get("outputs")
        _require(
            isinstance(outputs, list) and len(outputs) >= 1,
            f"{where}.outputs: expected a non-empty list of output objects",
        )
        self.input_names: list[str] = []
        self.input_units: list[str] = []
        self.knots: list[np.ndarray] = []
        for a, spec in enumerate(inputs):
            w = f"{where}.inputs[{a}]"
            _require(isinstance(spec, dict), f"{w}: expected an object")
            self.input_names.append(_name(spec.get("name"), f"{w}.name"))
            self.input_units.append(str(spec.get("unit", "")))
            knots = spec.get("knots")
            _require(
                isinstance(knots, list) and len(knots) >= 2,
                f"{w}.knots: expected a list of at least 2 numbers",
            )
            arr = np.array([_number(v, f"{w}.knots[{i}]") for i, v in enumerate(knots)])
            steps = np.diff(arr)
            if not np.all(steps > 0):
                i = int(np.argmax(~(steps > 0)))
                raise ExportError(
                    f"{w}.knots[{i + 1}]: knots must increase strictly, got "
                    f"{arr[i]!r} then {arr[i + 1]!r}"
                )
            rng = spec.get("range")
            _require(
                isinstance(rng, list) and len(rng) == 2,
                f"{w}.range: expected [low, high], got {rng!r}",
            )
            lo, hi = _number(rng[0], f"{w}.range[0]"), _number(rng[1], f"{w}.range[1]")
            _require(
                lo == arr[0] and hi == arr[-1],
                f"{w}.range: expected the first and last knot [{arr[0]!r}, {arr[-1]!r}], "
                f"got [{lo!r}, {hi!r}]",
            )
            self.knots.append(arr)
        self.output_names: list[str] = []
        self.output_units: list[str] = []
        self.output_ranges: list[tuple[float, float]] = []
        for j, spec in enumerate(outputs):
            w = f"{where}.outputs[{j}]"
            _require(isinstance(spec, dict), f"{w}: expected an object")
            self.output_names.append(_name(spec.get("name"), f"{w}.name"))
            self.output_units.append(str(spec.get("unit", "")))
            rng = spec.get("range")
            _require(
                isinstance(rng, list) and len(rng) == 2,
                f"{w}.range: expected [low, high], got {rng!r}",
            )
            lo, hi = _number(rng[0], f"{w}.range[0]"), _number(rng[1], f"{w}.range[1]")
            _require(lo < hi, f"{w}.range: expected low < high, got [{lo!r}, {hi!r}]")
            self.output_ranges.append((lo, hi))
        names = self.input_names + self.output_names
        dup = sorted({n for n in names if names.count(n) > 1})
        _require(not dup, f"{where}: variable names must be unique, repeated: {', '.join(dup)}")

        _require(
            content.get("interpolation") == "multilinear",
            f"{where}.interpolation: expected 'multilinear', got {content.get('interpolation')!r}",
        )
        policy = content.get("out_of_range")
        _require(
            policy in OUT_OF_RANGE_POLICIES,
            f"{where}.out_of_range: expected one of {', '.join(OUT_OF_RANGE_POLICIES)}, "
            f"got {policy!r}",
        )
        self.out_of_range: str = policy

        self.values = decode_table(content.get("table"), where=f"{where}.table")
        expected_shape = [a.size for a in self.knots] + [len(self.output_names)]
        _require(
            list(self.values.shape) == expected_shape,
            f"{where}.table.shape: expected {expected_shape} (knots per input, then outputs), "
            f"got {list(self.values.shape)}",
        )

        acc = content.get("accuracy")
        _require(isinstance(acc, dict), f"{where}.accuracy: expected an object")
        self.max_error = _number(acc.get("max_error"), f"{where}.accuracy.max_error")
        self.bound = _number(acc.get("bound"), f"{where}.accuracy.bound")
        _require(
            0 <= self.max_error <= self.bound,
            f"{where}.accuracy: expected 0 <= max_error <= bound, got max_error="
            f"{self.max_error!r}, bound={self.bound!r}",
        )

        golden = content.get("golden")
        _require(isinstance(golden, dict), f"{where}.golden: expected an object")
        k, m = len(self.input_names), len(self.output_names)
        self.golden_inputs = _matrix(golden.get("inputs"), k, f"{where}.golden.inputs")
        _require(len(self.golden_inputs) >= 1, f"{where}.golden.inputs: expected at least 1 row")
        self.golden_table = _matrix(golden.get("table"), m, f"{where}.golden.table")
        self.golden_engine = _matrix(golden.get("engine"), m, f"{where}.golden.engine")
        n = len(self.golden_inputs)
        for key, arr in (("table", self.golden_table), ("engine", self.golden_engine)):
            _require(
                len(arr) == n,
                f"{where}.golden.{key}: expected {n} rows (one per golden input), got {len(arr)}",
            )
        for key in ("name", "rulebase", "provenance"):
            _require(key in content, f"{where}: missing key {key!r}")


# --------------------------------------------------------------------------- the controller


class FrozenController:
    """A verified frozen controller: evaluate its lookup table.

    Build it with :func:`load` or :func:`loads`, never directly from untrusted data.

    Attributes
    ----------
    name : str
        The rule base's name.
    input_names, output_names : tuple of str
        Variable names in table order.
    input_units, output_units : tuple of str
        Units of the variables (``"1"``, ``"m"``, ``"deg"``).
    input_ranges, output_ranges : dict of str to (float, float)
        Table range of each input (inputs are clipped to it) and declared range of each output.
    knots : tuple of ndarray
        Grid knots of each input axis.
    max_error : float
        Measured maximum absolute error of the table against the live engine, in output units.
    out_of_range : {"clip", "error"}
        Policy for inputs outside ``input_ranges``.
    meta : dict
        Everything informational: name, format version, ``content_sha256``, accuracy,
        provenance (fuzzytune version, creation time, source file and its SHA-256), the
        resolved rule-base description.
    source : str
        Where it was loaded from (for messages).
    """

    def __init__(self, content: _Content, *, source: str, sha256: str, version: int) -> None:
        self.source = source
        self.name = str(content.raw.get("name"))
        self.input_names = tuple(content.input_names)
        self.output_names = tuple(content.output_names)
        self.input_units = tuple(content.input_units)
        self.output_units = tuple(content.output_units)
        self.knots = tuple(k.copy() for k in content.knots)
        for k in self.knots:
            k.setflags(write=False)
        self.input_ranges = {
            n: (float(k[0]), float(k[-1])) for n, k in zip(self.input_names, self.knots)
        }
        self.output_ranges = dict(zip(self.output_names, content.output_ranges))
        self.max_error = content.max_error
        self.out_of_range = content.out_of_range
        self._values = content.values.copy()
        self._values.setflags(write=False)
        self._lo = np.array([k[0] for k in self.knots])
        self._hi = np.array([k[-1] for k in self.knots])
        self._counts = [0] * len(self.input_names)
        raw = content.raw
        self.meta: dict[str, Any] = {
            "name": self.name,
            "format": FORMAT_NAME,
            "version": version,
            "content_sha256": sha256,
            "accuracy": json.loads(json.dumps(raw.get("accuracy"))),
            "provenance": json.loads(json.dumps(raw.get("provenance"))),
            "rulebase": json.loads(json.dumps(raw.get("rulebase"))),
            "table_shape": list(self._values.shape),
            "source": source,
        }
        # One flat list of Python floats per output: the generic scalar path indexes them
        # (two inputs use the cell coefficients of _cell_coefficients instead).
        self._flat: list[list[float]] = (
            []
            if len(self.input_names) == 2
            else [self._values[..., j].ravel().tolist() for j in range(len(self.output_names))]
        )
        self._cells: list[array] | None = None
        self._step: Callable[..., float] = self._make_step()
        self._point: Callable[[Sequence[float]], tuple[float, ...]] = self._make_point()

    # ------------------------------------------------------------------ public API

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_names)

    @property
    def table_shape(self) -> tuple[int, ...]:
        """Knots per input axis, then the number of outputs."""
        return tuple(self._values.shape)

    @property
    def table(self) -> np.ndarray:
        """The table values, shape ``table_shape``: ``table[i_1, ..., i_k, j]`` is output ``j``
        at knot ``(knots[0][i_1], ..., knots[k-1][i_k])`` (read-only)."""
        return self._values

    @property
    def clip_counts(self) -> dict[str, int]:
        """How many evaluated points had each input clipped to its range (since reset)."""
        return dict(zip(self.input_names, self._counts))

    def reset_counts(self) -> None:
        """Set every clip count back to zero."""
        for i in range(len(self._counts)):
            self._counts[i] = 0

    #: whether the live path keeps a state (a rule-base artifact with ``hold_previous``
    #: outputs); a table never does
    stateful = False

    def reset(self) -> None:
        """Forget the live path's state (previous values); a table has none: nothing to do."""

    @property
    def step(self) -> Callable[..., float]:
        """Evaluate one point given by input name; return the single output.

        ``ctrl.step(zncc=0.6, depth=1.2) -> float``: the hot path, a closure specialised at
        load time (pure-Python float math, ``bisect`` on non-uniform axes). For a rule-base
        artifact with ``hold_previous`` outputs (``stateful``) it is the live path: it reads
        and updates the previous values (``reset()`` forgets them).

        Parameters
        ----------
        **inputs : float
            One value per input name, in the inputs' units.

        Returns
        -------
        float
            The output (``step_deg`` for the vergence controller).

        Raises
        ------
        EngineError
            A missing or unknown input name, a NaN (or non-numeric) value, an out-of-range
            value under the ``error`` policy, or a controller with more than one output.
        """
        return self._step

    def evaluate_point(self, x: Sequence[float]) -> tuple[float, ...]:
        """Evaluate one point given in ``input_names`` order; return every output (the live
        path of a ``stateful`` artifact, as :attr:`step`; ``evaluate`` never holds across calls).

        Parameters
        ----------
        x : sequence of float, length k
            Input values in ``input_names`` order.

        Returns
        -------
        tuple of float, length m
        """
        return self._point(x)

    def evaluate(self, X: Any) -> np.ndarray:
        """Evaluate a batch (the vectorized path).

        Parameters
        ----------
        X : mapping, DataFrame or array_like
            ``{name: number or (n,) array}`` or a DataFrame: inputs read by NAME (every input
            name exactly once: a missing or an extra name is refused). An array ``(n, k)`` or
            ``(k,)`` is positional, in ``input_names`` order.

        Returns
        -------
        ndarray, shape (n, m) (or (m,) for a 1-D ``X`` or a mapping of numbers)

        Raises
        ------
        EngineError
            Missing or extra names, non-numeric values (strings, booleans, None), wrong
            shape, NaN values, or out-of-range values under the ``error`` policy.
        """
        arr, single = self._batch(X)
        nan = np.isnan(arr)
        if nan.any():
            row, col = (int(v) for v in np.argwhere(nan)[0])
            raise EngineError(
                f"{self.source}: input {self.input_names[col]!r} is NaN at row {row}; "
                "refusing to evaluate (fail safe)"
            )
        below = arr < self._lo
        above = arr > self._hi
        out = below | above
        if out.any():
            if self.out_of_range == "error":
                row, col = (int(v) for v in np.argwhere(out)[0])
                raise EngineError(self._range_message(self.input_names[col], arr[row, col], row))
            for a, c in enumerate(out.sum(axis=0)):
                self._counts[a] += int(c)
            arr = np.clip(arr, self._lo, self._hi)
        y = self._values_at(arr)
        return y[0] if single else y

    def _values_at(self, arr: np.ndarray) -> np.ndarray:
        """The outputs at checked, clipped points ``arr (n, k)`` -> ``(n, m)``."""
        return interpolate(self.knots, self._values, arr)

    def _batch(self, X: Any) -> tuple[np.ndarray, bool]:
        """Any accepted batch form -> (float64 array (n, k) in input order, 1-D flag)."""
        k = self.n_inputs
        names = self.input_names
        columns: Any = getattr(X, "columns", None)
        if isinstance(X, Mapping) or (columns is not None and hasattr(X, "to_numpy")):
            given = [str(c) for c in (X.keys() if isinstance(X, Mapping) else columns)]
            missing = [n for n in names if n not in given]
            extra = [c for c in given if c not in names]
            if missing or extra or len(given) != len(set(given)):
                parts = [f"missing {', '.join(missing)}"] if missing else []
                parts += [f"unexpected {', '.join(extra)}"] if extra else []
                if not parts:
                    parts = ["a name given twice"]
                raise EngineError(
                    f"{self.source}: evaluate() reads inputs by name and expects exactly "
                    f"{', '.join(names)}; {'; '.join(parts)}"
                )
            cols = []
            for n in names:
                col = X[n]
                col = col.to_numpy() if hasattr(col, "to_numpy") else col
                cols.append(self._numeric(col, n))
            if any(c.ndim > 1 for c in cols):
                bad = next(n for n, c in zip(names, cols) if c.ndim > 1)
                raise EngineError(
                    f"{self.source}: input {bad!r} must be a number or a 1-D array of numbers"
                )
            single = all(c.ndim == 0 for c in cols)
            try:
                stacked = np.stack(np.broadcast_arrays(*(np.atleast_1d(c) for c in cols)), axis=1)
            except ValueError:
                lengths = ", ".join(f"{n}: {np.size(c)}" for n, c in zip(names, cols))
                raise EngineError(
                    f"{self.source}: input arrays have different lengths ({lengths})"
                ) from None
            return stacked, single
        arr = self._numeric(X, None)
        single = arr.ndim == 1
        if single:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != k:
            raise EngineError(
                f"{self.source}: evaluate() expects X of shape (n, {k}) in the order "
                f"{', '.join(names)} (or a mapping / DataFrame by name), got shape {arr.shape}"
            )
        return arr, single

    def _numeric(self, value: Any, name: str | None) -> np.ndarray:
        """``value`` as a float64 array; strings, booleans, None and objects are refused."""
        what = f"input {name!r}" if name is not None else "evaluate() input"
        try:
            raw = np.asarray(value)
        except (TypeError, ValueError):
            raw = None
        if raw is None or raw.dtype.kind not in "iuf":
            kind = "non-numeric" if raw is None else f"{raw.dtype} ({raw.dtype.kind})"
            raise EngineError(
                f"{self.source}: {what} must be real numbers, got {kind} values "
                f"({value!r:.60}); refusing to evaluate (fail safe)"
            )
        return raw.astype(np.float64, copy=False)

    def __repr__(self) -> str:
        shape = "x".join(str(s) for s in self._values.shape[:-1])
        return (
            f"FrozenController({self.name!r}, inputs={list(self.input_names)}, "
            f"outputs={list(self.output_names)}, table={shape}, max_error={self.max_error:.3g})"
        )

    # ------------------------------------------------------------------ internals

    def _range_message(self, name: str, value: float, row: int | None = None) -> str:
        lo, hi = self.input_ranges[name]
        at = f" at row {row}" if row is not None else ""
        return (
            f"{self.source}: input {name!r} = {value!r}{at} is outside its range [{lo!r}, {hi!r}] "
            "and the controller's out_of_range policy is 'error'"
        )

    def _bad_inputs(self, given: Mapping[str, Any]) -> EngineError:
        missing = [n for n in self.input_names if n not in given]
        unknown = [n for n in given if n not in self.input_names]
        parts = []
        if missing:
            parts.append(f"missing {', '.join(missing)}")
        if unknown:
            parts.append(f"unknown {', '.join(unknown)}")
        return EngineError(
            f"{self.source}: step() expects the inputs {', '.join(self.input_names)}; "
            + "; ".join(parts)
        )

    def _number(self, name: str, value: Any) -> float:
        """``value`` as a float, or the one-line EngineError for a non-number."""
        try:
            return _scalar(value)
        except TypeError:
            raise self._not_a_number(name, value) from None

    def _not_a_number(self, name: str, value: Any) -> EngineError:
        what = (
            "is NaN"
            if isinstance(value, float) and value != value
            else (f"must be a number, got {type(value).__name__} {value!r:.40}")
        )
        return EngineError(
            f"{self.source}: input {name!r} {what}; refusing to evaluate (fail safe)"
        )

    def _axis_tables(self, a: int) -> tuple[list[float], list[float], bool, float]:
        """Knots, inverse interval widths, uniformity flag and inverse step of axis ``a``."""
        k = self.knots[a]
        knots = [float(v) for v in k]
        inv = [1.0 / (knots[i + 1] - knots[i]) for i in range(len(knots) - 1)]
        span = knots[-1] - knots[0]
        ideal = np.linspace(knots[0], knots[-1], len(knots))
        uniform = bool(np.max(np.abs(k - ideal)) <= 1e-12 * span)
        return knots, inv, uniform, (len(knots) - 1) / span

    def _make_step(self) -> Callable[..., float]:
        if self.n_outputs != 1:
            outs = ", ".join(self.output_names)

            def step_multi(**inputs: float) -> float:
                raise EngineError(
                    f"{self.source}: step() returns one output but this controller has "
                    f"{self.n_outputs} ({outs}); use evaluate_point()"
                )

            return step_multi
        if self.n_inputs == 2:
            return self._make_step2()
        if self.n_inputs == 3:
            return self._make_step3()
        names = self.input_names
        point = self._make_point()
        bad = self._bad_inputs

        def step_general(**inputs: float) -> float:
            try:
                x = [inputs[n] for n in names]
            except KeyError:
                raise bad(inputs) from None
            if len(inputs) != len(names):
                raise bad(inputs)
            return point(x)[0]

        return step_general

    def _cell_coefficients(self) -> list[array]:
        """Per output, the bilinear coefficients of every cell of a 2-D table, cell-major.

        Cell ``(i, j)`` holds ``a, b, c, d`` at ``4 * (i * (n1 - 1) + j)`` so that
        ``f = a + b tx + c ty + d tx ty``: one contiguous block per step (one cache line)
        instead of four scattered table values.
        """
        if self._cells is None:
            cells = []
            for j in range(self.n_outputs):
                v = self._values[..., j]
                a = v[:-1, :-1]
                b = v[1:, :-1] - a
                c = v[:-1, 1:] - a
                d = v[1:, 1:] - v[1:, :-1] - v[:-1, 1:] + a
                cells.append(array("d", np.stack([a, b, c, d], axis=-1).ravel().tobytes()))
            self._cells = cells
        return self._cells

    def _make_step2(self) -> Callable[..., float]:
        """The hot path for two inputs and one output: pure-Python float math, bisect, cells."""
        name0, name1 = self.input_names
        K0, W0, uni0, inv0 = self._axis_tables(0)
        K1, W1, uni1, inv1 = self._axis_tables(1)
        lo0, hi0, last0 = K0[0], K0[-1], len(K0) - 2
        lo1, hi1, last1 = K1[0], K1[-1], len(K1) - 2
        m1 = len(K1) - 1
        C = self._cell_coefficients()[0]
        counts = self._counts
        clip = self.out_of_range == "clip"
        bad = self._bad_inputs
        nan = self._not_a_number
        number = self._number
        range_message = self._range_message

        def step(**inputs: float) -> float:
            if len(inputs) != 2:
                raise bad(inputs)
            try:
                x = inputs[name0]
                y = inputs[name1]
            except KeyError:
                raise bad(inputs) from None
            if type(x) is not float:
                x = number(name0, x)
            if type(y) is not float:
                y = number(name1, y)
            if x != x:
                raise nan(name0, x)
            if y != y:
                raise nan(name1, y)
            if x < lo0 or x > hi0:
                if not clip:
                    raise EngineError(range_message(name0, x))
                x = lo0 if x < lo0 else hi0
                counts[0] += 1
            if y < lo1 or y > hi1:
                if not clip:
                    raise EngineError(range_message(name1, y))
                y = lo1 if y < lo1 else hi1
                counts[1] += 1
            if uni0:
                i = int((x - lo0) * inv0)
            else:
                i = bisect_right(K0, x) - 1
            if i > last0:
                i = last0
            if uni1:
                j = int((y - lo1) * inv1)
            else:
                j = bisect_right(K1, y) - 1
            if j > last1:
                j = last1
            tx = (x - K0[i]) * W0[i]
            ty = (y - K1[j]) * W1[j]
            q = 4 * (i * m1 + j)
            return C[q] + tx * (C[q + 1] + C[q + 3] * ty) + C[q + 2] * ty

        return step

    def _make_step3(self) -> Callable[..., float]:
        """The hot path for three inputs and one output: trilinear, pure-Python float math."""
        names = self.input_names
        name0, name1, name2 = names
        K0, W0, uni0, inv0 = self._axis_tables(0)
        K1, W1, uni1, inv1 = self._axis_tables(1)
        K2, W2, uni2, inv2 = self._axis_tables(2)
        lo0, hi0, last0 = K0[0], K0[-1], len(K0) - 2
        lo1, hi1, last1 = K1[0], K1[-1], len(K1) - 2
        lo2, hi2, last2 = K2[0], K2[-1], len(K2) - 2
        s1 = len(K2)
        s0 = len(K1) * s1
        F = self._flat[0]
        counts = self._counts
        clip = self.out_of_range == "clip"
        bad = self._bad_inputs
        nan = self._not_a_number
        number = self._number
        range_message = self._range_message

        def step(**inputs: float) -> float:
            if len(inputs) != 3:
                raise bad(inputs)
            try:
                x = inputs[name0]
                y = inputs[name1]
                z = inputs[name2]
            except KeyError:
                raise bad(inputs) from None
            if type(x) is not float:
                x = number(name0, x)
            if type(y) is not float:
                y = number(name1, y)
            if type(z) is not float:
                z = number(name2, z)
            if x != x:
                raise nan(name0, x)
            if y != y:
                raise nan(name1, y)
            if z != z:
                raise nan(name2, z)
            if x < lo0 or x > hi0:
                if not clip:
                    raise EngineError(range_message(name0, x))
                x = lo0 if x < lo0 else hi0
                counts[0] += 1
            if y < lo1 or y > hi1:
                if not clip:
                    raise EngineError(range_message(name1, y))
                y = lo1 if y < lo1 else hi1
                counts[1] += 1
            if z < lo2 or z > hi2:
                if not clip:
                    raise EngineError(range_message(name2, z))
                z = lo2 if z < lo2 else hi2
                counts[2] += 1
            i = int((x - lo0) * inv0) if uni0 else bisect_right(K0, x) - 1
            if i > last0:
                i = last0
            j = int((y - lo1) * inv1) if uni1 else bisect_right(K1, y) - 1
            if j > last1:
                j = last1
            k = int((z - lo2) * inv2) if uni2 else bisect_right(K2, z) - 1
            if k > last2:
                k = last2
            tx = (x - K0[i]) * W0[i]
            ty = (y - K1[j]) * W1[j]
            tz = (z - K2[k]) * W2[k]
            q = i * s0 + j * s1 + k
            r = q + s0
            a = F[q] + tz * (F[q + 1] - F[q])
            b = F[q + s1] + tz * (F[q + s1 + 1] - F[q + s1])
            c = F[r] + tz * (F[r + 1] - F[r])
            d = F[r + s1] + tz * (F[r + s1 + 1] - F[r + s1])
            a += ty * (b - a)
            c += ty * (d - c)
            return a + tx * (c - a)

        return step

    def _make_point(self) -> Callable[[Sequence[float]], tuple[float, ...]]:
        """Pure-Python scalar path for any number of inputs and outputs."""
        k, m = self.n_inputs, self.n_outputs
        axes = [self._axis_tables(a) for a in range(k)]
        grid = self._values.shape[:-1]
        strides = [math.prod(grid[a + 1 :]) for a in range(k)]
        if k == 2:
            return self._make_point2()
        flats = self._flat
        corners = []
        for corner in range(1 << k):
            bits = [corner >> (k - 1 - a) & 1 for a in range(k)]
            corners.append((sum(b * s for b, s in zip(bits, strides)), bits))
        counts = self._counts
        clip = self.out_of_range == "clip"
        names = self.input_names
        nan = self._not_a_number
        number = self._number
        range_message = self._range_message
        source = self.source

        def point(x: Sequence[float]) -> tuple[float, ...]:
            if not hasattr(x, "__len__") or len(x) != k:
                raise EngineError(
                    f"{source}: expected {k} input values ({', '.join(names)}), got {len(x)}"
                )
            base = 0
            fr = []
            for a in range(k):
                v = x[a]
                if type(v) is not float:
                    v = number(names[a], v)
                if v != v:
                    raise nan(names[a], v)
                K, W, uni, inv = axes[a]
                if v < K[0] or v > K[-1]:
                    if not clip:
                        raise EngineError(range_message(names[a], v))
                    v = K[0] if v < K[0] else K[-1]
                    counts[a] += 1
                i = int((v - K[0]) * inv) if uni else bisect_right(K, v) - 1
                if i > len(K) - 2:
                    i = len(K) - 2
                base += i * strides[a]
                fr.append((v - K[i]) * W[i])
            acc = [0.0] * m
            for offset, bits in corners:
                w = 1.0
                for a in range(k):
                    w *= fr[a] if bits[a] else 1.0 - fr[a]
                if w != 0.0:
                    at = base + offset
                    for j in range(m):
                        acc[j] += w * flats[j][at]
            return tuple(acc)

        return point

    def _make_point2(self) -> Callable[[Sequence[float]], tuple[float, ...]]:
        """The scalar path for two inputs and any number of outputs."""
        name0, name1 = self.input_names
        K0, W0, uni0, inv0 = self._axis_tables(0)
        K1, W1, uni1, inv1 = self._axis_tables(1)
        lo0, hi0, last0 = K0[0], K0[-1], len(K0) - 2
        lo1, hi1, last1 = K1[0], K1[-1], len(K1) - 2
        m1 = len(K1) - 1
        cells = self._cell_coefficients()
        counts = self._counts
        clip = self.out_of_range == "clip"
        nan = self._not_a_number
        number = self._number
        range_message = self._range_message
        source = self.source

        def point(x: Sequence[float]) -> tuple[float, ...]:
            if not hasattr(x, "__len__") or len(x) != 2:
                raise EngineError(
                    f"{source}: expected 2 input values ({name0}, {name1}), got {len(x)}"
                )
            u = x[0]
            if type(u) is not float:
                u = number(name0, u)
            v = x[1]
            if type(v) is not float:
                v = number(name1, v)
            if u != u:
                raise nan(name0, u)
            if v != v:
                raise nan(name1, v)
            if u < lo0 or u > hi0:
                if not clip:
                    raise EngineError(range_message(name0, u))
                u = lo0 if u < lo0 else hi0
                counts[0] += 1
            if v < lo1 or v > hi1:
                if not clip:
                    raise EngineError(range_message(name1, v))
                v = lo1 if v < lo1 else hi1
                counts[1] += 1
            i = int((u - lo0) * inv0) if uni0 else bisect_right(K0, u) - 1
            if i > last0:
                i = last0
            j = int((v - lo1) * inv1) if uni1 else bisect_right(K1, v) - 1
            if j > last1:
                j = last1
            tx = (u - K0[i]) * W0[i]
            ty = (v - K1[j]) * W1[j]
            q = 4 * (i * m1 + j)
            return tuple(C[q] + tx * (C[q + 1] + C[q + 3] * ty) + C[q + 2] * ty for C in cells)

        return point

    def _verify_golden(self, content: _Content) -> None:
        """Refuse unless the table reproduces the golden vectors on both evaluation paths."""
        spans = np.array([hi - lo for lo, hi in content.output_ranges])
        self._check_golden(
            content.golden_inputs,
            content.golden_table,
            content.golden_engine,
            spans,
            what="the table",
            gap_label="table ",
        )

    def _check_golden(
        self,
        X: np.ndarray,
        stated: np.ndarray,
        engine: np.ndarray,
        spans: np.ndarray,
        *,
        what: str,
        gap_label: str,
    ) -> None:
        """Refuse unless every evaluation path (vectorized, scalar, step) gives the ``stated``
        golden outputs and they are within ``max_error`` of the live ``engine``'s (the
        artifact's counters are left as they were)."""
        saved = list(self._counts)
        try:  # a stateful artifact: each path a sequence of time steps from no previous value
            batch = self.evaluate(X)
            self.reset()
            scalar = np.array([self.evaluate_point(row) for row in X.tolist()])
            if self.n_outputs == 1:
                self.reset()
                single = np.array(
                    [[self.step(**dict(zip(self.input_names, row)))] for row in X.tolist()]
                )
            else:
                single = scalar
        except EngineError as err:
            raise ExportError(
                f"{self.source}: golden vectors cannot be evaluated ({err}); refusing to load"
            ) from None
        finally:
            self._counts[:] = saved
            self.reset()
        tol = GOLDEN_RTOL * np.maximum(spans, 1.0)
        for label, got in (("vectorized", batch), ("scalar", scalar), ("step", single)):
            diff = np.abs(got - stated)
            if np.any(diff > tol):
                r, c = (int(v) for v in np.argwhere(diff > tol)[0])
                raise ExportError(
                    f"{self.source}: golden vector {r} ({self._point_text(X[r])}): {what} "
                    f"({label} path) gives {self.output_names[c]}={got[r, c]!r}, the artifact "
                    f"states {stated[r, c]!r}; refusing to load"
                )
        gap = np.abs(stated - engine)
        limit = self.max_error + tol
        if np.any(gap > limit):
            r, c = (int(v) for v in np.argwhere(gap > limit)[0])
            raise ExportError(
                f"{self.source}: golden vector {r} ({self._point_text(X[r])}): {gap_label}"
                f"{self.output_names[c]}={stated[r, c]!r} differs from the live "
                f"engine's {engine[r, c]!r} by more than the stated max_error "
                f"{self.max_error!r}; refusing to load"
            )

    def _point_text(self, x: np.ndarray) -> str:
        return ", ".join(f"{n}={float(v):.6g}" for n, v in zip(self.input_names, x))


# --------------------------------------------------------------------------- rule-base artifacts

#: Parameters of each input membership kind, in the order a rule-base artifact lists them
#: (the rule-file names of ``docs/rulefile.md``).
MF_PARAMS: dict[str, tuple[str, ...]] = {
    "gauss": ("mean", "sigma"),
    "gauss2": ("mean1", "sigma1", "mean2", "sigma2"),
    "trap": ("a", "b", "c", "d"),
    "tri": ("a", "b", "c"),
    "gbell": ("width", "slope", "center"),
    "sigmoid": ("center", "slope"),
    "dsigmoid": ("center1", "slope1", "center2", "slope2"),
    "psigmoid": ("center1", "slope1", "center2", "slope2"),
    "s": ("a", "b"),
    "z": ("a", "b"),
    "pi": ("a", "b", "c", "d"),
    # a point list: x_1, y_1, x_2, y_2, ... (x non-decreasing, 0 <= y <= 1, >= 1 point)
    "pwl": (),
    # fuzzylite's term classes (version 3; fuzzytune/rulebase/mf_kinds.py formulas)
    "concave": ("inflection", "end"),
    "cosine": ("center", "width"),
    "spike": ("center", "width"),
    "semiellipse": ("start", "end"),
    "binary": ("start", "direction"),
    "arc": ("start", "end"),
    # a formula of x (fuzzylite Function): its parsed tree under "formula", never text
    "function": (),
}
#: Kinds a version-2 artifact may hold (the others need version 3).
MF_KINDS_V2 = (
    "gauss", "gauss2", "trap", "tri", "gbell", "sigmoid", "dsigmoid", "psigmoid", "s", "z", "pi",
    "pwl",
)  # fmt: skip
AND_METHODS = ("min", "prod")
OR_METHODS = ("max", "probor")
IMPLICATIONS = ("min", "prod")
AGGREGATIONS = ("max", "min", "sum", "probor")
DEFUZZIFICATIONS = ("centroid", "bisector", "mom", "som", "lom")
#: How a rule-base artifact's output is defuzzified (docs/frozen.md, "Rule-base artifacts").
OUTPUT_MODES = ("pieces", "sampled", "moments", "sugeno", "singleton", "tsukamoto", "none")
SUGENO_METHODS = ("wtaver", "wtsum")
SINGLETON_METHODS = ("centroid", "mom", "som", "lom", "wtaver", "wtsum")
#: "Maximal" for mom/som/lom of singletons: h >= (1 - MAX_RTOL) max h (the engine's MAX_RTOL).
MAX_RTOL = 1e-12
#: Most rules, literals per rule program and stack depth of one program (bounded buffers in C).
MAX_RULES = 100_000
MAX_PROGRAM = 4096
MAX_STACK = 64
#: Highest rule stage (chained rules; ``docs/rulefile.md``: 0..1000).
MAX_STAGE = 1000
#: Most samples of a sampled output (as the engine's MAX_SAMPLED_RESOLUTION).
MAX_RESOLUTION = 2_000_001


# ---- version 3: fuzzylite's norms and hedges (fuzzytune/rulebase/norms.py, mf_kinds.HEDGES:
# the same formulas, operation for operation, so the results agree with the engine's bits)


def _hamacher_product(a: Any, b: Any) -> Any:
    s = a + b
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s != 0.0, (a * b) / (s - a * b), 0.0)


def _hamacher_sum(a: Any, b: Any) -> Any:
    ab = a * b
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(ab != 1.0, (1.0 - a) * (1.0 - b) / (1.0 - ab), 0.0)
    return np.clip(1.0 - q, 0.0, 1.0)


def _hamacher_product_f(a: float, b: float) -> float:
    s = a + b
    return (a * b) / (s - a * b) if s != 0.0 else 0.0


def _hamacher_sum_f(a: float, b: float) -> float:
    ab = a * b
    q = (1.0 - a) * (1.0 - b) / (1.0 - ab) if ab != 1.0 else 0.0
    y = 1.0 - q
    return 0.0 if y < 0.0 else (1.0 if y > 1.0 else y)


Norm = Callable[[Any, Any], Any]
#: and-norms (T-norms) on arrays: name -> f(a, b)
TNORMS: dict[str, Norm] = {
    "min": np.minimum,
    "prod": np.multiply,
    "bounded_difference": lambda a, b: np.maximum(0.0, a + b - 1.0),
    "drastic_product": lambda a, b: np.where(np.maximum(a, b) == 1.0, np.minimum(a, b), 0.0),
    "einstein_product": lambda a, b: (a * b) / (2.0 - (a + b - a * b)),
    "hamacher_product": _hamacher_product,
    "nilpotent_minimum": lambda a, b: np.where(a + b > 1.0, np.minimum(a, b), 0.0),
}
#: or-norms (S-norms) on arrays
SNORMS: dict[str, Norm] = {
    "max": np.maximum,
    "probor": lambda a, b: a + b - a * b,
    "bounded_sum": lambda a, b: np.minimum(1.0, a + b),
    "drastic_sum": lambda a, b: np.where(np.minimum(a, b) == 0.0, np.maximum(a, b), 1.0),
    "einstein_sum": lambda a, b: (a + b) / (1.0 + a * b),
    "hamacher_sum": _hamacher_sum,
    "nilpotent_maximum": lambda a, b: np.where(a + b < 1.0, np.maximum(a, b), 1.0),
    "normalized_sum": lambda a, b: (a + b) / np.maximum(1.0, a + b),
}
#: the same norms on Python floats (the scalar path)
NORMS_SCALAR: dict[str, Callable[[float, float], float]] = {
    "min": lambda a, b: a if a <= b else b,
    "prod": lambda a, b: a * b,
    "bounded_difference": lambda a, b: max(0.0, a + b - 1.0),
    "drastic_product": lambda a, b: min(a, b) if max(a, b) == 1.0 else 0.0,
    "einstein_product": lambda a, b: (a * b) / (2.0 - (a + b - a * b)),
    "hamacher_product": _hamacher_product_f,
    "nilpotent_minimum": lambda a, b: min(a, b) if a + b > 1.0 else 0.0,
    "max": lambda a, b: a if a >= b else b,
    "probor": lambda a, b: a + b - a * b,
    "bounded_sum": lambda a, b: min(1.0, a + b),
    "drastic_sum": lambda a, b: max(a, b) if min(a, b) == 0.0 else 1.0,
    "einstein_sum": lambda a, b: (a + b) / (1.0 + a * b),
    "hamacher_sum": _hamacher_sum_f,
    "nilpotent_maximum": lambda a, b: max(a, b) if a + b < 1.0 else 1.0,
    "normalized_sum": lambda a, b: (a + b) / max(1.0, a + b),
}
#: implications of a sampled output: min, prod or another T-norm (version 3)
ALL_IMPLICATIONS = tuple(TNORMS)
#: aggregations of a sampled output: the four, or another S-norm (version 3)
ALL_AGGREGATIONS = AGGREGATIONS + tuple(n for n in SNORMS if n not in AGGREGATIONS)
#: defuzzifications of a sampled output (mom_first: fuzzylite 5/6's first-plateau mom)
SAMPLED_DEFUZZIFICATIONS = DEFUZZIFICATIONS + ("mom_first",)


def _hedge_extremely(y: Any) -> Any:
    return np.where(y <= 0.5, 2.0 * y * y, 1.0 - 2.0 * (1.0 - y) * (1.0 - y))


def _hedge_seldom(y: Any) -> Any:
    return np.where(y <= 0.5, np.sqrt(0.5 * y), 1.0 - np.sqrt(0.5 * (1.0 - y)))


#: fuzzylite's hedges on arrays (mf_kinds.HEDGES)
HEDGES: dict[str, Callable[[Any], Any]] = {
    "any": np.ones_like,
    "extremely": _hedge_extremely,
    "not": lambda y: 1.0 - y,
    "seldom": _hedge_seldom,
    "somewhat": np.sqrt,
    "very": lambda y: y * y,
}


def hedge_power(name: str) -> float | None:
    """The exponent P of a ``"power P"`` hedge (Octave's hedges: y^P), None for other names."""
    if not name.startswith("power "):
        return None
    try:
        p = float(name[len("power ") :])
    except ValueError:
        return None
    return p if math.isfinite(p) and p > 0 else None


def hedge_function(name: str) -> Callable[[Any], Any]:
    """A (validated) hedge name's function of the degree: :data:`HEDGES`, or ``y ** P``."""
    p = hedge_power(name)
    if p is None:
        return HEDGES[name]
    return lambda y: np.power(y, p)


def _hedge_names(value: Any, where: str, *, allow_empty: bool) -> tuple[str, ...]:
    _require(
        isinstance(value, list) and (allow_empty or len(value) >= 1) and len(value) <= MAX_STACK,
        f"{where}: expected a list of {'0' if allow_empty else '1'} to {MAX_STACK} hedge names "
        f"({', '.join(HEDGES)}, power P), got {value!r:.60}",
    )
    for i, h in enumerate(value):
        _require(
            h in HEDGES or (isinstance(h, str) and hedge_power(h) is not None),
            f"{where}[{i}]: expected one of {', '.join(HEDGES)} or 'power P' (P a finite "
            f"number > 0), got {h!r:.40}",
        )
    return tuple(str(h) for h in value)


def _apply_hedges(y: np.ndarray, hedges: Sequence[str]) -> np.ndarray:
    """An input term's hedges on its base degrees: right to left, as mf_kinds.evaluate_term
    (the base is clipped, the hedges are not)."""
    for name in reversed(hedges):
        y = np.asarray(hedge_function(name)(y), dtype=np.float64)
    return y


#: Tsukamoto outputs (version 3; fuzzytune/rulebase/tsukamoto.py): methods and term kinds
TSUKAMOTO_METHODS = ("wtaver", "wtsum", "wtaver_fl6", "wtsum_fl6")
TSUKAMOTO_KINDS = ("trap", "sigmoid", "s", "z", "concave", "arc")  # arc: not under _fl6
_FL_MACHEPS = 1e-6  # fuzzylite's Op::isEq tolerance


def _trap_direction(p: Sequence[float], lo: float, hi: float) -> int:
    """+1 rising (fuzzylite's Ramp: c at or past the range's top), -1 falling, 0 neither."""
    rising = p[2] >= hi and p[1] > lo
    falling = p[1] <= lo and p[2] < hi
    return 1 if rising else -1 if falling else 0


def _tsukamoto_problem(kind: str, p: Sequence[float], lo: float, hi: float) -> str | None:
    if kind == "trap" and _trap_direction(p, lo, hi) == 0:
        return (
            "a trap is a Tsukamoto conclusion only with one shoulder open on the range "
            "(c >= high rising, or b <= low falling)"
        )
    if kind in ("s", "z") and not p[0] < p[1]:
        return f"an {kind} term needs a < b to be monotonic"
    return None


def _tsukamoto_shape(kind: str, p: Sequence[float], w: np.ndarray, fl6: bool) -> np.ndarray:
    a, b = p[0], p[1]
    d = b - a
    rising = kind == "s"
    if fl6:  # fuzzylite 5/6: two candidates, the one whose degree is nearer w
        lo_root, hi_root = np.sqrt(w * d * d / 2.0), np.sqrt(d * d * (w - 1.0) / -2.0)
        first = a + (lo_root if rising else hi_root)
        second = b + (hi_root if rising else lo_root)
        near = np.abs(w - membership(kind, p, first)) < np.abs(w - membership(kind, p, second))
        return np.where(near, first, second)
    low = w <= 0.5
    if rising:
        return np.where(low, a + d * np.sqrt(w / 2.0), b - d * np.sqrt((1.0 - w) / 2.0))
    return np.where(low, b - d * np.sqrt(w / 2.0), a + d * np.sqrt((1.0 - w) / 2.0))


def tsukamoto_value(
    kind: str, p: Sequence[float], w: np.ndarray, lo: float, hi: float, fl6: bool
) -> np.ndarray:
    """The rule values z of a monotonic term at degrees ``0 < w <= 1`` (the formulas of
    :func:`fuzzytune.rulebase.tsukamoto.tsukamoto_value`, operation for operation)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "trap":
            if _trap_direction(p, lo, hi) > 0:
                return p[0] + (p[1] - p[0]) * w
            return p[3] - (p[3] - p[2]) * w
        if kind == "sigmoid":
            z = p[0] + np.log(1.0 / w - 1.0) / -p[1]
            if fl6:
                up = p[1] >= 0
                z = np.where(np.abs(w - 1.0) < _FL_MACHEPS, hi if up else lo, z)
                z = np.where(np.abs(w) < _FL_MACHEPS, lo if up else hi, z)
            return np.asarray(z, dtype=np.float64)
        if kind in ("s", "z"):
            return _tsukamoto_shape(kind, p, w, fl6)
        if kind == "concave":
            i, e = p[0], p[1]
            at = membership(kind, p, w) if fl6 else w
            return (i - e) / at + 2.0 * e - i
        s, e = p[0], p[1]  # arc
        sign = -1.0 if s < e else 1.0
        return e + sign * abs(e - s) * np.sqrt(1.0 - w * w)


# ---- version 3: fuzzylite Function terms, their parsed tree (fuzzytune/rulebase/expression.py
# grammar; the same numpy functions, so the engine's values): never text, never eval

#: most nodes of one formula tree
MAX_FORMULA_NODES = 4096
_FORMULA_TAGS = ("num", "var", "un", "bin", "seq", "call")


def _cmp(fn: Callable[[Any, Any], Any]) -> Callable[[Any, Any], Any]:
    return lambda a, b: np.asarray(fn(a, b), dtype=np.float64)


#: name -> (arity, numpy function): expression.FUNCTIONS
FORMULA_FUNCTIONS: dict[str, tuple[int, Callable[..., Any]]] = {
    "gt": (2, _cmp(np.greater)),
    "ge": (2, _cmp(np.greater_equal)),
    "eq": (2, _cmp(np.equal)),
    "neq": (2, _cmp(np.not_equal)),
    "le": (2, _cmp(np.less_equal)),
    "lt": (2, _cmp(np.less)),
    "min": (2, lambda a, b: np.where(np.less(b, a), b, a)),
    "max": (2, lambda a, b: np.where(np.greater(b, a), b, a)),
    "acos": (1, np.arccos),
    "asin": (1, np.arcsin),
    "atan": (1, np.arctan),
    "ceil": (1, np.ceil),
    "cos": (1, np.cos),
    "cosh": (1, np.cosh),
    "exp": (1, np.exp),
    "abs": (1, np.fabs),
    "fabs": (1, np.fabs),
    "floor": (1, np.floor),
    "log": (1, np.log),
    "log10": (1, np.log10),
    "round": (1, np.round),
    "sin": (1, np.sin),
    "sinh": (1, np.sinh),
    "sqrt": (1, np.sqrt),
    "tan": (1, np.tan),
    "tanh": (1, np.tanh),
    "log1p": (1, np.log1p),
    "acosh": (1, np.arccosh),
    "asinh": (1, np.arcsinh),
    "atanh": (1, np.arctanh),
    "pow": (2, np.float_power),
    "atan2": (2, np.arctan2),
    "fmod": (2, np.fmod),
    "pi": (0, lambda: np.float64(np.pi)),
}
FORMULA_BINARY: dict[str, Callable[[Any, Any], Any]] = {
    "+": np.add,
    "-": np.subtract,
    "*": np.multiply,
    "/": np.true_divide,
    "%": np.remainder,
    "^": np.float_power,
    "**": np.float_power,
    "and": _cmp(lambda a, b: np.logical_and(a != 0, b != 0)),
    "or": _cmp(lambda a, b: np.logical_or(a != 0, b != 0)),
}
FORMULA_UNARY: dict[str, Callable[[Any], Any]] = {
    "-": np.negative,
    ".-": np.negative,
    "~": np.negative,
    "+": np.positive,
    ".+": np.positive,
    "!": lambda a: np.asarray(a == 0, dtype=np.float64),
}


def _formula_tree(node: Any, where: str, readable: Sequence[str] | None = None) -> list[Any]:
    """A validated formula tree (JSON lists): ``["num", v]``, ``["var", "x"]``, ``["un", op,
    a]``, ``["bin", op, a, b]``, ``["seq", [ops], [items]]``, ``["call", name, [args]]``.

    ``readable``: the names a Takagi-Sugeno formula term may read (the inputs and the outputs
    declared before its own); None: a membership formula, which reads only ``x``."""
    count = 0

    def walk(n: Any, w: str) -> list[Any]:
        nonlocal count
        count += 1
        _require(count <= MAX_FORMULA_NODES, f"{w}: more than {MAX_FORMULA_NODES} nodes")
        _require(
            isinstance(n, list) and len(n) >= 2 and n[0] in _FORMULA_TAGS,
            f'{w}: expected a formula node ["num"|"var"|"un"|"bin"|"seq"|"call", ...], '
            f"got {n!r:.60}",
        )
        tag = n[0]
        if tag == "num":
            _require(len(n) == 2, f'{w}: expected ["num", value]')
            return ["num", _number(n[1], f"{w}[1]")]
        if tag == "var":
            if readable is None:
                _require(
                    n == ["var", "x"], f"{w}: a membership formula reads only x, got {n!r:.40}"
                )
                return n
            _require(
                len(n) == 2 and isinstance(n[1], str) and n[1] in readable,
                f"{w}: a formula term reads the inputs and the outputs declared before its own "
                f"({', '.join(readable)}), got {n!r:.40}",
            )
            return n
        if tag == "un":
            _require(len(n) == 3, f'{w}: expected ["un", op, operand]')
            return ["un", _choice(n[1], tuple(FORMULA_UNARY), f"{w}[1]"), walk(n[2], f"{w}[2]")]
        if tag == "bin":
            _require(len(n) == 4, f'{w}: expected ["bin", op, left, right]')
            op = _choice(n[1], tuple(FORMULA_BINARY), f"{w}[1]")
            return ["bin", op, walk(n[2], f"{w}[2]"), walk(n[3], f"{w}[3]")]
        _require(len(n) == 3 and isinstance(n[2], list), f"{w}: expected [{tag!r}, ..., [...]]")
        if tag == "seq":
            ops, items = n[1], n[2]
            _require(
                isinstance(ops, list) and len(items) == len(ops) + 1 and len(ops) >= 1,
                f'{w}: expected ["seq", [op, ...], [item, ..., item]] (one more item than ops)',
            )
            ops = [_choice(op, tuple(FORMULA_BINARY), f"{w}[1][{i}]") for i, op in enumerate(ops)]
            return ["seq", ops, [walk(it, f"{w}[2][{i}]") for i, it in enumerate(items)]]
        name = _choice(n[1], tuple(FORMULA_FUNCTIONS), f"{w}[1]")
        arity = FORMULA_FUNCTIONS[name][0]
        _require(len(n[2]) == arity, f"{w}[2]: {name} takes {arity} argument(s), got {len(n[2])}")
        return ["call", name, [walk(a, f"{w}[2][{i}]") for i, a in enumerate(n[2])]]

    return walk(node, where)


def _formula_eval(node: list[Any], x: np.ndarray | Mapping[str, np.ndarray]) -> Any:
    """A validated tree at ``x``: an array (a membership formula's ``x``) or, for a formula
    term, a mapping of each name it reads to its values."""
    tag = node[0]
    if tag == "num":
        return np.float64(node[1])
    if tag == "var":
        return x[node[1]] if isinstance(x, Mapping) else x
    if tag == "un":
        return FORMULA_UNARY[node[1]](_formula_eval(node[2], x))
    if tag == "bin":
        return FORMULA_BINARY[node[1]](_formula_eval(node[2], x), _formula_eval(node[3], x))
    if tag == "seq":  # left to right
        acc = _formula_eval(node[2][0], x)
        for op, item in zip(node[1], node[2][1:]):
            acc = FORMULA_BINARY[op](acc, _formula_eval(item, x))
        return acc
    return FORMULA_FUNCTIONS[node[1]][1](*(_formula_eval(a, x) for a in node[2]))


def _formula_values(tree: list[Any], x: np.ndarray) -> np.ndarray:
    """A function term's degrees at ``x`` (clipped to [0, 1] by :func:`membership`)."""
    with np.errstate(all="ignore"):
        y = np.asarray(_formula_eval(tree, x), dtype=np.float64)
    return np.broadcast_to(y, x.shape).astype(np.float64)


def _needs_v3(version: int, what: str, where: str) -> None:
    _require(
        version >= 3,
        f"{where}: {what} needs a version-3 rule-base artifact, this one says version {version}",
    )


def _geometry() -> Any:
    """The engine's spec-free exact defuzzification kernel (numpy; numba when installed).

    One implementation of the piecewise-linear geometry (docs/engine.md, "The compiled
    kernel"): the rule-base runtime calls it with the static tables its artifact carries.
    """
    import fuzzytune.engines._kernels as kernels  # spec-free: numpy (and numba when installed)

    return kernels


def _defuzzify_samples(method: str, u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The engine's sampled reading of ``y (n, r)`` on ``u (r,)`` (value, empty): its one
    implementation, :func:`fuzzytune.engines._samples.defuzzify_samples` (spec-free)."""
    from fuzzytune.engines._samples import defuzzify_samples

    return defuzzify_samples(method, u, y)


def _logistic(z: np.ndarray) -> np.ndarray:
    e = np.exp(-np.abs(z))
    return np.where(z >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def _s_curve(x: np.ndarray, a: float, b: float) -> np.ndarray:
    y = np.where(x >= b, 1.0, 0.0)
    if b > a:
        mid = 0.5 * (a + b)
        m1 = (x > a) & (x <= mid)
        y = np.where(m1, 2.0 * ((x - a) / (b - a)) ** 2, y)
        m2 = (x > mid) & (x < b)
        y = np.where(m2, 1.0 - 2.0 * ((x - b) / (b - a)) ** 2, y)
    return y


def _trap_curve(x: np.ndarray, a: float, b: float, c: float, d: float) -> np.ndarray:
    y = np.where((x >= b) & (x <= c), 1.0, 0.0)
    if b > a:
        y = np.where((x > a) & (x < b), (x - a) / (b - a), y)
    if d > c:
        y = np.where((x > c) & (x < d), (d - x) / (d - c), y)
    return y


def _pwl_curve(x: np.ndarray, p: Sequence[float]) -> np.ndarray:
    """A point list ``x_1, y_1, x_2, y_2, ...``: linear between points, the end values outside,
    at a vertical step (equal x) the last point's y (docs/rulefile.md, kind pwl)."""
    px = np.asarray(p[0::2], dtype=np.float64)
    py = np.asarray(p[1::2], dtype=np.float64)
    n = px.size
    if n == 1:
        return np.full(x.shape, py[0])
    k = np.clip(np.searchsorted(px, x, side="right"), 1, n - 1)
    x0, x1, y0, y1 = px[k - 1], px[k], py[k - 1], py[k]
    y = y0 + (x - x0) / (x1 - x0) * (y1 - y0)
    y = np.where(x1 > x0, y, y1)
    y = np.where(x >= px[-1], py[-1], y)
    return np.where(x < px[0], py[0], y)


def _concave(x: np.ndarray, p: Sequence[float]) -> np.ndarray:
    i, e = p[0], p[1]
    if i < e:
        return np.where(x < e, (e - i) / (2.0 * e - i - x), 1.0)
    if i > e:
        return np.where(x > e, (i - e) / (i - 2.0 * e + x), 1.0)
    return np.ones_like(x)  # pragma: no cover - refused on load (inflection != end)


def _cosine(x: np.ndarray, p: Sequence[float]) -> np.ndarray:
    c, w = p[0], p[1]
    inside = (x >= c - 0.5 * w) & (x <= c + 0.5 * w)
    return np.where(inside, 0.5 * (1.0 + np.cos(2.0 / w * np.pi * (x - c))), 0.0)


def _semiellipse(x: np.ndarray, p: Sequence[float]) -> np.ndarray:
    s, e = min(p[0], p[1]), max(p[0], p[1])
    r = 0.5 * (e - s)
    c = s + r
    inside = (x >= s) & (x <= e)
    return np.where(inside, np.sqrt(np.maximum(r * r - (x - c) ** 2, 0.0)) / r, 0.0)


def _arc(x: np.ndarray, p: Sequence[float]) -> np.ndarray:
    s, e = p[0], p[1]
    r = e - s
    between = ((s <= x) & (x <= e)) if s < e else ((e <= x) & (x <= s))
    beyond = x > e if s < e else x < e
    arc = np.sqrt(np.maximum(r * r - (x - e) ** 2, 0.0)) / abs(r)
    return np.where(between, arc, np.where(beyond, 1.0, 0.0))


#: fuzzylite's term classes, the formulas of fuzzytune.rulebase.mf_kinds (version 3)
_FUZZYLITE_KINDS: dict[str, Callable[[np.ndarray, Sequence[float]], np.ndarray]] = {
    "concave": _concave,
    "cosine": _cosine,
    "spike": lambda x, p: np.exp(-np.abs(10.0 / p[1] * (x - p[0]))),
    "semiellipse": _semiellipse,
    "binary": lambda x, p: np.where(x >= p[0] if p[1] > 0 else x <= p[0], 1.0, 0.0),
    "arc": _arc,
}


def membership(kind: str, p: Sequence[float], x: np.ndarray) -> np.ndarray:
    """Membership degrees of an input term (``MF_PARAMS`` order), the rule-file formulas."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        if kind == "gauss":
            z = (x - p[0]) / p[1]
            y = np.exp(-0.5 * (z * z))
        elif kind == "gauss2":
            z1 = (x - p[0]) / p[1]
            z2 = (x - p[2]) / p[3]
            # MATLAB's gauss2mf: the left half times the right half (top < 1 if mean1 > mean2)
            y = np.where(x < p[0], np.exp(-0.5 * (z1 * z1)), 1.0) * np.where(
                x > p[2], np.exp(-0.5 * (z2 * z2)), 1.0
            )
        elif kind == "trap":
            y = _trap_curve(x, p[0], p[1], p[2], p[3])
        elif kind == "tri":
            y = _trap_curve(x, p[0], p[1], p[1], p[2])
        elif kind == "gbell":
            y = 1.0 / (1.0 + np.abs((x - p[2]) / p[0]) ** (2.0 * p[1]))
        elif kind == "sigmoid":
            y = _logistic(p[1] * (x - p[0]))
        elif kind == "dsigmoid":
            z1 = p[1] * (x - p[0])
            z2 = p[3] * (x - p[2])
            y = np.abs(
                np.where(
                    (z1 + z2) > 0, _logistic(-z2) - _logistic(-z1), _logistic(z1) - _logistic(z2)
                )
            )
        elif kind == "psigmoid":
            y = _logistic(p[1] * (x - p[0])) * _logistic(p[3] * (x - p[2]))
        elif kind == "s":
            y = _s_curve(x, p[0], p[1])
        elif kind == "z":
            y = 1.0 - _s_curve(x, p[0], p[1])
        elif kind == "pi":
            y = np.minimum(_s_curve(x, p[0], p[1]), 1.0 - _s_curve(x, p[2], p[3]))
        elif kind == "pwl":
            y = _pwl_curve(x, p)
        elif kind in _FUZZYLITE_KINDS:
            y = _FUZZYLITE_KINDS[kind](x, p)
        elif kind == "function":  # p is the validated formula tree
            y = _formula_values(p, x)  # type: ignore[arg-type]
        else:  # pragma: no cover - kinds are validated on load
            raise EngineError(f"unknown membership kind {kind!r}")
    return np.clip(y, 0.0, 1.0)


def _trap_scalar(x: float, a: float, b: float, c: float, d: float) -> float:
    if b <= x <= c:
        return 1.0
    if b > a and a < x < b:
        return (x - a) / (b - a)
    if d > c and c < x < d:
        return (d - x) / (d - c)
    return 0.0


def _gauss_scalar(x: float, mean: float, sigma: float) -> float:
    z = (x - mean) / sigma
    try:
        return math.exp(-0.5 * (z * z))
    except OverflowError:  # pragma: no cover - z * z overflows only beyond 1e154 sigmas
        return 0.0


def _membership_scalar(kind: str, p: Sequence[float], x: float) -> float:
    """:func:`membership` of one float (the scalar path: the same formulas in ``math``)."""
    if kind == "gauss":
        y = _gauss_scalar(x, p[0], p[1])
    elif kind == "trap":
        y = _trap_scalar(x, p[0], p[1], p[2], p[3])
    elif kind == "tri":
        y = _trap_scalar(x, p[0], p[1], p[1], p[2])
    elif kind in _FUZZYLITE_SCALAR:
        y = _FUZZYLITE_SCALAR[kind](x, p)
    else:
        return float(membership(kind, p, np.array([x]))[0])
    return 0.0 if y < 0.0 else (1.0 if y > 1.0 else y)


def _concave_f(x: float, p: Sequence[float]) -> float:
    i, e = p[0], p[1]
    if i < e:
        return (e - i) / (2.0 * e - i - x) if x < e else 1.0
    return (i - e) / (i - 2.0 * e + x) if x > e else 1.0


def _cosine_f(x: float, p: Sequence[float]) -> float:
    c, w = p[0], p[1]
    if c - 0.5 * w <= x <= c + 0.5 * w:
        return 0.5 * (1.0 + math.cos(2.0 / w * math.pi * (x - c)))
    return 0.0


def _semiellipse_f(x: float, p: Sequence[float]) -> float:
    s, e = min(p[0], p[1]), max(p[0], p[1])
    r = 0.5 * (e - s)
    c = s + r
    return math.sqrt(max(r * r - (x - c) ** 2, 0.0)) / r if s <= x <= e else 0.0


def _arc_f(x: float, p: Sequence[float]) -> float:
    s, e = p[0], p[1]
    r = e - s
    between = (s <= x <= e) if s < e else (e <= x <= s)
    if between:
        return math.sqrt(max(r * r - (x - e) ** 2, 0.0)) / abs(r)
    return 1.0 if (x > e if s < e else x < e) else 0.0


#: the fuzzylite kinds on one float (the scalar path; ``math`` for numpy, last-ulp equal)
_FUZZYLITE_SCALAR: dict[str, Callable[[float, Sequence[float]], float]] = {
    "concave": _concave_f,
    "cosine": _cosine_f,
    "spike": lambda x, p: math.exp(-abs(10.0 / p[1] * (x - p[0]))),
    "semiellipse": _semiellipse_f,
    "binary": lambda x, p: 1.0 if (x >= p[0] if p[1] > 0 else x <= p[0]) else 0.0,
    "arc": _arc_f,
}


def _check_params(kind: str, p: list[float], where: str) -> None:
    """The kind's constraints (those evaluation depends on), one line each."""

    def ordered(*idx: int) -> None:
        vals = [p[i] for i in idx]
        _require(
            all(a <= b for a, b in zip(vals, vals[1:])),
            f"{where}: {kind} parameters must be ordered "
            f"{' <= '.join(MF_PARAMS[kind][i] for i in idx)}, got {vals}",
        )

    def positive(*idx: int) -> None:
        for i in idx:
            _require(p[i] > 0, f"{where}: {kind} needs {MF_PARAMS[kind][i]} > 0, got {p[i]!r}")

    def nonzero(*idx: int) -> None:
        for i in idx:
            _require(p[i] != 0, f"{where}: {kind} needs {MF_PARAMS[kind][i]} != 0, got 0")

    if kind == "gauss":
        positive(1)
    elif kind == "gauss2":
        positive(1, 3)
    elif kind in ("trap", "pi"):
        ordered(0, 1, 2, 3)
    elif kind == "tri":
        ordered(0, 1, 2)
    elif kind == "gbell":
        positive(0, 1)
    elif kind == "sigmoid":
        nonzero(1)
    elif kind in ("dsigmoid", "psigmoid"):
        nonzero(1, 3)
    elif kind in ("s", "z"):
        ordered(0, 1)
    elif kind in ("concave", "semiellipse", "arc"):
        a, b = MF_PARAMS[kind]
        _require(p[0] != p[1], f"{where}: {kind} needs {a} != {b}, got {p[0]!r} for both")
    elif kind in ("cosine", "spike"):
        positive(1)
    elif kind == "binary":
        _require(p[1] in (-1.0, 1.0), f"{where}: binary needs direction +1 or -1, got {p[1]!r}")
    elif kind == "pwl":
        xs, ys = p[0::2], p[1::2]
        for i in range(1, len(xs)):
            _require(
                xs[i - 1] <= xs[i],
                f"{where}: pwl x must not decrease, got {xs[i - 1]!r} then {xs[i]!r} "
                f"(point {i + 1})",
            )
        for i, y in enumerate(ys):
            _require(0 <= y <= 1, f"{where}: pwl y must be in [0, 1], got {y!r} (point {i + 1})")


def _index(value: Any, n: int, where: str) -> int:
    _require(
        isinstance(value, int) and not isinstance(value, bool) and 0 <= value < n,
        f"{where}: expected an integer in [0, {n - 1}], got {value!r:.40}",
    )
    return int(value)


def _choice(value: Any, known: tuple[str, ...], where: str) -> str:
    _require(value in known, f"{where}: expected one of {', '.join(known)}, got {value!r:.40}")
    return str(value)


def _pair(value: Any, where: str) -> tuple[float, float]:
    _require(
        isinstance(value, list) and len(value) == 2,
        f"{where}: expected [low, high], got {value!r:.60}",
    )
    lo, hi = _number(value[0], f"{where}[0]"), _number(value[1], f"{where}[1]")
    _require(lo < hi, f"{where}: expected low < high, got [{lo!r}, {hi!r}]")
    return lo, hi


def _piece_points(term: Any, where: str) -> list[tuple[float, float]]:
    """A ``pieces`` term's point list: ``corners`` ``[a, b, c, d]`` (trap/tri: the points
    ``(a, 0), (b, 1), (c, 1), (d, 0)``) or ``points`` ``[[x, y], ...]`` (pwl: x
    non-decreasing, y in [0, 1]; the first y held to the left, the last to the right)."""
    _require(isinstance(term, dict), f"{where}: expected an object, got {term!r:.40}")
    if "points" in term:
        _keys(term, ("points", "rules"), (), where)
        pts = term["points"]
        _require(
            isinstance(pts, list) and len(pts) >= 1,
            f"{where}.points: expected a non-empty list of [x, y] pairs",
        )
        out: list[tuple[float, float]] = []
        for i, pt in enumerate(pts):
            w = f"{where}.points[{i}]"
            _require(isinstance(pt, list) and len(pt) == 2, f"{w}: expected [x, y]")
            x, y = _number(pt[0], f"{w}[0]"), _number(pt[1], f"{w}[1]")
            _require(0.0 <= y <= 1.0, f"{w}[1]: expected a degree in [0, 1], got {y!r}")
            previous = out[-1][0] if out else x
            _require(
                x >= previous, f"{w}[0]: expected x non-decreasing, got {x!r} after {previous!r}"
            )
            out.append((x, y))
        return out
    _keys(term, ("corners", "rules"), (), where)
    c = term["corners"]
    _require(isinstance(c, list) and len(c) == 4, f"{where}.corners: expected [a, b, c, d]")
    cs = [_number(v, f"{where}.corners[{i}]") for i, v in enumerate(c)]
    _require(
        cs[0] <= cs[1] <= cs[2] <= cs[3],
        f"{where}.corners: expected a <= b <= c <= d, got {cs}",
    )
    return [(cs[0], 0.0), (cs[1], 1.0), (cs[2], 1.0), (cs[3], 0.0)]


def _keys(obj: Any, required: tuple[str, ...], optional: tuple[str, ...], where: str) -> None:
    _require(isinstance(obj, dict), f"{where}: expected an object, got {obj!r:.40}")
    missing = [k for k in required if k not in obj]
    _require(not missing, f"{where}: missing key(s) {', '.join(missing)}")
    extra = sorted(set(obj) - set(required) - set(optional))
    _require(not extra, f"{where}: unknown key(s) {', '.join(extra)}")


class _Program:
    """A rule's antecedent in postfix: ``[["is", column], ["not", 0], ["and", n], ["or", n]]``."""

    def __init__(self, ops: Any, n_columns: int, where: str) -> None:
        _require(
            isinstance(ops, list) and 1 <= len(ops) <= MAX_PROGRAM,
            f"{where}: expected a list of 1 to {MAX_PROGRAM} [op, argument] pairs",
        )
        depth = 0
        self.ops: list[tuple[str, int]] = []
        for i, op in enumerate(ops):
            w = f"{where}[{i}]"
            _require(
                isinstance(op, list) and len(op) == 2,
                f"{w}: expected [op, argument], got {op!r:.40}",
            )
            name = _choice(op[0], ("is", "not", "and", "or"), f"{w}[0]")
            if name == "is":
                arg = _index(op[1], n_columns, f"{w}[1]")
                depth += 1
            elif name == "not":
                _require(op[1] == 0 and not isinstance(op[1], bool), f"{w}[1]: expected 0")
                _require(depth >= 1, f"{w}: 'not' needs an operand on the stack")
                arg = 0
            else:
                arg = _index(op[1], MAX_STACK + 1, f"{w}[1]")
                _require(arg >= 2, f"{w}[1]: '{name}' needs at least 2 operands, got {arg}")
                _require(depth >= arg, f"{w}: '{name}' needs {arg} operands, the stack has {depth}")
                depth -= arg - 1
            _require(depth <= MAX_STACK, f"{w}: deeper than {MAX_STACK} operands")
            self.ops.append((name, arg))
        _require(depth == 1, f"{where}: leaves {depth} values on the stack, expected 1")

    def scalar(
        self,
        m: list[float],
        prod: bool,
        probor: bool,
        and_norm: Callable[[float, float], float] | None = None,
        or_norm: Callable[[float, float], float] | None = None,
    ) -> float:
        """The program on one point's memberships (the same operations on floats); a norm
        other than min/prod (max/probor) is folded left to right."""
        stack: list[float] = []
        for name, arg in self.ops:
            if name == "is":
                stack.append(m[arg])
            elif name == "not":
                stack.append(1.0 - stack.pop())
            else:
                items = stack[len(stack) - arg :]
                del stack[len(stack) - arg :]
                out = items[0]
                other = and_norm if name == "and" else or_norm
                for v in items[1:]:
                    if other is not None:
                        out = other(out, v)
                    elif name == "and":
                        out = out * v if prod else min(out, v)
                    else:
                        out = out + v - out * v if probor else max(out, v)
                stack.append(out)
        return stack[0]

    def __call__(
        self,
        m: np.ndarray,
        prod: bool,
        probor: bool,
        and_norm: Norm | None = None,
        or_norm: Norm | None = None,
    ) -> np.ndarray:
        stack: list[np.ndarray] = []
        for name, arg in self.ops:
            if name == "is":
                stack.append(m[:, arg])
            elif name == "not":
                stack.append(1.0 - stack.pop())
            else:
                items = stack[len(stack) - arg :]
                del stack[len(stack) - arg :]
                out = items[0]
                other = and_norm if name == "and" else or_norm
                for v in items[1:]:
                    if other is not None:
                        out = other(out, v)
                    elif name == "and":
                        out = out * v if prod else np.minimum(out, v)
                    else:
                        out = out + v - out * v if probor else np.maximum(out, v)
                stack.append(out)
        return stack[0]


class _RuleOutput:
    """One validated output of a rule-base artifact."""

    def __init__(
        self,
        spec: Any,
        n_rules: int,
        n_inputs: int,
        where: str,
        *,
        version: int = 3,
        readable: Sequence[str] = (),
    ) -> None:
        _require(isinstance(spec, dict), f"{where}: expected an object")
        self.mode = _choice(spec.get("mode"), OUTPUT_MODES, f"{where}.mode")
        if self.mode == "tsukamoto":
            _needs_v3(version, "mode 'tsukamoto'", f"{where}.mode")
        common = ("name", "unit", "range", "default", "mode")
        per_mode = {
            "pieces": ("implication", "aggregation", "defuzzification", "terms"),
            "sampled": (
                "implication",
                "aggregation",
                "defuzzification",
                "resolution",
                "sets",
                "mu",
            ),
            "moments": ("sets",),
            "sugeno": ("defuzzification", "terms"),
            "singleton": ("aggregation", "defuzzification", "terms"),
            "tsukamoto": ("defuzzification", "terms"),
            "none": (),
        }[self.mode]
        optional = ("hedges", "hold_previous") if self.mode != "none" else ("hold_previous",)
        _keys(spec, common + per_mode, optional, where)
        self.name = _name(spec["name"], f"{where}.name")
        #: fuzzylite's lock-previous (version 3): where no rule fires, the previous value
        self.hold = False
        if "hold_previous" in spec:
            _needs_v3(version, "hold_previous", f"{where}.hold_previous")
            _require(
                spec["hold_previous"] is True or spec["hold_previous"] is False,
                f"{where}.hold_previous: expected true or false, got {spec['hold_previous']!r:.40}",
            )
            self.hold = bool(spec["hold_previous"])
        #: per term index: the parsed tree of a Takagi-Sugeno formula term (version 3)
        self.formulas: dict[int, list[Any]] = {}
        self.unit = spec["unit"]
        _require(isinstance(self.unit, str), f"{where}.unit: expected a string")
        self.lo, self.hi = _pair(spec["range"], f"{where}.range")
        default = spec["default"]
        self.default = None if default is None else _number(default, f"{where}.default")
        if self.mode in ("pieces", "sampled"):
            sampled = self.mode == "sampled"  # version 3: any norm, mom_first (sampled only)
            self.implication = _choice(
                spec["implication"],
                ALL_IMPLICATIONS if sampled else IMPLICATIONS,
                f"{where}.implication",
            )
            self.aggregation = _choice(
                spec["aggregation"],
                ALL_AGGREGATIONS if sampled else AGGREGATIONS,
                f"{where}.aggregation",
            )
            self.defuzzification = _choice(
                spec["defuzzification"],
                SAMPLED_DEFUZZIFICATIONS if sampled else DEFUZZIFICATIONS,
                f"{where}.defuzzification",
            )
            for key, value, old in (
                ("implication", self.implication, IMPLICATIONS),
                ("aggregation", self.aggregation, AGGREGATIONS),
                ("defuzzification", self.defuzzification, DEFUZZIFICATIONS),
            ):
                if value not in old:
                    _needs_v3(version, f"{key} {value!r}", f"{where}.{key}")
        self.rules: list[np.ndarray] = []
        if self.mode == "tsukamoto":
            self._tsukamoto_terms(spec, n_rules, where)
        if self.mode in ("sugeno", "singleton"):
            if self.mode == "singleton":
                self.aggregation = _choice(
                    spec["aggregation"], AGGREGATIONS, f"{where}.aggregation"
                )
            known = SUGENO_METHODS if self.mode == "sugeno" else SINGLETON_METHODS
            self.defuzzification = _choice(
                spec["defuzzification"], known, f"{where}.defuzzification"
            )
            terms = spec["terms"]
            _require(
                isinstance(terms, list) and len(terms) >= 1,
                f"{where}.terms: expected a non-empty list",
            )
            coefficients = []
            for t, term in enumerate(terms):
                w = f"{where}.terms[{t}]"
                if self.mode == "sugeno" and isinstance(term, dict) and "formula" in term:
                    _needs_v3(version, "a formula term", f"{w}.formula")
                    _keys(term, ("formula", "rules"), (), w)
                    self.formulas[t] = _formula_tree(term["formula"], f"{w}.formula", readable)
                    coefficients.append([0.0] * (n_inputs + 1))  # unused: the formula's z
                elif self.mode == "sugeno":
                    _keys(term, ("coefficients", "rules"), (), w)
                    c = term["coefficients"]
                    _require(
                        isinstance(c, list) and len(c) == n_inputs + 1,
                        f"{w}.coefficients: expected {n_inputs + 1} numbers (one per input, "
                        f"then the constant), got {c!r:.60}",
                    )
                    coefficients.append(
                        [_number(v, f"{w}.coefficients[{i}]") for i, v in enumerate(c)]
                    )
                else:
                    _keys(term, ("value", "rules"), (), w)
                    coefficients.append([0.0] * n_inputs + [_number(term["value"], f"{w}.value")])
                self.rules.append(self._rule_list(term["rules"], n_rules, f"{w}.rules"))
            self.coefficients = np.array(coefficients, dtype=np.float64)
        elif self.mode == "pieces":
            terms = spec["terms"]
            _require(
                isinstance(terms, list) and len(terms) >= 1,
                f"{where}.terms: expected a non-empty list",
            )
            points = [_piece_points(term, f"{where}.terms[{t}]") for t, term in enumerate(terms)]
            for t, term in enumerate(terms):
                if isinstance(term, dict) and "points" in term:
                    _needs_v3(version, "a pwl term's points", f"{where}.terms[{t}].points")
            for t, term in enumerate(terms):
                self.rules.append(
                    self._rule_list(term["rules"], n_rules, f"{where}.terms[{t}].rules")
                )
            # every term a padded point list (trap/tri: their corners), as the engine's kernel
            width = max(len(p) for p in points)
            self.px = np.zeros((len(points), width))
            self.py = np.zeros((len(points), width))
            self.npts = np.array([len(p) for p in points], dtype=np.int64)
            for t, pts in enumerate(points):
                self.px[t, : len(pts)] = [x for x, _ in pts]
                self.py[t, : len(pts)] = [y for _, y in pts]
            xs = np.concatenate([[self.lo, self.hi], *[[x for x, _ in p] for p in points]])
            self.knots = np.unique(xs[(xs >= self.lo) & (xs <= self.hi)])
            sizes = [len(r) for r in self.rules]
            self.offsets = np.zeros(len(sizes) + 1, dtype=np.int64)
            np.cumsum(sizes, out=self.offsets[1:])
            self.order = np.arange(int(self.offsets[-1]), dtype=np.int64)
            #: the terms' lines per static interval: (iv, pz, pl, events) of the kernel
            self.pieces = _geometry().piece_table(
                self.px, self.py, self.npts, self.offsets, self.knots
            )
        elif self.mode in ("sampled", "moments"):
            sets = spec["sets"]
            _require(
                isinstance(sets, list) and len(sets) >= 1,
                f"{where}.sets: expected a non-empty list",
            )
            self.area: list[float] = []
            self.moment: list[float] = []
            for s, item in enumerate(sets):
                w = f"{where}.sets[{s}]"
                if self.mode == "moments":
                    _keys(item, ("rules", "area", "moment"), (), w)
                    self.area.append(_number(item["area"], f"{w}.area"))
                    self.moment.append(_number(item["moment"], f"{w}.moment"))
                    _require(self.area[-1] >= 0, f"{w}.area: expected >= 0")
                else:
                    _keys(item, ("rules",), (), w)
                self.rules.append(self._rule_list(item["rules"], n_rules, f"{w}.rules"))
            if self.mode == "sampled":
                self.merge = self.aggregation in ("max", "min") or (
                    self.aggregation == "sum" and self.implication == "prod"
                )
                if not self.merge:
                    for s, r in enumerate(self.rules):
                        _require(
                            len(r) == 1,
                            f"{where}.sets[{s}].rules: {self.aggregation} aggregation with "
                            f"{self.implication} implication keeps one rule per set, got {len(r)}",
                        )
                res = spec["resolution"]
                _require(
                    isinstance(res, int)
                    and not isinstance(res, bool)
                    and 2 <= res <= MAX_RESOLUTION,
                    f"{where}.resolution: expected an integer in [2, {MAX_RESOLUTION}], "
                    f"got {res!r}",
                )
                self.resolution = int(res)
                mu = decode_table(spec["mu"], where=f"{where}.mu")
                _require(
                    list(mu.shape) == [len(sets), self.resolution],
                    f"{where}.mu.shape: expected [{len(sets)}, {self.resolution}] (sets, "
                    f"samples), got {list(mu.shape)}",
                )
                _require(
                    bool(np.all((mu >= 0) & (mu <= 1))), f"{where}.mu: degrees must be in [0, 1]"
                )
                self.mu = mu
                self.universe = np.linspace(self.lo, self.hi, self.resolution)
            else:
                self.area_arr = np.array(self.area)
                self.moment_arr = np.array(self.moment)
        self.pair_rules = (
            np.concatenate(self.rules) if self.rules else np.zeros(0, dtype=np.intp)
        ).astype(np.intp)
        #: per pair (pair_rules order): fuzzylite's conclusion hedges, in the order they act
        self.hedges: list[tuple[str, ...]] = []
        if "hedges" in spec:
            _needs_v3(version, "conclusion hedges", f"{where}.hedges")
            raw = spec["hedges"]
            n_pairs = len(self.pair_rules)
            _require(
                isinstance(raw, list) and len(raw) == n_pairs,
                f"{where}.hedges: expected a list of {n_pairs} hedge lists (one per rule entry "
                f"of the output, in order), got {raw!r:.60}",
            )
            self.hedges = [
                _hedge_names(h, f"{where}.hedges[{p}]", allow_empty=True) for p, h in enumerate(raw)
            ]

    def _tsukamoto_terms(self, spec: Any, n_rules: int, where: str) -> None:
        """A Tsukamoto output: each term's kind and parameters (monotonic on the range)."""
        self.defuzzification = _choice(
            spec["defuzzification"], TSUKAMOTO_METHODS, f"{where}.defuzzification"
        )
        self.fl6 = self.defuzzification.endswith("_fl6")
        terms = spec["terms"]
        _require(
            isinstance(terms, list) and len(terms) >= 1, f"{where}.terms: expected a non-empty list"
        )
        self.tsukamoto: list[tuple[str, list[float]]] = []
        kinds = TSUKAMOTO_KINDS if not self.fl6 else TSUKAMOTO_KINDS[:-1]
        for t, term in enumerate(terms):
            w = f"{where}.terms[{t}]"
            _keys(term, ("kind", "params", "rules"), (), w)
            kind = _choice(term["kind"], kinds, f"{w}.kind")
            params = term["params"]
            n_par = len(MF_PARAMS[kind])
            _require(
                isinstance(params, list) and len(params) == n_par,
                f"{w}.params: {kind} expects {n_par} numbers ({', '.join(MF_PARAMS[kind])}), "
                f"got {params!r:.60}",
            )
            values = [_number(v, f"{w}.params[{i}]") for i, v in enumerate(params)]
            _check_params(kind, values, f"{w}.params")
            problem = _tsukamoto_problem(kind, values, self.lo, self.hi)
            _require(problem is None, f"{w}: {problem}")
            self.tsukamoto.append((kind, values))
            self.rules.append(self._rule_list(term["rules"], n_rules, f"{w}.rules"))

    @staticmethod
    def _rule_list(value: Any, n_rules: int, where: str) -> np.ndarray:
        _require(
            isinstance(value, list) and len(value) >= 1,
            f"{where}: expected a non-empty list of rule indices",
        )
        return np.array([_index(r, n_rules, f"{where}[{i}]") for i, r in enumerate(value)])


class _RuleContent:
    """The validated fields of a rule-base artifact's ``content`` (version 2; 3 adds the
    optional ``degrees`` and ``rules[i].stage`` of chained rule bases)."""

    def __init__(self, content: Any, where: str, *, version: int = RULEBASE_VERSION) -> None:
        self.version = version
        required = (
            "evaluator",
            "name",
            "inputs",
            "outputs",
            "and",
            "or",
            "rules",
            "out_of_range",
            "accuracy",
            "golden",
            "rulebase",
            "provenance",
        )
        _keys(content, required, ("description", "degrees"), where)
        self.raw = content
        _require(
            content["evaluator"] == "rulebase",
            f"{where}.evaluator: expected 'rulebase' (version {RULEBASE_VERSION}), got "
            f"{content['evaluator']!r:.40}",
        )
        _require(isinstance(content["name"], str), f"{where}.name: expected a string")
        inputs = content["inputs"]
        _require(
            isinstance(inputs, list) and len(inputs) >= 1,
            f"{where}.inputs: expected a non-empty list of input objects",
        )
        self.input_names: list[str] = []
        self.input_units: list[str] = []
        self.input_ranges: list[tuple[float, float]] = []
        self.columns: list[tuple[int, str, list[float]]] = []  # (input, kind, params)
        #: per column: fuzzylite hedges over the term (version 3; applied right to left)
        self.column_hedges: list[tuple[str, ...]] = []
        for a, spec in enumerate(inputs):
            w = f"{where}.inputs[{a}]"
            _keys(spec, ("name", "unit", "range", "terms"), (), w)
            self.input_names.append(_name(spec["name"], f"{w}.name"))
            _require(isinstance(spec["unit"], str), f"{w}.unit: expected a string")
            self.input_units.append(spec["unit"])
            self.input_ranges.append(_pair(spec["range"], f"{w}.range"))
            terms = spec["terms"]
            _require(isinstance(terms, list), f"{w}.terms: expected a list")
            for t, term in enumerate(terms):
                wt = f"{w}.terms[{t}]"
                _keys(term, ("name", "kind", "params"), ("hedges", "formula"), wt)
                _name(term["name"], f"{wt}.name")
                kind = _choice(term["kind"], tuple(MF_PARAMS), f"{wt}.kind")
                if kind not in MF_KINDS_V2:
                    _needs_v3(version, f"kind {kind!r}", f"{wt}.kind")
                hedges: tuple[str, ...] = ()
                if "hedges" in term:
                    _needs_v3(version, "a hedged term", f"{wt}.hedges")
                    hedges = _hedge_names(term["hedges"], f"{wt}.hedges", allow_empty=False)
                self.column_hedges.append(hedges)
                params = term["params"]
                if kind == "function":
                    _require(
                        params == [] and "formula" in term,
                        f'{wt}: a function term has "params": [] and its parsed "formula" tree',
                    )
                    tree = _formula_tree(term["formula"], f"{wt}.formula")
                    self.columns.append((a, kind, tree))
                    continue
                _require("formula" not in term, f"{wt}.formula: only a function term has one")
                if kind == "pwl":
                    _require(
                        isinstance(params, list) and len(params) >= 2 and len(params) % 2 == 0,
                        f"{wt}.params: pwl expects x_1, y_1, x_2, y_2, ... (at least one "
                        f"point), got {params!r:.60}",
                    )
                else:
                    n_par = len(MF_PARAMS[kind])
                    _require(
                        isinstance(params, list) and len(params) == n_par,
                        f"{wt}.params: {kind} expects {n_par} numbers "
                        f"({', '.join(MF_PARAMS[kind])}), got {params!r:.60}",
                    )
                values = [_number(v, f"{wt}.params[{i}]") for i, v in enumerate(params)]
                _check_params(kind, values, f"{wt}.params")
                self.columns.append((a, kind, values))
        and_ = _choice(content["and"], tuple(TNORMS), f"{where}.and")
        or_ = _choice(content["or"], tuple(SNORMS), f"{where}.or")
        self.and_prod = and_ == "prod"
        self.or_probor = or_ == "probor"
        #: fuzzylite's other norms (version 3): arrays and floats; None for the four
        self.and_norm = None if and_ in AND_METHODS else TNORMS[and_]
        self.or_norm = None if or_ in OR_METHODS else SNORMS[or_]
        self.and_norm_f = None if and_ in AND_METHODS else NORMS_SCALAR[and_]
        self.or_norm_f = None if or_ in OR_METHODS else NORMS_SCALAR[or_]
        if self.and_norm is not None or self.or_norm is not None:
            _needs_v3(version, f"and {and_!r} / or {or_!r}", f"{where}.and")
        self.hedged_columns = any(self.column_hedges)
        rules = content["rules"]
        _require(
            isinstance(rules, list) and 1 <= len(rules) <= MAX_RULES,
            f"{where}.rules: expected a list of 1 to {MAX_RULES} rules",
        )
        degrees = content.get("degrees", [])
        _require(
            isinstance(degrees, list) and (bool(degrees) or "degrees" not in content),
            f"{where}.degrees: expected a non-empty list of degree objects (chained rules)",
        )
        _require(
            version >= 3 or "degrees" not in content,
            f"{where}.degrees: chained rules (stages) need a version-3 rule-base artifact, this "
            f"one says version {version}",
        )
        self.programs: list[_Program] = []
        self.stages: list[int] = []
        weights = []
        for r, rule in enumerate(rules):
            w = f"{where}.rules[{r}]"
            _keys(rule, ("program", "weight"), ("stage",), w)
            self.programs.append(
                _Program(rule["program"], len(self.columns) + len(degrees), f"{w}.program")
            )
            weight = _number(rule["weight"], f"{w}.weight")
            _require(weight >= 0, f"{w}.weight: expected a number >= 0, got {weight!r}")
            weights.append(weight)
            stage = rule.get("stage", 0)
            if "stage" in rule:
                _require(
                    isinstance(stage, int)
                    and not isinstance(stage, bool)
                    and 1 <= stage <= MAX_STAGE
                    and bool(degrees),
                    f"{w}.stage: expected a whole number 1 to {MAX_STAGE} (with "
                    f"{where}.degrees), got {stage!r:.40}",
                )
            self.stages.append(stage)
        self.weights = np.array(weights)
        self.degrees = _stage_plan(degrees, self.stages, self.programs, len(self.columns), where)
        #: the rules in stage order, and per position the degrees to fill before that rule
        self.order = sorted(range(len(self.programs)), key=self.stages.__getitem__)
        first = {self.stages[r]: pos for pos, r in reversed(list(enumerate(self.order)))}
        self.fill_at: dict[int, list[_Degree]] = {}
        for d in self.degrees:
            self.fill_at.setdefault(first[d.stage], []).append(d)
        outputs = content["outputs"]
        _require(
            isinstance(outputs, list) and len(outputs) >= 1,
            f"{where}.outputs: expected a non-empty list of output objects",
        )
        self.outputs: list[_RuleOutput] = []
        for j, spec in enumerate(outputs):  # a formula term reads the inputs and earlier outputs
            readable = (*self.input_names, *(o.name for o in self.outputs))
            self.outputs.append(
                _RuleOutput(
                    spec,
                    len(rules),
                    len(inputs),
                    f"{where}.outputs[{j}]",
                    version=version,
                    readable=readable,
                )
            )
        self.output_names = [o.name for o in self.outputs]
        names = self.input_names + self.output_names
        dup = sorted({n for n in names if names.count(n) > 1})
        _require(not dup, f"{where}: variable names must be unique, repeated: {', '.join(dup)}")
        self.out_of_range = _choice(
            content["out_of_range"], OUT_OF_RANGE_POLICIES, f"{where}.out_of_range"
        )
        acc = content["accuracy"]
        _require(isinstance(acc, dict), f"{where}.accuracy: expected an object")
        self.max_error = _number(acc.get("max_error"), f"{where}.accuracy.max_error")
        self.bound = _number(acc.get("bound"), f"{where}.accuracy.bound")
        _require(
            0 <= self.max_error <= self.bound,
            f"{where}.accuracy: expected 0 <= max_error <= bound, got max_error="
            f"{self.max_error!r}, bound={self.bound!r}",
        )
        golden = content["golden"]
        _keys(golden, ("inputs", "engine", "outputs"), (), f"{where}.golden")
        k, m = len(self.input_names), len(self.outputs)
        self.golden_inputs = _matrix(golden["inputs"], k, f"{where}.golden.inputs")
        _require(len(self.golden_inputs) >= 1, f"{where}.golden.inputs: expected at least 1 row")
        self.golden_outputs = _matrix(golden["outputs"], m, f"{where}.golden.outputs")
        self.golden_engine = _matrix(golden["engine"], m, f"{where}.golden.engine")
        n = len(self.golden_inputs)
        for key, arr in (("outputs", self.golden_outputs), ("engine", self.golden_engine)):
            _require(
                len(arr) == n,
                f"{where}.golden.{key}: expected {n} rows (one per golden input), got {len(arr)}",
            )
        _require(isinstance(content["provenance"], dict), f"{where}.provenance: expected an object")


def _hold_fill(
    value: np.ndarray, empty: np.ndarray, previous: float
) -> tuple[np.ndarray, np.ndarray]:
    """fuzzylite's lock-previous over rows in order (``engines.stateful.hold_fill``): where
    ``empty``, the last finite value of an earlier row (``previous`` before the first row;
    nan: none) -> ``(filled, still empty)``."""
    n = len(value)
    known = ~empty & np.isfinite(value)
    index = np.where(known, np.arange(n), -1)
    last = np.maximum.accumulate(index) if n else index
    out = value.copy()
    fill = empty & (last >= 0)
    out[fill] = value[last[fill]]
    rest = empty & (last < 0)
    if math.isfinite(previous):
        out[rest] = previous
        rest = np.zeros(n, dtype=bool)
    return out, rest


class _Degree:
    """One degree column of a chained rule base: filled before the rules of ``stage`` run."""

    __slots__ = ("column", "stage", "rules", "probor")

    def __init__(self, column: int, stage: int, rules: list[int], probor: bool) -> None:
        self.column, self.stage, self.rules, self.probor = column, stage, rules, probor


def _stage_plan(
    degrees: list[Any], stages: list[int], programs: list[_Program], n_columns: int, where: str
) -> list[_Degree]:
    """Validate ``content.degrees`` against the rules' stages and programs (see
    :meth:`RuleBaseController._staged_firing`)."""
    plan = []
    for j, spec in enumerate(degrees):
        w = f"{where}.degrees[{j}]"
        _keys(spec, ("stage", "rules", "aggregation"), (), w)
        stage = spec["stage"]
        _require(
            isinstance(stage, int) and not isinstance(stage, bool) and 1 <= stage <= MAX_STAGE,
            f"{w}.stage: expected a whole number 1 to {MAX_STAGE}, got {stage!r:.40}",
        )
        feeding = spec["rules"]
        _require(isinstance(feeding, list), f"{w}.rules: expected a list of rule indices")
        rules = [_index(r, len(stages), f"{w}.rules[{i}]") for i, r in enumerate(feeding)]
        for i, r in enumerate(rules):
            _require(
                stages[r] < stage,
                f"{w}.rules[{i}]: rule {r} is of stage {stages[r]}, expected a stage below "
                f"{stage} (a degree sums up earlier stages)",
            )
        agg = _choice(spec["aggregation"], ("max", "probor"), f"{w}.aggregation")
        plan.append(_Degree(n_columns + j, stage, rules, agg == "probor"))
    for r, prog in enumerate(programs):
        for i, (name, arg) in enumerate(prog.ops):
            if name == "is" and arg >= n_columns:
                d = plan[arg - n_columns]
                _require(
                    d.stage == stages[r],
                    f"{where}.rules[{r}].program[{i}][1]: column {arg} is a degree of stage "
                    f"{d.stage}, read by a rule of stage {stages[r]} (expected the same)",
                )
    return plan


class RuleBaseController(FrozenController):
    """A verified rule-base artifact: its membership functions and rules, evaluated exactly.

    The same API as :class:`FrozenController` (``step``, ``evaluate_point``, ``evaluate``,
    names, units, ranges, ``clip_counts``, ``meta``); there is no table (``table`` and
    ``knots`` raise). Output modes: ``pieces`` (trap/tri output terms: the engine's exact
    piecewise-linear kernel), ``sampled`` (other terms: the engine's sampled reading on the
    stored samples; version 3: also under fuzzylite's norms and ``mom_first``), ``moments``
    (``prod`` + ``sum`` + ``centroid``: per-term area and moment), ``sugeno``, ``singleton``,
    ``tsukamoto`` (version 3: each rule's value where its monotonic term takes its degree),
    ``none`` (no rule concludes on the output: always its default). Version 3: a Sugeno
    term may be a formula (its parsed tree) of the inputs and the earlier outputs, and an
    output may hold its previous value (``hold_previous``): then ``evaluate`` treats the rows
    as time steps from no previous value, while ``step`` and ``evaluate_point`` are the live
    path whose previous values are this object's state (``previous``, ``reset()``).
    """

    def __init__(self, content: _RuleContent, *, source: str, sha256: str, version: int) -> None:
        self.source = source
        self._rules = content
        self.name = str(content.raw.get("name"))
        self.input_names = tuple(content.input_names)
        self.output_names = tuple(content.output_names)
        self.input_units = tuple(content.input_units)
        self.output_units = tuple(o.unit for o in content.outputs)
        self.input_ranges = dict(zip(self.input_names, content.input_ranges))
        self.output_ranges = {o.name: (o.lo, o.hi) for o in content.outputs}
        self.max_error = content.max_error
        self.out_of_range = content.out_of_range
        self._lo = np.array([r[0] for r in content.input_ranges])
        self._hi = np.array([r[1] for r in content.input_ranges])
        self._counts = [0] * len(self.input_names)
        raw = content.raw
        self.meta: dict[str, Any] = {
            "name": self.name,
            "format": FORMAT_NAME,
            "version": version,
            "evaluator": "rulebase",
            "content_sha256": sha256,
            "accuracy": json.loads(json.dumps(raw.get("accuracy"))),
            "provenance": json.loads(json.dumps(raw.get("provenance"))),
            "rulebase": json.loads(json.dumps(raw.get("rulebase"))),
            "modes": {o.name: o.mode for o in content.outputs},
            "source": source,
        }
        self._kernel: Any = (
            _geometry() if any(o.mode == "pieces" for o in content.outputs) else None
        )
        if self._kernel is not None and hasattr(self._kernel, "ensure_compiled"):
            self._kernel.ensure_compiled()  # one line on stderr when numba's cache is cold
        #: whether an output holds its previous value (then ``step`` / ``evaluate_point`` are
        #: the live path, whose previous values are this object's state)
        self.stateful = any(o.hold for o in content.outputs)
        self._previous = [math.nan] * len(content.outputs)
        self.meta["hold_previous"] = [o.name for o in content.outputs if o.hold]
        self._step = self._make_step()
        self._point = self._make_point()

    @property
    def previous(self) -> dict[str, float]:
        """The live path's previous value of each output (nan: none yet); only the outputs
        with ``hold_previous`` use theirs."""
        return dict(zip(self.output_names, self._previous))

    def reset(self) -> None:
        """Forget the previous values: the live path (``step``, ``evaluate_point``) starts
        afresh, as a batch ``evaluate`` always does."""
        self._previous[:] = [math.nan] * len(self._previous)

    @property
    def table_shape(self) -> tuple[int, ...]:
        raise EngineError(f"{self.source}: a rule-base artifact has no table")

    @property
    def table(self) -> np.ndarray:
        raise EngineError(f"{self.source}: a rule-base artifact has no table")

    @property
    def knots(self) -> tuple[np.ndarray, ...]:
        raise EngineError(f"{self.source}: a rule-base artifact has no table knots")

    @knots.setter
    def knots(self, value: Any) -> None:  # pragma: no cover - never set
        raise AttributeError("knots")

    @property
    def modes(self) -> dict[str, str]:
        """Output name -> its mode (``pieces``, ``sampled``, ``moments``, ``sugeno``,
        ``singleton``, ``tsukamoto`` or ``none``)."""
        return {o.name: o.mode for o in self._rules.outputs}

    def __repr__(self) -> str:
        return (
            f"RuleBaseController({self.name!r}, inputs={list(self.input_names)}, "
            f"outputs={list(self.output_names)}, rules={len(self._rules.programs)}, "
            f"max_error={self.max_error:.3g})"
        )

    def _make_step(self) -> Callable[..., float]:
        if self.n_outputs != 1:
            return super()._make_step()
        names = self.input_names
        point = self._make_point()
        bad = self._bad_inputs

        def step(**inputs: float) -> float:
            try:
                x = [inputs[n] for n in names]
            except KeyError:
                raise bad(inputs) from None
            if len(inputs) != len(names):
                raise bad(inputs)
            return point(x)[0]

        return step

    def _make_point(self) -> Callable[[Sequence[float]], tuple[float, ...]]:
        k = self.n_inputs
        names = self.input_names
        los = [float(v) for v in self._lo]
        his = [float(v) for v in self._hi]
        clip = self.out_of_range == "clip"
        counts = self._counts
        columns = self._rules.columns
        scalar_mf = _membership_scalar
        hedged = self._rules.hedged_columns
        stateful = self.stateful
        previous = self._previous

        def point(x: Sequence[float]) -> tuple[float, ...]:
            if not hasattr(x, "__len__") or len(x) != k:
                raise EngineError(
                    f"{self.source}: expected {k} input values ({', '.join(names)}), got "
                    f"{len(x) if hasattr(x, '__len__') else type(x).__name__}"
                )
            row = []
            for a in range(k):
                v = x[a]
                if type(v) is not float:
                    v = self._number(names[a], v)
                if v != v:
                    raise self._not_a_number(names[a], v)
                if v < los[a] or v > his[a]:
                    if not clip:
                        raise EngineError(self._range_message(names[a], v))
                    v = los[a] if v < los[a] else his[a]
                    counts[a] += 1
                row.append(v)
            m = np.array([[scalar_mf(kind, params, row[a]) for a, kind, params in columns]])
            if hedged:
                m = self._hedge_columns(m)
            if not stateful:
                y = self._from_memberships(m.reshape(1, len(columns)), np.array([row]))
                return tuple(float(v) for v in y[0])
            y = self._from_memberships(m.reshape(1, len(columns)), np.array([row]), previous)
            out = tuple(float(v) for v in y[0])
            for j, v in enumerate(out):  # fuzzylite keeps the last finite value
                if math.isfinite(v):
                    previous[j] = v
            return out

        return point

    def _values_at(self, arr: np.ndarray) -> np.ndarray:
        """Memberships, rule firing, then each output's defuzzification (``arr`` checked)."""
        rc = self._rules
        n = arr.shape[0]
        m = np.empty((n, len(rc.columns)))
        for c, (a, kind, params) in enumerate(rc.columns):
            m[:, c] = membership(kind, params, arr[:, a])
        if rc.hedged_columns:
            m = self._hedge_columns(m)
        return self._from_memberships(m, arr)

    def _hedge_columns(self, m: np.ndarray) -> np.ndarray:
        """Hedged input terms: their hedges on the base term's degrees (version 3)."""
        for c, hedges in enumerate(self._rules.column_hedges):
            if hedges:
                m[:, c] = _apply_hedges(m[:, c], hedges)
        return m

    def _staged_firing(self, m: np.ndarray) -> np.ndarray:
        """Firing strengths of a chained rule base: stage by stage, each stage's degree
        columns (``content.degrees``) filled from the firing of the stages before it."""
        rc = self._rules
        n, n_col = m.shape
        if n == 1:  # Python floats, as the plain scalar path
            row = m[0].tolist() + [0.0] * len(rc.degrees)
            fired = [0.0] * len(rc.programs)
            weights = rc.weights.tolist()
            for pos, r in enumerate(rc.order):
                for d in rc.fill_at.get(pos, ()):
                    v = 0.0
                    for q in d.rules:
                        f = fired[q]
                        v = v + f - v * f if d.probor else (f if f > v else v)
                    row[d.column] = v
                fired[r] = (
                    rc.programs[r].scalar(
                        row, rc.and_prod, rc.or_probor, rc.and_norm_f, rc.or_norm_f
                    )
                    * weights[r]
                )
            return np.array([fired])
        full = np.zeros((n, n_col + len(rc.degrees)))
        full[:, :n_col] = m
        firing = np.zeros((n, len(rc.programs)))
        for pos, r in enumerate(rc.order):
            for d in rc.fill_at.get(pos, ()):
                acc: np.ndarray = np.zeros(n)
                for q in d.rules:
                    fq = firing[:, q]
                    acc = acc + fq - acc * fq if d.probor else np.maximum(acc, fq)
                full[:, d.column] = acc
            firing[:, r] = (
                rc.programs[r](full, rc.and_prod, rc.or_probor, rc.and_norm, rc.or_norm)
                * rc.weights[r]
            )
        return firing

    def _from_memberships(
        self, m: np.ndarray, arr: np.ndarray, previous: Sequence[float] | None = None
    ) -> np.ndarray:
        """Firing strengths, then the outputs in declaration order (a formula term reads
        the inputs and the earlier outputs' final values; a held output forward-fills the
        rows, in order, where none of its rules fired, from ``previous`` before the first
        row: None, no previous value)."""
        rc = self._rules
        n = arr.shape[0]
        if rc.degrees:  # chained rules (stages)
            firing = self._staged_firing(m)
        elif n == 1:  # one point: the programs on Python floats (numpy's per-call cost dominates)
            row = m[0].tolist()
            values = [
                prog.scalar(row, rc.and_prod, rc.or_probor, rc.and_norm_f, rc.or_norm_f)
                for prog in rc.programs
            ]
            firing = np.array([values]) * rc.weights
        else:
            firing = np.empty((n, len(rc.programs)))
            for r, prog in enumerate(rc.programs):
                firing[:, r] = prog(m, rc.and_prod, rc.or_probor, rc.and_norm, rc.or_norm)
            firing *= rc.weights
        y = np.empty((n, len(rc.outputs)))
        env: dict[str, np.ndarray] | None = None
        if any(o.formulas for o in rc.outputs):
            env = {name: arr[:, a] for a, name in enumerate(rc.input_names)}
        for j, out in enumerate(rc.outputs):
            value, empty = self._defuzzify(out, firing, arr, env)
            if out.hold:
                start = math.nan if previous is None else float(previous[j])
                value, empty = _hold_fill(value, empty, start)
            if empty.any():
                if out.default is None:
                    row = int(np.argmax(empty))
                    raise EngineError(
                        f"{self.source}: output {out.name!r}: no rule fired (or the aggregated "
                        f"set is empty) at row {row} ({self._point_text(arr[row])}) and no "
                        "default is declared; refusing to evaluate (fail safe)"
                    )
                value[empty] = out.default
            y[:, j] = value
            if env is not None:
                env[out.name] = y[:, j]
        return y

    def _defuzzify(
        self,
        out: _RuleOutput,
        firing: np.ndarray,
        arr: np.ndarray,
        env: Mapping[str, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(value, empty)`` of one output: ``empty`` marks the rows where no rule fired
        (value NaN; a formula term's value may also be NaN where its rule fired)."""
        if out.formulas:
            h = np.ascontiguousarray(firing[:, out.pair_rules])
            self._conclusion_hedges(out, h)
            total = h.sum(axis=1)
            return self._weighted(out, h, arr, env), ~(total > 0)
        value = self._value(out, firing, arr)
        return value, np.isnan(value)

    @staticmethod
    def _conclusion_hedges(out: _RuleOutput, h: np.ndarray) -> None:
        """fuzzylite's conclusion hedges on the pair strengths ``h``, where the rule fired."""
        if out.hedges:
            for p, acting in enumerate(out.hedges):
                if acting:
                    w = h[:, p]
                    fired = w > 0
                    v = w[fired]
                    for name in acting:
                        v = np.clip(hedge_function(name)(v), 0.0, 1.0)
                    w[fired] = v

    def _value(self, out: _RuleOutput, firing: np.ndarray, arr: np.ndarray) -> np.ndarray:
        n = firing.shape[0]
        value = np.full(n, np.nan)
        if out.mode == "none":
            return value
        h = np.ascontiguousarray(firing[:, out.pair_rules])
        self._conclusion_hedges(out, h)  # (version 3)
        if out.mode in ("sugeno", "singleton"):
            return self._weighted(out, h, arr)
        if out.mode == "tsukamoto":
            return self._tsukamoto(out, h)
        if out.mode == "pieces":
            kern = self._kernel
            kern.defuzzify_points(
                h,
                out.order,
                out.offsets,
                *out.pieces,
                out.knots,
                out.lo,
                out.hi,
                kern.AGG_CODES[out.aggregation],
                kern.DEFUZZ_CODES[out.defuzzification],
                out.implication == "prod",
                value,
            )
            return value
        # per set: the rules' strengths combined (merged sets) or the one rule's
        sets = np.empty((n, len(out.rules)))
        start = 0
        for s, rules in enumerate(out.rules):
            block = h[:, start : start + len(rules)]
            start += len(rules)
            if len(rules) == 1:
                sets[:, s] = block[:, 0]
            elif out.mode == "moments" or out.aggregation == "sum":
                acc = block[:, 0].copy()
                for q in range(1, len(rules)):
                    acc += block[:, q]
                sets[:, s] = acc
            elif out.aggregation == "max":
                sets[:, s] = block.max(axis=1)
            else:
                sets[:, s] = block.min(axis=1)
        if out.mode == "moments":
            area = sets @ out.area_arr
            moment = sets @ out.moment_arr
            ok = area > 0
            value[ok] = moment[ok] / area[ok]
            return value
        y = self._sampled_aggregate(out, sets)
        value, _ = _defuzzify_samples(out.defuzzification, out.universe, y)
        return value

    @staticmethod
    def _weighted(
        out: _RuleOutput,
        h: np.ndarray,
        arr: np.ndarray,
        env: Mapping[str, np.ndarray] | None = None,
    ) -> np.ndarray:
        """Sugeno (wtaver/wtsum of each rule's z) and singleton (COGS, maxima) outputs; a
        formula term's z is its tree at ``env`` (the inputs and the earlier outputs)."""
        n = h.shape[0]
        value = np.full(n, np.nan)
        # each term's z: sum of c_i x_i left to right, then the constant
        z_terms = np.zeros((n, len(out.rules)))
        for t in range(len(out.rules)):
            if t in out.formulas:
                assert env is not None  # _from_memberships passes it
                with np.errstate(all="ignore"):
                    z_t = np.asarray(_formula_eval(out.formulas[t], env), dtype=np.float64)
                z_terms[:, t] = np.broadcast_to(z_t, (n,))
                continue
            c = out.coefficients[t]
            z = np.zeros(n)
            for i in range(c.size - 1):
                z = z + c[i] * arr[:, i]
            z_terms[:, t] = z + c[-1]
        sizes = [len(r) for r in out.rules]
        if out.defuzzification in ("wtaver", "wtsum"):
            z = np.repeat(z_terms, sizes, axis=1)  # one column per (rule, term) pair
            total = h.sum(axis=1)
            if out.formulas:  # only fired rules count (a formula may be nan elsewhere)
                with np.errstate(invalid="ignore"):
                    moment = np.where(h > 0, h * z, 0.0).sum(axis=1)
            else:
                moment = (h * z).sum(axis=1)
            fired = total > 0
            if out.defuzzification == "wtaver":
                value[fired] = moment[fired] / total[fired]
            else:
                value[fired] = moment[fired]
            return value
        # singleton: h_t = the aggregation over the strengths of term t's rules
        ht = np.zeros((n, len(out.rules)))
        start = 0
        for t, size in enumerate(sizes):
            block = h[:, start : start + size]
            start += size
            if out.aggregation == "max":
                ht[:, t] = block.max(axis=1)
            elif out.aggregation == "min":
                ht[:, t] = block.min(axis=1)
            elif out.aggregation == "sum":
                ht[:, t] = block.sum(axis=1)
            else:
                with np.errstate(divide="ignore"):
                    ht[:, t] = -np.expm1(np.log1p(-block).sum(axis=1))
        v = z_terms
        if out.defuzzification == "centroid":
            total = ht.sum(axis=1)
            fired = total > 0
            value[fired] = (ht * v).sum(axis=1)[fired] / total[fired]
            return value
        top = ht.max(axis=1)
        fired = top > 0
        maximal = ht >= (top * (1.0 - MAX_RTOL))[:, None]
        if out.defuzzification == "som":
            pick = np.where(maximal, v, np.inf).min(axis=1)
        elif out.defuzzification == "lom":
            pick = np.where(maximal, v, -np.inf).max(axis=1)
        else:
            pick = np.where(maximal, v, 0.0).sum(axis=1) / maximal.sum(axis=1)
        value[fired] = pick[fired]
        return value

    @staticmethod
    def _tsukamoto(out: _RuleOutput, h: np.ndarray) -> np.ndarray:
        """Tsukamoto: each rule's value where its term takes its degree, weighed (version 3)."""
        n = h.shape[0]
        total = h.sum(axis=1)
        weighted = np.zeros(n)
        p = 0
        for (kind, params), rules in zip(out.tsukamoto, out.rules):
            for _ in range(len(rules)):
                w = h[:, p]
                p += 1
                fired = w > 0
                if fired.any():
                    z = tsukamoto_value(kind, params, w[fired], out.lo, out.hi, out.fl6)
                    weighted[fired] += w[fired] * z
        empty = ~(total > 0)
        if out.defuzzification.startswith("wtsum"):
            value = weighted
        else:
            value = weighted / np.where(empty, 1.0, total)
        return np.where(empty, np.nan, value)

    @staticmethod
    def _sampled_aggregate(out: _RuleOutput, sets: np.ndarray) -> np.ndarray:
        """The aggregate on the universe (as the engine's sampled mode), ``(n, resolution)``."""
        n = sets.shape[0]
        agg = out.aggregation
        if out.implication not in IMPLICATIONS or agg not in AGGREGATIONS:
            return RuleBaseController._norms_aggregate(out, sets)
        acc: np.ndarray | None = np.zeros((n, out.resolution)) if agg in ("sum", "probor") else None
        for s in range(sets.shape[1]):
            col = out.mu[None, s, :]
            hs = sets[:, s : s + 1]
            imp = col * hs if out.implication == "prod" else np.minimum(col, hs)
            if agg == "sum":
                assert acc is not None
                acc += imp
            elif agg == "probor":
                assert acc is not None
                with np.errstate(divide="ignore"):
                    acc += np.log1p(-imp)
            elif acc is None:
                acc = imp.copy()
            elif agg == "max":
                np.maximum(acc, imp, out=acc)
            else:
                np.minimum(acc, imp, out=acc)
        assert acc is not None
        return -np.expm1(acc) if agg == "probor" else acc

    @staticmethod
    def _norms_aggregate(out: _RuleOutput, sets: np.ndarray) -> np.ndarray:
        """fuzzylite's reading (the engine's ``SampledSet._aggregate_norms``): each implied set
        ``T(h, mu(u))`` clipped to [0, 1], folded ``S(...S(S(0, I_1), I_2)...)`` in order."""
        n, r = sets.shape[0], out.resolution
        imp_norm = TNORMS[out.implication] if out.implication not in IMPLICATIONS else None
        agg_norm = SNORMS[out.aggregation] if out.aggregation not in AGGREGATIONS else None
        acc = np.zeros((n, r))
        skip = out.aggregation != "min"  # T(0, mu) = 0 and S(acc, 0) = acc (as the C does)
        for s in range(sets.shape[1]):
            col, hs = out.mu[None, s, :], sets[:, s : s + 1]
            if skip and not hs.any():
                continue
            if imp_norm is not None:
                imp = np.clip(imp_norm(np.broadcast_to(hs, (n, r)), col), 0.0, 1.0)
            elif out.implication == "prod":
                imp = col * hs
            else:
                imp = np.minimum(col, hs)
            if agg_norm is not None:
                acc = agg_norm(acc, imp)
            elif out.aggregation == "sum":
                acc = acc + imp
            elif out.aggregation == "probor":
                acc = acc + imp - acc * imp
            elif out.aggregation == "max":
                acc = np.maximum(acc, imp)
            else:
                acc = imp.copy() if s == 0 else np.minimum(acc, imp)
        return acc

    def _verify_rule_golden(self, content: _RuleContent) -> None:
        """Refuse unless every path reproduces the golden outputs (and they the engine's)."""
        spans = np.array([o.hi - o.lo for o in content.outputs])
        self._check_golden(
            content.golden_inputs,
            content.golden_outputs,
            content.golden_engine,
            spans,
            what="the rule base",
            gap_label="",
        )


# --------------------------------------------------------------------------- loading


def _check_depth(doc: Any, source: str) -> None:
    """Refuse documents nested deeper than MAX_NESTING_DEPTH (iterative, no recursion)."""
    stack: list[tuple[Any, int, str]] = [(doc, 1, "")]
    while stack:
        node, depth, path = stack.pop()
        if depth > MAX_NESTING_DEPTH:
            raise ExportError(
                f"{source}: not a frozen controller: JSON nested deeper than "
                f"{MAX_NESTING_DEPTH} levels at {path or 'the top'}"
            )
        if isinstance(node, dict):
            for key, val in node.items():
                if isinstance(val, dict | list):
                    stack.append((val, depth + 1, f"{path}.{key}" if path else str(key)))
        elif isinstance(node, list):
            for i, val in enumerate(node):
                if isinstance(val, dict | list):
                    stack.append((val, depth + 1, f"{path}[{i}]"))


def from_document(doc: Any, *, source: str = "<document>") -> FrozenController:
    """Verify a parsed artifact (the top-level JSON object) and build its controller.

    Checks, in order: the format name, the version, the content SHA-256, every field, the
    golden vectors. Each failure raises :class:`~fuzzytune.errors.ExportError` with one line
    naming ``source`` and the place.
    """
    _check_depth(doc, source)
    if not isinstance(doc, dict):
        raise ExportError(
            f"{source}: not a fuzzytune frozen controller (expected a JSON object at the top, "
            f"got {type(doc).__name__})"
        )
    fmt = doc.get("format")
    if fmt != FORMAT_NAME:
        raise ExportError(
            f"{source}: not a fuzzytune frozen controller (format {fmt!r}, expected "
            f"{FORMAT_NAME!r})"
        )
    version = doc.get("version")
    if (
        not isinstance(version, int)
        or isinstance(version, bool)
        or version not in SUPPORTED_VERSIONS
    ):
        supported = ", ".join(str(v) for v in SUPPORTED_VERSIONS)
        raise ExportError(
            f"{source}: unknown frozen-controller format version {version!r}; this runtime "
            f"reads version {supported} (re-export the controller with this fuzzytune)"
        )
    if "content" not in doc:
        raise ExportError(f"{source}: missing key 'content'")
    stored = doc.get("content_sha256")
    if not isinstance(stored, str):
        raise ExportError(f"{source}: content_sha256: expected a hex string, got {stored!r}")
    try:
        computed = content_sha256(doc["content"])
    except ValueError as err:  # NaN/inf smuggled into the content
        raise ExportError(f"{source}: content: not canonical JSON ({err})") from None
    if computed != stored.lower():
        raise ExportError(
            f"{source}: content SHA-256 mismatch (stored {stored[:12]}…, computed "
            f"{computed[:12]}…): the file was modified or corrupted; refusing to load"
        )
    if version in RULEBASE_VERSIONS:
        rules = _RuleContent(doc["content"], f"{source}: content", version=version)
        rctrl = RuleBaseController(rules, source=source, sha256=computed, version=version)
        rctrl._verify_rule_golden(rules)
        return rctrl
    content = _Content(doc["content"], f"{source}: content")
    ctrl = FrozenController(content, source=source, sha256=computed, version=version)
    ctrl._verify_golden(content)
    return ctrl


def loads(text: str | bytes, *, source: str = "<string>") -> FrozenController:
    """Verify and load an artifact from its JSON text (see :func:`from_document`).

    Bytes must be UTF-8 (other encodings are refused in one line, never guessed).
    """
    if isinstance(text, bytes | bytearray):
        try:
            text = bytes(text).decode("utf-8")
        except UnicodeDecodeError as err:
            raise ExportError(
                f"{source}: not a frozen controller: not UTF-8 text (byte {err.start}: "
                f"{err.reason})"
            ) from None
    if len(text) > MAX_ARTIFACT_BYTES:
        raise ExportError(
            f"{source}: not a frozen controller: {len(text)} characters, more than the "
            f"{MAX_ARTIFACT_BYTES}-byte limit"
        )
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ExportError(
            f"{source}: not a frozen controller: JSON error at line {err.lineno} column "
            f"{err.colno} ({err.msg}) — truncated or corrupted file?"
        ) from None
    except RecursionError:
        raise ExportError(
            f"{source}: not a frozen controller: JSON nested deeper than {MAX_NESTING_DEPTH} levels"
        ) from None
    return from_document(doc, source=source)


def load(path: str | Path) -> FrozenController:
    """Verify and load a frozen controller artifact from a file.

    Parameters
    ----------
    path : str or Path
        A file written by :func:`fuzzytune.export.freeze.freeze` (``fuzzytune export``).

    Returns
    -------
    FrozenController

    Raises
    ------
    ExportError
        Not a regular file (a FIFO, a device such as ``/dev/zero``: refused without opening
        it), larger than :data:`MAX_ARTIFACT_BYTES`, unreadable, not UTF-8, not a frozen
        controller, nested deeper than :data:`MAX_NESTING_DEPTH`, unknown version, hash
        mismatch, malformed field or golden-vector mismatch (one line naming the file and
        the place).
    """
    p = Path(path)
    try:
        info = os.stat(p)
    except OSError as err:
        raise ExportError(f"{p}: cannot read frozen controller ({err.strerror or err})") from None
    if not stat.S_ISREG(info.st_mode):
        raise ExportError(
            f"{p}: not a regular file (a directory, pipe or device); a frozen controller is a "
            "JSON file"
        )
    if info.st_size > MAX_ARTIFACT_BYTES:
        raise ExportError(
            f"{p}: {info.st_size} bytes, more than the {MAX_ARTIFACT_BYTES}-byte limit of a "
            "frozen controller"
        )
    try:
        # O_NONBLOCK: should the path be swapped for a FIFO after the check, open() still
        # returns at once instead of waiting for a writer
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise ExportError(f"{p}: not a regular file; a frozen controller is a JSON file")
            data = fh.read(MAX_ARTIFACT_BYTES + 1)
    except OSError as err:
        raise ExportError(f"{p}: cannot read frozen controller ({err.strerror or err})") from None
    if len(data) > MAX_ARTIFACT_BYTES:
        raise ExportError(
            f"{p}: more than the {MAX_ARTIFACT_BYTES}-byte limit of a frozen controller"
        )
    return loads(data, source=str(p))
