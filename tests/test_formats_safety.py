"""Issue 21, reader side: every interchange reader goes through the one safe reader.

FIFOs and devices are refused without blocking, the size is checked by ``stat`` before
reading, encodings (UTF-16, invalid UTF-8) and NUL bytes are named as such (not as syntax
errors at line 1), nesting depth and rule counts are bounded (one line with the file and the
line, never a RecursionError), and a .fis of 10^6 rules ends quickly with one line.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from _interchange import DATA

from fuzzytune.cli.main import main
from fuzzytune.errors import FuzzytuneError
from fuzzytune.formats._interchange import MAX_FILE_BYTES, MAX_NESTING, MAX_RULES
from fuzzytune.formats.fcl import fcl_to_toml, load_fcl
from fuzzytune.formats.fis import fis_to_toml, load_fis
from fuzzytune.formats.fll import fll_to_toml, load_fll

LOADERS = {".fis": load_fis, ".fll": load_fll, ".fcl": load_fcl}
TIPPER = {ext: (DATA / f"tipper{ext}") for ext in (".fis", ".fcl")}
TIPPER[".fll"] = DATA / "fuzzylite5" / "tipper.fll"


def _one_line(err: BaseException, path: Path, *needles: str) -> str:
    message = str(err)
    assert "\n" not in message and message.startswith(str(path)), message
    for needle in needles:
        assert needle in message, message
    return message


@pytest.mark.parametrize("ext", sorted(LOADERS))
def test_fifo_and_device_are_refused_without_blocking(tmp_path, ext):
    fifo = tmp_path / f"pipe{ext}"
    os.mkfifo(fifo)
    start = time.monotonic()
    with pytest.raises(FuzzytuneError) as info:
        LOADERS[ext](fifo)
    _one_line(info.value, fifo, "named pipe (FIFO)")
    assert time.monotonic() - start < 5
    with pytest.raises(FuzzytuneError) as info:
        LOADERS[ext](Path("/dev/zero"))
    _one_line(info.value, Path("/dev/zero"), "is a device")


@pytest.mark.parametrize("ext", sorted(LOADERS))
def test_size_is_checked_before_reading(tmp_path, ext):
    big = tmp_path / f"big{ext}"
    with big.open("wb") as fh:
        fh.truncate(MAX_FILE_BYTES + 1)  # sparse: nothing is written or read
    with pytest.raises(FuzzytuneError) as info:
        LOADERS[ext](big)
    _one_line(info.value, big, f"expected at most {MAX_FILE_BYTES} bytes")


@pytest.mark.parametrize("ext", sorted(LOADERS))
def test_encodings_are_named(tmp_path, ext):
    text = TIPPER[ext].read_text()
    utf16 = tmp_path / f"utf16{ext}"
    utf16.write_bytes(text.encode("utf-16"))
    with pytest.raises(FuzzytuneError) as info:
        LOADERS[ext](utf16)
    _one_line(info.value, utf16, "UTF-16-LE (byte-order mark at byte 0); expected UTF-8 text")
    bad = tmp_path / f"bad{ext}"
    bad.write_bytes(b"\x81\x8d" + text.encode())  # invalid UTF-8, and not Windows-1252 either
    with pytest.raises(FuzzytuneError) as info:
        LOADERS[ext](bad)
    _one_line(info.value, bad, "invalid UTF-8 at byte 0 (line 1)")
    nul = tmp_path / f"nul{ext}"
    nul.write_bytes(text.encode().replace(b"\n", b"\n\x00", 3))
    with pytest.raises(FuzzytuneError) as info:
        LOADERS[ext](nul)
    _one_line(info.value, nul, "NUL byte at byte", "(line 2)")


def test_windows_1252_is_read_and_said(tmp_path):
    """MATLAB writes .fis in the platform encoding: Windows-1252 text is read and noted, and a
    refusal of such a file says how it was decoded."""
    path = tmp_path / "cafe.fis"
    text = TIPPER[".fis"].read_text().replace("Name='tipper'", "Name='caf\u00e9 tipper'")
    path.write_bytes(text.encode("cp1252"))
    assert load_fis(path).name == "caf\u00e9 tipper"
    header = " ".join(line.lstrip("#").strip() for line in fis_to_toml(path).splitlines()
                      if line.startswith("#"))  # fmt: skip
    assert "it was read as Windows-1252 text" in header
    path.write_bytes(text.replace("NumMFs=2", "NumMFs=x").encode("cp1252"))
    with pytest.raises(FuzzytuneError) as info:
        load_fis(path)
    _one_line(info.value, path, "expected a whole number", "read as Windows-1252")


def _deep_fll(tmp_path: Path, kind: str) -> Path:
    text = TIPPER[".fll"].read_text()
    depth = 100_000
    cond = "(" * depth + "service is poor" + ")" * depth if kind == "parens" else (
        "service is " + "not " * depth + "poor")  # fmt: skip
    lines = text.splitlines()
    k = next(i for i, line in enumerate(lines) if line.strip().startswith("rule:"))
    lines[k] = f"  rule: if {cond} then tip is cheap"
    path = tmp_path / f"deep-{kind}.fll"
    path.write_text("\n".join(lines) + "\n")
    return path, k + 1


def _deep_fcl(tmp_path: Path, kind: str) -> tuple[Path, int]:
    text = TIPPER[".fcl"].read_text()
    depth = 100_000
    cond = "(" * depth + "service IS poor" + ")" * depth if kind == "parens" else (
        "NOT " * depth + "service IS poor")  # fmt: skip
    lines = text.splitlines()
    k = next(i for i, line in enumerate(lines) if line.strip().upper().startswith("RULE 1"))
    lines[k] = f"    RULE 1 : IF {cond} THEN tip IS cheap;"
    path = tmp_path / f"deep-{kind}.fcl"
    path.write_text("\n".join(lines) + "\n")
    return path, k + 1


@pytest.mark.parametrize("kind", ["parens", "nots"])
@pytest.mark.parametrize("make", [_deep_fll, _deep_fcl], ids=["fll", "fcl"])
def test_deep_nesting_is_one_line_with_file_and_line(tmp_path, make, kind, capsys):
    path, line = make(tmp_path, kind)
    with pytest.raises(FuzzytuneError) as info:
        LOADERS[path.suffix](path)
    message = _one_line(info.value, path, f"nested more than {MAX_NESTING} levels")
    assert message.startswith(f"{path}:{line}: ")
    # and through the CLI: exit 2, one line, no RecursionError
    out = tmp_path / "out.toml"
    assert main(["import", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Recursion" not in err and str(path) in err


def test_a_million_rules_end_quickly_with_one_line(tmp_path):
    text = TIPPER[".fis"].read_text()
    n = 1_000_000
    head = text[: text.index("[Rules]") + len("[Rules]\n")].replace("NumRules=3", f"NumRules={n}")
    path = tmp_path / "million.fis"
    with path.open("w") as fh:
        fh.write(head)
        fh.write("1 1, 1 (1) : 1\n" * n)
    start = time.monotonic()
    with pytest.raises(FuzzytuneError) as info:
        load_fis(path)
    _one_line(info.value, path, f"more than {MAX_RULES} rules")
    assert time.monotonic() - start < 15


@pytest.mark.parametrize("ext", [".fll", ".fcl"])
def test_rule_counts_are_bounded_in_every_format(tmp_path, ext):
    source = TIPPER[ext].read_text()
    if ext == ".fll":
        rule = "  rule: if service is poor then tip is cheap\n"
        text = source + rule * (MAX_RULES + 1)
    else:
        rule = "    RULE 9 : IF service IS poor THEN tip IS cheap;\n"
        cut = source.upper().index("END_RULEBLOCK")
        text = source[:cut] + rule * (MAX_RULES + 1) + source[cut:]
    path = tmp_path / f"many{ext}"
    path.write_text(text)
    convert = {".fll": fll_to_toml, ".fcl": fcl_to_toml}[ext]
    with pytest.raises(FuzzytuneError) as info:
        convert(path)
    _one_line(info.value, path, f"more than {MAX_RULES} rules")


def test_import_writes_with_the_umask_mode(tmp_path):
    """The imported rule file goes through the one safe writer: 0666 & ~umask (not 0600)."""
    out = tmp_path / "tipper.toml"
    old = os.umask(0o022)
    try:
        assert main(["import", str(TIPPER[".fis"]), "--out", str(out)]) == 0
    finally:
        os.umask(old)
    assert out.stat().st_mode & 0o777 == 0o644
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
