"""The sampled reading of a fuzzy set: defuzzification on evenly spaced samples (spec-free).

The engine's numpy fallback (:mod:`fuzzytune.engines.sampled`) and the frozen runtime's
rule-base artifacts (:mod:`fuzzytune.frozen`, numpy only) both read sampled sets with this one
function; it needs numpy and :data:`fuzzytune.engines.definitions.MAX_RTOL` only, so the
robot's runtime can import it without the rule-file model.
"""

from __future__ import annotations

import numpy as np

from fuzzytune._typing import FloatArray
from fuzzytune.engines.definitions import MAX_RTOL

__all__ = ["defuzzify_samples"]


def defuzzify_samples(method: str, u: FloatArray, y: FloatArray) -> tuple[FloatArray, np.ndarray]:
    """Defuzzify sampled sets ``y (n, r)`` on the evenly spaced samples ``u (r,)``.

    Returns the value (n,) (NaN where empty) and where the set is empty: no area (centroid,
    bisector) or no positive sample (mom, som, lom, mom_first). ``mom_first`` is the middle of
    the first run of maximal samples (fuzzylite 5/6's MeanOfMaximum: its first plateau).
    """
    n = y.shape[0]
    if method in ("centroid", "bisector"):
        dx = np.diff(u)
        area = 0.5 * dx * (y[:, :-1] + y[:, 1:])
        total = area.sum(axis=1)
        empty = ~(total > 0)
        safe = np.where(empty, 1.0, total)
        if method == "centroid":
            moment = dx * (
                u[:-1] * (2.0 * y[:, :-1] + y[:, 1:]) + u[1:] * (y[:, :-1] + 2.0 * y[:, 1:])
            )
            value = moment.sum(axis=1) / 6.0 / safe
        else:
            cum = np.concatenate([np.zeros((n, 1)), np.cumsum(area, axis=1)], axis=1)
            half = 0.5 * cum[:, -1:]
            rows = np.arange(n)
            # left: the first sample where the cumulative area reaches half; right: the last
            # one where it has not passed half (they differ across a zero gap)
            i = np.clip(np.argmax(cum >= half, axis=1), 1, len(u) - 1)
            j = np.clip(len(u) - 1 - np.argmax((cum <= half)[:, ::-1], axis=1), 0, len(u) - 2)
            c0, c1 = cum[rows, i - 1], cum[rows, i]
            with np.errstate(divide="ignore", invalid="ignore"):
                f = np.where(c1 > c0, (half[:, 0] - c0) / (c1 - c0), 1.0)
            left = u[i - 1] + np.clip(f, 0.0, 1.0) * (u[i] - u[i - 1])
            d0, d1 = cum[rows, j], cum[rows, j + 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                g = np.where(d1 > d0, (half[:, 0] - d0) / (d1 - d0), 0.0)
            right = u[j] + np.clip(g, 0.0, 1.0) * (u[j + 1] - u[j])
            value = 0.5 * (left + right)
        return np.where(empty, np.nan, value), empty
    top = y.max(axis=1)
    empty = ~(top > 0)
    maximal = y >= (top * (1.0 - MAX_RTOL))[:, None]
    if method == "mom_first":
        # fuzzylite 5/6's MeanOfMaximum: the middle of the first run of maximal samples
        first = np.argmax(maximal, axis=1)
        after = ~maximal & (np.arange(len(u))[None, :] > first[:, None])
        last = np.where(after.any(axis=1), np.argmax(after, axis=1) - 1, len(u) - 1)
        value = 0.5 * (u[first] + u[last])
    elif method == "som":
        value = u[np.argmax(maximal, axis=1)]
    elif method == "lom":
        value = u[len(u) - 1 - np.argmax(maximal[:, ::-1], axis=1)]
    else:
        count = maximal.sum(axis=1)
        value = (maximal * u).sum(axis=1) / np.maximum(count, 1)
    return np.where(empty, np.nan, value), empty
