"""Bad recordings and datasets (issue 11 catalogue): one line naming file and place, exit 2.

Families: sizes (huge files, huge fields, huge integers), encodings, nesting depth, special
files and paths (NUL, escaping keys, symlinks), numeric ranges (int64, the head's declared
angle range), and decompression bombs. Every recording here is built in ``tmp_path``.
"""

from __future__ import annotations

import io
import json
import math
import os
import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from fuzzytune.cli.main import main
from fuzzytune.errors import DatasetError
from fuzzytune.recordings import catalog
from fuzzytune.recordings import format as rformat
from fuzzytune.recordings.catalog import open_dataset, write_manifest
from fuzzytune.recordings.format import RecordingWriter, check_recording, read_recording

ROOT = Path(__file__).resolve().parents[1]


def _meta(**head) -> dict:
    cam = {"f_px": 100.0, "cx_px": 19.5, "cy_px": 14.5, "width_px": 40, "height_px": 30}
    return {
        "kind": "sweep",
        "head": {"baseline_m": 0.1, "cameras": {"left": dict(cam), "right": dict(cam)}, **head},
        "scene": {"name": "bad-inputs", "description": "random texture"},
        "ground_truth": {"theta_deg": [1.0], "depth_m": [2.86]},
        "frames": {
            "pixel_format": "gray8",
            "left": {"content": "window", "x0_px": 12, "y0_px": 7, "width_px": 16, "height_px": 16},
            "right": {"content": "strip", "x0_px": 0, "y0_px": 7, "width_px": 40, "height_px": 16},
        },
    }


def _write(folder: Path, n: int = 5, **head) -> Path:
    rng = np.random.default_rng(1)
    with RecordingWriter(folder, _meta(**head)) as w:
        for i in range(n):
            theta = 0.5 * i
            w.write_step(
                {
                    "time_s": 0.05 * i,
                    "theta_left_deg": theta,
                    "theta_right_deg": theta,
                    "zncc": 0.6,
                    "depth_m": math.inf if i == 0 else 0.05 / math.tan(math.radians(theta)),
                },
                left=rng.integers(0, 256, (16, 16), dtype=np.uint8),
                right=rng.integers(0, 256, (16, 40), dtype=np.uint8),
            )
    return folder


def _cli_refuses(capsys, argv: list[str], *needles: str) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    for needle in needles:
        assert needle in err, err
    return err


def _edit_meta(folder: Path, change) -> None:
    path = folder / "recording.json"
    meta = json.loads(path.read_text())
    change(meta)
    path.write_text(json.dumps(meta))


# --- sizes and huge numbers ----------------------------------------------------------------


def test_step_beyond_int64_is_one_line(tmp_path, capsys):
    rec = _write(tmp_path / "rec")
    steps = rec / "steps.csv"
    lines = steps.read_text().splitlines()
    lines[2] = "99999999999999999999999" + lines[2][lines[2].index(",") :]
    steps.write_text("\n".join(lines) + "\n")
    _cli_refuses(capsys, ["recordings", "info", str(rec)], "steps.csv:3", "< 2**63")


def test_width_px_of_400_digits_is_refused_by_info_check(tmp_path, capsys):
    rec = _write(tmp_path / "rec")
    _edit_meta(rec, lambda m: m["head"]["cameras"]["left"].update(width_px=10**400))
    _cli_refuses(
        capsys,
        ["recordings", "info", "--check", str(rec)],
        "head.cameras.left.width_px",
        "an integer of 401 digits",
    )


@pytest.mark.parametrize("value", [2**31, 10**30, -1])
def test_metadata_integers_are_range_checked(tmp_path, value):
    rec = _write(tmp_path / "rec")
    _edit_meta(rec, lambda m: m["frames"]["left"].update(x0_px=value))
    with pytest.raises(DatasetError, match=r"frames\.left\.x0_px: expected an integer "):
        read_recording(rec)


