"""fuzzylite's output locks, read exactly or refused (private to ``formats``).

- ``lock-range: true`` (FCL ``LOCK : RANGE``) on an output clips its value to the range. It
  is stateless; fuzzytune has no output clip, so it is read when it cannot change anything
  (a Mamdani output's defuzzified value lies in its range, and so does its default; a
  weighted average of Takagi-Sugeno values that all lie in the range does too) and refused
  in one line otherwise.
- ``lock-previous: true`` (FCL ``LOCK : PREVIOUS``, ``DEFAULT := NC``) keeps the previous
  output where no rule fires: a state carried from one call to the next, which fuzzytune's
  engines (stateless: a batch of points is a set, not a sequence) do not have. The readers
  refuse it with their own one-line messages.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

from fuzzytune.formats._interchange import DraftVariable, fmt, refuse

__all__ = ["output_lock_range"]


def output_lock_range(
    dv: DraftVariable,
    inputs: Sequence[DraftVariable],
    defuzzification: object,
    source: str,
    line: int | None,
    tool: str,
) -> str:
    """The header note for an output with ``lock-range`` (or refuse: module doc)."""
    lo, hi = dv.range
    kinds = {t.kind for t, _ in dv.terms}
    if not kinds <= {"constant", "linear"}:
        return (f"output {dv.name}: {tool}'s lock-range (clip to the range) has no effect: a "
                "defuzzified value and the default lie in the range")  # fmt: skip
    values: list[float] = []
    corners = list(itertools.product(*(v.range for v in inputs)))
    for t, _ in dv.terms:
        if t.kind == "constant":
            values.append(float(t.params["value"]))
        else:
            for c in corners:
                values.append(sum(a * x for a, x in zip(t.coefficients, c)) + t.coefficients[-1])
    inside = all(math.isfinite(v) and lo <= v <= hi for v in values)
    if defuzzification == "wtaver" and inside:
        return (f"output {dv.name}: {tool}'s lock-range (clip to the range) has no effect: the "
                "weighted average of its terms' values, which lie in the range")  # fmt: skip
    worst = max(values, key=lambda v: max(lo - v, v - hi, 0.0)) if values else math.nan
    refuse(
        source,
        line,
        f"output {dv.name!r}: lock-range clips the output to [{fmt(lo)}, {fmt(hi)}], which "
        + (
            f"its terms leave (value {fmt(worst)})"
            if not inside
            else "a weighted sum of its terms can leave"
        )
        + "; fuzzytune does not clip outputs",
    )
