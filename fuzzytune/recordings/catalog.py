"""Datasets of recordings: the manifest (names, kinds, SHA-256 checksums) and the train/test split.

A dataset is a folder of recording folders plus two files::

    vergence/
      manifest.json     {"format": "fuzzytune-dataset", "version": "1.0", "recordings": [
                          {"name", "path", "kind", "scene", "experiment", "n_steps",
                           "sha256", "files": {relative path: sha256, ...}}, ...]}
      split.toml        [split] train = [names...]  test = [names...]
                        optional [heads] train = [heads...]  test = [heads...]
      <recording>/      one folder per recording (docs/recording-format.md)

``split.toml`` is the single source of the split (the manifest does not repeat it); every
recording of the manifest is in exactly one of ``train`` and ``test``. A split BY HEAD adds a
``[heads]`` table: then every recording names its head (``head.name`` of its metadata, kept
as ``head`` in the manifest), every head is in exactly one list, and every recording sits on
its head's side, so tuning on ``train`` never sees a test head. The ``sha256`` of a
recording is the SHA-256 of its ``sha256sum``-style listing (``"<hex>  <path>\\n"`` per file,
sorted by path), so one digest pins every byte of the recording.

This module is the one place that resolves "a dataset and its split": :func:`select` turns the
paths a user gives (recording folders, dataset folders, folders of recordings, ``Recording``
objects, an open :class:`Dataset`) into :class:`Located` recordings, opening each dataset once,
and names each recording's split. The sweep, the tuner, its objectives and the demo ask it
(``Located.split_with(meta)``); none of them reads ``manifest.json`` or ``split.toml``. The rule:
a recording listed in a dataset's manifest has the split ``split.toml`` gives it; a recording
outside any dataset has the ``split`` of its ``recording.json``, if any (else ``""``: unknown).

Importing this module is cheap (no pandas): the recording reader is imported on first need.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import sys
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import TYPE_CHECKING, Any

from fuzzytune import _files
from fuzzytune.errors import DatasetError

if TYPE_CHECKING:  # the reader imports pandas: imported where a recording is read
    from fuzzytune.recordings.format import Recording

__all__ = [
    "DATASET_FORMAT",
    "DATASET_VERSION",
    "MANIFEST_FILE",
    "SPLIT_FILE",
    "SPLITS",
    "CatalogEntry",
    "Dataset",
    "Located",
    "Selector",
    "bundled_dataset_dir",
    "check_split_heads",
    "find_recordings",
    "one_or_many",
    "open_dataset",
    "select",
    "split_problem",
    "sha256_file",
    "write_manifest",
]

log = logging.getLogger(__name__)

DATASET_FORMAT = "fuzzytune-dataset"
DATASET_VERSION = "1.0"
MANIFEST_FILE = "manifest.json"
SPLIT_FILE = "split.toml"
SPLITS = ("train", "test")
#: The metadata file that makes a folder a recording (``recordings.format.META_FILE``).
META_FILE = "recording.json"
ENV_VAR = "FUZZYTUNE_DATASET"
_IGNORED_SUFFIXES = (".tmp",)
#: Limits checked before parsing (``fuzzytune._files``).
MAX_MANIFEST_BYTES = 64 * 1024 * 1024
MAX_SPLIT_BYTES = 4 * 1024 * 1024
MAX_DEPTH = 16
_SHA256 = re.compile(r"[0-9a-f]{64}")


def sha256_file(path: Path, *, chunk: int = 1 << 20) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def _tree_digest(files: Mapping[str, str]) -> str:
    listing = "".join(f"{files[p]}  {p}\n" for p in sorted(files))
    return hashlib.sha256(listing.encode("utf-8")).hexdigest()


def _recording_files(folder: Path) -> dict[str, str]:
    files = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and not p.name.endswith(_IGNORED_SUFFIXES):
            files[p.relative_to(folder).as_posix()] = sha256_file(p)
    return files


@dataclass(frozen=True)
class CatalogEntry:
    """One recording of a dataset.

    Attributes
    ----------
    name : str
        Unique name in the dataset.
    path : Path
        Absolute path of the recording folder.
    kind : str
        ``"sweep"`` or ``"run"``.
    split : str
        ``"train"`` or ``"test"``.
    scene : str
        ``scene.name`` of the recording.
    experiment : str
        ``scene.experiment`` (e.g. ``"person"``, ``"objects"``, ``"infinity"``), or ``""``.
    n_steps : int
        Number of rows of its steps table.
    head : str
        The head that recorded it (``head.name`` of its metadata), or ``""``.
    sha256 : str
        Digest of the recording's file listing (module docstring).
    files : dict
        Relative path -> SHA-256 of every file.
    """

    name: str
    path: Path
    kind: str
    split: str
    scene: str
    experiment: str
    n_steps: int
    sha256: str
    files: Mapping[str, str]
    head: str = ""


class Dataset:
    """A dataset folder: its entries, their split, and checksum verification.

    Use :func:`open_dataset`.
    """

    def __init__(self, root: Path, manifest: dict[str, Any], entries: list[CatalogEntry]) -> None:
        self.root = root
        self.manifest = manifest
        self.entries = entries
        self._by_name = {e.name: e for e in entries}
        self._head_split: dict[str, str] = {}
        self._by_path: dict[str, CatalogEntry] | None = None

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[CatalogEntry]:
        return iter(self.entries)

    def __contains__(self, name: object) -> bool:
        return name in self._by_name

    def __getitem__(self, name: str) -> CatalogEntry:
        try:
            return self._by_name[name]
        except KeyError:
            known = ", ".join(sorted(self._by_name))
            raise DatasetError(
                f"{self.root / MANIFEST_FILE}: no recording named {name!r}; known: {known}"
            ) from None

    def names(self, split: str | None = None, kind: str | None = None) -> list[str]:
        """Names of the recordings, optionally only one split (``train``/``test``) or kind."""
        if split is not None and split not in SPLITS:
            raise DatasetError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
        return [
            e.name
            for e in self.entries
            if (split is None or e.split == split) and (kind is None or e.kind == kind)
        ]

    def heads(self, split: str | None = None) -> list[str]:
        """Names of the heads (sorted), optionally only those of one split."""
        if split is not None and split not in SPLITS:
            raise DatasetError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
        return sorted(
            {e.head for e in self.entries if e.head and (split is None or e.split == split)}
        )

    @property
    def split_by_head(self) -> dict[str, str]:
        """Head -> split from ``split.toml``'s ``[heads]`` table (empty without one)."""
        return dict(self._head_split)

    def split(self, name: str) -> list[CatalogEntry]:
        """The entries of one split (``"train"`` or ``"test"``), in manifest order."""
        if name not in SPLITS:
            raise DatasetError(f"unknown split {name!r}; known: {', '.join(SPLITS)}")
        return [e for e in self.entries if e.split == name]

    def recordings(self, split: str | None = None, kind: str | None = None) -> list[Path]:
        """Folders of the recordings, optionally only one split or kind, in manifest order."""
        return [self[n].path for n in self.names(split, kind)]

    def entry_at(self, folder: str | os.PathLike[str]) -> CatalogEntry | None:
        """The entry whose folder is ``folder`` (symlinks resolved), or None."""
        if self._by_path is None:
            self._by_path = {str(Path(e.path).resolve()): e for e in self.entries}
        return self._by_path.get(str(Path(folder).resolve()))

    def open(self, name: str, **kwargs: Any) -> Recording:
        """Read one recording by name (keyword arguments go to :func:`read_recording`)."""
        from fuzzytune.recordings.format import read_recording

        return read_recording(self[name].path, **kwargs)

    def verify(self) -> None:
        """Recompute every checksum; raise :class:`DatasetError` naming the first bad file.

        Also refuses files inside a recording that the manifest does not list.
        """
        for e in self.entries:
            on_disk = {
                p.relative_to(e.path).as_posix()
                for p in e.path.rglob("*")
                if p.is_file() and not p.name.endswith(_IGNORED_SUFFIXES)
            }
            extra = sorted(on_disk - set(e.files))
            if extra:
                raise DatasetError(
                    f"{e.path / extra[0]}: file not listed in {self.root / MANIFEST_FILE} "
                    f"(recording {e.name!r}, {len(extra)} unlisted)"
                )
            for rel, digest in e.files.items():
                path = e.path / rel
                if not path.is_file():
                    raise DatasetError(f"{path}: listed in {MANIFEST_FILE} but missing")
                got = sha256_file(path)
                if got != digest:
                    raise DatasetError(
                        f"{path}: SHA-256 {got[:16]}... differs from {MANIFEST_FILE} "
                        f"({digest[:16]}...): the file changed since the manifest was written"
                    )
            if _tree_digest(e.files) != e.sha256:
                raise DatasetError(
                    f"{self.root / MANIFEST_FILE}: recordings[{e.name}].sha256 does not match "
                    "its file list"
                )

    def __repr__(self) -> str:
        n_train = len(self.names("train"))
        return f"Dataset({str(self.root)!r}, recordings={len(self)}, train={n_train})"


