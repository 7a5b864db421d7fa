"""Recording format: round trip, lazy frames, every malformed-recording case, SIGKILL safety."""

from __future__ import annotations

import json
import logging
import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from fuzzytune.errors import DatasetError
from fuzzytune.recordings import _png, format
from fuzzytune.recordings.format import (
    STEP_COLUMNS,
    FrameGeometry,
    RecordingWriter,
    check_recording,
    read_recording,
)

DOCS = Path(__file__).resolve().parents[1] / "docs" / "recording-format.md"


def make_meta(kind: str = "sweep", *, frames: bool = True) -> dict:
    """A valid metadata table: 80x60 cameras, 16x16 left window, 48x16 right strip."""
    cam = {"f_px": 100.0, "cx_px": 39.7, "cy_px": 29.2, "width_px": 80, "height_px": 60}
    meta = {
        "kind": kind,
        "head": {"baseline_m": 0.075, "cameras": {"left": dict(cam), "right": dict(cam)}},
        "scene": {"name": "unit-test", "description": "random texture"},
        "ground_truth": {"theta_deg": [2.0], "depth_m": [1.07]},
    }
    if frames:
        meta["frames"] = {
            "pixel_format": "gray8",
            "left": {
                "content": "window",
                "x0_px": 32,
                "y0_px": 22,
                "width_px": 16,
                "height_px": 16,
            },
            "right": {
                "content": "strip",
                "x0_px": 16,
                "y0_px": 22,
                "width_px": 48,
                "height_px": 16,
            },
        }
    return meta


def row(i: int, **kw) -> dict:
    base = {
        "time_s": 0.04 * i,
        "theta_left_deg": 0.1 * i,
        "theta_right_deg": 0.1 * i + 0.003,
        "command_step_deg": -0.1,
        "applied_step_deg": -0.1,
        "clipped": i == 2,
        "zncc": 0.5 + 0.01 * i,
        "zncc_raw": 0.02 * i,
        "depth_m": math.inf if i == 0 else 0.0375 / math.tan(math.radians(0.1 * i)),
    }
    base.update(kw)
    return base


def write(folder: Path, n: int = 4, *, meta: dict | None = None, rng=None) -> list:
    rng = np.random.default_rng(0) if rng is None else rng
    frames = []
    with RecordingWriter(folder, meta or make_meta(), extra_columns=["gt_theta_deg"]) as w:
        for i in range(n):
            left = rng.integers(0, 256, (16, 16), dtype=np.uint8)
            right = rng.integers(0, 256, (16, 48), dtype=np.uint8)
            w.write_step(row(i, gt_theta_deg=2.0), left=left, right=right)
            frames.append((left, right))
    return frames


@pytest.fixture
def rec_dir(tmp_path) -> Path:
    folder = tmp_path / "rec"
    write(folder)
    return folder


# --------------------------------------------------------------------------- round trip


def test_round_trip_identical(tmp_path):
    """Rows, metadata and frames read back exactly as written."""
    folder = tmp_path / "rec"
    frames = write(folder, n=5)
    rec = read_recording(folder)
    assert rec.kind == "sweep" and len(rec) == 5
    assert list(rec.steps.columns) == [*STEP_COLUMNS, "gt_theta_deg"]
    for i in range(5):
        expect = row(i, gt_theta_deg=2.0)
        got = rec.steps.iloc[i]
        assert got["step"] == i
        for key, value in expect.items():
            assert got[key] == value, key  # exact, including inf
        assert got["frame_left"] == f"frames/{i:06d}_left.png"
        left, right = rec.frame(i)
        np.testing.assert_array_equal(left, frames[i][0])
        np.testing.assert_array_equal(right, frames[i][1])
    assert rec.steps["step"].dtype == np.int64
    assert rec.steps["clipped"].dtype == bool
    assert rec.baseline_m == 0.075 and rec.f_px == 100.0
    assert rec.ground_truth_deg == (2.0,)
    assert rec.ground_truth_depth_m == (1.07,)
    assert rec.scene["name"] == "unit-test"
    assert rec.meta["format"] == "fuzzytune-recording" and rec.meta["version"] == "1.1"
    assert rec.camera_right.cx_px == 39.7
    np.testing.assert_allclose(rec.theta_deg(), 0.1 * np.arange(5) + 0.0015)