def test_one_huge_field_is_refused_before_parsing(tmp_path, capsys):
    rec = _write(tmp_path / "rec")
    with open(rec / "steps.csv", "a") as fh:
        fh.write("5,0.3," + "9" * 200_000 + ",0,,,0,,,,,\n")
    _cli_refuses(capsys, ["recordings", "info", str(rec)], "steps.csv:7: line is", "bytes long")


def test_a_2gb_steps_table_is_refused_from_its_size(tmp_path, capsys):
    rec = _write(tmp_path / "rec")
    with open(rec / "steps.csv", "r+b") as fh:
        fh.truncate(2 * 1024**3)  # sparse: instant to make, would take a minute to parse
    _cli_refuses(capsys, ["recordings", "info", str(rec)], "steps table", "at most")


def test_a_steps_table_over_the_limit_is_refused(tmp_path, monkeypatch):
    rec = _write(tmp_path / "rec")
    size = (rec / "steps.csv").stat().st_size
    monkeypatch.setattr(rformat, "MAX_STEPS_BYTES", size - 1)
    with pytest.raises(DatasetError, match=f"{size} bytes; expected at most {size - 1}"):
        read_recording(rec)


# --- encodings and nesting -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "data", "needle"),
    [
        ("recording.json", '{"a": 1}'.encode("utf-16"), "UTF-16-LE"),
        ("recording.json", b'{"kind": "\xe9"}', "invalid UTF-8 at byte 10 (line 1)"),
        ("recording.json", b"[" * 5000 + b"]" * 5000, "nested more than 32 levels"),
        ("steps.csv", "step,time_s\n".encode("utf-32"), "UTF-32-LE"),
        ("steps.csv", None, "NUL byte"),
    ],
    ids=["meta-utf16", "meta-latin1", "meta-deep", "steps-utf32", "steps-nul"],
)
def test_encodings_and_depth_of_recording_files(tmp_path, capsys, name, data, needle):
    rec = _write(tmp_path / "rec")
    if data is None:  # a NUL byte inside a frame path of steps.csv
        text = (rec / "steps.csv").read_text().replace("frames/000001_left.png", "frames/\0.png")
        data = text.encode()
    (rec / name).write_bytes(data)
    _cli_refuses(capsys, ["recordings", "info", str(rec)], f"{rec / name}", needle)


def test_nul_in_a_parquet_frame_path_is_refused(tmp_path):
    rec = _write(tmp_path / "rec")
    steps = read_recording(rec).steps.copy()
    steps.loc[1, "frame_left"] = "frames/a\0b.png"
    steps.to_parquet(rec / "steps.parquet", index=False)
    (rec / "steps.csv").unlink()
    with pytest.raises(DatasetError, match="control character"):
        read_recording(rec)


@pytest.mark.parametrize("special", ["fifo", "dir"])
def test_metadata_that_is_not_a_regular_file(tmp_path, capsys, special):
    rec = _write(tmp_path / "rec")
    (rec / "recording.json").unlink()
    if special == "fifo":
        os.mkfifo(rec / "recording.json")
    else:
        (rec / "recording.json").mkdir()
    _cli_refuses(capsys, ["recordings", "info", str(rec)], "expected a regular file")


# --- the head's declared range ---------------------------------------------------------------


def test_angles_outside_the_heads_declared_range_are_refused(tmp_path, capsys):
    rec = _write(tmp_path / "rec", n=4, theta_min_deg=0.0, theta_max_deg=0.9)  # up to 1.5 deg
    _cli_refuses(
        capsys,
        ["recordings", "info", str(rec)],
        "steps.csv:5 (row 3)",
        "1.5 deg is outside the head's declared range [0.0, 0.9]",
    )


def test_angles_within_the_slack_of_the_range_are_kept(tmp_path):
    rec = _write(tmp_path / "rec", n=4, theta_min_deg=0.0, theta_max_deg=1.2)  # 1.5 <= 1.2 + 0.5
    assert len(read_recording(rec).steps) == 4


