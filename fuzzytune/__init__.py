"""fuzzytune: design, tune and deploy fuzzy controllers from recorded data.

The public API is the names in ``__all__``; they are imported lazily, so that
``import fuzzytune`` stays cheap and the frozen runtime (``fuzzytune.frozen``, numpy only:
``pip install fuzzytune``) never pulls in the rest. A name whose optional dependencies are
not installed raises :class:`fuzzytune._extras.MissingExtraError` (an ``ImportError``) naming
the extra to install, e.g. ``pip install 'fuzzytune[tune]'``.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

# public name -> "module:attribute"
_LAZY = {
    "RuleBase": "fuzzytune.rulebase.model:RuleBase",
    "errors": "fuzzytune.errors:",
    "evaluate": "fuzzytune.engines.choice:evaluate",
    "freeze": "fuzzytune.export.freeze:freeze",
    "load_rulebase": "fuzzytune.formats.toml:load_rulebase",
    "loads_rulebase": "fuzzytune.formats.toml:loads_rulebase",
    "save_rulebase": "fuzzytune.formats.toml:save_rulebase",
    "summarize": "fuzzytune.evaluation.sweep:summarize",
    "sweep": "fuzzytune.evaluation.sweep:sweep",
    "tune": "fuzzytune.evaluation.tune:tune",
}

__all__ = sorted(_LAZY) + ["__version__"]


def __getattr__(name: str) -> Any:
    try:
        target = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'fuzzytune' has no attribute {name!r}") from None
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        # imported here: the frozen runtime loads fuzzytune, .errors and .frozen only
        from fuzzytune._extras import missing_extra

        missing = missing_extra(err, needed_by=f"fuzzytune.{name}")
        if missing is None:
            raise
        raise missing from err
    return getattr(module, attr) if attr else module


def __dir__() -> list[str]:
    return __all__
