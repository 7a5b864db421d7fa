"""``fuzzytune recordings info|plot|list`` on small recordings and the bundled dataset."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from fuzzytune.cli.main import main
from fuzzytune.recordings.format import RecordingWriter

BUNDLED = Path(__file__).resolve().parents[1] / "datasets" / "vergence"


def _write(folder: Path, kind: str = "sweep", *, zncc: bool = True) -> Path:
    cam = {"f_px": 100.0, "cx_px": 19.5, "cy_px": 14.5, "width_px": 40, "height_px": 30}
    meta = {
        "kind": kind,
        "head": {"baseline_m": 0.1, "cameras": {"left": cam, "right": cam}},
        "scene": {"name": "cli-scene", "description": "two bumps", "experiment": "objects"},
        "ground_truth": {"theta_deg": [1.5], "depth_m": [1.9]},
        "frames": {
            "pixel_format": "gray8",
            "left": {"content": "window", "x0_px": 12, "y0_px": 7, "width_px": 16, "height_px": 16},
            "right": {"content": "strip", "x0_px": 0, "y0_px": 7, "width_px": 40, "height_px": 16},
        },
    }
    rng = np.random.default_rng(0)
    with RecordingWriter(folder, meta) as w:
        for i in range(31):
            theta = 0.1 * i
            w.write_step(
                {
                    "time_s": 0.05 * i,
                    "theta_left_deg": theta,
                    "theta_right_deg": theta,
                    "zncc": 0.5 + 0.45 * math.exp(-((theta - 1.5) ** 2) / 0.1) if zncc else None,
                    "depth_m": math.inf if i == 0 else 0.05 / math.tan(math.radians(theta)),
                },
                left=rng.integers(0, 256, (16, 16), dtype=np.uint8),
                right=rng.integers(0, 256, (16, 40), dtype=np.uint8),
            )
    return folder


def test_info_summarises(tmp_path, capsys):
    """info prints kind, steps, angle and ZNCC ranges, ground truth and frame geometry."""
    folder = _write(tmp_path / "rec")
    assert main(["recordings", "info", str(folder), "--check"]) == 0
    out = capsys.readouterr().out
    assert "sweep (format version 1.1), 31 steps" in out
    assert "theta_left  0.000 .. 3.000 deg" in out
    assert "zncc        0.500 .. 0.950 (max at theta 1.500 deg, row 15)" in out
    assert "truth       theta 1.500 deg, depth 1.900 m" in out
    assert "window 16x16 px at (12, 7)" in out and "strip 40x16 px at (0, 7)" in out
    assert "depth       0.954 .. inf m" in out
    assert "every frame read" in out


def test_info_json(tmp_path, capsys):
    """info --json gives the machine-readable summary."""
    folder = _write(tmp_path / "rec", "run")
    assert main(["recordings", "info", str(folder), "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["kind"] == "run" and s["steps"] == 31 and s["ground_truth_deg"] == [1.5]
    assert s["frames"]["files"] == 62 and s["best_zncc"]["row"] == 15


def test_info_json_is_strict_json_with_infinite_depth(tmp_path, capsys):
    """An infinite depth (theta = 0) is written as "inf", as in recording.json, not Infinity."""
    folder = _write(tmp_path / "rec")
    assert main(["recordings", "info", str(folder), "--json"]) == 0
    text = capsys.readouterr().out
    assert "Infinity" not in text and "NaN" not in text

    def refuse(token):
        raise ValueError(f"non-standard JSON constant {token}")

    s = json.loads(text, parse_constant=refuse)
    assert s["depth_m"][1] == "inf" and s["depth_m"][0] == pytest.approx(0.954, abs=1e-3)


def test_info_bad_recording_is_one_line(tmp_path, capsys):
    """A malformed recording gives exit code 2 and one line naming file and row."""
    folder = _write(tmp_path / "rec")
    steps = folder / "steps.csv"
    lines = steps.read_text().splitlines()
    cells = lines[4].split(",")
    cells[2] = "nan"  # theta_left_deg of row 3
    lines[4] = ",".join(cells)
    steps.write_text("\n".join(lines) + "\n")
    assert main(["recordings", "info", str(folder)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "steps.csv:5 (row 3): column theta_left_deg: expected a finite number" in err


@pytest.mark.parametrize("kind", ["sweep", "run"])
def test_plot_writes_png(tmp_path, kind, capsys):
    """plot writes a PNG figure (ZNCC vs angle, ground truth marked)."""
    folder = _write(tmp_path / "rec", kind)
    out = tmp_path / "fig.png"
    assert main(["recordings", "plot", str(folder), "--out", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 5000
    assert f"wrote {out}" in capsys.readouterr().out


def test_plot_marks_ground_truth(tmp_path):
    """The figure has a vertical line at each ground-truth angle and the ZNCC curve."""
    import matplotlib.pyplot as plt

    from fuzzytune.plots.recording import plot_recording
    from fuzzytune.recordings.format import read_recording

    rec = read_recording(_write(tmp_path / "rec"))
    fig = plot_recording(rec)
    ax = fig.axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_array_equal(lines["ground truth"].get_xdata(), [1.5, 1.5])
    np.testing.assert_allclose(lines["zncc"].get_ydata(), rec.steps["zncc"])
    plt.close(fig)


def test_plot_without_online_zncc_computes_it_from_the_frames(tmp_path):
    """No logged zncc: the index of the stored central windows is plotted (vision.zncc)."""
    import matplotlib.pyplot as plt

    from fuzzytune.plots.recording import plot_recording, recording_zncc
    from fuzzytune.recordings.format import read_recording
    from fuzzytune.vision.zncc import central_window, zncc

    rec = read_recording(_write(tmp_path / "rec", zncc=False))
    want = []
    for i in range(len(rec)):
        left, right = rec.frame(i)  # the stored 16x16 window and the 40x16 strip
        # the right central window: cx 19.5, 16 px wide -> columns 12..27 of the strip
        want.append(zncc(left, right[:, 12:28]).index)
        np.testing.assert_array_equal(
            right[:, 12:28], central_window(rec.frame(i, full=True)[1], 19.5, 14.5, 16)
        )
    np.testing.assert_allclose(recording_zncc(rec), want, rtol=0, atol=1e-15)
    fig = plot_recording(rec)
    lines = {ln.get_label(): ln for ln in fig.axes[0].get_lines()}
    np.testing.assert_allclose(lines["zncc"].get_ydata(), want)
    plt.close(fig)


def test_bundled_sweep_zncc_recomputed_from_frames_matches_the_log(tmp_path):
    """The bundled dataset's logged zncc equals the index of its stored central windows."""
    import shutil

    from fuzzytune.plots.recording import recording_zncc
    from fuzzytune.recordings.format import read_recording

    src = BUNDLED / "sweep-wide-320-person"
    folder = shutil.copytree(src, tmp_path / "sweep")
    lines = (folder / "steps.csv").read_text().splitlines()
    header = lines[0].split(",")
    cols = [header.index("zncc"), header.index("zncc_raw")]
    blanked = [lines[0]]
    for ln in lines[1:]:
        cells = ln.split(",")
        for c in cols:
            cells[c] = ""
        blanked.append(",".join(cells))
    (folder / "steps.csv").write_text("\n".join(blanked) + "\n")
    logged = read_recording(src).steps["zncc"].to_numpy()
    np.testing.assert_allclose(recording_zncc(read_recording(folder)), logged, atol=1e-12)