def test_ground_truth_outside_the_range_and_inverted_ranges_are_refused(tmp_path):
    rec = _write(tmp_path / "rec", n=2, theta_min_deg=0.0, theta_max_deg=12.0)
    _edit_meta(rec, lambda m: m["ground_truth"].update(theta_deg=[55.0]))
    with pytest.raises(DatasetError, match=r"ground_truth\.theta_deg\[0\]: 55.0 deg is outside"):
        read_recording(rec)
    _edit_meta(rec, lambda m: m["head"].update(theta_min_deg=13.0))
    with pytest.raises(DatasetError, match="theta_min_deg: expected < theta_max_deg"):
        read_recording(rec)


# --- PNG decompression bomb ------------------------------------------------------------------


def _png_claiming(width: int, height: int) -> bytes:
    """A tiny PNG whose IHDR claims ``width x height`` (valid CRC, truncated data)."""
    buf = io.BytesIO()
    Image.new("L", (16, 16)).save(buf, format="PNG")
    data = bytearray(buf.getvalue())
    ihdr = 8  # signature, then length (4) + b"IHDR" (4) + 13 bytes + CRC (4)
    body = bytearray(data[ihdr + 8 : ihdr + 8 + 13])
    body[0:8] = struct.pack(">II", width, height)
    data[ihdr + 8 : ihdr + 8 + 13] = body
    data[ihdr + 21 : ihdr + 25] = struct.pack(">I", zlib.crc32(b"IHDR" + body) & 0xFFFFFFFF)
    return bytes(data)


@pytest.mark.parametrize("size", [(40_000, 40_000), (17, 16), (2**31 - 1, 1)])
def test_png_header_is_checked_before_decoding(tmp_path, capsys, size):
    rec = _write(tmp_path / "rec")
    (rec / "frames" / "000001_left.png").write_bytes(_png_claiming(*size))
    with pytest.raises(DatasetError, match="000001_left.png: frame is|decompression bomb"):
        read_recording(rec).frame(1)
    _cli_refuses(capsys, ["recordings", "info", "--check", str(rec)], "000001_left.png")


def test_a_frame_that_is_a_device_is_refused(tmp_path):
    if not os.path.exists("/dev/zero"):
        pytest.skip("no /dev/zero")
    rec = _write(tmp_path / "rec")
    frame = rec / "frames" / "000002_left.png"
    frame.unlink()
    frame.symlink_to("/dev/zero")
    with pytest.raises(DatasetError, match=r"\(row 2\): frame path .* resolves outside"):
        check_recording(rec)  # the symlink leaves the folder: refused before it is opened
    from fuzzytune.recordings import _png

    with pytest.raises(DatasetError, match=r"^rec row 2: /dev/zero: frame: is a device"):
        _png.read_png(Path("/dev/zero"), "gray8", (16, 16), "rec row 2")


def test_a_parquet_steps_table_that_is_a_fifo_is_refused_without_blocking(tmp_path):
    rec = _write(tmp_path / "rec")
    (rec / "steps.csv").unlink()
    os.mkfifo(rec / "steps.parquet")
    with pytest.raises(DatasetError, match="steps.parquet: steps table: is a named pipe"):
        read_recording(rec)


# --- writers never follow planted files ------------------------------------------------------


