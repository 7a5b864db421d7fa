"""T-norms (``and``) and S-norms (``or``) of rule antecedents: names and formulas (numpy only).

``min``/``prod`` and ``max``/``probor`` are MATLAB's; the others are fuzzylite's (pyfuzzylite 8,
``fuzzylite/norm.py``; fuzzylite 6 writes them into .fis files under these names), evaluated
on two degrees ``a, b`` in [0, 1]. An antecedent with more operands folds them left to right,
``((a op b) op c)``, as fuzzylite's rule tree does (every one of them is associative, so only
round-off depends on the order):

=====================  ======================================================================
name                   formula
=====================  ======================================================================
min                    min(a, b)
prod                   a b
bounded_difference     max(0, a + b - 1)                          (fuzzylite BoundedDifference)
drastic_product        min(a, b) if max(a, b) = 1, else 0         (fuzzylite DrasticProduct)
einstein_product       a b / (2 - (a + b - a b))                  (fuzzylite EinsteinProduct)
hamacher_product       a b / (a + b - a b), 0 if a + b = 0        (fuzzylite HamacherProduct)
nilpotent_minimum      min(a, b) if a + b > 1, else 0             (fuzzylite NilpotentMinimum)
max                    max(a, b)
probor                 a + b - a b
bounded_sum            min(1, a + b)                              (fuzzylite BoundedSum)
drastic_sum            max(a, b) if min(a, b) = 0, else 1         (fuzzylite DrasticSum)
einstein_sum           (a + b) / (1 + a b)                        (fuzzylite EinsteinSum)
hamacher_sum           (a + b - 2 a b) / (1 - a b), 1 if a b = 1  (fuzzylite HamacherSum; see
                       :func:`_hamacher_sum` for its stable form)
nilpotent_maximum      max(a, b) if a + b < 1, else 1             (fuzzylite NilpotentMaximum)
normalized_sum         (a + b) / max(1, a + b)                    (fuzzylite NormalizedSum)
=====================  ======================================================================

fuzzylite's ``UnboundedSum`` (``a + b``) is not an ``or``: it leaves [0, 1].
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fuzzytune._typing import FloatArray

__all__ = ["TNORMS", "SNORMS", "norm"]

Norm = Callable[[FloatArray, FloatArray], FloatArray]


def _hamacher_product(a: FloatArray, b: FloatArray) -> FloatArray:
    s = a + b
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(s != 0.0, (a * b) / (s - a * b), 0.0)


def _hamacher_sum(a: FloatArray, b: FloatArray) -> FloatArray:
    """fuzzylite's ``(a + b - 2ab) / (1 - ab)`` (1 at ``ab = 1``), written as the same function
    ``1 - (1 - a)(1 - b) / (1 - ab)``: fuzzylite's form cancels near (1, 1) (at a = b = 1 - 1e-12
    it is off by 1e-4, and a result rounded above 1 gives 2 in the next fold); this one stays in
    [0, 1] to round-off (clipped)."""
    ab = a * b
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(ab != 1.0, (1.0 - a) * (1.0 - b) / (1.0 - ab), 0.0)
    return np.clip(1.0 - q, 0.0, 1.0)


#: and-norms by name (min and prod first: MATLAB's)
TNORMS: dict[str, Norm] = {
    "min": np.minimum,
    "prod": np.multiply,
    "bounded_difference": lambda a, b: np.maximum(0.0, a + b - 1.0),
    "drastic_product": lambda a, b: np.where(np.maximum(a, b) == 1.0, np.minimum(a, b), 0.0),
    "einstein_product": lambda a, b: (a * b) / (2.0 - (a + b - a * b)),
    "hamacher_product": _hamacher_product,
    "nilpotent_minimum": lambda a, b: np.where(a + b > 1.0, np.minimum(a, b), 0.0),
}
#: or-norms by name (max and probor first: MATLAB's)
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


def norm(name: str) -> Norm:
    """The two-argument function of an and/or method name (KeyError for an unknown name).

    Examples
    --------
    >>> float(norm("einstein_product")(np.float64(0.5), np.float64(0.5)))
    0.2
    """
    return TNORMS[name] if name in TNORMS else SNORMS[name]
