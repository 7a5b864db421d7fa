"""``fuzzytune demo``: the main job on the bundled defaults (grows with each issue)."""

from __future__ import annotations

import argparse

from fuzzytune.spec.mf_kinds import MF_KINDS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("demo", help="run the main job on the bundled defaults")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    for kind in MF_KINDS.values():
        print(f"{kind.name:9s} {', '.join(kind.params):32s} {kind.formula}")
    return 0
