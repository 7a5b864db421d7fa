"""fuzzytune._files: safe reading and writing of user files, in families of bad inputs."""

from __future__ import annotations

import os
import socket
import threading

import pytest

from fuzzytune import _files
from fuzzytune.errors import DatasetError, FuzzytuneError, SpecError


def _one_line(err: pytest.ExceptionInfo) -> str:
    text = str(err.value)
    assert "\n" not in text
    return text


# --- sizes -------------------------------------------------------------------------------------


@pytest.mark.parametrize("size", [0, 1, 99, 100])
def test_sizes_up_to_the_limit_are_read_whole(tmp_path, size):
    path = tmp_path / "f.bin"
    path.write_bytes(bytes(range(256)) * (size // 256) + bytes(range(size % 256)))
    assert _files.read_bytes(path, what="thing", max_bytes=100) == path.read_bytes()


@pytest.mark.parametrize("size", [101, 102, 10_000])
def test_sizes_over_the_limit_are_refused_with_the_numbers(tmp_path, size):
    path = tmp_path / "big.bin"
    path.write_bytes(b"x" * size)
    with pytest.raises(DatasetError) as err:
        _files.read_bytes(path, what="steps file", max_bytes=100, error=DatasetError)
    line = _one_line(err)
    assert line.startswith(f"{path}: steps file: ")
    assert f"{size} bytes" in line and "at most 100 bytes" in line


def test_a_sparse_huge_file_is_refused_from_its_size_without_reading(tmp_path):
    path = tmp_path / "sparse.toml"
    with open(path, "wb") as fh:
        fh.truncate(2 * 1024**3)  # 2 GB of holes: reading it would take seconds and memory
    with pytest.raises(FuzzytuneError, match="at most 1024 bytes"):
        _files.read_text(path, what="rule file", max_bytes=1024)


def test_stream_reading_is_bounded_too(tmp_path):
    path = tmp_path / "s"
    path.write_bytes(b"a" * 50)
    with open(path, "rb") as fh:
        assert _files.read_stream_bytes(fh, what="rule file", max_bytes=50) == b"a" * 50
    with open(path, "rb") as fh, pytest.raises(FuzzytuneError, match="<stdin>: rule file: more"):
        _files.read_stream_bytes(fh, what="rule file", max_bytes=49)


# --- encodings ---------------------------------------------------------------------------------


def test_utf8_with_and_without_bom(tmp_path):
    path = tmp_path / "t.txt"
    path.write_bytes("\ufeffhé = 1\n".encode())
    assert _files.read_text(path, what="x", max_bytes=100) == "hé = 1\n"
    path.write_bytes("hé\r\n".encode())
    assert _files.read_text(path, what="x", max_bytes=100) == "hé\r\n"


@pytest.mark.parametrize(
    ("encoding", "name"),
    [
        ("utf-16", "UTF-16-LE"),
        ("utf-16-be", None),
        ("utf-32", "UTF-32-LE"),
    ],
)
def test_utf16_and_utf32_are_refused_naming_the_encoding(tmp_path, encoding, name):
    path = tmp_path / "t.toml"
    path.write_bytes("a = 1\n".encode(encoding))  # utf-16-be has no BOM: its NULs give it away
    with pytest.raises(SpecError) as err:
        _files.read_text(path, what="tune spec", max_bytes=100, error=SpecError)
    line = _one_line(err)
    assert line.startswith(f"{path}: tune spec: ")
    assert "expected UTF-8" in line
    if name:
        assert name in line
    else:
        assert "NUL byte at byte 0 (line 1)" in line


@pytest.mark.parametrize(
    ("data", "offset", "line"),
    [
        (b"\xff", 0, 1),
        (b"ok\nok\n\xe9t\xe9\n", 6, 3),  # Latin-1 'été'
        (b"abc\xc3", 3, 1),  # truncated sequence at the end
        (b"\xef\xbb\xbfa\n\x80", 5, 2),  # after a BOM: offsets count the BOM
        (b"a\xed\xa0\x80", 1, 1),  # an encoded surrogate is not UTF-8
    ],
)
def test_invalid_utf8_names_byte_offset_and_line(tmp_path, data, offset, line):
    path = tmp_path / "bad.json"
    path.write_bytes(data)
    with pytest.raises(FuzzytuneError) as err:
        _files.read_text(path, what="manifest", max_bytes=100)
    assert f"invalid UTF-8 at byte {offset} (line {line})" in _one_line(err)


# --- special files -----------------------------------------------------------------------------


def test_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    result: list[BaseException] = []

    def attempt():
        try:
            _files.read_bytes(fifo, what="rule file", max_bytes=10)
        except FuzzytuneError as err:
            result.append(err)

    thread = threading.Thread(target=attempt, daemon=True)
    thread.start()
    thread.join(timeout=10)
    assert not thread.is_alive(), "reading a FIFO blocked"
    assert "named pipe" in str(result[0])


@pytest.mark.parametrize("device", ["/dev/zero", "/dev/null"])
def test_devices_are_refused(device):
    if not os.path.exists(device):
        pytest.skip(f"{device} missing")
    with pytest.raises(FuzzytuneError, match=f"^{device}: artifact: is a device"):
        _files.read_bytes(device, what="artifact", max_bytes=10)


def test_directory_socket_missing_and_nul_are_refused(tmp_path):
    with pytest.raises(FuzzytuneError, match="is a directory; expected a regular file"):
        _files.read_bytes(tmp_path, what="x", max_bytes=10)
    sock_path = tmp_path / "s.sock"
    sock = socket.socket(socket.AF_UNIX)
    try:
        sock.bind(str(sock_path))
        with pytest.raises(FuzzytuneError, match="is a socket"):
            _files.read_bytes(sock_path, what="x", max_bytes=10)
    finally:
        sock.close()
    with pytest.raises(FuzzytuneError, match="no such file"):
        _files.read_bytes(tmp_path / "missing", what="x", max_bytes=10)
    with pytest.raises(FuzzytuneError, match="NUL byte"):
        _files.read_bytes(str(tmp_path / "a\x00b"), what="x", max_bytes=10)
    with pytest.raises(FuzzytuneError, match="a parent of the path is not a directory"):
        (tmp_path / "file").write_text("x")
        _files.read_bytes(tmp_path / "file" / "child", what="x", max_bytes=10)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads everything")
def test_unreadable_file_is_refused(tmp_path):
    path = tmp_path / "secret"
    path.write_text("x")
    path.chmod(0)
    with pytest.raises(FuzzytuneError, match="permission denied"):
        _files.read_bytes(path, what="x", max_bytes=10)


# --- nesting -----------------------------------------------------------------------------------


@pytest.mark.parametrize("depth", [1, 10, 64])
def test_toml_nesting_up_to_the_limit_parses(depth):
    text = "a = " + "[" * depth + "1" + "]" * depth + "\n"
    data = _files.parse_toml(text, source="r.toml")
    inner = data["a"]
    for _ in range(depth - 1):
        inner = inner[0]
    assert inner == [1]


@pytest.mark.parametrize(
    "text",
    [
        "a = " + "[" * 65 + "]" * 65,
        "a = " + "{b = " * 65 + "1" + "}" * 65,
        "a = " + "[" * 100_000,  # unterminated and deep: the depth check comes first
        "x = 1\n" + "a = " + "[{b = " * 40 + "1" + "}]" * 40,
    ],
    ids=["arrays", "inline-tables", "unterminated", "mixed"],
)
def test_deep_toml_is_refused_with_its_place(text):
    with pytest.raises(SpecError) as err:
        _files.parse_toml(text, source="r.toml", what="rule file", error=SpecError)
    line = _one_line(err)
    assert line.startswith("r.toml:") and "more than 64 levels" in line
    assert err.value.issues[0].line is not None


def test_deep_toml_from_dotted_keys_and_headers_is_refused():
    dotted = "a" + ".a" * 100 + " = 1\n"
    header = "[" + ".".join(["t"] * 100) + "]\nx = 1\n"
    for text in (dotted, header):
        with pytest.raises(FuzzytuneError, match="dotted keys or table headers"):
            _files.parse_toml(text, source="s.toml")


def test_brackets_inside_toml_strings_and_comments_do_not_count():
    text = (
        "a = '" + "[" * 200 + "'\n"
        'b = "' + "{" * 200 + '\\""\n'
        "# " + "[" * 200 + "\n"
        'c = """\n' + "[" * 200 + '\n"""\n'
        "d = '''" + "{" * 200 + "'''\n"
    )
    data = _files.parse_toml(text, source="s.toml")
    assert data["a"] == "[" * 200 and data["b"] == "{" * 200 + '"'


def test_toml_syntax_error_has_line_and_column():
    with pytest.raises(SpecError) as err:
        _files.parse_toml("a = 1\nb = = 2\n", source="x.toml", what="split file", error=SpecError)
    assert _one_line(err).startswith("x.toml:2: split file: TOML syntax error: ")
    assert str(err.value).endswith("(column 5)")
    assert err.value.issues[0].line == 2


@pytest.mark.parametrize("depth", [65, 1000, 200_000])
def test_deep_json_is_refused(depth):
    texts = {65: "[" * depth + "]" * depth, 321: '{"a":' * depth + "1" + "}" * depth}
    for col, text in texts.items():
        with pytest.raises(DatasetError) as err:
            _files.parse_json(text, source="m.json", what="manifest", error=DatasetError)
        line = _one_line(err)
        assert line.startswith("m.json:1: manifest: arrays/tables nested more than 64")
        assert f"(column {col})" in line


def test_json_strings_with_brackets_and_escapes_do_not_count():
    text = '{"a": "' + "[" * 300 + '\\"]", "b": [[1]]}'
    assert _files.parse_json(text, source="m.json")["b"] == [[1]]


def test_json_errors_are_one_line():
    pattern = r"^m.json:2: meta: JSON syntax error: .* \(column 5\)$"
    with pytest.raises(FuzzytuneError, match=pattern):
        _files.parse_json('{"a":\n  1 2}', source="m.json", what="meta")
    with pytest.raises(FuzzytuneError, match="invalid JSON: .*(digits|limit)"):
        _files.parse_json("[" + "9" * 5000 + "]", source="m.json", what="meta")
    with pytest.raises(FuzzytuneError, match="NaN is not valid JSON"):
        _files.parse_json("[NaN]", source="m.json", allow_nan=False)
    assert _files.parse_json("[Infinity]", source="m.json")[0] == float("inf")


def test_load_helpers_combine_the_checks(tmp_path):
    path = tmp_path / "a.json"
    path.write_text('{"a": [1, 2]}')
    assert _files.load_json(path, what="meta") == {"a": [1, 2]}
    path = tmp_path / "a.toml"
    path.write_bytes(b"\xef\xbb\xbfa = [1]\n")
    assert _files.load_toml(path) == {"a": [1]}
    with pytest.raises(FuzzytuneError, match="at most 3 bytes"):
        _files.load_toml(path, max_bytes=3)


# --- writing and symlinks ----------------------------------------------------------------------


def test_atomic_write_replaces_and_leaves_no_temp_files(tmp_path):
    target = tmp_path / "out.json"
    _files.atomic_write(target, "one")
    _files.atomic_write(target, b"two")
    assert target.read_bytes() == b"two"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
    mode = target.stat().st_mode & 0o777
    assert mode == 0o666 & ~_files._current_umask()


def test_atomic_write_never_follows_a_planted_symlink(tmp_path):
    victim = tmp_path / "victim"
    victim.write_text("keep me")
    # planted at the fixed names a naive writer would use, and at the target itself
    for name in ("out.json.tmp", ".out.json.tmp", "out.tmp"):
        (tmp_path / name).symlink_to(victim)
    target = tmp_path / "out.json"
    target.symlink_to(victim)
    _files.atomic_write(target, "new")
    assert victim.read_text() == "keep me"
    assert not target.is_symlink() and target.read_text() == "new"


def test_atomic_write_failures_are_one_line(tmp_path):
    with pytest.raises(FuzzytuneError, match="does not exist"):
        _files.atomic_write(tmp_path / "no" / "x", "a")
    with pytest.raises(FuzzytuneError, match="is a directory"):
        _files.atomic_write(tmp_path, "a")


def test_check_output_refuses_inputs_in_every_relation(tmp_path):
    rule = tmp_path / "rules" / "mine.toml"
    rule.parent.mkdir()
    rule.write_text("x")
    rec = tmp_path / "rec"
    (rec / "frames").mkdir(parents=True)
    link = tmp_path / "link.toml"
    link.symlink_to(rule)
    hard = tmp_path / "hard.toml"
    os.link(rule, hard)
    cases = {
        rule: "is an input",
        tmp_path / "rules" / ".." / "rules" / "mine.toml": "is an input",
        link: "is an input",
        hard: "is an input",
        rec / "frames" / "000000_left.png": "inside the input folder",
        rec: "is an input",
        tmp_path: "contains the input",
    }
    for out, expected in cases.items():
        with pytest.raises(FuzzytuneError, match=expected):
            _files.check_output(out, inputs=[rule, rec], force=True, what="--out")


def test_check_output_existing_files_need_force(tmp_path):
    existing = tmp_path / "old.json"
    existing.write_text("{}")
    with pytest.raises(FuzzytuneError, match="exists; pass --force"):
        _files.check_output(existing, inputs=[], force=False)
    assert _files.check_output(existing, inputs=[], force=True) == existing
    assert _files.check_output(tmp_path / "new.json", inputs=[], force=False)
    with pytest.raises(FuzzytuneError, match="is a folder"):
        _files.check_output(tmp_path, inputs=[], force=True)
    assert _files.check_output(tmp_path, inputs=[], force=False, folder=True) == tmp_path
    with pytest.raises(FuzzytuneError, match="not a folder"):
        _files.check_output(existing, inputs=[], force=True, folder=True)


@pytest.mark.parametrize(
    ("text", "path"),
    [
        ("a = 9223372036854775808\n", "a"),
        ("[t]\nb = [1, -9223372036854775809]\n", "t.b[1]"),
        ("c = { d = 1" + "0" * 400 + " }\n", "c.d"),
    ],
)
def test_toml_integers_beyond_int64_are_refused_with_their_key(text, path):
    with pytest.raises(SpecError) as err:
        _files.parse_toml(text, source="s.toml", what="tune spec", error=SpecError)
    assert f"s.toml: tune spec: {path}: expected an integer from -2**63" in _one_line(err)
    assert _files.parse_toml("a = 9223372036854775807\nb = -9223372036854775808\n", source="s")


def test_json_integer_bits_are_opt_in():
    big = '{"rng": {"state": 340282366920938463463374607431768211455}}'
    assert _files.parse_json(big, source="ck.json")["rng"]["state"] == 2**128 - 1
    with pytest.raises(FuzzytuneError, match=r"rng.state: expected an integer .* got an integer"):
        _files.parse_json(big, source="m.json", int_bits=64)
    assert _files.find_problem({"a": [[1]]}, max_depth=1) == (
        "a[0]",
        "tables/arrays nested more than 1 levels deep (dotted keys or table headers); "
        "expected at most 1",
    )


def test_check_file_checks_without_reading(tmp_path):
    path = tmp_path / "a.json"
    path.write_bytes(b"x" * 10)
    assert _files.check_file(path, what="artifact", max_bytes=10) == 10
    with pytest.raises(FuzzytuneError, match="10 bytes; expected at most 9 bytes"):
        _files.check_file(path, what="artifact", max_bytes=9)
    with pytest.raises(FuzzytuneError, match="is a directory"):
        _files.check_file(tmp_path, what="artifact", max_bytes=9)
    os.mkfifo(tmp_path / "p")
    with pytest.raises(FuzzytuneError, match="named pipe"):
        _files.check_file(tmp_path / "p", what="artifact", max_bytes=9)


def test_is_inside_resolves_symlinks_and_dotdot(tmp_path):
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "link").symlink_to(tmp_path / "a")
    assert _files.is_inside(tmp_path / "link" / "b" / "x", tmp_path / "a")
    assert _files.is_inside(tmp_path / "a", tmp_path / "a")
    assert not _files.is_inside(tmp_path / "a" / ".." / "c", tmp_path / "a")
    assert not _files.is_inside(tmp_path / "ab", tmp_path / "a")  # a prefix is not a parent


def test_new_files_get_the_umask_permissions(tmp_path):
    old = os.umask(0o027)
    try:
        _files._umask = None  # re-read
        _files.atomic_write(tmp_path / "f", "x")
        assert (tmp_path / "f").stat().st_mode & 0o777 == 0o640 == _files.new_file_mode()
    finally:
        os.umask(old)
        _files._umask = None


def test_strict_json_is_readable_by_any_json_reader(tmp_path):
    """NaN/inf become null, numpy values Python ones, paths strings: allow_nan=False accepts it."""
    import json
    import math

    import numpy as np

    value = {
        "nan": math.nan,
        "inf": -math.inf,
        "arr": np.array([1.5, np.nan]),
        "n": np.int64(3),
        "p": tmp_path,
        1: (True, None),
    }
    text = json.dumps(_files.strict_json(value), allow_nan=False)
    assert json.loads(text) == {
        "nan": None,
        "inf": None,
        "arr": [1.5, None],
        "n": 3,
        "p": str(tmp_path),
        "1": [True, None],
    }


@pytest.mark.parametrize("writer", ["atomic_write", "atomic_write_with"])
def test_a_full_disk_names_the_target_and_keeps_the_old_file(tmp_path, writer):
    import resource
    import subprocess
    import sys

    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    # RLIMIT_FSIZE (``ulimit -f``) in a child: the write fails with EFBIG "File too large"
    code = (
        "import sys; from fuzzytune import _files\n"
        f"w = _files.{writer}\n"
        "data = b'x' * 100_000\n"
        "arg = data if w is _files.atomic_write else (lambda fh: fh.write(data))\n"
        "try:\n"
        f"    w({str(target)!r}, arg)\n"
        "except _files.FuzzytuneError as err:\n"
        "    print(err); sys.exit(2)\n"
    )

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    res = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, preexec_fn=limit, timeout=60
    )
    assert res.returncode == 2, res.stderr
    assert res.stdout.strip() == f"{target}: output file: cannot write: File too large"
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["out.bin"]


