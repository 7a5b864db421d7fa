"""The data description: which columns of a tabular log feed a rule file, and how it is split.

A data description is a small TOML file (``*.data.toml``, beside the rule file or given with
``--data``) that turns CSV or Parquet files from any logger into tuning data for any rule
file (docs/data.md has every key and message)::

    [data]
    files = ["auto-mpg.csv"]        # CSV or Parquet, relative to this file; globs allowed
    episode = "run"                 # optional: a column grouping rows into episodes, or
                                    # "@file" (each file one episode); without it every row
                                    # is an episode of its own (independent samples)
    time = "t_s"                    # optional: the time column (rate, integral)
    dt_s = 0.1                      # optional: the sample period when there is no time column
    dropna = true                   # rows missing a used value are dropped (counted, said once)

    [inputs]                        # rule-file input -> column, or a feature derived from one
    weight = "Weight_in_lbs"
    d_error = { column = "e", op = "diff", lag = 1 }   # value | lag | diff | rate | integral

    [targets]                       # rule-file output -> the column it should reproduce
    mpg = "Miles_per_Gallon"

    [split]                         # by episode, never by row
    method = "odd-even"             # odd-even | fraction | episodes | column
    folds = 5                       # optional: k-fold (by episode) inside train

This module only reads and checks the description (:func:`load_description`); the table
itself is read by :mod:`fuzzytune.tabular.table`. Every problem is one
:class:`~fuzzytune.errors.DatasetError` line ``FILE:LINE: key.path: what was expected``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fuzzytune._files import parse_toml, read_text
from fuzzytune.errors import DatasetError
from fuzzytune.formats._toml_lines import scan_lines

__all__ = [
    "OPS",
    "SPLIT_METHODS",
    "Feature",
    "SplitRule",
    "DataDescription",
    "load_description",
    "parse_description",
]

#: How an input is derived from its column, within each episode (docs/data.md):
#: ``value`` the column itself; ``lag`` its value ``lag`` rows before (the episode's first value
#: before that); ``diff`` ``x[t] - x[t - lag]``; ``rate`` that difference over the time between
#: the two rows; ``integral`` the running trapezoidal integral over time (0 at the start).
OPS = ("value", "lag", "diff", "rate", "integral")
#: How episodes are split into train and test.
SPLIT_METHODS = ("odd-even", "fraction", "episodes", "column")
#: Largest table file read (bytes), checked with ``stat`` before reading.
MAX_TABLE_BYTES = 1 << 30
MAX_DESCRIPTION_BYTES = 1 << 20
MAX_FOLDS = 100


@dataclass(frozen=True)
class Feature:
    """One rule-file input: ``op`` applied to ``column`` (``lag`` rows back where it applies)."""

    column: str
    op: str = "value"
    lag: int = 1


@dataclass(frozen=True)
class SplitRule:
    """How episodes are split: see :data:`SPLIT_METHODS` and docs/data.md."""

    method: str = "odd-even"
    fraction: float = 0.7
    seed: int = 0
    train: tuple[str, ...] = ()
    test: tuple[str, ...] = ()
    column: str = ""
    folds: int = 0


@dataclass(frozen=True)
class DataDescription:
    """A checked data description.

    Attributes
    ----------
    source : str
        The description file (for messages).
    files : tuple of Path
        The table files, resolved (globs expanded, sorted).
    episode, time : str
        Column names ('' when not given).
    dt_s : float or None
        Sample period used when there is no time column.
    inputs : mapping of str to Feature
        Rule-file input -> how it is computed.
    targets : mapping of str to str
        Rule-file output -> target column.
    split : SplitRule
    dropna : bool
    """

    source: str
    files: tuple[Path, ...]
    inputs: Mapping[str, Feature]
    targets: Mapping[str, str] = field(default_factory=dict)
    episode: str = ""
    time: str = ""
    dt_s: float | None = None
    split: SplitRule = SplitRule()
    dropna: bool = True

    @property
    def columns(self) -> tuple[str, ...]:
        """Every column the description reads, in a stable order."""
        cols = [self.episode, self.time, self.split.column]
        cols += [f.column for f in self.inputs.values()] + list(self.targets.values())
        seen: dict[str, None] = {}
        for c in cols:
            if c:
                seen.setdefault(c, None)
        return tuple(seen)


class _Checker:
    """One-line errors with the file, the line of the key and the key path."""

    def __init__(self, source: str, lines: Mapping[str, int]) -> None:
        self.source = source
        self.lines = lines

    def fail(self, key: str, message: str) -> DatasetError:
        path = key
        while path and path not in self.lines:
            path = path.rpartition(".")[0]
        line = self.lines.get(path)
        where = f"{self.source}:{line}" if line else self.source
        return DatasetError(f"{where}: {key}: {message}")

    def table(self, data: Mapping[str, Any], key: str, *, required: bool) -> dict[str, Any]:
        value = data.get(key.rpartition(".")[2])
        if value is None:
            if required:
                raise self.fail(key, "missing table; expected e.g. [" + key + "]")
            return {}
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a table, got {type(value).__name__}")
        return value

    def string(self, key: str, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"expected a non-empty string, got {value!r}")
        return value

    def unknown(self, key: str, table: Mapping[str, Any], known: tuple[str, ...]) -> None:
        for k in table:
            if k not in known:
                raise self.fail(f"{key}.{k}", f"unknown key; expected one of {', '.join(known)}")


def load_description(path: str | Path) -> DataDescription:
    """Read and check a data description file (see the module docstring).

    Raises
    ------
    DatasetError
        One line: the file, the line, the key path and what was expected.
    """
    text = read_text(
        path, what="data description", max_bytes=MAX_DESCRIPTION_BYTES, error=DatasetError
    )
    return parse_description(text, source=str(path), base=Path(path).resolve().parent)


def parse_description(
    text: str, *, source: str = "<string>", base: Path | None = None
) -> DataDescription:
    """Check a data description given as TOML text; relative files are under ``base``."""
    data = parse_toml(text, source=source, what="data description", error=DatasetError)
    c = _Checker(source, scan_lines(text))
    c.unknown("", data, ("data", "inputs", "targets", "split"))
    d = c.table(data, "data", required=True)
    c.unknown("data", d, ("files", "episode", "time", "dt_s", "dropna"))
    files = _files(c, d.get("files"), base or Path.cwd())
    episode = c.string("data.episode", d["episode"]) if "episode" in d else ""
    time = c.string("data.time", d["time"]) if "time" in d else ""
    dt_s = None
    if "dt_s" in d:
        v = d["dt_s"]
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < float("inf"):
            raise c.fail("data.dt_s", f"expected a sample period > 0 s, got {v!r}")
        dt_s = float(v)
    dropna = d.get("dropna", True)
    if not isinstance(dropna, bool):
        raise c.fail("data.dropna", f"expected true or false, got {dropna!r}")

    raw_inputs = c.table(data, "inputs", required=True)
    if not raw_inputs:
        raise c.fail("inputs", "expected at least one rule-file input")
    inputs = {name: _feature(c, f"inputs.{name}", v) for name, v in raw_inputs.items()}
    derived = [n for n, f in inputs.items() if f.op != "value"]
    if derived and not episode:
        raise c.fail(
            f"inputs.{derived[0]}.op",
            f"{inputs[derived[0]].op} looks back along an episode: give data.episode (a column "
            'grouping rows into episodes, or "@file": each file one episode)',
        )
    needs_time = [n for n, f in inputs.items() if f.op in ("rate", "integral")]
    if needs_time and not time and dt_s is None:
        raise c.fail(
            f"inputs.{needs_time[0]}.op",
            f"{inputs[needs_time[0]].op} needs time: give data.time (a column) or data.dt_s",
        )
    targets = {
        name: c.string(f"targets.{name}", v)
        for name, v in c.table(data, "targets", required=False).items()
    }
    split = _split(c, c.table(data, "split", required=False))
    if split.method == "column" and not split.column:
        raise c.fail("split.column", "method 'column' needs split.column (a train/test column)")
    return DataDescription(
        source=source,
        files=files,
        inputs=inputs,
        targets=targets,
        episode=episode,
        time=time,
        dt_s=dt_s,
        split=split,
        dropna=dropna,
    )


def _files(c: _Checker, value: Any, base: Path) -> tuple[Path, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise c.fail("data.files", f"expected a list of CSV/Parquet file names, got {value!r}")
    out: list[Path] = []
    for i, pattern in enumerate(value):
        p = Path(pattern)
        p = p if p.is_absolute() else base / p
        if any(ch in pattern for ch in "*?["):
            found = sorted(p.parent.glob(p.name))
            if not found:
                raise c.fail(f"data.files[{i}]", f"no file matches {pattern!r} in {p.parent}")
            out += found
        else:
            out.append(p)
    for i, p in enumerate(out):
        if p.suffix.lower() not in (".csv", ".parquet", ".pq"):
            raise c.fail(
                f"data.files[{min(i, len(value) - 1)}]", f"{p.name}: expected .csv or .parquet"
            )
    return tuple(out)


def _feature(c: _Checker, key: str, value: Any) -> Feature:
    if isinstance(value, str):
        return Feature(column=c.string(key, value))
    if not isinstance(value, dict):
        raise c.fail(key, f"expected a column name or {{ column = ..., op = ... }}, got {value!r}")
    c.unknown(key, value, ("column", "op", "lag"))
    column = c.string(f"{key}.column", value.get("column"))
    op = value.get("op", "value")
    if op not in OPS:
        raise c.fail(f"{key}.op", f"expected one of {', '.join(OPS)}, got {op!r}")
    lag = value.get("lag", 1)
    if isinstance(lag, bool) or not isinstance(lag, int) or not 1 <= lag <= 1_000_000:
        raise c.fail(f"{key}.lag", f"expected an integer number of rows >= 1, got {lag!r}")
    return Feature(column=column, op=op, lag=lag)


def _split(c: _Checker, s: Mapping[str, Any]) -> SplitRule:
    c.unknown("split", s, ("method", "fraction", "seed", "train", "test", "column", "folds"))
    method = s.get("method", "odd-even")
    if method not in SPLIT_METHODS:
        raise c.fail("split.method", f"expected one of {', '.join(SPLIT_METHODS)}, got {method!r}")
    fraction = s.get("fraction", 0.7)
    if isinstance(fraction, bool) or not isinstance(fraction, int | float) or not 0 < fraction < 1:
        raise c.fail(
            "split.fraction", f"expected a share of the episodes in (0, 1), got {fraction!r}"
        )
    seed = s.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise c.fail("split.seed", f"expected an integer >= 0, got {seed!r}")
    lists = {}
    for side in ("train", "test"):
        v = s.get(side, [])
        if not isinstance(v, list) or not all(
            isinstance(e, str | int) and not isinstance(e, bool) for e in v
        ):
            raise c.fail(f"split.{side}", f"expected a list of episode ids, got {v!r}")
        lists[side] = tuple(str(e) for e in v)
    if method == "episodes":
        if not lists["train"] or not lists["test"]:
            raise c.fail("split", "method 'episodes' needs both split.train and split.test lists")
        both = set(lists["train"]) & set(lists["test"])
        if both:
            raise c.fail("split.test", f"episode {sorted(both)[0]!r} is in train and test")
    column = c.string("split.column", s["column"]) if "column" in s else ""
    folds = s.get("folds", 0)
    if (
        isinstance(folds, bool)
        or not isinstance(folds, int)
        or not (folds == 0 or 2 <= folds <= MAX_FOLDS)
    ):
        raise c.fail("split.folds", f"expected 0 (none) or 2..{MAX_FOLDS} folds, got {folds!r}")
    return SplitRule(
        method=method,
        fraction=float(fraction),
        seed=seed,
        train=lists["train"],
        test=lists["test"],
        column=column,
        folds=folds,
    )
