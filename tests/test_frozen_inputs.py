"""The frozen runtime refuses non-numbers, reads inputs by name, and loads only sane files.

Families: every scalar path (``step``, ``evaluate_point``, ``evaluate``) against every kind of
non-number (str, bytes, bool, None, arrays, complex, objects); mappings and DataFrames read by
name in any column order, missing/extra/duplicate names refused; files that are FIFOs,
devices, oversized, non-UTF-8 or deeply nested refused in one line without hanging.
"""

from __future__ import annotations

import json
import os
import threading

import numpy as np
import pandas as pd
import pytest
from test_frozen import hand_artifact, naive_multilinear, write

from fuzzytune import frozen
from fuzzytune.errors import EngineError, ExportError

K0 = [0.0, 0.5, 1.0]
K1 = [0.0, 1.0, 2.0, 4.0]
V = np.add.outer(np.array(K0) * 3.0, np.array(K1) ** 2)  # distinct values, asymmetric
NAMES = ["zncc", "depth"]


@pytest.fixture()
def ctrl(tmp_path):
    doc = hand_artifact(
        [K0, K1], V, golden_inputs=[[0.2, 0.3], [0.9, 3.0]], names=NAMES, outputs=["step"]
    )
    return frozen.load(write(tmp_path, doc))


def one_line(err: pytest.ExceptionInfo) -> str:
    msg = str(err.value)
    assert "\n" not in msg
    return msg


NON_NUMBERS = ["0.5", b"0.5", True, False, np.True_, None, [0.5], np.array([0.5]),
               np.array(0.5), 1 + 2j, object(), {"v": 1}]  # fmt: skip


@pytest.mark.parametrize("bad", NON_NUMBERS, ids=lambda v: type(v).__name__)
def test_issue_13_step_refuses_every_non_number(ctrl, bad):
    """step("0.5") and every other non-number raise EngineError naming the input (docs say
    so); the scalar path evaluate_point does the same."""
    with pytest.raises(EngineError, match="'depth' must be a number") as err:
        ctrl.step(zncc=0.5, depth=bad)
    one_line(err)
    with pytest.raises(EngineError, match="'zncc' must be a number"):
        ctrl.evaluate_point([bad, 1.0])


@pytest.mark.parametrize("good", [1, np.float32(1.0), np.int64(1), 1.0], ids=repr)
def test_step_accepts_real_numbers_of_any_type(ctrl, good):
    """int, numpy float/int scalars and float give the same value."""
    want = naive_multilinear([np.array(K0), np.array(K1)], V[..., None], [0.5, 1.0])[0]
    assert ctrl.step(zncc=0.5, depth=good) == pytest.approx(want, abs=1e-12)
    assert ctrl.evaluate_point([0.5, good])[0] == pytest.approx(want, abs=1e-12)


@pytest.mark.parametrize(
    "bad", [[["0.5", "1.0"]], [[True, False]], [[None, 1.0]], [[1 + 1j, 1.0]]], ids=str
)
def test_evaluate_refuses_non_numeric_arrays(ctrl, bad):
    """The vectorized path refuses string/bool/object/complex arrays (numpy would parse the
    strings) in one line."""
    with pytest.raises(EngineError, match="must be real numbers") as err:
        ctrl.evaluate(bad)
    one_line(err)


def test_evaluate_reads_a_mapping_and_a_dataframe_by_name(ctrl):
    """Columns in the other order give the same numbers as the positional array (the issue:
    0.008 instead of 3.278 when a DataFrame was read by position)."""
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 1, 20), rng.uniform(0, 4, 20)])
    want = np.array([naive_multilinear([np.array(K0), np.array(K1)], V[..., None], x) for x in X])
    np.testing.assert_allclose(ctrl.evaluate(X), want, atol=1e-12)
    frame = pd.DataFrame({"depth": X[:, 1], "zncc": X[:, 0]}, index=range(100, 120))
    np.testing.assert_allclose(ctrl.evaluate(frame), want, atol=1e-12)
    mapping = {"depth": X[:, 1], "zncc": X[:, 0]}
    np.testing.assert_allclose(ctrl.evaluate(mapping), want, atol=1e-12)
    one = ctrl.evaluate({"depth": 1.0, "zncc": 0.5})
    assert one.shape == (1,)
    assert one[0] == pytest.approx(ctrl.step(zncc=0.5, depth=1.0), abs=1e-12)


