"""``fuzzytune recordings info|plot|list`` on small recordings and the bundled dataset."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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
    assert "sweep (format version 1.0), 31 steps" in out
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


def test_plot_without_zncc_is_a_clear_error(tmp_path, capsys):
    """A recording without online ZNCC cannot be plotted: one line, exit 2."""
    folder = _write(tmp_path / "rec", zncc=False)
    assert main(["recordings", "plot", str(folder), "--out", str(tmp_path / "x.png")]) == 2
    assert "column zncc has no values to plot" in capsys.readouterr().err


def test_list_bundled_dataset(capsys):
    """list shows the bundled dataset's recordings with their split (and verifies it)."""
    if not (BUNDLED / "manifest.json").is_file():
        pytest.fail("datasets/vergence is missing: run datasets/build_dataset.py")
    assert main(["recordings", "list", "--split", "test"]) == 0
    out = capsys.readouterr().out
    assert "sweep-person-1.2m" in out and " train " not in out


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