@settings(max_examples=25, deadline=None)
@given(
    values=st.lists(
        st.floats(allow_nan=False, allow_infinity=False, width=64, min_value=-1e6, max_value=1e6),
        min_size=1,
        max_size=6,
    )
)
def test_round_trip_floats_exact(tmp_path_factory, values):
    """Any finite float angle survives write → read bit for bit."""
    folder = tmp_path_factory.mktemp("prop") / "rec"
    with RecordingWriter(folder, make_meta(frames=False)) as w:
        for i, v in enumerate(values):
            w.write_step({"time_s": float(i), "theta_left_deg": v, "theta_right_deg": -v})
    rec = read_recording(folder)
    assert rec.steps["theta_left_deg"].tolist() == values
    assert rec.steps["theta_right_deg"].tolist() == [-v for v in values]
    assert rec.steps["zncc"].isna().all()


def test_empty_optional_values_are_nan(tmp_path):
    """Optional numbers left out are NaN, frames left out are empty strings."""
    folder = tmp_path / "rec"
    with RecordingWriter(folder, make_meta("run")) as w:
        w.write_step({"time_s": 0.0, "theta_left_deg": 1.0, "theta_right_deg": 1.0})
    rec = read_recording(folder)
    assert rec.kind == "run"
    assert math.isnan(rec.steps["zncc"].iat[0]) and rec.steps["frame_left"].iat[0] == ""
    assert rec.frame(0) == (None, None)


def test_full_frames_crop_and_mask(rec_dir):
    """full=True pastes the stored rectangle at its full-image place; crop cuts it back."""
    rec = read_recording(rec_dir)
    left, right = rec.frame(1)
    full_l, full_r = rec.frame(1, full=True)
    assert full_l.shape == (60, 80) and full_r.shape == (60, 80)
    np.testing.assert_array_equal(full_l[22:38, 32:48], left)
    np.testing.assert_array_equal(full_r[22:38, 16:64], right)
    mask = rec.valid_mask("right")
    assert mask.sum() == 48 * 16 and not full_r[~mask].any()
    np.testing.assert_array_equal(rec.crop(1, "left", 34, 24, 8, 8), left[2:10, 2:10])
    with pytest.raises(DatasetError, match="not inside the stored window"):
        rec.crop(1, "left", 30, 24, 8, 8)
    assert rec.frame_geometry("right") == FrameGeometry("strip", 16, 22, 48, 16, 1)


def test_downsampled_frames(tmp_path):
    """A downsampled full frame has the reduced size and is upsampled by repetition."""
    meta = make_meta()
    meta["frames"] = {
        "pixel_format": "gray8",
        "left": {"content": "full", "downsample": 4},
        "right": {"content": "full", "downsample": 4},
    }
    img = np.arange(20 * 15, dtype=np.uint8).reshape(15, 20)
    with RecordingWriter(tmp_path / "r", meta) as w:
        w.write_step(row(0), left=img, right=img)
    rec = read_recording(tmp_path / "r")
    assert rec.frame_geometry("left").stored_shape_hw == (15, 20)
    full_l, _ = rec.frame(0, full=True)
    assert full_l.shape == (60, 80) and full_l[5, 9] == img[1, 2]


@pytest.mark.parametrize(
    ("fmt", "dtype", "shape"),
    [("gray16", np.uint16, (16, 16)), ("rgb8", np.uint8, (16, 16, 3))],
)
def test_other_pixel_formats(tmp_path, fmt, dtype, shape):
    """16-bit grayscale and RGB frames round trip."""
    meta = make_meta()
    meta["frames"]["pixel_format"] = fmt
    meta["frames"]["right"] = dict(meta["frames"]["left"])
    img = np.random.default_rng(1).integers(0, np.iinfo(dtype).max, shape, dtype=dtype)
    with RecordingWriter(tmp_path / "r", meta) as w:
        w.write_step(row(0), left=img, right=img)
    got, _ = read_recording(tmp_path / "r").frame(0)
    assert got.dtype == dtype
    np.testing.assert_array_equal(got, img)


# --------------------------------------------------------------------------- laziness