@pytest.mark.parametrize(
    ("given", "words"),
    [
        ({"zncc": [0.5]}, "missing depth"),
        ({"zncc": [0.5], "depth": [1.0], "speed": [1.0]}, "unexpected speed"),
        ({"ZNCC": [0.5], "depth": [1.0]}, "missing zncc; unexpected ZNCC"),
    ],
)
def test_evaluate_by_name_refuses_missing_and_extra_names(ctrl, given, words):
    """A missing or an extra name is refused, for mappings and DataFrames alike."""
    for form in (given, pd.DataFrame(given)):
        with pytest.raises(EngineError, match=words) as err:
            ctrl.evaluate(form)
        one_line(err)


def test_evaluate_refuses_mismatched_lengths_and_string_columns(ctrl):
    with pytest.raises(EngineError, match="different lengths"):
        ctrl.evaluate({"zncc": [0.1, 0.2], "depth": [1.0, 2.0, 3.0]})
    with pytest.raises(EngineError, match="'depth' must be real numbers"):
        ctrl.evaluate(pd.DataFrame({"zncc": [0.1], "depth": ["1.0"]}))


# ---- the loader ---------------------------------------------------------------------------
def test_loader_refuses_a_fifo_without_hanging(tmp_path):
    """A named pipe is refused from its stat, before opening (no writer ever comes)."""
    fifo = tmp_path / "pipe.json"
    os.mkfifo(fifo)
    done = []

    def attempt():
        try:
            frozen.load(fifo)
        except ExportError as err:
            done.append(str(err))

    t = threading.Thread(target=attempt, daemon=True)
    t.start()
    t.join(10)
    assert done and "not a regular file" in done[0]


def test_loader_refuses_devices_and_directories(tmp_path):
    for path in ("/dev/zero", tmp_path):
        with pytest.raises(ExportError, match="not a regular file") as err:
            frozen.load(path)
        one_line(err)


def test_loader_refuses_an_oversized_file_before_reading(tmp_path, monkeypatch):
    """The size is checked before reading (a sparse file: no disk, no memory used)."""
    big = tmp_path / "big.json"
    with open(big, "wb") as fh:
        fh.truncate(frozen.MAX_ARTIFACT_BYTES + 1)
    with pytest.raises(ExportError, match="byte limit") as err:
        frozen.load(big)
    one_line(err)


@pytest.mark.parametrize("encoding", ["utf-16", "latin-1"])
def test_loader_refuses_non_utf8(tmp_path, encoding):
    doc = hand_artifact([K0, K1], V, golden_inputs=[[0.2, 0.3]], names=["zncç", "depth"])
    path = tmp_path / "enc.json"
    path.write_bytes(json.dumps(doc, ensure_ascii=False).encode(encoding))
    with pytest.raises(ExportError, match="not UTF-8") as err:
        frozen.load(path)
    one_line(err)


@pytest.mark.parametrize("depth", [250, 100_000])
def test_loader_refuses_deep_nesting(tmp_path, depth):
    """Nesting beyond the limit (and far beyond the recursion limit) is one line."""
    path = tmp_path / "deep.json"
    path.write_text(
        '{"format": "fuzzytune-frozen-controller", "x": ' + "[" * depth + "]" * depth + "}"
    )
    with pytest.raises(ExportError, match="nested deeper") as err:
        frozen.load(path)
    one_line(err)
