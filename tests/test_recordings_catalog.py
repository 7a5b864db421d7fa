"""Dataset catalog: manifest checksums, split, tamper detection; and the bundled dataset."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fuzzytune.errors import DatasetError
from fuzzytune.recordings.catalog import (
    bundled_dataset_dir,
    open_dataset,
    sha256_file,
    write_manifest,
)
from fuzzytune.recordings.format import RecordingWriter

BUNDLED = Path(__file__).resolve().parents[1] / "datasets" / "vergence"


def _meta(kind: str, name: str, experiment: str) -> dict:
    cam = {"f_px": 100.0, "cx_px": 19.5, "cy_px": 14.5, "width_px": 40, "height_px": 30}
    return {
        "kind": kind,
        "head": {"baseline_m": 0.1, "cameras": {"left": cam, "right": cam}},
        "scene": {"name": name, "experiment": experiment},
        "frames": {
            "pixel_format": "gray8",
            "left": {"content": "window", "x0_px": 12, "y0_px": 7, "width_px": 16, "height_px": 16},
            "right": {"content": "full"},
        },
    }


@pytest.fixture
def dataset(tmp_path) -> Path:
    root = tmp_path / "ds"
    rng = np.random.default_rng(3)
    for name, kind in (("sweep-a", "sweep"), ("run-a-0", "run"), ("sweep-b", "sweep")):
        with RecordingWriter(root / name, _meta(kind, name.split("-")[1], "person")) as w:
            for i in range(3):
                w.write_step(
                    {"time_s": 0.1 * i, "theta_left_deg": 0.5 * i, "theta_right_deg": 0.5 * i},
                    left=rng.integers(0, 256, (16, 16), dtype=np.uint8),
                    right=rng.integers(0, 256, (30, 40), dtype=np.uint8),
                )
    write_manifest(
        root,
        {"sweep-a": "train", "run-a-0": "train", "sweep-b": "test"},
        description="unit test",
        split_comment="test split",
    )
    return root


def test_manifest_lists_recordings_with_split_and_checksums(dataset):
    """The manifest holds every recording; split.toml their split; digests match sha256sum."""
    ds = open_dataset(dataset, verify=True)
    assert sorted(e.name for e in ds) == ["run-a-0", "sweep-a", "sweep-b"]
    assert ds.names("train") == ["run-a-0", "sweep-a"]
    assert ds.names("test", kind="sweep") == ["sweep-b"]
    e = ds["sweep-a"]
    assert e.kind == "sweep" and e.n_steps == 3 and e.experiment == "person"
    # independent reference: hashlib over the file bytes, sha256sum-style listing
    files = sorted(p for p in e.path.rglob("*") if p.is_file())
    assert len(e.files) == len(files) == 2 + 6
    for p in files:
        rel = p.relative_to(e.path).as_posix()
        assert e.files[rel] == hashlib.sha256(p.read_bytes()).hexdigest()
    listing = "".join(f"{e.files[r]}  {r}\n" for r in sorted(e.files))
    assert e.sha256 == hashlib.sha256(listing.encode()).hexdigest()
    assert len(ds.open("sweep-b")) == 3
    assert (dataset / "split.toml").read_text().startswith("# test split\n[split]\n")


def test_tampered_frame_is_caught(dataset):
    """Changing one byte of one frame makes verify() name that file."""
    frame = dataset / "sweep-b" / "frames" / "000001_left.png"
    data = bytearray(frame.read_bytes())
    data[-20] ^= 0xFF
    frame.write_bytes(bytes(data))
    open_dataset(dataset)  # without verify: opens
    with pytest.raises(DatasetError, match=r"000001_left\.png: SHA-256 .* differs from manifest"):
        open_dataset(dataset, verify=True)


def test_unlisted_and_missing_files_are_caught(dataset):
    """A file the manifest does not list, or a listed file that is gone, fails verify()."""
    extra = dataset / "sweep-a" / "frames" / "extra.png"
    extra.write_bytes(b"x")
    with pytest.raises(DatasetError, match=r"extra\.png: file not listed"):
        open_dataset(dataset, verify=True)
    extra.unlink()
    (dataset / "run-a-0" / "frames" / "000000_right.png").unlink()
    with pytest.raises(
        DatasetError, match=r"000000_right\.png: listed in manifest\.json but missing"
    ):
        open_dataset(dataset, verify=True)


@pytest.mark.parametrize(
    ("split_text", "pattern"),
    [
        ('[split]\ntrain = ["sweep-a", "run-a-0"]\ntest = []\n', "'sweep-b' is in neither"),
        (
            '[split]\ntrain = ["sweep-a", "run-a-0", "sweep-b"]\ntest = ["sweep-b"]\n',
            r"split\.test: 'sweep-b' is also in split\.train",
        ),
        (
            '[split]\ntrain = ["sweep-a", "run-a-0", "ghost"]\ntest = ["sweep-b"]\n',
            "'ghost' is not a recording",
        ),
        ('[split]\ntrain = ["sweep-a"]\nvalidation = []\n', r"split\.validation: unknown split"),
        ("[split\n", "TOML syntax error"),
    ],
)
def test_bad_split_is_refused(dataset, split_text, pattern):
    """Every recording is in exactly one known split, and only recordings are named."""
    (dataset / "split.toml").write_text(split_text)
    with pytest.raises(DatasetError, match=pattern) as info:
        open_dataset(dataset)
    assert "split.toml" in str(info.value) and "\n" not in str(info.value)


def test_bad_manifest_is_refused(dataset):
    """An unknown manifest format or a path leaving the dataset is refused."""
    path = dataset / "manifest.json"
    m = json.loads(path.read_text())
    m["recordings"][0]["path"] = "../elsewhere"
    path.write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=r"recordings\[0\]\.path: '\.\./elsewhere' leaves"):
        open_dataset(dataset)
    path.write_text(json.dumps({"format": "other"}))
    with pytest.raises(DatasetError, match="format: expected 'fuzzytune-dataset'"):
        open_dataset(dataset)
    write_manifest(dataset, {"sweep-a": "train", "run-a-0": "train", "sweep-b": "test"})
    with pytest.raises(DatasetError, match="no recording named 'nope'; known: run-a-0"):
        open_dataset(dataset)["nope"]


@pytest.mark.parametrize(
    ("damage", "pattern"),
    [
        (
            lambda m, root: m["recordings"][1].update(n_steps="three"),
            r"recordings\[1\]\.n_steps: expected an integer >= 0, got 'three'",
        ),
        (
            lambda m, root: m["recordings"][1].update(files=["steps.csv"]),
            r"recordings\[1\]\.files: expected an object \(file -> SHA-256\), got list",
        ),
        (
            lambda m, root: __import__("shutil").rmtree(root / m["recordings"][1]["path"]),
            r"recordings\[1\]\.path: recording folder '.*' does not exist",
        ),
    ],
    ids=["n_steps not an integer", "files not an object", "recording folder deleted"],
)
def test_malformed_manifest_entry_is_one_line(dataset, damage, pattern):
    """A manifest entry of the wrong type, or naming a deleted folder, names the entry."""
    path = dataset / "manifest.json"
    m = json.loads(path.read_text())
    damage(m, dataset)
    path.write_text(json.dumps(m))
    with pytest.raises(DatasetError, match=pattern) as info:
        open_dataset(dataset)
    assert "manifest.json" in str(info.value) and "\n" not in str(info.value)


def test_write_manifest_needs_a_split_for_every_recording(dataset):
    """A recording without a split is refused when the manifest is written."""
    with pytest.raises(DatasetError, match="'sweep-b' needs a split"):
        write_manifest(dataset, {"sweep-a": "train", "run-a-0": "train"})


# --------------------------------------------------------------------------- bundled dataset


def bundled():
    if not (BUNDLED / "manifest.json").is_file():
        pytest.fail("datasets/vergence is missing: run datasets/build_dataset.py")
    return open_dataset(BUNDLED)


def test_bundled_dataset_checksums():
    """Every byte of the bundled dataset matches its manifest (SHA-256)."""
    ds = bundled()
    ds.verify()
    assert bundled_dataset_dir() == BUNDLED
    for e in ds:
        assert sha256_file(e.path / "steps.csv") == e.files["steps.csv"]


def test_bundled_dataset_split_and_coverage():
    """>= 6 heads split BY HEAD; every experiment on train and test heads; sweeps and runs."""
    ds = bundled()
    sweeps = [ds[n] for n in ds.names(kind="sweep")]
    assert len({e.scene for e in sweeps}) >= 24
    assert len(ds.names(kind="run")) >= 3
    assert len(ds.heads()) >= 6
    assert ds.heads("train") and ds.heads("test")
    assert not set(ds.heads("train")) & set(ds.heads("test"))
    by_head = ds.split_by_head
    for e in ds:
        assert e.head and e.split == by_head[e.head], e.name
    for experiment in ("person", "objects", "infinity"):
        for split in ("train", "test"):
            assert any(e.experiment == experiment and e.split == split for e in sweeps), (
                experiment,
                split,
            )


def test_bundled_heads_span_the_issue_ranges():
    """Focal lengths 150-2000 px, baselines 0.06-0.30 m, 160x120 to 1280x960, left != right."""
    ds = bundled()
    heads = {}
    for e in ds:
        if e.kind == "sweep":
            heads.setdefault(e.head, ds.open(e.name))
    f = [r.camera_left.f_px for r in heads.values()]
    b = [r.baseline_m for r in heads.values()]
    sizes = {(r.camera_left.width_px, r.camera_left.height_px) for r in heads.values()}
    assert min(f) <= 150 and max(f) >= 2000, f
    assert min(b) <= 0.06 and max(b) >= 0.30, b
    assert (160, 120) in sizes and (1280, 960) in sizes, sizes
    differ = [
        h
        for h, r in heads.items()
        if r.meta["head"]["cameras"]["left"] != r.meta["head"]["cameras"]["right"]
    ]
    assert len(differ) >= 6, differ
    scenes = {r.scene["sim_scene"] for r in heads.values()}
    for e in ds.names(kind="sweep"):
        scenes.add(ds.open(e).scene["sim_scene"])
    assert {"person", "objects", "infinity", "occluder", "motorcycle"} <= scenes, scenes


def test_bundled_size_budget():
    """datasets/ stays under the 30 MB budget."""
    total = sum(p.stat().st_size for p in BUNDLED.parent.rglob("*") if p.is_file())
    assert total < 30e6, total


def test_bundled_sweeps_peak_at_ground_truth():
    """Sweeps with exact ground truth (planar scenes, Middlebury) peak there within 0.3 deg."""
    ds = bundled()
    checked = 0
    for name in ds.names(kind="sweep"):
        rec = ds.open(name)
        assert rec.kind == "sweep" and np.all(np.diff(rec.theta_deg()) > 0)
        gt = rec.ground_truth_deg
        assert gt, name
        if rec.scene["sim"]["backend"] == "planar" or rec.scene["sim_scene"] == "motorcycle":
            theta = rec.theta_deg()
            best = theta[int(np.nanargmax(rec.steps["zncc"].to_numpy()))]
            assert min(abs(best - g) for g in gt) <= 0.3, (name, best, gt)
            checked += 1
        if rec.scene["experiment"] == "infinity":
            assert gt[0] < 0.05
    assert checked >= 10


#: How far a measurement recomputed from the stored frames may be from the logged one. ZNCC and
#: the disparity search (``fuzzytune.vision.disparity.zncc_scores``) are fuzzytune's own float64
#: code: every window sum is exact for the integer-valued frames and each correlation is one
#: float64 dot product, whose summation order may differ between numpy builds and CPUs by a few
#: ULPs (~1e-13 relative at the 1,024 products of a 32x32 window). The scores are at most 1 in
#: magnitude; the sub-pixel parabola divides a score difference by its curvature (>= 1e-3 at
#: every matched peak: ``test_vision_cpu_paths``), so 1e-9 is 10^4 above the round-off of both.
#: (These columns used to come from ``cv2.matchTemplate``, float32: 3.7e-4 apart between CPUs.)
MEASURE_ATOL = 1e-9
#: ZNCC: float64 sums as above, compared relatively (index and raw ``r``).
ZNCC_RTOL = 1e-9


def test_bundled_frames_reproduce_the_recorded_measurements():
    """ZNCC and disparity recomputed from the stored window/strip match the logged columns.

    The frames are bit-exact PNGs and every number is computed from them by fuzzytune's own
    float64 code, so the tolerance is round-off, on any CPU (see ``MEASURE_ATOL``).
    """
    from fuzzytune.vision.disparity import central_disparity
    from fuzzytune.vision.zncc import central_window, zncc

    ds = bundled()
    names = (ds.names(kind="sweep")[0], ds.names(kind="run")[0], "sweep-motorcycle-741-motorcycle")
    for name in names + ("sweep-hd-1280-occluder",):
        rec = ds.open(name)
        cl, cr = rec.camera_left, rec.camera_right
        w = rec.meta["zncc"]["window_px"]
        dmax = rec.meta["disparity"]["max_disparity_px"]
        for i in range(0, len(rec), max(1, len(rec) // 6)):
            left, right = rec.frame(i, full=True)
            z = zncc(
                central_window(left, cl.cx_px, cl.cy_px, w),
                central_window(right, cr.cx_px, cr.cy_px, w),
            )
            row = rec.steps.iloc[i]
            assert z.index == pytest.approx(row["zncc"], rel=ZNCC_RTOL, abs=1e-12)
            assert z.r == pytest.approx(row["zncc_raw"], rel=ZNCC_RTOL, abs=1e-12)
            d = central_disparity(
                left,
                right,
                cx_left_px=cl.cx_px,
                cy_left_px=cl.cy_px,
                cx_right_px=cr.cx_px,
                cy_right_px=cr.cy_px,
                window_px=w,
                max_disparity_px=dmax,
            )
            assert d.disparity_px == pytest.approx(row["disparity_px"], abs=MEASURE_ATOL)
            assert d.score == pytest.approx(row["disparity_score"], abs=MEASURE_ATOL)
            assert d.second_score == pytest.approx(row["disparity_second_score"], abs=MEASURE_ATOL)
            assert (int(d.ambiguous), int(d.at_limit)) == (
                row["disparity_ambiguous"],
                row["disparity_at_limit"],
            )
            theta = 0.5 * (row["theta_left_deg"] + row["theta_right_deg"])
            expect = (
                math.inf if theta == 0 else rec.baseline_m / (2 * math.tan(math.radians(theta)))
            )
            assert row["depth_m"] == pytest.approx(expect, rel=1e-12)
