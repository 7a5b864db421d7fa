"""One home for "a dataset and its split": the catalog (``fuzzytune.recordings.catalog``).

Following ``recordings`` from ``tune(recordings)`` (objectives, sweep tables, replay, the
train/test table) the dataset is opened once and each recording's entry looked up once, by the
catalog; the evaluation layer and the demo hold no split logic of their own.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest

from fuzzytune.errors import DatasetError
from fuzzytune.recordings import catalog
from fuzzytune.recordings.format import RecordingWriter, read_recording

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "rulebases" / "vergence-paper.toml"
F_PX = 300.0
BASELINE_M = 0.1
SPLIT = {"box": "train", "wall": "train", "person-1m": "test", "walk": "train"}


def _write(folder: Path, name: str, gt: float, kind: str, split: str | None = None) -> None:
    cam = {"f_px": F_PX, "cx_px": 79.5, "cy_px": 59.5, "width_px": 160, "height_px": 120}
    meta = {
        "kind": kind,
        "head": {"baseline_m": BASELINE_M, "cameras": {"left": cam, "right": dict(cam)}},
        "scene": {"name": name},
        "ground_truth": {"theta_deg": [gt]},
    }
    if split is not None:
        meta["split"] = split
    th = np.round(np.arange(0.0, 8.0001, 0.2), 10) if kind == "sweep" else np.linspace(6, gt, 12)
    with RecordingWriter(folder, meta) as w:
        for i, a in enumerate(th):
            z = 0.5 + 0.45 * math.exp(-((a - gt) ** 2) / 0.8)
            row = {
                "step": i,
                "time_s": 0.05 * i,
                "theta_left_deg": float(a),
                "theta_right_deg": float(a),
                "clipped": False,
                "zncc": z,
                "zncc_raw": 2 * z - 1,
                "depth_m": math.inf if a == 0 else BASELINE_M / (2 * math.tan(math.radians(a))),
            }
            if kind == "run":
                row["command_step_deg"] = row["applied_step_deg"] = 0.1
            w.write_step(row)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("split-home") / "ds"
    for name, gt in (("box", 4.0), ("wall", 1.5), ("person-1m", 2.86)):
        _write(root / name, name, gt, "sweep")
    _write(root / "walk", "walk", 3.0, "run")
    catalog.write_manifest(root, SPLIT)
    return root


class _Counter:
    def __init__(self, monkeypatch, owner, name):
        self.calls: list[tuple] = []
        real = getattr(owner, name)

        def counted(*args, **kwargs):
            self.calls.append(args)
            return real(*args, **kwargs)

        monkeypatch.setattr(owner, name, counted)


def test_tune_resolves_the_split_once_by_the_catalog(dataset, monkeypatch):
    """tune(recordings) with the train/test table and baselines: the dataset is opened once,
    each recording's entry looked up once, and every split is split.toml's."""
    from fuzzytune.evaluation import objectives
    from fuzzytune.evaluation.tune import tune

    opened = _Counter(monkeypatch, catalog, "open_dataset")
    looked_up = _Counter(monkeypatch, catalog.Selector, "entry_of")
    seen = []
    real_split = objectives.split_recordings

    def spy(paths, **kwargs):
        train, test = real_split(paths, **kwargs)
        seen.append({d.ident: d.split for d in (*train, *test)})
        return train, test

    monkeypatch.setattr(objectives, "split_recordings", spy)
    result = tune(
        PAPER,
        [dataset],
        objective="imitation",
        maxiter=1,
        popsize=2,
        starts=2,
        seed=0,
        polish="none",
        progress=False,
        evaluate=True,
        baselines=True,
    )
    assert len(opened.calls) == 1, opened.calls
    assert sorted(Path(c[1]).name for c in looked_up.calls) == sorted(SPLIT)
    assert len(seen) == 2 and seen[0] == seen[1] == SPLIT
    assert set(result.table["split"]) == {"train", "test"}


def test_dataset_and_loose_recordings(dataset, tmp_path):
    """split.toml decides inside a dataset; a loose recording's recording.json split otherwise
    (a bad one is one line); Dataset.split/.recordings and select() agree."""
    ds = catalog.open_dataset(dataset)
    assert [e.name for e in ds.split("test")] == ["person-1m"]
    assert ds.recordings("train", kind="sweep") == [ds["box"].path, ds["wall"].path]
    assert ds.entry_at(dataset / "box") is ds["box"]
    located = catalog.select(dataset)
    assert {Path(x.path).name: x.split for x in located} == SPLIT
    assert catalog.select(located) == located  # already located: passed through
    from_ds = catalog.select(ds)
    assert [x.entry for x in from_ds] == sorted(ds.entries, key=lambda e: e.path)

    _write(tmp_path / "loose", "loose", 2.0, "sweep", split="test")
    (loose,) = catalog.select(tmp_path / "loose")
    assert loose.entry is None and loose.split == ""
    assert loose.split_with(read_recording(loose.path).meta) == "test"
    assert loose.split_with({}) == ""
    with pytest.raises(DatasetError, match=r"recording\.json: split: expected one of train, test"):
        loose.split_with({"split": "dev"})
    rec = read_recording(dataset / "box")
    (given,) = catalog.select(rec)
    assert given.recording is rec and given.split == "train"


def test_evaluation_and_demo_hold_no_split_logic():
    """No module of the evaluation layer (nor the demo) opens a dataset, names the manifest or
    split file, or reads a recording's split from its metadata: they ask the catalog."""
    banned_names = {"open_dataset", "MANIFEST_FILE", "SPLIT_FILE", "_split_of", "_catalog_split"}
    banned_text = ("split.toml", "manifest.json")
    files = sorted((ROOT / "fuzzytune" / "evaluation").glob("*.py"))
    files.append(ROOT / "fuzzytune" / "demo.py")
    bad = []
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docstrings = {
            id(n.body[0].value)
            for n in ast.walk(tree)
            if isinstance(n, ast.Module | ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
            and n.body
            and isinstance(n.body[0], ast.Expr)
            and isinstance(n.body[0].value, ast.Constant)
        }
        for node in ast.walk(tree):
            name = getattr(node, "id", None) or getattr(node, "attr", None)
            if isinstance(node, ast.alias):
                name = node.name
            if name in banned_names:
                bad.append(f"{path.name}:{node.lineno}: {name}")
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Attribute)
                and node.func.attr == "get"
                and node.args
                and isinstance(node.args[0], ast.Constant)
                and node.args[0].value == "split"
            ):
                bad.append(f"{path.name}:{node.lineno}: .get('split')")
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and id(node) not in docstrings
                and any(t in node.value for t in banned_text)
            ):
                bad.append(f"{path.name}:{node.lineno}: {node.value[:40]!r}")
    assert not bad, bad
