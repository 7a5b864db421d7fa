"""Where the example files are: rule files, head files and the bundled datasets.

In a source checkout they are the folders at its top (``rulebases/``, ``heads/``,
``datasets/``); an installed wheel carries a copy under ``fuzzytune/_examples/`` (written by
``setup.py`` at build time: the rule files, the head files, the small dataset
``datasets/vergence-small`` and the vendored OAK-D pairs). Every default path of the package
(the demo's rule files and head, the bundled dataset, the OAK-D scenes) goes through
:func:`example_path`, so ``fuzzytune demo`` and ``fuzzytune recordings list`` work in both.
``fuzzytune examples DIR`` copies them out with :func:`write_examples`.

Standard library only (layer 0).
"""

from __future__ import annotations

from pathlib import Path

from fuzzytune import _files
from fuzzytune.errors import FuzzytuneError

__all__ = [
    "CHECKOUT_ROOT",
    "EXAMPLE_FOLDERS",
    "INSTALLED_ROOT",
    "default_dataset_dir",
    "example_path",
    "examples_root",
    "write_examples",
]

INSTALLED_ROOT = Path(__file__).resolve().parent / "_examples"
CHECKOUT_ROOT = Path(__file__).resolve().parents[1]

# what ``fuzzytune examples DIR`` writes (and a wheel carries), relative to the root
EXAMPLE_FOLDERS = (
    "rulebases",
    "heads",
    "datasets/vergence-small",
    "datasets/sources/oak-d",
    "datasets/auto-mpg",
)

FULL_DATASET = "datasets/vergence"
SMALL_DATASET = "datasets/vergence-small"


def _is_checkout(root: Path) -> bool:
    return (root / "pyproject.toml").is_file() and (root / "rulebases").is_dir()


def examples_root() -> Path:
    """The folder holding ``rulebases/``, ``heads/`` and ``datasets/``.

    The checkout's top folder when this package runs from a source checkout (an editable
    install included), otherwise the copy inside the installed package.

    Raises
    ------
    FuzzytuneError
        Neither exists (a wheel built without its example files).
    """
    if _is_checkout(CHECKOUT_ROOT):
        return CHECKOUT_ROOT
    if INSTALLED_ROOT.is_dir():
        return INSTALLED_ROOT
    raise FuzzytuneError(
        f"{INSTALLED_ROOT}: the example files are missing from this installation "
        "(reinstall fuzzytune from a wheel or run from a source checkout)"
    )


def example_path(relative: str) -> Path:
    """The path of an example file or folder, e.g. ``"rulebases/vergence-paper.toml"``.

    The path is returned whether it exists or not: callers report a missing file with their
    own context.
    """
    return examples_root() / relative


def default_dataset_dir() -> Path:
    """The bundled dataset: ``datasets/vergence`` of a checkout, else the installed small one."""
    root = examples_root()
    full = root / FULL_DATASET
    return full if full.is_dir() else root / SMALL_DATASET


def write_examples(dest: str | Path, *, overwrite: bool = False) -> list[Path]:
    """Copy the example files into ``dest`` (created); return the folders written.

    Parameters
    ----------
    dest : path
        Target folder; it gets ``rulebases/``, ``heads/``, ``datasets/vergence-small/`` and
        ``datasets/sources/oak-d/``.
    overwrite : bool
        Replace files that exist already; without it an existing file is an error and
        nothing is written.

    Raises
    ------
    FuzzytuneError
        ``dest`` is a file, an example folder is missing, or a file exists (without
        ``overwrite``).
    """
    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise FuzzytuneError(f"{dest}: is a file; expected a folder for the example files")
    root = examples_root()
    # never onto the example files themselves (``fuzzytune examples .`` in a checkout)
    _files.check_output(
        dest, inputs=[root / f for f in EXAMPLE_FOLDERS], force=True, what="DIR", folder=True
    )
    plan: list[tuple[Path, Path]] = []
    for folder in EXAMPLE_FOLDERS:
        src = root / folder
        if not src.is_dir():
            raise FuzzytuneError(f"{src}: example folder missing from this installation")
        for path in sorted(src.rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                plan.append((path, dest / folder / path.relative_to(src)))
    # A symbolic link planted among the folders is never followed (it could lead the copy
    # anywhere): refused before anything is written. A link at a file's place is replaced
    # (with overwrite), its target untouched: every file is written to a fresh temporary name
    # and renamed over it.
    checked: set[Path] = set()
    for _, dst_file in plan:
        part = dest
        for name in dst_file.parent.relative_to(dest).parts:
            part = part / name
            if part in checked:
                continue
            checked.add(part)
            if part.is_symlink():
                raise FuzzytuneError(
                    f"{part}: is a symbolic link inside {dest}; expected a folder or nothing "
                    "(examples never writes through a link: remove it)"
                )
            if part.exists() and not part.is_dir():
                raise FuzzytuneError(f"{part}: is a file; expected a folder for the examples")
    for _, dst_file in plan:
        if dst_file.is_dir() and not dst_file.is_symlink():
            raise FuzzytuneError(f"{dst_file}: is a folder; expected an example file's place")
    if not overwrite:
        clashes = [d for _, d in plan if d.exists() or d.is_symlink()]
        if clashes:
            raise FuzzytuneError(
                f"{clashes[0]}: exists ({len(clashes)} example files would be replaced); "
                "use --force to overwrite"
            )
    for src_file, dst_file in plan:
        try:
            dst_file.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise FuzzytuneError(
                f"{dst_file.parent}: cannot create the folder: {err.strerror or err}"
            ) from None
        data = _files.read_bytes(src_file, what="example file", max_bytes=1 << 30)
        # no fsync per file (hundreds of small copies of packaged files, written again by a
        # re-run): a kill still leaves each file old or whole, as the rename is atomic
        _files.atomic_write(dst_file, data, what="example file", fsync=False)
    return [dest / folder for folder in EXAMPLE_FOLDERS]
