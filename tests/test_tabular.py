"""Tabular logs as data: the data description, derived features, splits by episode, bad files."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from fuzzytune.errors import DatasetError
from fuzzytune.tabular import load_description, load_log
from fuzzytune.tabular.description import Feature, parse_description
from fuzzytune.tabular.table import derive

ROOT = Path(__file__).resolve().parents[1]
AUTO_MPG = ROOT / "datasets" / "auto-mpg" / "auto-mpg.data.toml"


def _write(tmp_path: Path, csv: str, toml: str) -> Path:
    (tmp_path / "log.csv").write_text(csv)
    desc = tmp_path / "log.data.toml"
    desc.write_text(toml)
    return desc


LOG = "run,t_s,e,u\n" + "".join(
    f"{r},{0.5 * k},{(i + 1) * (k + 1)},{0.1 * k}\n" for i, r in enumerate("abcd") for k in range(4)
)
DESC = """
[data]
files = ["log.csv"]
episode = "run"
time = "t_s"

[inputs]
e = "e"
de = { column = "e", op = "diff", lag = 1 }
rate = { column = "e", op = "rate" }
ie = { column = "e", op = "integral" }
prev = { column = "e", op = "lag", lag = 2 }

[targets]
u = "u"
"""


def test_derived_features_by_hand_and_never_across_episodes(tmp_path):
    d = load_log(_write(tmp_path, LOG, DESC))
    assert d.inputs == ("e", "de", "rate", "ie", "prev") and d.targets == ("u",)
    # episode "b": e = 2, 4, 6, 8 at t = 0, .5, 1, 1.5
    b = d.episode == "b"
    X = d.X[b]
    assert X[:, 0].tolist() == [2, 4, 6, 8]
    assert X[:, 1].tolist() == [0, 2, 2, 2]  # diff: 0 at the episode's start
    assert X[:, 2].tolist() == [0, 4, 4, 4]  # rate: 2 / 0.5 s
    assert X[:, 3].tolist() == pytest.approx([0, 1.5, 4.0, 7.5])  # trapezoid
    assert X[:, 4].tolist() == [2, 2, 2, 4]  # lag 2, held at the first value
    assert d.Y[b, 0].tolist() == pytest.approx([0, 0.1, 0.2, 0.3])


def test_derive_matches_a_loop_on_random_episodes():
    rng = np.random.default_rng(3)
    ep = np.repeat(np.arange(5), rng.integers(1, 9, 5)).astype(str)
    x = rng.normal(size=ep.size)
    t = np.cumsum(rng.uniform(0.1, 1.0, ep.size))
    for op in ("lag", "diff", "rate", "integral"):
        got = derive(Feature("x", op, 2), x, ep, t)
        want = np.empty_like(x)
        for i in range(x.size):
            start = i
            while start > 0 and ep[start - 1] == ep[i]:
                start -= 1
            j = max(i - 2, start)
            if op == "lag":
                want[i] = x[j]
            elif op == "diff":
                want[i] = x[i] - x[j]
            elif op == "rate":
                want[i] = 0.0 if i == j else (x[i] - x[j]) / (t[i] - t[j])
            else:
                want[i] = sum(
                    0.5 * (x[k] + x[k - 1]) * (t[k] - t[k - 1]) for k in range(start + 1, i + 1)
                )
        assert np.allclose(got, want, atol=1e-12), op


def test_splits_are_by_episode(tmp_path):
    odd_even = load_log(_write(tmp_path, LOG, DESC))
    assert dict(
        zip(*np.unique(odd_even.episode[odd_even.split == "train"], return_counts=True))
    ) == {
        "a": 4,
        "c": 4,
    }
    frac = load_log(_write(tmp_path, LOG, DESC + '[split]\nmethod = "fraction"\nfraction = 0.5\n'))
    for e in frac.episodes:
        assert len(set(frac.split[frac.episode == e])) == 1
    assert sorted(set(frac.split)) == ["test", "train"]
    lists = DESC + '[split]\nmethod = "episodes"\ntrain = ["a", "b", "c"]\ntest = ["d"]\n'
    ep = load_log(_write(tmp_path, LOG, lists))
    assert set(ep.episode[ep.split == "test"]) == {"d"}
    folds = list(odd_even.kfold(4))
    assert len(folds) == 4
    for fit, held in folds:
        assert not set(fit.episode) & set(held.episode)
        assert fit.n + held.n == odd_even.n


def test_split_column_must_be_constant_per_episode(tmp_path):
    csv = "run,x,y,side\na,1,1,train\na,2,2,test\nb,1,1,test\n"
    toml = (
        '[data]\nfiles = ["log.csv"]\nepisode = "run"\n[inputs]\nx = "x"\n[targets]\ny = "y"\n'
        '[split]\nmethod = "column"\ncolumn = "side"\n'
    )
    with pytest.raises(DatasetError, match=r"log\.csv: line 3: episode 'a' is in train and test"):
        load_log(_write(tmp_path, csv, toml))


def test_auto_mpg_is_the_matlab_split():
    d = load_log(AUTO_MPG)
    assert d.n == 392  # 406 rows, 14 with a missing value dropped
    assert d.inputs == ("cylinders", "displacement", "horsepower", "weight", "acceleration", "year")
    train, test = d.part("train"), d.part("test")
    assert (train.n, test.n) == (196, 196)
    assert train.X[0].tolist() == [8, 307, 130, 3504, 12, 1970]  # the first row trains
    assert test.X[0].tolist() == [8, 350, 165, 3693, 11.5, 1970]  # the second validates


@pytest.mark.parametrize(
    ("csv", "toml", "message"),
    [
        (
            "x,y\n1,2\n",
            '[data]\nfiles = ["log.csv"]\n[inputs]\nx = "z"\n',
            r"log\.csv: no column 'z'",
        ),
        (
            "x,y\n1,2\nabc,3\n",
            '[data]\nfiles = ["log.csv"]\ndropna = false\n[inputs]\nx = "x"\n',
            r"log\.csv: line 3, column 'x': expected a finite number, got 'abc'",
        ),
        (
            "x,y\n1,2\n",
            '[data]\nfiles = ["log.csv"]\n[inputs]\nx = { column = "x", op = "square" }\n',
            r"log\.data\.toml:4: inputs\.x\.op: expected one of value, lag, diff",
        ),
        (
            "x,y\n1,2\n",
            '[data]\nfiles = ["log.csv"]\nepisode = "@file"\n'
            '[inputs]\nx = { column = "x", op = "rate" }\n',
            r"inputs\.x\.op: rate needs time: give data\.time",
        ),
        (
            "x,y\n1,2\n",
            '[data]\nfiles = ["log.csv"]\n[inputs]\nx = { column = "x", op = "diff" }\n',
            r"inputs\.x\.op: diff looks back along an episode: give data\.episode",
        ),
        (
            "x,y\n1,2\n",
            '[data]\nfiles = ["nope.csv"]\n[inputs]\nx = "x"\n',
            r"nope\.csv: data table",
        ),
        (
            "x,y\n1,2\n",
            '[data]\nfiles = ["log.txt"]\n[inputs]\nx = "x"\n',
            r"expected \.csv or \.parquet",
        ),
        (
            "x,y\n1,2\n",
            '[data]\nfiles = ["log.csv"]\nmystery = 1\n[inputs]\nx = "x"\n',
            r"data\.mystery: unknown key",
        ),
        (
            "t,x\n0,1\n1,2\n0.5,3\n",
            '[data]\nfiles = ["log.csv"]\nepisode = "@file"\ntime = "t"\n[inputs]\nx = "x"\n',
            r"log\.csv: line 4, column 't': time must increase",
        ),
    ],
)
def test_bad_logs_are_one_line_naming_file_and_place(tmp_path, csv, toml, message):
    desc = _write(tmp_path, csv, toml)
    with pytest.raises(DatasetError, match=message) as info:
        load_log(desc, inputs=["x"])
    assert "\n" not in str(info.value)


def test_a_fifo_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "log.csv"
    os.mkfifo(fifo)
    desc = tmp_path / "d.data.toml"
    desc.write_text('[data]\nfiles = ["log.csv"]\n[inputs]\nx = "x"\n')
    with pytest.raises(DatasetError, match="FIFO"):
        load_log(desc)


def test_an_input_the_description_does_not_feed_is_named(tmp_path):
    desc = _write(tmp_path, "x,y\n1,2\n", '[data]\nfiles = ["log.csv"]\n[inputs]\nx = "x"\n')
    with pytest.raises(DatasetError, match=r"inputs\.speed: the rule file's input 'speed'"):
        load_log(desc, inputs=["x", "speed"])


def test_description_from_text_resolves_globs(tmp_path):
    for i in range(3):
        (tmp_path / f"day{i}.csv").write_text("x\n1\n")
    d = parse_description('[data]\nfiles = ["day*.csv"]\n[inputs]\nx = "x"\n', base=tmp_path)
    assert [p.name for p in d.files] == ["day0.csv", "day1.csv", "day2.csv"]
    assert load_description(AUTO_MPG).targets == {"mpg": "mpg"}