def test_frames_are_lazy_and_cached(rec_dir, monkeypatch):
    """Reading opens no PNG; frame(i) opens only row i's two, once (LRU cache)."""
    opened = []
    real = _png.read_png

    def spy(path, *args, **kwargs):
        opened.append(Path(path).name)
        return real(path, *args, **kwargs)

    monkeypatch.setattr(_png, "read_png", spy)
    rec = read_recording(rec_dir, cache_size=2)
    assert opened == []
    rec.frame(2)
    rec.frame(2)
    assert opened == ["000002_left.png", "000002_right.png"]
    rec.frame(0)
    rec.frame(1)  # evicts row 2
    rec.frame(2)
    assert len(opened) == 8
    left, _ = rec.frame(2)
    assert not left.flags.writeable


def test_frame_index_out_of_range(rec_dir):
    """A row index past the end is a DatasetError, not an IndexError."""
    with pytest.raises(DatasetError, match="row 9 out of range"):
        read_recording(rec_dir).frame(9)


# --------------------------------------------------------------------------- bad recordings


def _edit_csv(folder: Path, fn) -> None:
    path = folder / "steps.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")


def _set_cell(folder: Path, line: int, col: str, value: str) -> None:
    def fn(lines):
        header = lines[0].split(",")
        cells = lines[line - 1].split(",")
        cells[header.index(col)] = value
        lines[line - 1] = ",".join(cells)
        return lines

    _edit_csv(folder, fn)


def _edit_meta(folder: Path, fn) -> None:
    path = folder / "recording.json"
    meta = json.loads(path.read_text())
    fn(meta)
    path.write_text(json.dumps(meta))


def _drop_column(folder: Path, col: str) -> None:
    def fn(lines):
        idx = lines[0].split(",").index(col)
        return [",".join(c for j, c in enumerate(ln.split(",")) if j != idx) for ln in lines]

    _edit_csv(folder, fn)


def _symlink_out(folder: Path) -> None:
    outside = folder.parent / "outside.png"
    Image.fromarray(np.zeros((16, 16), np.uint8)).save(outside)
    os.symlink(outside, folder / "frames" / "evil.png")
    _set_cell(folder, 3, "frame_left", "frames/evil.png")


def _symlink_dir_out(folder: Path) -> None:
    outside = folder.parent / "elsewhere"
    outside.mkdir()
    Image.fromarray(np.zeros((16, 16), np.uint8)).save(outside / "a.png")
    os.symlink(outside, folder / "linked")
    _set_cell(folder, 4, "frame_left", "linked/a.png")


