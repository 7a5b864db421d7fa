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
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from fuzzytune import _files
from fuzzytune.errors import DatasetError
from fuzzytune.recordings.format import META_FILE, Recording, read_recording

__all__ = [
    "DATASET_FORMAT",
    "DATASET_VERSION",
    "MANIFEST_FILE",
    "SPLIT_FILE",
    "SPLITS",
    "CatalogEntry",
    "Dataset",
    "bundled_dataset_dir",
    "open_dataset",
    "sha256_file",
    "write_manifest",
]

log = logging.getLogger(__name__)

DATASET_FORMAT = "fuzzytune-dataset"
DATASET_VERSION = "1.0"
MANIFEST_FILE = "manifest.json"
SPLIT_FILE = "split.toml"
SPLITS = ("train", "test")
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

    def open(self, name: str, **kwargs: Any) -> Recording:
        """Read one recording by name (keyword arguments go to :func:`read_recording`)."""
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
    unknown_keys = sorted(set(doc) - {"split", "heads"})
    if unknown_keys:
        raise DatasetError(f"{path}: {unknown_keys[0]}: unknown table; known: split, heads")
    return out, heads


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