def test_writer_ignores_planted_temp_symlinks(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("keep")
    rec = tmp_path / "rec"
    (rec / "frames").mkdir(parents=True)
    for name in ("recording.json.tmp", "frames/000000_left.png.tmp", "frames/000000_right.png.tmp"):
        (rec / name).symlink_to(victim)
    _write(rec, n=2)
    assert victim.read_text() == "keep"
    assert len(read_recording(rec).steps) == 2


def test_writer_refuses_a_planted_steps_symlink(tmp_path):
    victim = tmp_path / "victim"
    rec = tmp_path / "rec"
    rec.mkdir()
    (rec / "steps.csv").symlink_to(victim)  # dangling: exists() is False, open("w") would follow
    with pytest.raises(DatasetError, match="steps.csv: already exists"):
        _write(rec, n=1)
    assert not victim.exists()


# --- datasets: manifest keys that escape -----------------------------------------------------


@pytest.fixture
def dataset(tmp_path):
    root = tmp_path / "ds"
    _write(root / "a", n=3)
    write_manifest(root, {"a": "train"})
    return root


def _edit_manifest(root: Path, change) -> None:
    path = root / "manifest.json"
    manifest = json.loads(path.read_text())
    change(manifest["recordings"][0])
    path.write_text(json.dumps(manifest))


@pytest.mark.parametrize(
    ("key", "needle"),
    [
        ("../../../../etc/hostname", "leaves the recording folder"),
        ("/etc/hostname", "leaves the recording folder"),
        ("frames\\..\\..\\x", "'/' separators"),
        ("frames/\0x", "control characters"),
        ("link/hostname", "resolves outside the recording folder"),
    ],
)
def test_manifest_file_keys_stay_inside_the_recording(dataset, capsys, key, needle):
    (dataset / "a" / "link").symlink_to("/etc")
    digest = "0" * 64
    _edit_manifest(dataset, lambda r: r["files"].update({key: digest}))
    with pytest.raises(DatasetError, match=needle):
        open_dataset(dataset)
    _cli_refuses(capsys, ["recordings", "list", "--verify", str(dataset)], "manifest.json")


def test_manifest_checksums_must_be_hex(dataset):
    _edit_manifest(dataset, lambda r: r["files"].update({"steps.csv": "not-a-hash"}))
    with pytest.raises(DatasetError, match=r"\['steps.csv'\]: expected a SHA-256"):
        open_dataset(dataset)


@pytest.mark.parametrize(
    ("name", "data", "needle"),
    [
        ("manifest.json", b"[" * 100_000, "nested more than 16 levels"),
        ("manifest.json", "{}".encode("utf-16"), "UTF-16-LE"),
        ("split.toml", b"[split]\ntrain = " + b"[" * 5000, "nested more than 16 levels"),
        ("split.toml", b"[split]\ntrain = ['\xff']\n", "invalid UTF-8 at byte 18 (line 2)"),
    ],
)
def test_dataset_files_are_bounded_and_checked(dataset, capsys, name, data, needle):
    (dataset / name).write_bytes(data)
    _cli_refuses(capsys, ["recordings", "list", str(dataset)], f"{dataset / name}", needle)


def test_manifest_writes_are_atomic_with_unique_temp_names(dataset):
    victim = dataset.parent / "victim"
    victim.write_text("keep")
    for name in ("manifest.json.tmp", "split.toml.tmp"):
        (dataset / name).symlink_to(victim)
    write_manifest(dataset, {"a": "test"})
    assert victim.read_text() == "keep"
    assert open_dataset(dataset).names("test") == ["a"]
    assert catalog.MAX_MANIFEST_BYTES >= 1024**2


def test_temp_files_of_a_killed_writer_are_ignored_by_verify(dataset):
    # what atomic_write leaves when killed between mkstemp and rename
    (dataset / "a" / ".recording.json.k3j2h1.tmp").write_text("{")
    (dataset / "a" / "frames" / ".000001_left.png.x9y8.tmp").write_bytes(b"\x89PNG")
    open_dataset(dataset, verify=True)
    assert len(read_recording(dataset / "a").steps) == 3


# --- plausibility of calibrations and splits (issue 21) ---------------------------------------

# (camera key, value, needle): implausible calibrations, each refused in one line
IMPLAUSIBLE = [
    ("f_px", 1e-9, "field of view of 180 deg"),
    ("f_px", 1e12, "field of view of 2.29e-09 deg"),
    ("fy_px", 1e12, "vertical field of view"),
    ("cx_px", -3.0, "principal point -3 px is outside the image"),
    ("cx_px", 41.0, "principal point 41 px is outside the image (width_px 40)"),
    ("cy_px", 1e6, "outside the image (height_px 30)"),
]


@pytest.mark.parametrize(("key", "value", "needle"), IMPLAUSIBLE)
@pytest.mark.parametrize("command", ["info --check", "plot", "sweep", "read"])
def test_implausible_calibrations_are_refused_wherever_recordings_are_read(
    tmp_path, capsys, key, value, needle, command
):
    rec = _write(tmp_path / "rec", n=3)
    _edit_meta(rec, lambda m: m["head"]["cameras"]["right"].__setitem__(key, value))
    where = f"head.cameras.right.{key}"
    if command == "read":
        with pytest.raises(DatasetError, match="recording.json") as info:
            read_recording(rec)
        assert where in str(info.value) and needle in str(info.value)
        return
    argv = {
        "info --check": ["recordings", "info", str(rec), "--check"],
        "plot": ["recordings", "plot", str(rec), "--out", str(tmp_path / "p.png")],
        "sweep": [
            "sweep", str(ROOT / "rulebases" / "vergence-paper.toml"), "--recordings", str(rec),
            "--out", str(tmp_path / "o"), "--starts", "1", "--no-plots", "--quiet",
        ],
    }[command]  # fmt: skip
    err = _cli_refuses(capsys, argv, where, needle)
    assert "recording.json" in err
    assert not (tmp_path / "p.png").exists() and not (tmp_path / "o" / "episodes.csv").exists()


def test_unusual_but_possible_focal_lengths_warn_and_are_read(tmp_path, caplog):
    rec = _write(tmp_path / "rec", n=3)
    # 1.5 deg (a strong telephoto) and 160 deg (a very wide lens): possible, so only warned
    tele = 40 / (2 * math.tan(math.radians(0.75)))
    wide = 40 / (2 * math.tan(math.radians(80)))
    _edit_meta(rec, lambda m: m["head"]["cameras"]["left"].__setitem__("f_px", tele))
    _edit_meta(rec, lambda m: m["head"]["cameras"]["right"].__setitem__("f_px", wide))
    with caplog.at_level("WARNING"):
        assert len(read_recording(rec)) == 3
    text = caplog.text
    assert "head.cameras.left.f_px" in text and "field of view of 1.5 deg" in text
    assert "head.cameras.right.f_px" in text and "field of view of 160 deg" in text
    # the bundled calibrations are all usual: no warning
    caplog.clear()
    with caplog.at_level("WARNING"):
        for meta in (ROOT / "datasets" / "vergence").glob("*/recording.json"):
            rformat.validate_meta(json.loads(meta.read_text()), source=str(meta))
    assert "field of view" not in caplog.text


def test_limits_of_the_plausible_focal_length_are_where_stated():
    cam = {"f_px": 1.0, "cx_px": 80.0, "cy_px": 60.0, "width_px": 160, "height_px": 120}
    lo, hi = rformat.FOV_LIMITS_DEG
    for fov, ok in ((lo * 1.01, True), (lo * 0.99, False), (hi - 0.01, True), (hi + 0.01, False)):
        f = 160 / (2 * math.tan(math.radians(fov) / 2))
        trial = {**cam, "f_px": f, "fy_px": 60 / math.tan(math.radians(90) / 2)}
        if ok:
            rformat.check_calibration(trial, "cam")
        else:
            with pytest.raises(DatasetError, match=r"^cam\.f_px: .* expected 0\.5 to 179 deg"):
                rformat.check_calibration(trial, "cam")


@pytest.mark.parametrize(
    ("heads", "needle"),
    [
        ({"train": [], "test": []}, "heads: names no heads"),
        ({}, "heads: names no heads"),
        ({"train": ["a"], "test": []}, "heads.test: names no head"),
        ({"train": [], "test": ["a"]}, "heads.train: names no head"),
        ({"train": ["a"], "test": ["ghost"]}, "heads.test: head 'ghost' has no recording"),
    ],
)
def test_a_split_naming_no_heads_is_refused(heads, needle):
    with pytest.raises(DatasetError, match="^ds/split.toml: ") as info:
        catalog.check_split_heads("ds/split.toml", heads, {"r1": "a", "r2": "b"})
    assert needle in str(info.value) and len(str(info.value).splitlines()) == 1
    catalog.check_split_heads("ds/split.toml", None, {"r1": "a"})  # a split by recording
    catalog.check_split_heads(
        "ds/split.toml", {"train": ["a"], "test": ["b"]}, {"1": "a", "2": "b"}
    )


def test_a_full_disk_while_recording_keeps_whole_rows_and_names_the_file(tmp_path):
    """``run`` appends a row per step: a full disk (``ulimit -f``) ends it in one line naming
    ``steps.csv``, whose rows are all whole (the torn one is cut back)."""
    import resource

    from fuzzytune.errors import DatasetError

    folder = tmp_path / "rec"
    read_fd, write_fd = os.pipe()
    pid = os.fork()  # RLIMIT_FSIZE in a forked child only (no interpreter start-up)
    if pid == 0:  # pragma: no cover - the child
        code = 3
        try:
            resource.setrlimit(resource.RLIMIT_FSIZE, (6000, 6000))
            meta = _meta()
            del meta["frames"]
            w = RecordingWriter(folder, meta)
            for i in range(10_000):
                w.write_step({"time_s": 0.01 * i, "theta_left_deg": 0.001 * i,
                              "theta_right_deg": 0.001 * i, "zncc": 0.5})  # fmt: skip
            code = 0
        except DatasetError as err:
            os.write(write_fd, str(err).encode())
            code = 2
        finally:
            os._exit(code)
    os.close(write_fd)
    with os.fdopen(read_fd, "rb") as fh:
        out = fh.read().decode()
    returncode = os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1])
    assert returncode == 2, out
    line = out.strip()
    assert line.startswith(f"{folder / 'steps.csv'}: cannot append a row: File too large"), line
    data = (folder / "steps.csv").read_bytes()
    assert data.endswith(b"\n") and len(data) <= 6000
    rec = read_recording(folder)
    assert f"{len(rec)} rows kept, none torn" in line
    assert len(rec) == data.count(b"\n") - 1 > 10


