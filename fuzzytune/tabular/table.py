"""A tabular log read as tuning data: rule-file inputs and targets per row, grouped by episode.

:func:`load_log` reads the CSV/Parquet files of a :class:`~fuzzytune.tabular.description.
DataDescription` (size checked by ``stat`` first, FIFOs and devices refused), checks every used
column (one line naming the file, the row and the column for a value that is not a number),
derives the features episode by episode (``lag``/``diff``/``rate``/``integral`` never reach
across an episode boundary) and splits **by episode**: a train/test split or a fold never
puts rows of one episode on both sides.

The only module of :mod:`fuzzytune.tabular` that imports pandas (lazily, inside
:func:`load_log`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune._files import check_file
from fuzzytune._typing import FloatArray
from fuzzytune.errors import DatasetError
from fuzzytune.tabular.description import (
    MAX_TABLE_BYTES,
    DataDescription,
    Feature,
    load_description,
)

__all__ = ["LogData", "load_log", "derive"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class LogData:
    """Rows of a log as arrays, in a rule base's input (and output) order.

    Attributes
    ----------
    inputs : tuple of str
        Column order of ``X`` (rule-file input names).
    targets : tuple of str
        Column order of ``Y`` (rule-file output names; may be empty).
    X : ndarray, shape (n, k)
    Y : ndarray, shape (n, m)
    episode : ndarray of str, shape (n,)
        The episode of each row (rows of one episode are contiguous, in file order).
    split : ndarray of str, shape (n,)
        ``"train"`` or ``"test"`` per row (constant per episode).
    source : str
        The data description (for messages).
    folds : int
        k of the description's k-fold (0: none).
    """

    inputs: tuple[str, ...]
    targets: tuple[str, ...]
    X: FloatArray
    Y: FloatArray
    episode: np.ndarray
    split: np.ndarray
    source: str = ""
    folds: int = 0

    @property
    def n(self) -> int:
        return int(self.X.shape[0])

    @property
    def episodes(self) -> list[str]:
        """Episode ids in order of first appearance."""
        _, first = np.unique(self.episode, return_index=True)
        return [str(self.episode[i]) for i in sorted(first)]

    def rows(self, mask: np.ndarray) -> LogData:
        """The rows where ``mask`` is true."""
        return LogData(
            self.inputs,
            self.targets,
            self.X[mask],
            self.Y[mask],
            self.episode[mask],
            self.split[mask],
            self.source,
            self.folds,
        )

    def part(self, split: str) -> LogData:
        """The ``"train"`` or ``"test"`` rows (refused in one line when there are none)."""
        if split not in ("train", "test"):
            raise DatasetError(f"{self.source}: unknown split {split!r}; expected train or test")
        mask = self.split == split
        if not mask.any():
            raise DatasetError(f"{self.source}: split {split!r} holds no episode")
        return self.rows(mask)

    def kfold(self, k: int | None = None) -> Iterator[tuple[LogData, LogData]]:
        """``(fit, held_out)`` pairs of a k-fold by episode (episodes dealt round-robin)."""
        k = self.folds if k is None else int(k)
        eps = self.episodes
        if not 2 <= k <= len(eps):
            raise DatasetError(f"{self.source}: {k}-fold needs 2 <= k <= the {len(eps)} episodes")
        fold_of = {e: i % k for i, e in enumerate(eps)}
        f = np.array([fold_of[str(e)] for e in self.episode])
        for i in range(k):
            yield self.rows(f != i), self.rows(f == i)


def load_log(
    description: DataDescription | str | Path,
    *,
    inputs: Sequence[str] | None = None,
    targets: Sequence[str] | None = None,
) -> LogData:
    """Read the tables of a data description.

    Parameters
    ----------
    description : DataDescription or path
    inputs : sequence of str, optional
        The rule base's input names (``rb.input_names``): ``X`` follows this order and every
        name must be described. Default: the description's order.
    targets : sequence of str, optional
        The rule base's outputs to imitate; default every described target.

    Raises
    ------
    DatasetError
        One line naming the file (and row and column) for a missing, oversized or unreadable
        file, a missing column, a value that is not a number, an input the description does not
        feed, or a split that leaves a side empty.
    """
    desc = (
        description if isinstance(description, DataDescription) else load_description(description)
    )
    names = tuple(desc.inputs) if inputs is None else tuple(inputs)
    missing = [n for n in names if n not in desc.inputs]
    if missing:
        raise DatasetError(
            f"{desc.source}: inputs.{missing[0]}: the rule file's input {missing[0]!r} is not "
            f"described; expected [inputs] to name a column for each of {', '.join(names)}"
        )
    outs = (
        tuple(desc.targets) if targets is None else tuple(t for t in targets if t in desc.targets)
    )
    frame = _read_tables(desc)
    used = desc.columns
    n0 = len(frame)
    if desc.dropna:
        keep = frame[[c for c in used if c != "@file"]].notna().all(axis=1).to_numpy()
        if not keep.all():
            log.warning(
                "%s: %d of %d rows dropped (a missing value in a used column)",
                desc.source,
                int((~keep).sum()),
                n0,
            )
            frame = frame[keep].reset_index(drop=True)
    if len(frame) == 0:
        raise DatasetError(f"{desc.source}: no row left to use (of {n0} read)")
    if desc.episode == "@file":
        episode = frame["__file__"].astype(str).to_numpy()
    elif desc.episode:
        episode = frame[desc.episode].astype(str).to_numpy()
    else:  # independent samples: every row an episode of its own
        episode = np.array([str(i) for i in range(len(frame))])
    t = _time(desc, frame, episode)
    X = np.column_stack(
        [
            derive(desc.inputs[n], _numbers(desc, frame, desc.inputs[n].column), episode, t)
            for n in names
        ]
    )
    Y = (
        np.column_stack([_numbers(desc, frame, desc.targets[o]) for o in outs])
        if outs
        else np.zeros((len(frame), 0))
    )
    for j, o in enumerate(outs):
        bad = ~np.isfinite(Y[:, j])
        if bad.any():
            raise DatasetError(
                f"{desc.source}: targets.{o}: column {desc.targets[o]!r} has no value at row "
                f"{int(np.flatnonzero(bad)[0]) + 1} (set data.dropna = true to drop such rows)"
            )
    split = _split(desc, frame, episode)
    return LogData(names, outs, X, Y, episode, split, desc.source, desc.split.folds)


def _read_tables(desc: DataDescription) -> Any:
    import pandas as pd

    parts = []
    for path in desc.files:
        check_file(path, what="data table", max_bytes=MAX_TABLE_BYTES, error=DatasetError)
        try:
            if path.suffix.lower() == ".csv":
                df = pd.read_csv(path, low_memory=False)
            else:
                df = pd.read_parquet(path)
        except (ValueError, OSError, UnicodeDecodeError) as err:
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise DatasetError(f"{path}: not a readable table: {msg}") from None
        except Exception as err:  # pyarrow/pandas parser errors
            msg = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise DatasetError(f"{path}: not a readable table: {msg}") from None
        absent = [c for c in desc.columns if c not in df.columns and c != "@file"]
        if absent:
            have = ", ".join(map(str, list(df.columns)[:12]))
            raise DatasetError(
                f"{path}: no column {absent[0]!r} (named in {desc.source}); columns: {have}"
            )
        df = df[[c for c in desc.columns if c != "@file"]].copy()
        df["__file__"] = str(path)
        df["__row__"] = np.arange(2, len(df) + 2)  # the file's line: header is line 1
        parts.append(df)
    return pd.concat(parts, ignore_index=True)


def _numbers(desc: DataDescription, frame: Any, column: str) -> FloatArray:
    import pandas as pd

    values = pd.to_numeric(frame[column], errors="coerce").to_numpy(dtype=float)
    raw = frame[column]
    bad = np.isnan(values) & raw.notna().to_numpy()
    bad |= np.isinf(values)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DatasetError(
            f"{frame['__file__'].iloc[i]}: line {int(frame['__row__'].iloc[i])}, column "
            f"{column!r}: expected a finite number, got {raw.iloc[i]!r}"
        )
    return values


def _time(desc: DataDescription, frame: Any, episode: np.ndarray) -> FloatArray:
    if desc.time:
        t = _numbers(desc, frame, desc.time)
        starts = np.r_[True, episode[1:] != episode[:-1]]
        back = np.flatnonzero((np.diff(t) <= 0) & ~starts[1:])
        if back.size:
            i = int(back[0]) + 1
            raise DatasetError(
                f"{frame['__file__'].iloc[i]}: line {int(frame['__row__'].iloc[i])}, column "
                f"{desc.time!r}: time must increase within an episode, got {t[i - 1]!r} then "
                f"{t[i]!r}"
            )
        return t
    dt = 1.0 if desc.dt_s is None else desc.dt_s
    return np.arange(len(frame), dtype=float) * dt


def derive(feature: Feature, x: FloatArray, episode: np.ndarray, t: FloatArray) -> FloatArray:
    """``feature.op`` of column values ``x``, episode by episode (see ``description.OPS``).

    Parameters
    ----------
    feature : Feature
    x : ndarray, shape (n,)
        The column.
    episode : ndarray, shape (n,)
        Episode of each row; episodes are contiguous runs.
    t : ndarray, shape (n,)
        Time of each row, s (increasing within an episode).
    """
    x = np.asarray(x, dtype=float)
    if feature.op == "value":
        return x.copy()
    n = x.size
    starts = np.flatnonzero(np.r_[True, episode[1:] != episode[:-1]])
    ends = np.r_[starts[1:], n]
    out = np.empty(n)
    for a, b in zip(starts, ends):
        xs, ts = x[a:b], t[a:b]
        if feature.op == "integral":
            inc = 0.5 * (xs[1:] + xs[:-1]) * np.diff(ts)
            out[a:b] = np.r_[0.0, np.cumsum(inc)]
            continue
        idx = np.maximum(np.arange(b - a) - feature.lag, 0)
        if feature.op == "lag":
            out[a:b] = xs[idx]
        elif feature.op == "diff":
            out[a:b] = xs - xs[idx]
        else:  # rate
            dt = ts - ts[idx]
            with np.errstate(invalid="ignore", divide="ignore"):
                r = (xs - xs[idx]) / dt
            out[a:b] = np.where(dt > 0, r, 0.0)
    return out


def _split(desc: DataDescription, frame: Any, episode: np.ndarray) -> np.ndarray:
    rule = desc.split
    _, first = np.unique(episode, return_index=True)
    eps = [str(episode[i]) for i in sorted(first)]
    side: dict[str, str]
    if rule.method == "odd-even":
        # 1-based odd episodes (the 1st, 3rd, ...) train, even ones test: MATLAB's tunefis example
        side = {e: ("train" if i % 2 == 0 else "test") for i, e in enumerate(eps)}
    elif rule.method == "fraction":
        order = np.random.default_rng(rule.seed).permutation(len(eps))
        n_train = min(max(1, round(rule.fraction * len(eps))), len(eps) - 1)
        train = {eps[i] for i in order[:n_train]}
        side = {e: ("train" if e in train else "test") for e in eps}
    elif rule.method == "episodes":
        known = set(eps)
        for name in rule.train + rule.test:
            if name not in known:
                raise DatasetError(
                    f"{desc.source}: split: episode {name!r} is not in the data "
                    f"({len(eps)} episodes, e.g. {', '.join(eps[:3])})"
                )
        side = {e: "train" for e in rule.train} | {e: "test" for e in rule.test}
        unlisted = [e for e in eps if e not in side]
        if unlisted:
            log.warning(
                "%s: %d episodes in neither split.train nor split.test are not used",
                desc.source,
                len(unlisted),
            )
            side |= {e: "none" for e in unlisted}
    else:  # column
        col = frame[rule.column].astype(str).str.strip().str.lower().to_numpy()
        side = {}
        for i, (e, s) in enumerate(zip(episode, col)):
            if s not in ("train", "test"):
                raise DatasetError(
                    f"{frame['__file__'].iloc[i]}: line {int(frame['__row__'].iloc[i])}, column "
                    f"{rule.column!r}: expected train or test, got {s!r}"
                )
            if side.setdefault(str(e), s) != s:
                raise DatasetError(
                    f"{frame['__file__'].iloc[i]}: line {int(frame['__row__'].iloc[i])}: episode "
                    f"{e!r} is in train and test (a split is by episode, never by row)"
                )
    out = np.array([side[str(e)] for e in episode])
    for s in ("train", "test"):
        if not (out == s).any():
            raise DatasetError(f"{desc.source}: split: no episode in {s} ({len(eps)} episodes)")
    return out
