"""Save a Matplotlib figure atomically (every PNG fuzzytune writes goes through here).

The figure is rendered into a unique temporary file beside the target (``O_EXCL``: a planted
file or symlink is never followed), synced and renamed over it (:func:`fuzzytune._files.
atomic_write_with`): a Ctrl-C, a SIGKILL or a full disk leaves the old image or none, never a
truncated one, and a full disk is one line naming the real file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from fuzzytune import _files
from fuzzytune.errors import FuzzytuneError

__all__ = ["check_image_path", "image_formats", "save_figure_file"]


def image_formats() -> list[str]:
    """The image formats (file suffixes without the dot) Matplotlib can write here."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(FigureCanvasBase.get_supported_filetypes())


def check_image_path(
    path: str | os.PathLike[str],
    *,
    what: str = "plot",
    error: type[FuzzytuneError] = FuzzytuneError,
) -> str:
    """The format of ``path`` from its suffix (none: ``png``), or one line naming ``path``
    when Matplotlib cannot write it. For a check before any work."""
    target = Path(path)
    fmt = target.suffix.lower().lstrip(".") or "png"
    kinds = image_formats()
    if fmt not in kinds:
        raise _files.make_error(
            error,
            target,
            what,
            f"cannot write a .{fmt} image; expected one of " + ", ".join(f".{k}" for k in kinds),
        )
    return fmt


def save_figure_file(
    fig: Any,
    path: str | os.PathLike[str],
    *,
    dpi: int = 110,
    what: str = "plot",
    error: type[FuzzytuneError] = FuzzytuneError,
    **savefig_kwargs: Any,
) -> Path:
    """Write ``fig`` to ``path`` atomically; the format follows the suffix (no suffix: PNG).

    Raises ``error`` (one line naming ``path``) for an OS error while writing and for a
    suffix Matplotlib cannot write. The figure is not closed.
    """
    target = Path(path)
    fmt = check_image_path(target, what=what, error=error)
    return _files.atomic_write_with(
        target,
        lambda fh: fig.savefig(fh, format=fmt, dpi=dpi, **savefig_kwargs),
        what=what,
        error=error,
    )