def bundled_dataset_dir() -> Path:
    """The bundled dataset: ``$FUZZYTUNE_DATASET``, ``datasets/vergence`` of the checkout, or
    (installed without a checkout) the small dataset inside the package."""
    from fuzzytune.resources import default_dataset_dir

    env = os.environ.get(ENV_VAR)
    root = Path(env) if env else default_dataset_dir()
    if not (root / MANIFEST_FILE).is_file():
        raise DatasetError(
            f"{root}: no {MANIFEST_FILE}; the bundled dataset lives in datasets/vergence of the "
            f"source checkout (rebuild: python datasets/build_dataset.py) or set {ENV_VAR}"
        )
    return root


def _read_split(root: Path) -> tuple[dict[str, str], dict[str, str]]:
    """``(recording -> split, head -> split)`` from ``split.toml`` (heads may be empty)."""
    path = root / SPLIT_FILE
    if not path.exists() and not path.is_symlink():
        raise DatasetError(f"{path}: missing split file ([split] train = [...], test = [...])")
    doc = _files.load_toml(
        path, what="split file", max_bytes=MAX_SPLIT_BYTES, max_depth=MAX_DEPTH, error=DatasetError
    )
    table = doc.get("split")
    if not isinstance(table, dict):
        raise DatasetError(f"{path}: split: expected a table with train and test lists")
    unknown = sorted(set(table) - set(SPLITS))
    if unknown:
        raise DatasetError(f"{path}: split.{unknown[0]}: unknown split; known: {', '.join(SPLITS)}")
    out = _split_lists(path, "split", table, "recording names")
    heads: dict[str, str] = {}
    if "heads" in doc:
        htable = doc["heads"]
        if not isinstance(htable, dict):
            raise DatasetError(f"{path}: heads: expected a table with train and test lists")
        unknown = sorted(set(htable) - set(SPLITS))
        if unknown:
            raise DatasetError(
                f"{path}: heads.{unknown[0]}: unknown split; known: {', '.join(SPLITS)}"
            )
        heads = _split_lists(path, "heads", htable, "head names")
        check_split_heads(str(path), htable)
    unknown_keys = sorted(set(doc) - {"split", "heads"})
    if unknown_keys:
        raise DatasetError(f"{path}: {unknown_keys[0]}: unknown table; known: split, heads")
    return out, heads


