"""Optional dependencies: which ``pip install 'fuzzytune[EXTRA]'`` provides a module.

``pip install fuzzytune`` installs numpy alone (the frozen controller's runtime,
``fuzzytune.frozen``); the rest of the toolkit comes in extras (``pyproject.toml``). A module
of an extra that is not installed surfaces as :class:`MissingExtraError`, an ``ImportError``
whose message is one line naming the extra: the package's lazy attributes
(``fuzzytune.tune``, ...) and the command line (``fuzzytune ...``) translate a
``ModuleNotFoundError`` of a known module with :func:`missing_extra`.

Standard library only (layer 0).
"""

from __future__ import annotations

__all__ = ["EXTRA_OF_MODULE", "MissingExtraError", "missing_extra"]

# top-level import name -> the extra that installs it
EXTRA_OF_MODULE: dict[str, str] = {
    "tomlkit": "rules",
    "matplotlib": "plots",
    "scipy": "tune",
    "pandas": "tune",
    "pyarrow": "tune",
    "tqdm": "tune",
    "dask": "tune",
    "distributed": "tune",
    "PIL": "vision",
    "cv2": "vision",
    "skimage": "vision",
    "can": "can",
    "canopen": "can",
    "skfuzzy": "reference",
    "networkx": "reference",
    "gymnasium": "plants",
    "control": "plants",
    "fmpy": "plants",
}


class MissingExtraError(ImportError):
    """A module of an optional extra is not installed (message: one line naming the extra)."""

    def __init__(self, module: str, extra: str, *, needed_by: str = "") -> None:
        self.module = module
        self.extra = extra
        by = f"{needed_by} needs" if needed_by else "this needs"
        super().__init__(
            f"{by} {module}, which is not installed: pip install 'fuzzytune[{extra}]' "
            "(or 'fuzzytune[all]' for the whole toolkit)",
            name=module,
        )


def missing_extra(err: ImportError, *, needed_by: str = "") -> MissingExtraError | None:
    """The :class:`MissingExtraError` for ``err`` when it is a known optional module, else None."""
    if isinstance(err, MissingExtraError):
        return err
    name = (getattr(err, "name", None) or "").split(".")[0]
    extra = EXTRA_OF_MODULE.get(name)
    if not isinstance(err, ModuleNotFoundError) or extra is None:
        return None
    return MissingExtraError(name, extra, needed_by=needed_by)
