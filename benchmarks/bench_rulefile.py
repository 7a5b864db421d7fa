"""Speed of reading big rule files, with ratios against tomllib measured in the same run.

A rule file padded to ~5 and ~50 MB (a long ``rules.list`` of sentences with comments, plus a
long multi-line description), the sizes of issue 11's "50 MB rule file takes 68 s":

* ``scan_lines`` (the key-path -> line scanner of ``formats/_toml_lines.py``) vs
  ``tomllib.loads`` of the same text (the parser itself, no positions);
* the safety checks of ``fuzzytune._files`` (size/type/UTF-8 read + bracket-depth scan) vs
  ``tomllib.loads``;
* linearity: the 50 MB time over the 5 MB time (10 for a linear reader).

Run: ``.venv/bin/python benchmarks/bench_rulefile.py``.
"""

from __future__ import annotations

import tempfile
import time
import tomllib
from pathlib import Path

from fuzzytune import _files
from fuzzytune.formats._toml_lines import scan_lines

BASE = Path(__file__).resolve().parents[1] / "rulebases" / "vergence-paper.toml"


def _padded(n_rules: int) -> str:
    rule = '  "if zncc is low and depth is near then step is DM",  # {i}\n'
    rules = "".join(rule.format(i=i) for i in range(n_rules))
    text = BASE.read_text(encoding="utf-8")
    return text + f'\n[padding]\nlist = [\n{rules}]\nnote = """\n{"x" * 60 + chr(10)}"""\n'


def _best_s(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> int:
    times = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n_rules in (80_000, 800_000):
            text = _padded(n_rules)
            path = Path(tmp) / "big.toml"
            path.write_text(text, encoding="utf-8")
            mb = len(text) / 1e6
            t_toml = _best_s(lambda text=text: tomllib.loads(text), repeat=2)
            t_scan = _best_s(lambda text=text: scan_lines(text), repeat=2)

            def checks(path: Path = path) -> None:
                raw = _files.read_text(path, what="rule file", max_bytes=1 << 30)
                _files.check_depth(raw, syntax="toml", source=str(path), what="rule file")

            t_check = _best_s(checks, repeat=2)
            times[n_rules] = t_scan
            print(
                f"{mb:6.1f} MB  scan_lines {t_scan:6.2f} s  tomllib.loads {t_toml:6.2f} s  "
                f"ratio {t_scan / t_toml:4.2f}x   _files checks {t_check:6.2f} s  "
                f"ratio {t_check / t_toml:4.2f}x"
            )
    print(
        f"linearity: 10x the text takes {times[800_000] / times[80_000]:.1f}x the scan time "
        "(10 = linear; best of 2 runs, so noisy on a loaded machine)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