def test_plot_without_zncc_or_frames_is_a_clear_error(tmp_path, capsys):
    """No logged ZNCC and no frames to compute it from: one line, exit 2."""
    folder = _write(tmp_path / "rec", zncc=False)
    meta = json.loads((folder / "recording.json").read_text())
    meta["frames"]["left"] = {
        "content": "region",
        "x0_px": 0,
        "y0_px": 0,
        "width_px": 8,
        "height_px": 8,
    }
    meta["zncc"] = {"window_px": 16}
    (folder / "recording.json").write_text(json.dumps(meta))
    for p in (folder / "frames").glob("*_left.png"):
        Image.fromarray(np.zeros((8, 8), np.uint8)).save(p)
    assert main(["recordings", "plot", str(folder), "--out", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert "column zncc has no values and the stored frames do not hold both" in err


def test_list_bundled_dataset(capsys):
    """list shows the bundled dataset's recordings with their split (and verifies it)."""
    if not (BUNDLED / "manifest.json").is_file():
        pytest.fail("datasets/vergence is missing: run datasets/build_dataset.py")
    assert main(["recordings", "list", "--split", "test"]) == 0
    out = capsys.readouterr().out
    assert "sweep-hd-1280-person" in out and " train " not in out


def test_console_entry_point(tmp_path):
    """``python -m fuzzytune recordings info`` works in a subprocess."""
    folder = _write(tmp_path / "rec")
    out = subprocess.run(
        [sys.executable, "-m", "fuzzytune", "recordings", "info", str(folder)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "31 steps" in out.stdout


def test_plot_of_an_empty_recording_is_a_clear_error(tmp_path, capsys):
    """A recording whose logger died before its first step: info works, plot says why not."""
    folder = tmp_path / "empty"
    meta = json.loads((_write(tmp_path / "rec") / "recording.json").read_text())
    RecordingWriter(folder, meta).close()
    assert main(["recordings", "info", str(folder)]) == 0
    assert "0 steps" in capsys.readouterr().out
    assert main(["recordings", "plot", str(folder), "--out", str(tmp_path / "x.png")]) == 2
    assert "the recording has no steps" in capsys.readouterr().err
