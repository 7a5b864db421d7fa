"""Chained rule bases (``Rule.stage``) through ``fuzzytune eval``, ``plot`` and ``export``.

The reference is :class:`fuzzytune.engines.chain.ChainEngine` (itself proved against
pyfuzzylite and the .fld tables in tests/test_chain.py) and, independently, fuzzylite's own
.fld reference tables of its chained examples (SimpleDimmerChained, SimpleDimmerInverse):
every path — the CLI's eval and plot, the frozen table, the frozen rule-base artifact
(vectorized and scalar), the C compiled with ``-std=c99 -Wall -Wextra -Werror -pedantic`` —
agrees with ChainEngine (to 1e-9 of the range; the table to its stated bound) and with the
.fld (to one sampling step of fuzzylite). The C of every controller is compiled once.
"""

from __future__ import annotations

import copy
import ctypes
import dataclasses
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from _interchange import CORPUS, fld_resolution, fld_table
from test_chain import random_chain

from fuzzytune import frozen
from fuzzytune.cli.main import main
from fuzzytune.engines import engine_for
from fuzzytune.engines.chain import ChainEngine
from fuzzytune.errors import EngineError, ExportError, SpecError
from fuzzytune.export.c import export_c
from fuzzytune.export.freeze import freeze
from fuzzytune.formats.fcl import load_fcl
from fuzzytune.formats.fll import load_fll
from fuzzytune.formats.toml import dumps_rulebase
from fuzzytune.rulebase.chain import refuse_chained
from fuzzytune.rulebase.model import RuleBase

FL6 = CORPUS / "fuzzylite-6.0" / "mamdani"
#: (name, the fuzzylite file imported, its .fld reference table)
DIMMERS = [
    ("chained", FL6 / "SimpleDimmerChained.fll"),
    ("inverse", FL6 / "SimpleDimmerInverse.fcl"),
]
CC = shutil.which("cc") or shutil.which("gcc")
FLAGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1"]  # -O1: gcc's flow warnings


def _import(path: Path) -> RuleBase:
    """The imported file, its outputs defaulting to the range's low end where no rule fires
    (fuzzylite: NaN; only at Ambient = 0 and 1, left out of every comparison)."""
    rb = load_fll(path) if path.suffix == ".fll" else load_fcl(path)
    assert rb.chained
    outs = tuple(dataclasses.replace(v, default=v.range[0]) for v in rb.outputs)
    return rb.replace(outputs=outs)