def test_atomic_write_with_streams_with_the_umask_mode_and_cleans_up_on_interrupt(tmp_path):
    target = tmp_path / "t.bin"
    old = os.umask(0o022)
    try:
        _files.atomic_write_with(target, lambda fh: fh.write(b"abc"), fsync=False)
    finally:
        os.umask(old)
    assert target.read_bytes() == b"abc" and target.stat().st_mode & 0o777 == 0o644

    def interrupted(fh) -> None:
        fh.write(b"half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        _files.atomic_write_with(target, interrupted)
    assert target.read_bytes() == b"abc" and [p.name for p in tmp_path.iterdir()] == ["t.bin"]
    victim = tmp_path / "victim"
    victim.write_bytes(b"keep")
    (tmp_path / "link").symlink_to(victim)
    _files.atomic_write_with(tmp_path / "link", lambda fh: fh.write(b"new"))
    assert victim.read_bytes() == b"keep" and not (tmp_path / "link").is_symlink()


# --- a folder replaced whole (the demo's) ------------------------------------------------------


def _tree(folder):
    return {
        str(p.relative_to(folder)): (os.readlink(p) if p.is_symlink() else p.read_bytes())
        for p in sorted(folder.rglob("*"))
        if p.is_symlink() or p.is_file()
    }


def _earlier(tmp_path):
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    (out / "index.html").write_text("old\n")
    (out / "plots" / "a.png").write_bytes(b"old png")
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    victim_dir = tmp_path / "victim-dir"
    victim_dir.mkdir()
    (victim_dir / "keep.csv").write_text("keep\n")
    (out / "summary.json").symlink_to(victim)
    (out / "sweep").symlink_to(victim_dir, target_is_directory=True)
    return out, victim, victim_dir


OWNED = ("index.html", "plots", "summary.json", "sweep")


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_a_complete_folder_takes_the_old_ones_place_links_removed_as_links(
    tmp_path, monkeypatch, exchange
):
    out, victim, victim_dir = _earlier(tmp_path)
    if not exchange:  # a file system (or OS) that cannot swap two paths in one step
        monkeypatch.setattr(_files, "_exchange", lambda a, b: False)
    with _files.StagedFolder(out, owned=OWNED) as stage:
        assert stage.parent == out.parent and stage.name.startswith(".out.fuzzytune-stage-")
        (stage / "index.html").write_text("new\n")
        assert _tree(out)["index.html"] == b"old\n"  # nothing visible before the end
    assert _tree(out) == {"index.html": b"new\n"}
    assert victim.read_text() == "precious\n" and (victim_dir / "keep.csv").is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "victim-dir", "victim.txt"]