def check_split_heads(
    source: str,
    heads: Mapping[str, Sequence[str]] | None,
    recording_heads: Mapping[str, str] | None = None,
) -> None:
    """Check a split BY HEAD (``split.toml``'s ``[heads]`` table) before it is used.

    Parameters
    ----------
    source : str
        The split file, for messages.
    heads : mapping or None
        The parsed ``[heads]`` table (``{"train": [...], "test": [...]}``); ``None`` when the
        file has none (a split by recording: nothing to check here).
    recording_heads : mapping, optional
        Recording name -> its head's name (``head.name`` of its metadata), to check that
        every head named has a recording.

    Raises
    ------
    DatasetError
        One line naming ``source`` and the key: a ``[heads]`` table that names no head, or
        no head on one side (a split by head with nothing held out, or nothing to tune on),
        or a head no recording has.
    """
    if heads is None:
        return
    train, test = list(heads.get("train", []) or []), list(heads.get("test", []) or [])
    if not train and not test:
        raise DatasetError(
            f"{source}: heads: names no heads; expected head names in heads.train and "
            "heads.test (or no [heads] table, for a split by recording)"
        )
    for side, names in (("train", train), ("test", test)):
        if not names:
            raise DatasetError(
                f"{source}: heads.{side}: names no head; a split by head needs at least one "
                "head on each side"
            )
    if recording_heads is not None:
        have = set(recording_heads.values())
        for side, names in (("train", train), ("test", test)):
            for name in names:
                if name not in have:
                    raise DatasetError(
                        f"{source}: heads.{side}: head {name!r} has no recording (heads of the "
                        f"recordings: {', '.join(sorted(have)) or 'none'})"
                    )


