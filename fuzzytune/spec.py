"""Deprecated alias of :mod:`fuzzytune.rulebase` (the rule-base data model), kept for one release.

``fuzzytune.spec`` was renamed ``fuzzytune.rulebase``: tools that follow the RSpec convention
read a folder called ``spec/`` as tests. ``import fuzzytune.spec.model`` and the like still work
and warn once; import from ``fuzzytune.rulebase`` instead.
"""

from __future__ import annotations

import importlib
import sys
import warnings

from fuzzytune import rulebase as _rulebase

warnings.warn(
    "fuzzytune.spec is deprecated and will be removed in the next release: "
    "import fuzzytune.rulebase instead",
    DeprecationWarning,
    stacklevel=2,
)

for _name in ("model", "mf_kinds", "grammar", "validate"):
    _module = importlib.import_module(f"fuzzytune.rulebase.{_name}")
    sys.modules[f"{__name__}.{_name}"] = _module
    globals()[_name] = _module

__path__: list[str] = []  # a package for the import system: submodules come from sys.modules
__all__ = getattr(_rulebase, "__all__", [])