@pytest.mark.parametrize("failure", [FuzzytuneError("bad"), OSError(27, "File too large"),
                                     KeyboardInterrupt()])  # fmt: skip
def test_a_failed_run_leaves_the_old_folder_exactly_and_no_staging(tmp_path, failure):
    out, _, _ = _earlier(tmp_path)
    before = _tree(out)
    with pytest.raises(type(failure)), _files.StagedFolder(out, owned=OWNED) as stage:
        (stage / "index.html").write_text("half")
        raise failure
    assert _tree(out) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out", "victim-dir", "victim.txt"]


def test_a_new_folder_is_made_by_one_rename(tmp_path):
    out = tmp_path / "new" / "out"
    with _files.StagedFolder(out, owned=OWNED) as stage:
        (stage / "index.html").write_text("new\n")
    assert _tree(out) == {"index.html": b"new\n"}
    assert [p.name for p in out.parent.iterdir()] == ["out"]


def test_a_folder_with_other_entries_or_around_the_cwd_is_refused(tmp_path, monkeypatch):
    out, _, _ = _earlier(tmp_path)
    (out / "notes.txt").write_text("mine\n")
    with pytest.raises(FuzzytuneError) as err:
        _files.StagedFolder(out, owned=OWNED, what="--out")
    line = _one_line(err)
    assert line.startswith(f"{out}: --out: holds entries") and "notes.txt" in line
    (out / "notes.txt").unlink()
    monkeypatch.chdir(out / "plots")
    with pytest.raises(FuzzytuneError) as err:
        _files.StagedFolder(out, owned=OWNED, what="--out")
    assert "is the current folder or holds it" in _one_line(err)
    (tmp_path / "file").write_text("x")
    with pytest.raises(FuzzytuneError) as err:
        _files.StagedFolder(tmp_path / "file", owned=OWNED)
    assert "exists and is not a folder" in _one_line(err)


def test_a_linked_folder_keeps_its_link_and_a_killed_runs_staging_is_removed(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    (real / "index.html").write_text("old\n")
    link = tmp_path / "out"
    link.symlink_to(real, target_is_directory=True)
    dead = tmp_path / ".real.fuzzytune-stage-999999999-abc"  # no such process
    dead.mkdir()
    alive = tmp_path / f".real.fuzzytune-stage-{os.getppid()}-abc"  # a running process
    alive.mkdir()
    with _files.StagedFolder(link, owned=OWNED) as stage:
        (stage / "index.html").write_text("new\n")
    assert link.is_symlink() and (link / "index.html").read_text() == "new\n"
    assert not dead.exists() and alive.is_dir()
