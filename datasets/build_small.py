"""Build ``datasets/vergence-small/``: the few recordings that ship inside the wheel.

A copy (byte for byte) of six recordings of ``datasets/vergence`` -- per split two sweeps and
one run, scenes of two experiments -- with their own manifest and split, so that an installed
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
    "sweep-person-0.8m": "train",
    "sweep-objects-0.6m": "train",
    "run-person-0.8m-0": "train",
    "sweep-person-1.2m": "test",
    "sweep-objects-0.9m": "test",
    "run-person-1.2m-0": "test",
}


def main() -> None:
    source = open_dataset(SOURCE)
    for name, split in SPLIT.items():
        entry = next(e for e in source.entries if e.name == name)
        if entry.split != split:
            raise SystemExit(f"{name}: is {entry.split} in {SOURCE}, not {split}")
    if TARGET.exists():
        shutil.rmtree(TARGET)
    TARGET.mkdir()
    for name in SPLIT:
        shutil.copytree(SOURCE / name, TARGET / name)
    write_manifest(
        TARGET,
        SPLIT,
        description="fuzzytune small vergence dataset: 6 recordings of datasets/vergence",
        split_comment=(
            "Six recordings of datasets/vergence, same split as there (by scene): the\n"
            "dataset that ships inside the wheel (datasets/build_small.py)."
        ),
    )
    open_dataset(TARGET, verify=True)
    print(f"wrote {TARGET} ({len(SPLIT)} recordings)")


if __name__ == "__main__":
    main()