def _fld(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """The .fld rows where fuzzylite gave numbers: inputs, outputs and one sampling step."""
    fld = path.with_suffix(".fld")
    _, table = fld_table(fld)
    fired = ~np.isnan(table[:, 1:]).any(axis=1)
    return table[fired, :1], table[fired, 1:], 1.0 / fld_resolution(fld)


@pytest.fixture(scope="module")
def dimmers(tmp_path_factory):
    """Per dimmer: the rule base, its TOML file and the .fld rows."""
    d = tmp_path_factory.mktemp("dimmers")
    out = {}
    for name, path in DIMMERS:
        rb = _import(path)
        toml = d / f"{name}.toml"
        toml.write_text(dumps_rulebase(rb))
        out[name] = (rb, toml, *_fld(path))
    return out


@pytest.fixture(scope="module")
def artifacts(dimmers, tmp_path_factory):
    """Rule-base artifacts of the two dimmers and a random 3-stage chain (probor, weights,
    negations; its rules in reverse stage order), and their C compiled into one library (one
    compiler run)."""
    d = tmp_path_factory.mktemp("chain-c")
    cases = {name: rb for name, (rb, *_rest) in dimmers.items()}
    # 3 stages, probor and max degrees, probor or; written stage 2 first (any file order)
    chain = random_chain(5)
    cases["random5"] = chain.replace(rules=tuple(reversed(chain.rules)))
    built = {}
    sources = []
    for name, rb in cases.items():
        art = d / f"{name}.json"
        result = freeze(rb, art, evaluator="rulebase")
        assert result.evaluator == "rulebase" and result.max_error <= 1e-9
        header, source = export_c(art, d, name=f"ch_{name}")
        sources.append(str(source))
        built[name] = (rb, frozen.load(art), art)
    lib = None
    if CC is not None:
        so = d / "libchains.so"
        proc = subprocess.run(
            [CC, *FLAGS, "-shared", "-fPIC", "-o", str(so), *sources],
            capture_output=True,
            text=True,
        )
        assert proc.returncode == 0, proc.stderr
        lib = ctypes.CDLL(str(so))
    return built, lib


def _random_points(rb: RuleBase, n: int, seed: int) -> np.ndarray:
    lo = np.array([v.range[0] for v in rb.inputs])
    hi = np.array([v.range[1] for v in rb.inputs])
    return lo + (hi - lo) * np.random.default_rng(seed).random((n, len(lo)))


def _span(rb: RuleBase) -> np.ndarray:
    return np.array([v.range[1] - v.range[0] for v in rb.outputs])


# ------------------------------------------------------------------------------ CLI eval/plot


@pytest.mark.parametrize("name", [n for n, _ in DIMMERS])
def test_cli_eval_of_a_chained_file_is_chain_engine_and_the_fld(dimmers, name, tmp_path, capsys):
    rb, toml, X, ref, step = dimmers[name]
    points = tmp_path / "points.csv"
    points.write_text("Ambient\n" + "".join(f"{x!r}\n" for x in X[:, 0].tolist()))
    assert main(["eval", str(toml), "--csv", str(points), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    Y = np.array([[p["outputs"][o] for o in rb.output_names] for p in got])
    want = ChainEngine(rb).evaluate_array(X)
    assert np.abs(Y - want).max() <= 1e-9 * _span(rb).max()
    assert np.abs(Y - ref).max() <= step * _span(rb).max()  # fuzzylite's own table
    # one point, text and --explain: the original rules with ChainEngine's strengths
    assert main(["eval", str(toml), "--set", "Ambient=0.3", "--explain"]) == 0
    text = capsys.readouterr().out
    y, ex = ChainEngine(rb).evaluate({"Ambient": 0.3}, explain=True)
    assert f"InversePower = {y['InversePower']:.6g}" in text
    assert "if Power is HIGH then InversePower is LOW" in text
    assert f"{ex.firing[0][5]:8.4f}  if Power is HIGH" in text


def test_cli_eval_overrides_reach_the_degrees(dimmers, capsys):
    """--aggregation also merges the degrees (probor here); one that cannot is one line."""
    rb, toml, *_ = dimmers["chained"]
    args = ["eval", str(toml), "--set", "Ambient=0.3", "--json"]
    assert main([*args, "--aggregation", "probor"]) == 0
    got = json.loads(capsys.readouterr().out)["outputs"]
    probor = rb.with_methods(aggregation="probor")
    probor = probor.replace(
        outputs=tuple(dataclasses.replace(v, aggregation=None) for v in probor.outputs)
    )
    assert got == ChainEngine(probor).evaluate({"Ambient": 0.3})
    assert main([*args, "--aggregation", "sum"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "a tested output needs max or probor" in err


def test_cli_plot_of_a_chained_file(dimmers, tmp_path, capsys):
    """plot writes every figure; the surface is ChainEngine's; the later stage's rule table
    is a grid over the output its rules test."""
    import matplotlib

    matplotlib.use("Agg")
    from fuzzytune.plots.rulebase import plot_rule_table, plot_surface

    rb, toml, *_ = dimmers["chained"]
    assert main(["plot", str(toml), "--out", str(tmp_path / "p"), "--json"]) == 0
    files = [Path(f).name for f in json.loads(capsys.readouterr().out)["files"]]
    assert files == [
        "variables.png",
        "surface-Power.png",
        "surface-InversePower.png",
        "rule-table-Power.png",
        "rule-table-InversePower.png",
    ]
    assert all((tmp_path / "p" / f).stat().st_size > 1000 for f in files)
    fig = plot_surface(rb, output="InversePower", n=33)
    line = fig.axes[0].lines[0]
    x = np.asarray(line.get_xdata())
    want = ChainEngine(rb).evaluate_array(x[:, None])[:, 1]
    np.testing.assert_array_equal(np.asarray(line.get_ydata()), want)
    table = plot_rule_table(rb, output="InversePower")
    assert table.axes[0].get_ylabel() == "Power"  # the tested output is the axis


def test_sweep_and_tune_refuse_a_chained_file_in_one_line(dimmers, tmp_path, capsys):
    """The head's sweep (recordings) refuses a chained file; ``--data``/``--plant`` run it
    (tests/test_engine_choice.py)."""
    rb, toml, *_ = dimmers["chained"]
    runs = [
        (["sweep", str(toml), "--out", str(tmp_path / "h")], "sweep"),
    ]
    for args, command in runs:
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err, err
        assert f"rules.list[3]: fuzzytune {command} does not run chained rule bases" in err
    assert not any((tmp_path / n).exists() for n in ("s", "h", "t.toml"))
    refuse_chained(rb.replace(rules=rb.rules[:3], outputs=rb.outputs[:1]), "tune")  # plain: ok


# ------------------------------------------------------------------------------ export


def test_export_table_of_a_chained_file(dimmers, tmp_path, capsys):
    """A table samples ChainEngine (within its bound; the defaults at Ambient = 0 and 1 jump,
    so the table spans the inside) and the .fld to fuzzylite's step plus that bound; the
    CLI's --check rebuilds ChainEngine from the embedded description."""
    rb, toml, X, ref, step = dimmers["inverse"]
    art = tmp_path / "t.json"
    ranges = {"Ambient": (0.005, 0.995)}
    result = freeze(rb, art, evaluator="table", ranges=ranges, n_random=2000)
    assert result.evaluator == "table"
    ctrl = frozen.load(art)
    assert ctrl.meta["provenance"]["engine"] == "fuzzytune.engines.chain.ChainEngine"
    inside = (X[:, 0] > 0.005) & (X[:, 0] < 0.995)
    T = ctrl.evaluate(X[inside])
    assert np.abs(T - ChainEngine(rb).evaluate_array(X[inside])).max() <= result.bound
    assert np.abs(T - ref[inside]).max() <= step + result.bound
    assert main(["export", "--check", str(art), "--points", "500"]) == 0
    assert "OK" in capsys.readouterr().out


def test_cli_export_rule_base_and_check(dimmers, tmp_path, capsys):
    rb, toml, *_ = dimmers["chained"]
    art = tmp_path / "r.json"
    assert main(["export", str(toml), "--out", str(art), "--evaluator", "rulebase"]) == 0
    out = capsys.readouterr().out
    assert "6 rules in 2 stages (chained) over Ambient" in out
    assert main(["export", "--check", str(art), "--points", "500"]) == 0
    assert capsys.readouterr().out.rstrip().endswith("OK")
    doc = json.loads(art.read_text())
    assert doc["version"] == frozen.RULEBASE_VERSION == 3
    content = doc["content"]
    assert [r.get("stage", 0) for r in content["rules"]] == [0, 0, 0, 1, 1, 1]
    # Power LOW/MEDIUM/HIGH as rules 2, 1, 0 conclude them (stage 0), read by stage 1
    assert content["degrees"] == [
        {"stage": 1, "rules": [2], "aggregation": "max"},
        {"stage": 1, "rules": [1], "aggregation": "max"},
        {"stage": 1, "rules": [0], "aggregation": "max"},
    ]
    assert content["provenance"]["engine"] == "fuzzytune.engines.chain.ChainEngine"


@pytest.mark.parametrize("name", ["chained", "inverse", "random5"])
def test_rule_base_artifact_and_c_agree_with_chain_engine(artifacts, dimmers, name):
    """Vectorized, scalar and C paths: ChainEngine to 1e-9 of the range on random points (and
    the .fld within fuzzylite's step for the dimmers)."""
    built, lib = artifacts
    rb, ctrl, _ = built[name]
    X = _random_points(rb, 2000, seed=5)
    want = ChainEngine(rb).evaluate_array(X)
    tol = 1e-9 * np.maximum(_span(rb), 1.0)
    assert (np.abs(ctrl.evaluate(X) - want) <= tol).all()
    scalar = np.array([ctrl.evaluate_point(row) for row in X[:300].tolist()])
    assert (np.abs(scalar - want[:300]) <= tol).all()
    if name in dimmers:
        _, _, Xf, ref, step = dimmers[name]
        assert np.abs(ctrl.evaluate(Xf) - ref).max() <= step * _span(rb).max()
    if lib is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    run = getattr(lib, f"ch_{name}_eval")
    run.restype = ctypes.c_int
    k, m = len(rb.inputs), len(rb.outputs)
    C = np.empty_like(want)
    for i, row in enumerate(X.tolist()):
        inp, out = (ctypes.c_double * k)(*row), (ctypes.c_double * m)()
        assert run(inp, out) in (0, 8)  # ok, or a declared default returned
        C[i] = out[:]
    assert (np.abs(C - want) <= tol).all()
    if name in dimmers:
        _, _, Xf, ref, step = dimmers[name]
        for row, r in zip(Xf.tolist(), ref):
            inp, out = (ctypes.c_double * k)(*row), (ctypes.c_double * m)()
            run(inp, out)
            assert np.abs(np.array(out[:]) - r).max() <= step * _span(rb).max()


def test_chained_c_is_self_contained_and_the_plain_c_unchanged(artifacts):
    built, _ = artifacts
    source = built["random5"][2].with_name("ch_random5.c").read_text()
    assert "ch_random5_degrees(ri);" in source and "malloc" not in source
    plain = built["chained"][0].replace(rules=built["chained"][0].rules[:3])
    plain = plain.replace(outputs=plain.outputs[:1])
    from fuzzytune.export.c import generate_c

    path = built["chained"][2].with_name("plain.json")
    freeze(plain, path, evaluator="rulebase")
    code = generate_c(path, name="plain")
    assert "degrees" not in code.source and "for (r = 0; r < 3; ++r)" in code.source


def test_cli_export_of_a_chained_file_to_fll_and_c(dimmers, tmp_path, capsys):
    """FLL keeps the chain (rules in stage order, read back into the same stages); --format c
    freezes the rule base with its stages and writes NAME.h/NAME.c."""
    rb, toml, X, *_ = dimmers["chained"]
    fll = tmp_path / "back.fll"
    assert main(["export", str(toml), "--format", "fll", "--out", str(fll)]) == 0
    back = load_fll(fll)
    assert [r.stage for r in back.rules] == [r.stage for r in rb.rules]
    back = back.replace(outputs=rb.outputs)  # FLL's default is nan: the same defaults
    np.testing.assert_array_equal(
        ChainEngine(back).evaluate_array(X), ChainEngine(rb).evaluate_array(X)
    )
    out = tmp_path / "c"
    args = ["export", str(toml), "--format", "c", "--evaluator", "rulebase", "--out", str(out)]
    assert main([*args, "--name", "dim"]) == 0
    capsys.readouterr()
    assert "dim_degrees(ri);" in (out / "dim.c").read_text()
    assert frozen.load(out / "dim.frozen.json").meta["modes"] == {
        "Power": "pieces",
        "InversePower": "sampled",
    }


def _doc(path: Path) -> dict:
    return json.loads(path.read_text())


#: (edit of a chained artifact's content, what the one-line error says)
TAMPER = [
    (lambda c: c["degrees"][0].update(rules=[4]), "degrees[0].rules[0]: rule 4 is of stage 1"),
    (lambda c: c["degrees"][0].update(aggregation="sum"), "degrees[0].aggregation: expected"),
    (lambda c: c["degrees"][0].update(stage=0), "degrees[0].stage: expected a whole number 1"),
    (lambda c: c["degrees"][0].update(extra=1), "degrees[0]: unknown key(s) extra"),
    (lambda c: c["degrees"][0].update(rules=[99]), "degrees[0].rules[0]: expected an integer"),
    (lambda c: c.update(degrees=[]), "content.degrees: expected a non-empty list"),
    (lambda c: c.update(degrees={"a": 1}), "content.degrees: expected a non-empty list"),
    (lambda c: c["rules"][3].update(stage=True), "rules[3].stage: expected a whole number"),
    (lambda c: c["rules"][3].update(stage=1001), "rules[3].stage: expected a whole number"),
    (lambda c: c["rules"][3].pop("stage"), "program[0][1]: column 3 is a degree of stage 1"),
    (
        lambda c: [r.pop("stage", None) for r in c["rules"]] and c.pop("degrees"),
        "rules[3].program[0][1]: expected an integer",
    ),
]


@pytest.mark.parametrize(("edit", "expected"), TAMPER, ids=[t[1][:40] for t in TAMPER])
def test_every_chain_field_is_checked_in_one_line(artifacts, tmp_path, edit, expected):
    """Each edit re-hashed, so only validation can catch it: one line naming the place."""
    doc = copy.deepcopy(_doc(artifacts[0]["chained"][2]))
    edit(doc["content"])
    doc["content_sha256"] = frozen.content_sha256(doc["content"])
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ExportError) as err:
        frozen.load(bad)
    assert "\n" not in str(err.value) and expected in str(err.value) and str(bad) in str(err.value)


def test_degrees_need_version_3(artifacts, tmp_path):
    doc = _doc(artifacts[0]["chained"][2])
    doc["version"] = 2
    bad = tmp_path / "v2.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(ExportError) as err:
        frozen.load(bad)
    assert "degrees: chained rules (stages) need a version-3 rule-base artifact" in str(err.value)


def test_engine_for_a_chain_exposes_what_freeze_reads(dimmers):
    rb = dimmers["chained"][0]  # the .fll: InversePower's 500 (fuzzylite) + 1 samples
    engine = engine_for(rb)
    assert isinstance(engine, ChainEngine)
    assert engine.modes == {"Power": "exact", "InversePower": "sampled"}
    assert engine.resolutions["InversePower"] == 501
    engine.evaluate_array(np.array([[-1.0], [0.5]]))  # clipped to the range: counted
    assert engine.stats.clipped["Ambient"] == 1
    with pytest.raises(EngineError):
        ChainEngine(rb, aggregation="sum")
    with pytest.raises(SpecError):
        refuse_chained(rb, "sweep")