def _split_lists(path: Path, key: str, table: dict, what: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for split in SPLITS:
        names = table.get(split, [])
        if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
            raise DatasetError(f"{path}: {key}.{split}: expected a list of {what}")
        for n in names:
            if n in out:
                raise DatasetError(f"{path}: {key}.{split}: {n!r} is also in {key}.{out[n]}")
            out[n] = split
    return out


def _check_file_keys(files: Mapping[str, Any], folder: Path, where: str) -> None:
    """Every ``files`` key is a plain relative path that stays inside the recording folder."""
    for key, digest in files.items():
        shown = key if len(key) <= 80 else key[:77] + "..."
        if not key or any(ord(c) < 32 or c == "\x7f" for c in key) or "\\" in key:
            raise DatasetError(
                f"{where}[{shown!r}]: expected a relative path with '/' separators and no "
                "control characters"
            )
        rel = PurePosixPath(key)
        if rel.is_absolute() or ".." in rel.parts or (len(key) > 1 and key[1] == ":"):
            raise DatasetError(f"{where}[{shown!r}]: the path leaves the recording folder")
        if not _files.is_inside(folder / key, folder):
            raise DatasetError(
                f"{where}[{shown!r}]: the path resolves outside the recording folder (symlink?)"
            )
        if not isinstance(digest, str) or not _SHA256.fullmatch(digest):
            raise DatasetError(f"{where}[{shown!r}]: expected a SHA-256 (64 lowercase hex digits)")


def _type(value: Any) -> str:
    return "null" if value is None else type(value).__name__


def open_dataset(path: str | os.PathLike[str] | None = None, *, verify: bool = False) -> Dataset:
    """Open a dataset folder (default: :func:`bundled_dataset_dir`).

    Parameters
    ----------
    path : path-like, optional
        The dataset folder, holding ``manifest.json`` and ``split.toml``.
    verify : bool
        Recompute every SHA-256 (reads every byte; :meth:`Dataset.verify`).

    Returns
    -------
    Dataset

    Raises
    ------
    DatasetError
        Missing or malformed manifest or split, a recording in no split or in an unknown one,
        a path leaving the dataset folder, and with ``verify`` any checksum mismatch.
    """
    root = Path(path) if path is not None else bundled_dataset_dir()
    mpath = root / MANIFEST_FILE
    if not mpath.exists() and not mpath.is_symlink():
        raise DatasetError(f"{mpath}: missing dataset manifest")
    manifest = _files.load_json(
        mpath,
        what="dataset manifest",
        max_bytes=MAX_MANIFEST_BYTES,
        max_depth=MAX_DEPTH,
        int_bits=64,
        error=DatasetError,
    )
    if not isinstance(manifest, dict) or manifest.get("format") != DATASET_FORMAT:
        got = manifest.get("format") if isinstance(manifest, dict) else manifest
        raise DatasetError(f"{mpath}: format: expected {DATASET_FORMAT!r}, got {got!r}")
    version = str(manifest.get("version", ""))
    if version.split(".")[0] != DATASET_VERSION.split(".")[0]:
        raise DatasetError(
            f"{mpath}: version: unknown version {manifest.get('version')!r}; supported 1.x"
        )
    split, head_split = _read_split(root)
    records = manifest.get("recordings")
    if not isinstance(records, list):
        raise DatasetError(f"{mpath}: recordings: expected a list")
    entries = []
    seen: set[str] = set()
    for i, r in enumerate(records):
        where = f"{mpath}: recordings[{i}]"
        if not isinstance(r, dict):
            raise DatasetError(f"{where}: expected an object")
        missing = [k for k in ("name", "path", "kind", "n_steps", "sha256", "files") if k not in r]
        if missing:
            raise DatasetError(f"{where}: missing key(s) {', '.join(missing)}")
        name = r["name"]
        if not isinstance(name, str) or not name:
            raise DatasetError(f"{where}.name: expected a non-empty string, got {_type(name)}")
        if name in seen:
            raise DatasetError(f"{where}: duplicate name {name!r}")
        seen.add(name)
        rel = PurePosixPath(str(r["path"]))
        if rel.is_absolute() or ".." in rel.parts:
            raise DatasetError(f"{where}.path: {r['path']!r} leaves the dataset folder")
        if name not in split:
            raise DatasetError(
                f"{root / SPLIT_FILE}: recording {name!r} is in neither split.train nor split.test"
            )
        n_steps = r["n_steps"]
        if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 0:
            raise DatasetError(f"{where}.n_steps: expected an integer >= 0, got {n_steps!r}")
        if not isinstance(r["files"], dict):
            raise DatasetError(
                f"{where}.files: expected an object (file -> SHA-256), got {_type(r['files'])}"
            )
        folder = (root / rel).resolve()
        if not _files.is_inside(folder, root):
            raise DatasetError(f"{where}.path: {r['path']!r} resolves outside the dataset folder")
        if not folder.is_dir():
            raise DatasetError(f"{where}.path: recording folder {str(rel)!r} does not exist")
        _check_file_keys(r["files"], folder, f"{where}.files")
        if not isinstance(r["sha256"], str) or not _SHA256.fullmatch(r["sha256"]):
            raise DatasetError(f"{where}.sha256: expected 64 lowercase hex digits")
        head = r.get("head", "")
        if not isinstance(head, str):
            raise DatasetError(f"{where}.head: expected a head name (string), got {head!r}")
        if head_split:
            if head not in head_split:
                raise DatasetError(
                    f"{root / SPLIT_FILE}: recording {name!r} is of head {head or '(none)'!r}, "
                    "which is in neither heads.train nor heads.test"
                )
            if head_split[head] != split[name]:
                raise DatasetError(
                    f"{root / SPLIT_FILE}: recording {name!r} is in split.{split[name]} but its "
                    f"head {head!r} is in heads.{head_split[head]}"
                )
        entries.append(
            CatalogEntry(
                name=name,
                path=folder,
                kind=str(r["kind"]),
                split=split[name],
                scene=str(r.get("scene", "")),
                experiment=str(r.get("experiment", "")),
                n_steps=n_steps,
                sha256=str(r["sha256"]),
                files=dict(r["files"]),
                head=head,
            )
        )
    unknown = sorted(set(split) - seen)
    if unknown:
        raise DatasetError(
            f"{root / SPLIT_FILE}: {unknown[0]!r} is not a recording of {MANIFEST_FILE}"
        )
    unused = sorted(set(head_split) - {e.head for e in entries})
    if unused:
        raise DatasetError(f"{root / SPLIT_FILE}: head {unused[0]!r} has no recording")
    ds = Dataset(root, manifest, entries)
    ds._head_split = head_split
    if verify:
        ds.verify()
    return ds


def find_recordings(paths: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """Recording folders in ``paths``: each path is a recording or a folder searched for them.

    A recording folder is one holding ``recording.json``; results are sorted per path.

    Raises
    ------
    DatasetError
        A path that is neither a recording nor a folder holding one.
    """
    out: list[Path] = []
    for p in paths:
        path = Path(p)
        if (path / META_FILE).is_file():
            out.append(path)
        elif path.is_dir():
            found = sorted(q.parent for q in path.rglob(META_FILE))
            if not found:
                raise DatasetError(f"{path}: no recording (no {META_FILE}) found in it")
            out.extend(found)
        else:
            raise DatasetError(f"{path}: not a recording folder or a folder of recordings")
    return out


@dataclass(frozen=True)
class Located:
    """A recording found by :func:`select`, with what the catalog knows of it.

    Attributes
    ----------
    path : Path
        The recording folder (as found under the path given; a dataset's entries: resolved).
    entry : CatalogEntry or None
        Its manifest entry when a dataset lists it, else None (a recording outside any
        dataset, or one its dataset's manifest does not list or cannot be read).
    recording : Recording or None
        The ``Recording`` object when one was given (the catalog itself reads no recording).
    """

    path: Path
    entry: CatalogEntry | None = None
    recording: Any = None

    @property
    def split(self) -> str:
        """The split ``split.toml`` gives it, or ``""`` outside a dataset."""
        return self.entry.split if self.entry is not None else ""

    def split_with(self, meta: Mapping[str, Any] | None) -> str:
        """The recording's split, given its metadata (``recording.json``).

        A recording of a dataset: the dataset's split (``split.toml``, the single source;
        the metadata is not consulted). Outside any dataset: ``meta["split"]`` when it is
        ``"train"`` or ``"test"``, else ``""`` (unknown; the tuner counts it as train).
        """
        if self.entry is not None:
            return self.entry.split
        given = str((meta or {}).get("split") or "")
        if given and given not in SPLITS:
            raise DatasetError(
                f"{self.path / META_FILE}: split: expected one of {', '.join(SPLITS)}, "
                f"got {given[:40]!r}"
            )
        return given

    def __fspath__(self) -> str:
        return os.fspath(self.path)

    def __str__(self) -> str:
        return str(self.path)


class Selector:
    """Resolves recordings to their dataset entries (so their splits); each dataset is read
    once per selector.

    The dataset of a recording folder is the folder holding it or the one above that (a
    recording named ``group/name``), when it holds a ``manifest.json``. A manifest or split
    file that cannot be read is an error (one line naming it): a split is never guessed.
    """

    def __init__(self) -> None:
        self._datasets: dict[str, Dataset | None] = {}

    def dataset(self, root: str | os.PathLike[str]) -> Dataset | None:
        """The dataset at ``root`` (opened on first use), or None when it cannot be read."""
        key = str(Path(root).resolve())
        if key not in self._datasets:
            self._datasets[key] = open_dataset(root)
        return self._datasets[key]

    def add(self, ds: Dataset) -> None:
        """Use an already open dataset for the recordings under its root."""
        self._datasets[str(Path(ds.root).resolve())] = ds

    def entry_of(self, folder: str | os.PathLike[str]) -> CatalogEntry | None:
        """The manifest entry of a recording folder, or None outside a dataset."""
        resolved = Path(folder).resolve()
        for root in (resolved.parent, resolved.parent.parent):
            manifest = root / MANIFEST_FILE
            # present in any form (a FIFO, a folder, a dangling link): opened, so that what
            # cannot be read is one line naming it, never a dataset silently without splits
            if not (manifest.exists() or manifest.is_symlink()):
                continue
            ds = self.dataset(root)
            entry = ds.entry_at(resolved) if ds is not None else None
            if entry is not None:
                return entry
        return None

    def locate(self, item: Any) -> list[Located]:
        """The recordings of one item: a path (recording, dataset or folder of recordings), a
        ``Recording``, a :class:`Dataset` (its manifest's recordings) or a :class:`Located`."""
        if isinstance(item, Located):
            return [item]
        if isinstance(item, Dataset):
            self.add(item)
            return [Located(e.path, e) for e in sorted(item.entries, key=lambda e: e.path)]
        if not isinstance(item, str | os.PathLike):
            from fuzzytune.recordings.format import Recording

            if isinstance(item, Recording):
                return [Located(item.path, self.entry_of(item.path), item)]
            raise DatasetError(
                f"expected a recording folder, a dataset or a Recording, got {type(item).__name__}"
            )
        return [Located(folder, self.entry_of(folder)) for folder in find_recordings([item])]


def select(items: Any, *, selector: Selector | None = None) -> list[Located]:
    """The recordings of ``items``, each with its dataset entry (so its split).

    Parameters
    ----------
    items : path, Recording, Dataset, Located or an iterable of them
        Recording folders, dataset folders or folders of recordings (searched for
        ``recording.json``), ``Recording`` objects, open datasets, or recordings already
        located (passed through: nothing is resolved twice).
    selector : Selector, optional
        Share opened datasets with other calls.

    Returns
    -------
    list of Located
        In the order given; a folder's recordings sorted by path.
    """
    selector = selector if selector is not None else Selector()
    out: list[Located] = []
    for item in one_or_many(items):
        out.extend(selector.locate(item))
    return out


def one_or_many(items: Any) -> list[Any]:
    """``items`` as a list: one path, ``Recording``, :class:`Dataset` or :class:`Located` is a
    list of one (a path is not an iterable of characters); an iterable is listed."""
    if isinstance(items, str | os.PathLike | Dataset | Located):
        return [items]
    # a Recording exists only once its module is imported: no import (pandas) just to ask
    fmt = sys.modules.get("fuzzytune.recordings.format")
    if fmt is not None and isinstance(items, fmt.Recording):
        return [items]
    return list(items)


def split_problem(split: str, found: Sequence[str], folders: Sequence[Path]) -> str:
    """One line: why no recording is in ``split`` (the splits ``found``, else what is missing
    in the dataset folder of ``folders``)."""
    have = sorted({s for s in found if s})
    if have:
        counts = ", ".join(f"{s}: {sum(f == s for f in found)}" for s in have)
        return f"--split {split}: no sweep recording in split {split!r} (splits found: {counts})"
    roots = sorted({str(Path(f).resolve().parent) for f in folders})
    if not roots:
        return f"--split {split}: the sweep tables given carry no split"
    root = Path(roots[0])
    where = root if len(roots) == 1 else f"{root} (and {len(roots) - 1} more)"
    if not (root / MANIFEST_FILE).is_file():
        missing = f"no {MANIFEST_FILE} in {where}"
    elif not (root / SPLIT_FILE).is_file():
        missing = f"no {SPLIT_FILE} in {where}"
    else:
        missing = f"{where}/{SPLIT_FILE} does not list these recordings"
    return (
        f"--split {split}: cannot tell the split of the recordings: {missing} and no "
        "'split' in their recording.json (a dataset folder needs manifest.json and split.toml,"
        " written by recordings.catalog.write_manifest; or leave out --split)"
    )


def write_manifest(
    root: str | os.PathLike[str],
    split: Mapping[str, str],
    *,
    heads: Mapping[str, str] | None = None,
    description: str = "",
    split_comment: str = "",
) -> Path:
    """Write ``manifest.json`` and ``split.toml`` for every recording folder under ``root``.

    Parameters
    ----------
    root : path-like
        The dataset folder; recordings are the folders holding a ``recording.json``.
    split : mapping
        Recording name (its path relative to ``root``, ``/`` separated) -> ``"train"`` or
        ``"test"``; must cover every recording.
    description : str
        Stored in the manifest.
    heads : mapping, optional
        Head name -> ``"train"``/``"test"``: a split by head, written as ``[heads]``; each
        recording's ``split`` must then be its head's (``head.name`` of its metadata).
    split_comment : str
        Comment lines written at the top of ``split.toml`` (why this split).

    Returns
    -------
    Path
        The manifest path.
    """
    from fuzzytune.recordings.format import read_recording

    root = Path(root)
    folders = sorted(p.parent for p in root.rglob(META_FILE))
    records = []
    for folder in folders:
        name = folder.relative_to(root).as_posix()
        if split.get(name) not in SPLITS:
            raise DatasetError(f"{folder}: recording {name!r} needs a split (train or test)")
        rec = read_recording(folder)
        files = _recording_files(folder)
        head = str((rec.meta.get("head") or {}).get("name", ""))
        if heads is not None:
            if heads.get(head) not in SPLITS:
                raise DatasetError(f"{folder}: head {head or '(none)'!r} needs a split in heads")
            if heads[head] != split[name]:
                raise DatasetError(
                    f"{folder}: recording {name!r} is in {split[name]} but its head {head!r} "
                    f"is in {heads[head]}"
                )
        records.append(
            {
                "name": name,
                "path": name,
                "kind": rec.kind,
                "scene": rec.scene["name"],
                "head": head,
                "experiment": str(rec.scene.get("experiment", "")),
                "n_steps": len(rec),
                "sha256": _tree_digest(files),
                "files": files,
            }
        )
    names = {r["name"] for r in records}
    unknown = sorted(set(split) - names)
    if unknown:
        raise DatasetError(f"{root}: split names {unknown[0]!r}, which is not a recording folder")
    manifest = {
        "format": DATASET_FORMAT,
        "version": DATASET_VERSION,
        "description": description,
        "recordings": records,
    }
    mpath = root / MANIFEST_FILE
    text = json.dumps(manifest, indent=1, sort_keys=False) + "\n"
    _files.atomic_write(mpath, text, what="dataset manifest", error=DatasetError)
    lines = [f"# {ln}".rstrip() for ln in split_comment.splitlines()]
    if heads is not None:
        lines.append("[heads]")
        for s in SPLITS:
            members = [n for n in sorted(heads) if heads[n] == s]
            lines.append(f"{s} = [")
            lines.extend(f"  {json.dumps(n)}," for n in members)
            lines.append("]")
        lines.append("")
    lines.append("[split]")
    for s in SPLITS:
        members = [n for n in sorted(split) if split[n] == s]
        lines.append(f"{s} = [")
        lines.extend(f"  {json.dumps(n)}," for n in members)
        lines.append("]")
    _files.atomic_write(
        root / SPLIT_FILE, "\n".join(lines) + "\n", what="split file", error=DatasetError
    )
    return mpath
