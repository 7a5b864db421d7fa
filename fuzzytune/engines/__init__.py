"""Evaluators of a rule base: the fast vectorized engine, the chained and stateful layers on
it, and the scikit-fuzzy bridge.

:func:`engine_for` (:mod:`fuzzytune.engines.choice`) is THE choice of engine for a rule base;
:func:`evaluate` is ``fuzzytune.evaluate``. Both are imported lazily: the frozen runtime imports
``fuzzytune.engines._kernels`` and must not pull in the rest.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["engine_for", "evaluate"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        return getattr(importlib.import_module("fuzzytune.engines.choice"), name)
    raise AttributeError(f"module 'fuzzytune.engines' has no attribute {name!r}")
