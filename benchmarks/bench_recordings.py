"""Speed of reading recordings, with ratios against plain library calls measured in the same run.

Peers, on the bundled dataset's ``sweep-motorcycle-741-motorcycle`` (58 rows, 116 PNG frames):

* ``read_recording`` (metadata + table + every check, frames lazy) vs ``pandas.read_csv`` of
  the same ``steps.csv`` (no checks at all);
* ``Recording.frame(i)`` on a cold cache (Pillow decode + dtype/size checks) vs
  ``cv2.imread(..., IMREAD_GRAYSCALE)`` of the same two PNGs;
* ``RecordingWriter.write_step`` with two frames (PNG encode + rename + CSV flush) vs
  ``cv2.imwrite`` of the same two frames.

Run: ``.venv/bin/python benchmarks/bench_recordings.py``.
"""

from __future__ import annotations

import tempfile
import timeit
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from fuzzytune.recordings.format import RecordingWriter, read_recording

DATASET = Path(__file__).resolve().parents[1] / "datasets" / "vergence"
REC = DATASET / "sweep-motorcycle-741-motorcycle"


def best_ms(fn, number: int, repeat: int = 5) -> float:
    """Best-of-``repeat`` mean time per call, milliseconds."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e3


def main() -> int:
    rec = read_recording(REC)
    n = len(rec)
    t_read = best_ms(lambda: read_recording(REC), 5)
    t_csv = best_ms(lambda: pd.read_csv(REC / "steps.csv"), 5)
    print(
        f"read_recording      {t_read:8.2f} ms   pandas.read_csv {t_csv:8.2f} ms   "
        f"ratio {t_read / t_csv:5.1f}x  ({n} rows, all checks)"
    )

    names = list(zip(rec.steps["frame_left"], rec.steps["frame_right"]))

    def cold_frames():
        r = read_recording(REC, cache_size=1)
        for i in range(0, n, 10):
            r.frame(i)

    def cv2_frames():
        for i in range(0, n, 10):
            for name in names[i]:
                cv2.imread(str(REC / name), cv2.IMREAD_GRAYSCALE)

    k = len(range(0, n, 10))
    t_frame = (best_ms(cold_frames, 3) - t_read) / k
    t_cv2 = best_ms(cv2_frames, 3) / k
    print(
        f"frame(i) cold       {t_frame:8.3f} ms   cv2.imread x2   {t_cv2:8.3f} ms   "
        f"ratio {t_frame / t_cv2:5.1f}x  (per pair)"
    )

    left, right = rec.frame(0)
    meta = dict(rec.meta)
    with tempfile.TemporaryDirectory() as tmp:
        counter = iter(range(10**9))

        def writer_steps():
            with RecordingWriter(Path(tmp) / f"w{next(counter)}", meta) as w:
                for i in range(20):
                    w.write_step(
                        {"time_s": 0.1 * i, "theta_left_deg": 0.1 * i, "theta_right_deg": 0.1 * i},
                        left=left,
                        right=right,
                    )

        def cv2_writes():
            out = Path(tmp) / f"c{next(counter)}"
            out.mkdir()
            for i in range(20):
                cv2.imwrite(str(out / f"{i}_l.png"), np.asarray(left))
                cv2.imwrite(str(out / f"{i}_r.png"), np.asarray(right))

        t_write = best_ms(writer_steps, 1) / 20
        t_cv2w = best_ms(cv2_writes, 1) / 20
    print(
        f"write_step + frames {t_write:8.3f} ms   cv2.imwrite x2  {t_cv2w:8.3f} ms   "
        f"ratio {t_write / t_cv2w:5.1f}x  (per step)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
