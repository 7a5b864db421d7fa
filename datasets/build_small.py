"""Build ``datasets/vergence-small/``: the few recordings that ship inside the wheel.

A copy (byte for byte) of six recordings of ``datasets/vergence`` -- per split two sweeps and
one run, of three small heads (two train heads, one test head) -- with their own manifest and
split by head, so that an installed
``fuzzytune`` (no checkout) can list, sweep, tune and run its demo. Run from the checkout:

    python datasets/build_small.py
"""

from __future__ import annotations

import shutil
from pathlib import Path

from fuzzytune.recordings.catalog import open_dataset, write_manifest

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "vergence"
TARGET = HERE / "vergence-small"
SPLIT = {
    "sweep-webcam-160-person": "train",
    "sweep-oakd-320-oakd-toy": "train",
    "run-webcam-160-objects-0": "train",
    "sweep-wide-320-person": "test",
    "sweep-wide-320-objects": "test",
    "run-wide-320-person-0": "test",
}
#: The split by head of these recordings (the same as in datasets/vergence).
HEADS = {"webcam-160": "train", "oakd-320": "train", "wide-320": "test"}


def main() -> None:
    source = open_dataset(SOURCE)
    for name, split in SPLIT.items():
        entry = next(e for e in source.entries if e.name == name)
        if entry.split != split or HEADS.get(entry.head) != split:
            raise SystemExit(f"{name}: is {entry.split} ({entry.head}) in {SOURCE}, not {split}")
    if TARGET.exists():
        shutil.rmtree(TARGET)
    TARGET.mkdir()
    for name in SPLIT:
        shutil.copytree(SOURCE / name, TARGET / name)
    write_manifest(
        TARGET,
        SPLIT,
        heads=HEADS,
        description="fuzzytune small vergence dataset: 6 recordings of datasets/vergence",
        split_comment=(
            "Six recordings of datasets/vergence, same split as there (by head): the\n"
            "dataset that ships inside the wheel (datasets/build_small.py)."
        ),
    )
    open_dataset(TARGET, verify=True)
    print(f"wrote {TARGET} ({len(SPLIT)} recordings)")


if __name__ == "__main__":
    main()
