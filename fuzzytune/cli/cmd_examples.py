"""``fuzzytune examples DIR``: write the example rule files, head files and small dataset."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "examples",
        help="copy the example rule files, head files and a small dataset into a folder",
        description=(
            "Write rulebases/, heads/, datasets/vergence-small/ (six recordings, train and "
            "test) and datasets/sources/oak-d/ into DIR: what the README's commands use, "
            "for an installed fuzzytune without a source checkout."
        ),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    p.add_argument("dir", help="target folder (created)")
    p.add_argument("--force", action="store_true", help="overwrite files that exist")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from fuzzytune.resources import write_examples

    folders = write_examples(Path(args.dir), overwrite=args.force)
    for folder in folders:
        n = sum(1 for p in folder.rglob("*") if p.is_file())
        print(f"{folder}/  ({n} files)")
    dataset = Path(args.dir) / "datasets" / "vergence-small"
    print(
        f"try: fuzzytune validate {Path(args.dir) / 'rulebases' / 'vergence-paper.toml'}; "
        f"fuzzytune recordings list {dataset}"
    )
    return 0