BAD = {
    "missing metadata": (lambda f: (f / "recording.json").unlink(), r"recording\.json: missing"),
    "missing version": (
        lambda f: _edit_meta(f, lambda m: m.pop("version")),
        r"recording\.json: version: missing",
    ),
    "unknown version": (
        lambda f: _edit_meta(f, lambda m: m.update(version="2.0")),
        r"recording\.json: version: unknown version '2\.0'",
    ),
    "malformed version": (
        lambda f: _edit_meta(f, lambda m: m.update(version=1)),
        r"recording\.json: version: expected \"MAJOR\.MINOR\"",
    ),
    "wrong format name": (
        lambda f: _edit_meta(f, lambda m: m.update(format="rosbag")),
        r"recording\.json: format: expected 'fuzzytune-recording'",
    ),
    "invalid json": (
        lambda f: (f / "recording.json").write_text(
            '{\n  "format": "fuzzytune-recording",\n  x\n}'
        ),
        r"recording\.json:3:3: invalid JSON",
    ),
    "unknown kind": (
        lambda f: _edit_meta(f, lambda m: m.update(kind="replay")),
        r"recording\.json: kind: expected one of sweep, run, got 'replay'",
    ),
    "bad intrinsics": (
        lambda f: _edit_meta(f, lambda m: m["head"]["cameras"]["right"].update(f_px=-3)),
        r"recording\.json: head\.cameras\.right\.f_px: expected a positive number",
    ),
    "missing baseline": (
        lambda f: _edit_meta(f, lambda m: m["head"].pop("baseline_m")),
        r"recording\.json: head\.baseline_m: expected a finite number, got None",
    ),
    "window outside image": (
        lambda f: _edit_meta(f, lambda m: m["frames"]["left"].update(x0_px=70)),
        r"recording\.json: frames\.left: rectangle .* leaves the left image",
    ),
    "wrong units": (
        lambda f: _edit_meta(f, lambda m: m.update(units={"angle": "rad"})),
        r"recording\.json: units\.angle: this format stores angle in 'deg', got 'rad'",
    ),
    "missing steps table": (
        lambda f: (f / "steps.csv").unlink(),
        r"steps\.csv: missing steps table",
    ),
    "empty steps table": (
        lambda f: (f / "steps.csv").write_text(""),
        r"steps\.csv:1: missing header line",
    ),
    "missing column": (
        lambda f: _drop_column(f, "zncc"),
        r"steps\.csv:1: missing column\(s\) zncc in header",
    ),
    "truncated row": (
        lambda f: _edit_csv(f, lambda ls: ls[:2] + [",".join(ls[2].split(",")[:5])] + ls[3:]),
        r"steps\.csv:3: truncated or malformed row: 5 field\(s\), expected 13",
    ),
    "nan angle": (
        lambda f: _set_cell(f, 4, "theta_left_deg", "nan"),
        r"steps\.csv:4 \(row 2\): column theta_left_deg: expected a finite number, got 'nan'",
    ),
    "empty angle": (
        lambda f: _set_cell(f, 2, "theta_right_deg", ""),
        r"steps\.csv:2 \(row 0\): column theta_right_deg: expected a finite number, got ''",
    ),
    "text in a number": (
        lambda f: _set_cell(f, 3, "zncc", "high"),
        r"steps\.csv:3 \(row 1\): column zncc: expected a number, got 'high'",
    ),
    "zncc out of range": (
        lambda f: _set_cell(f, 3, "zncc", "1.5"),
        r"steps\.csv:3 \(row 1\): column zncc: expected a value in \[0, 1\]",
    ),
    "bad clipped flag": (
        lambda f: _set_cell(f, 3, "clipped", "maybe"),
        r"steps\.csv:3 \(row 1\): column clipped: expected 0, 1, true or false",
    ),
    "time goes backwards": (
        lambda f: _set_cell(f, 4, "time_s", "0.01"),
        r"steps\.csv:4 \(row 2\): column time_s: time goes backwards",
    ),
    "step does not increase": (
        lambda f: _set_cell(f, 5, "step", "1"),
        r"steps\.csv:5 \(row 3\): column step: 1 does not increase",
    ),
    "missing frame": (
        lambda f: (f / "frames" / "000002_right.png").unlink(),
        r"steps\.csv:4 \(row 2\): column frame_right: frame file "
        r"'frames/000002_right\.png' is missing",
    ),
    "dot-dot frame path": (
        lambda f: _set_cell(f, 3, "frame_left", "../secret.png"),
        r"steps\.csv:3 \(row 1\): frame path '\.\./secret\.png' leaves the recording folder",
    ),
    "absolute frame path": (
        lambda f: _set_cell(f, 3, "frame_left", "/etc/passwd"),
        r"steps\.csv:3 \(row 1\): frame path '/etc/passwd' is absolute",
    ),
    "backslash frame path": (
        lambda f: _set_cell(f, 3, "frame_left", r"frames\000001_left.png"),
        r"steps\.csv:3 \(row 1\): frame path .* uses '\\'",
    ),
    "symlink leaving the folder": (
        _symlink_out,
        r"steps\.csv:3 \(row 1\): frame path 'frames/evil\.png' resolves outside",
    ),
    "symlinked folder leaving the folder": (
        _symlink_dir_out,
        r"steps\.csv:4 \(row 2\): frame path 'linked/a\.png' resolves outside",
    ),
    "frames without geometry": (
        lambda f: _edit_meta(f, lambda m: m.pop("frames")),
        r"steps\.csv:2 \(row 0\): column frame_left names a frame but recording\.json has no",
    ),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_recording_one_clear_line(rec_dir, case):
    """Each malformed recording raises DatasetError: one line, naming the file and the place."""
    damage, pattern = BAD[case]
    damage(rec_dir)
    with pytest.raises(DatasetError) as info:
        read_recording(rec_dir)
    msg = str(info.value)
    assert "\n" not in msg
    assert str(rec_dir) in msg
    assert re.search(pattern, msg), msg


def _garbage(path: Path) -> None:
    path.write_bytes(b"this is not a png")


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _resize(path: Path) -> None:
    Image.fromarray(np.zeros((8, 16), np.uint8)).save(path)


def _rgb(path: Path) -> None:
    Image.fromarray(np.zeros((16, 16, 3), np.uint8)).save(path)


BAD_FRAMES = {
    "garbage bytes": (_garbage, r"frame 000001_left\.png is unreadable"),
    "truncated png": (_truncate, r"frame 000001_left\.png is unreadable"),
    "wrong size": (
        _resize,
        r"frame 000001_left\.png: frame is 8x16 but the metadata declares 16x16",
    ),
    "wrong mode": (_rgb, r"frame 000001_left\.png has mode RGB, expected 8-bit grayscale"),
}


@pytest.mark.parametrize("case", list(BAD_FRAMES), ids=list(BAD_FRAMES))
def test_bad_frame_reported_when_loaded(rec_dir, case):
    """Unreadable or wrongly sized frames fail at frame(i) and in check_recording, with the row."""
    damage, pattern = BAD_FRAMES[case]
    damage(rec_dir / "frames" / "000001_left.png")
    rec = read_recording(rec_dir)  # the table itself is fine
    rec.frame(0)
    for call in (lambda: rec.frame(1), lambda: check_recording(rec_dir)):
        with pytest.raises(DatasetError) as info:
            call()
        msg = str(info.value)
        assert "\n" not in msg and "steps.csv:3 (row 1)" in msg
        assert re.search(pattern, msg), msg


def test_torn_last_line_warns_and_reads_up_to_it(rec_dir, caplog):
    """A last line without its newline (killed writer) is dropped with a warning."""
    path = rec_dir / "steps.csv"
    path.write_text(path.read_text() + "4,0.16,0.4,0.4")
    with caplog.at_level(logging.WARNING, logger="fuzzytune.recordings.format"):
        rec = read_recording(rec_dir)
    assert len(rec) == 4
    assert any("steps.csv:6: last line is incomplete" in r.getMessage() for r in caplog.records)


def test_newer_minor_version_reads_with_warning(rec_dir, caplog):
    """Version 1.7 (newer minor) is read; unknown extras are kept; a warning is logged."""
    _edit_meta(rec_dir, lambda m: m.update(version="1.7", future_key={"x": 1}))
    with caplog.at_level(logging.WARNING, logger="fuzzytune.recordings.format"):
        rec = read_recording(rec_dir)
    assert rec.meta["future_key"] == {"x": 1}
    assert any("newer than 1.1" in r.getMessage() for r in caplog.records)


def test_unknown_extra_columns_are_kept(rec_dir):
    """An extra column a logger adds is read (numeric when every cell is numeric)."""

    def fn(lines):
        return [lines[0] + ",note,disparity_px"] + [
            ln + f",n{i},{i}.5" for i, ln in enumerate(lines[1:])
        ]

    _edit_csv(rec_dir, fn)
    steps = read_recording(rec_dir).steps
    assert steps["note"].tolist() == ["n0", "n1", "n2", "n3"]
    assert steps["disparity_px"].tolist() == [0.5, 1.5, 2.5, 3.5]


def _to_parquet(folder: Path) -> None:
    df = pd.read_csv(folder / "steps.csv", keep_default_na=False, dtype=str)
    typed = {}
    for col in df.columns:
        if col.startswith("frame_"):
            typed[col] = df[col]
        elif col == "step":
            typed[col] = df[col].astype("int64")
        elif col == "clipped":
            typed[col] = df[col] == "1"
        else:
            typed[col] = pd.to_numeric(df[col].replace("", "nan"))
    pd.DataFrame(typed).to_parquet(folder / "steps.parquet")
    (folder / "steps.csv").unlink()


def test_parquet_steps_read_like_csv(rec_dir):
    """A recording converted to steps.parquet reads to the same table."""
    expect = read_recording(rec_dir).steps
    _to_parquet(rec_dir)
    rec = read_recording(rec_dir)
    pd.testing.assert_frame_equal(rec.steps, expect, check_dtype=False)
    assert rec.frame(1)[0].shape == (16, 16)


def test_parquet_nan_angle_names_the_row(rec_dir):
    """The checks apply to Parquet tables too, naming the row."""
    _to_parquet(rec_dir)
    df = pd.read_parquet(rec_dir / "steps.parquet")
    df.loc[2, "theta_right_deg"] = float("nan")
    df.to_parquet(rec_dir / "steps.parquet")
    with pytest.raises(DatasetError, match=r"steps\.parquet \(row 2\): column theta_right_deg"):
        read_recording(rec_dir)
    (rec_dir / "steps.parquet").write_bytes(b"PAR1 broken")
    with pytest.raises(DatasetError, match=r"steps\.parquet: unreadable Parquet file"):
        read_recording(rec_dir)


# --------------------------------------------------------------------------- writer checks


def test_writer_refuses_bad_input(tmp_path):
    """The writer checks frames, time order, columns and never overwrites a recording."""
    folder = tmp_path / "rec"
    with RecordingWriter(folder, make_meta()) as w:
        w.write_step(row(0))
        with pytest.raises(DatasetError, match=r"left frame: frame is 16x15 but the metadata"):
            w.write_step(row(1), left=np.zeros((16, 15), np.uint8))
        with pytest.raises(DatasetError, match=r"dtype float64 does not match pixel_format"):
            w.write_step(row(1), left=np.zeros((16, 16)))
        with pytest.raises(DatasetError, match="time goes backwards"):
            w.write_step(row(1, time_s=-1.0))
        with pytest.raises(DatasetError, match="theta_left_deg: expected a finite number"):
            w.write_step(row(1, theta_left_deg=math.nan))
        with pytest.raises(DatasetError, match="unknown column"):
            w.write_step(row(1, disparity_px=3.0))
        with pytest.raises(DatasetError, match="leaves the recording folder"):
            w.write_step(row(1, frame_left="../x.png"))
        w.write_step(row(1))
    assert len(read_recording(folder)) == 2
    with pytest.raises(DatasetError, match="already holds a recording"):
        RecordingWriter(folder, make_meta())
    with pytest.raises(DatasetError, match=r"\(writer\): kind: expected one of"):
        RecordingWriter(tmp_path / "other", {**make_meta(), "kind": "movie"})


def test_infinite_ground_truth_depth(tmp_path):
    """An "infinity" ground truth (theta 0) is stored as the string "inf" and read as inf."""
    meta = make_meta(frames=False)
    meta["ground_truth"] = {"theta_deg": [0.0], "depth_m": [math.inf]}
    with RecordingWriter(tmp_path / "r", meta) as w:
        w.write_step(row(0))
    assert json.loads((tmp_path / "r" / "recording.json").read_text())["ground_truth"][
        "depth_m"
    ] == ["inf"]
    assert read_recording(tmp_path / "r").ground_truth_depth_m == (math.inf,)


# --------------------------------------------------------------------------- killed writer

_CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    sys.path.insert(0, {tests!r})
    from test_recordings_format import make_meta, row
    from fuzzytune.recordings.format import RecordingWriter
    rng = np.random.default_rng(0)
    w = RecordingWriter({folder!r}, make_meta())
    for i in range(100000):
        left = rng.integers(0, 256, (16, 16), dtype=np.uint8)
        right = rng.integers(0, 256, (16, 48), dtype=np.uint8)
        w.write_step(row(i % 10, time_s=0.04 * i), left=left, right=right)
        if i == 5:
            print("ready", flush=True)
    """
)


def test_sigkill_leaves_readable_recording(tmp_path):
    """A writer killed by SIGKILL mid-run leaves a recording readable up to its last step."""
    folder = tmp_path / "killed"
    code = _CHILD.format(tests=str(Path(__file__).parent), folder=str(folder))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(0.3)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    rec = check_recording(folder)  # every listed frame is complete and readable
    assert len(rec) >= 6
    assert rec.steps["step"].tolist() == list(range(len(rec)))


# --------------------------------------------------------------------------- the docs example


def test_docs_example_is_a_valid_recording(tmp_path):
    """The hand-written example of docs/recording-format.md reads (a logger without fuzzytune)."""
    text = DOCS.read_text(encoding="utf-8")
    meta = re.search(r"```json\n(.*?)```", text, re.S).group(1)
    steps = re.search(r"```csv\n(.*?)```", text, re.S).group(1)
    folder = tmp_path / "example"
    (folder / "frames").mkdir(parents=True)
    (folder / "recording.json").write_text(meta)
    (folder / "steps.csv").write_text(steps)
    m = json.loads(meta)
    shapes = {c: format._geometry_from(m, c, "x").stored_shape_hw for c in ("left", "right")}
    df = pd.read_csv(folder / "steps.csv")
    for col, cam in (("frame_left", "left"), ("frame_right", "right")):
        for name in df[col].dropna():
            Image.fromarray(np.full(shapes[cam], 128, np.uint8)).save(folder / name)
    rec = check_recording(folder)
    assert len(rec) == len(df) and rec.kind == m["kind"]


# --------------------------------------------------------------------------- audit additions


def test_header_only_table_is_an_empty_recording(tmp_path):
    """A writer closed (or killed) before its first step leaves a readable, empty recording."""
    folder = tmp_path / "empty"
    RecordingWriter(folder, make_meta()).close()
    rec = check_recording(folder)
    assert len(rec) == 0 and list(rec.steps.columns) == list(format.STEP_COLUMNS)
    assert rec.summary()["steps"] == 0


def test_time_backwards_message_shows_plain_numbers(rec_dir):
    """The message quotes the two times as numbers, not as numpy reprs."""
    _set_cell(rec_dir, 4, "time_s", "0.01")
    with pytest.raises(DatasetError) as info:
        read_recording(rec_dir)
    assert "np.float64" not in str(info.value)
    assert "(0.01 s after 0.04 s)" in str(info.value)


@pytest.mark.parametrize(
    ("kw", "msg"),
    [
        ({"time_s": "soon"}, r"\(row 0\): column time_s: expected a finite number, got 'soon'"),
        ({"theta_left_deg": [1.0]}, r"column theta_left_deg: expected a finite number"),
        ({"step": "one"}, r"\(row 0\): column step: expected an integer >= 0, got 'one'"),
        ({"step": 1.5}, r"column step: expected an integer >= 0, got 1\.5"),
        ({"step": -1}, r"column step: expected an integer >= 0, got -1"),
    ],
)
def test_writer_refuses_non_numbers_with_one_line(tmp_path, kw, msg):
    """Wrong types in a step are DatasetError naming the row and column, never a TypeError."""
    with RecordingWriter(tmp_path / "rec", make_meta(frames=False)) as w:
        with pytest.raises(DatasetError, match=msg):
            w.write_step(row(0, **kw))
        w.write_step(row(0, step=3.0))  # an integral float is an integer step
    assert read_recording(tmp_path / "rec").steps["step"].tolist() == [3]


@pytest.mark.parametrize("index", [1.5, "2", None, True])
def test_frame_index_must_be_an_integer(rec_dir, index):
    """A non-integer row index is a DatasetError naming the table, not a pandas TypeError."""
    rec = read_recording(rec_dir)
    with pytest.raises(DatasetError, match=r"steps\.csv: row index must be an integer"):
        rec.frame(index)
    assert rec.frame(np.int64(1))[0].shape == (16, 16)


@pytest.mark.parametrize(
    ("value", "msg"),
    [
        (math.nan, r"scene\.x: nan is not valid JSON"),
        ([1.0, math.inf], r"scene\.x\[1\]: inf is not valid JSON \(write infinity as"),
        (object(), r"scene\.x: a object is not JSON"),
    ],
)
def test_writer_refuses_metadata_json_cannot_hold(tmp_path, value, msg):
    """NaN, inf or objects in the metadata: one line with the key path; nothing is created."""
    meta = make_meta(frames=False)
    meta["scene"]["x"] = value
    with pytest.raises(DatasetError, match=msg) as info:
        RecordingWriter(tmp_path / "rec", meta)
    assert "recording.json (writer)" in str(info.value)
    assert not (tmp_path / "rec").exists()


def test_writer_cannot_create_folder_is_one_line(tmp_path):
    """A folder that cannot be created (a file is in the way) is a DatasetError."""
    (tmp_path / "file").write_text("x")
    with pytest.raises(DatasetError, match="cannot create the recording"):
        RecordingWriter(tmp_path / "file" / "rec", make_meta(frames=False))