@pytest.mark.parametrize(
    ("heads", "needle"),
    [
        ("[heads]\ntrain = []\ntest = []\n", "heads: names no heads"),
        ("[heads]\n", "heads: names no heads"),
        ('[heads]\ntrain = ["h"]\n', "heads.test: names no head"),
    ],
)
@pytest.mark.parametrize("command", ["recordings list", "sweep", "tune"])
def test_a_split_file_naming_no_heads_is_refused_by_every_command(
    tmp_path, capsys, heads, needle, command
):
    root = tmp_path / "ds"
    _write(root / "a", n=3)
    write_manifest(root, {"a": "train"})
    split = root / "split.toml"
    split.write_text(split.read_text() + "\n" + heads)
    rule = str(ROOT / "rulebases" / "vergence-paper.toml")
    argv = {
        "recordings list": ["recordings", "list", str(root)],
        "sweep": ["sweep", rule, "--recordings", str(root), "--out", str(tmp_path / "o"),
                  "--split", "train", "--starts", "1", "--no-plots", "--quiet"],
        "tune": ["tune", rule, "--recordings", str(root), "--out", str(tmp_path / "t.toml"),
                 "--maxiter", "1", "--quiet"],
    }[command]  # fmt: skip
    _cli_refuses(capsys, argv, f"{split}: ", needle)
