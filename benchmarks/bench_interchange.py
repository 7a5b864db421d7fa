"""Interchange benchmark: the corpus import rate (issue 20) and read speed next to pyfuzzylite.

1. Every distinct file of the corpus (``tests/data/corpus``, see SOURCES.md there, plus the
   .fll examples pyfuzzylite ships) is imported: the rate per writing tool and format, and
   the refusals grouped by their reason (the one-line message with names and numbers
   blanked).
2. Every imported file that has a .fld reference table from fuzzylite is evaluated on its
   rows and compared with it, in units of fuzzylite's own sampling step ``span / R``.
3. Read speed: fuzzytune's ``load_fll`` (parse + validate) next to pyfuzzylite's
   ``FllImporter`` on the same .fll files, measured in the same run (best of 3).

Usage: ``python benchmarks/bench_interchange.py [-v] [DIR ...]`` (``-v``: every refusal; each
``DIR`` adds its .fis/.fll/.fcl files as a group of its own, e.g. files whose licence keeps
them out of the repository). Run from the repository root; pyfuzzylite must be installed.
"""

from __future__ import annotations

import collections
import re
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import numpy as np  # noqa: E402
from _interchange import (  # noqa: E402
    corpus_files,
    evaluate_with_defaults,
    fld_resolution,
    fld_table,
    load_any,
)

from fuzzytune.errors import FuzzytuneError  # noqa: E402


def _reason(message: str) -> str:
    text = message.split(": ", 1)[-1] if message.count(":") else message
    text = re.sub(r"^\d+: ", "", text)
    text = re.sub(r"'[^']*'", "'…'", text)
    return re.sub(r"\d+(\.\d+)?", "N", text)[:90]


def main() -> None:
    verbose = "-v" in sys.argv
    files = corpus_files()
    for arg in sys.argv[1:]:
        if arg != "-v":
            extra = Path(arg)
            files += [(extra.name, p) for p in sorted(extra.rglob("*"))
                      if p.suffix in (".fis", ".fll", ".fcl")]  # fmt: skip
    table: collections.Counter = collections.Counter()
    reasons: collections.Counter = collections.Counter()
    imported = {}
    start = time.perf_counter()
    for group, path in files:
        try:
            imported[path] = load_any(path)
            table[(group, path.suffix, True)] += 1
        except FuzzytuneError as err:
            table[(group, path.suffix, False)] += 1
            reasons[_reason(str(err))] += 1
            if verbose:
                print(f"  refused {err}")
    seconds = time.perf_counter() - start
    ok = sum(v for k, v in table.items() if k[2])
    print(f"corpus: {len(files)} distinct files, {ok} import = {ok / len(files):.1%} "
          f"({seconds:.1f} s for all)")  # fmt: skip
    print(f"  {'writer':15s} {'format':6s} {'imported':>9s} {'refused':>8s}")
    for group, suffix in sorted({k[:2] for k in table}):
        print(f"  {group:15s} {suffix:6s} {table[(group, suffix, True)]:9d} "
              f"{table[(group, suffix, False)]:8d}")  # fmt: skip
    print("refusals by reason:")
    for reason, n in reasons.most_common():
        print(f"  {n:3d}  {reason}")

    worst, checked = 0.0, 0
    paths = collections.Counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for path, rb in imported.items():
            fld = path.with_suffix(".fld")
            if not fld.exists():
                continue
            _, rows = fld_table(fld)
            rows = rows[:64]
            k = len(rb.inputs)
            got, empty, how = evaluate_with_defaults(rb, rows[:, :k])
            res = fld_resolution(fld)
            for j, var in enumerate(rb.outputs):
                ref = rows[:, k + j]
                keep = ~np.isnan(ref) & ~empty[:, j]
                err = np.abs(got[keep, j] - ref[keep]).max(initial=0.0)
                worst = max(worst, err / ((var.range[1] - var.range[0]) / res))
            checked += 1
            paths[how] += 1
    print(f"reference tables: {checked} imported files with a .fld, worst error "
          f"{worst:.3g} x fuzzylite's step span/R (evaluated by {dict(paths)})")  # fmt: skip

    import fuzzylite as fl

    from fuzzytune.formats.fll import load_fll

    flls, texts = [], []
    for _, p in files:
        if p.suffix == ".fll" and p in imported:
            try:  # pyfuzzylite 8 does not read fuzzylite 5's FLL (accumulation:)
                fl.FllImporter().from_string(p.read_text())
            except Exception:  # noqa: BLE001 - a peer's failure only excludes the file
                continue
            flls.append(p)
            texts.append(p.read_text())

    def best(fn) -> float:
        times = []
        for _ in range(3):
            t = time.perf_counter()
            fn()
            times.append(time.perf_counter() - t)
        return min(times)

    ours = best(lambda: [load_fll(p) for p in flls])
    theirs = best(lambda: [fl.FllImporter().from_string(t) for t in texts])
    print(f"read speed on {len(flls)} .fll files: fuzzytune load_fll {1e3 * ours / len(flls):.2f}"
          f" ms/file (parse + validate), pyfuzzylite FllImporter "
          f"{1e3 * theirs / len(flls):.2f} ms/file: ratio {ours / theirs:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()
