"""Writing the new rule-file constructs (issue 20): pwl, singleton, Takagi-Sugeno and
per-output methods in FIS/FLL/FCL; round trips TOML -> format -> TOML exact for what each
format can say; headers without machine paths; FCL's opt-in point-list approximation with
its measured worst error in the header."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from _interchange import evaluate_with_defaults, points

from fuzzytune.errors import SpecError
from fuzzytune.formats.fcl import APPROX_CHECK_POINTS, dumps_fcl, loads_fcl
from fuzzytune.formats.fis import dumps_fis, loads_fis
from fuzzytune.formats.fll import dumps_fll, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, load_rulebase, loads_rulebase
from fuzzytune.rulebase.mf_kinds import evaluate_term

FIXTURES = Path(__file__).resolve().parent / "data" / "rulebases"


def _fixture(name: str):
    rb = load_rulebase(FIXTURES / f"{name}.toml")
    strip = lambda v: dataclasses.replace(v, unit="", description="")  # noqa: E731
    return rb.replace(
        inputs=tuple(map(strip, rb.inputs)), outputs=tuple(map(strip, rb.outputs)), description=""
    )


def _same(a, b, *, methods=True) -> None:
    """TOML -> format -> TOML: the variables, rules and (what the format says of) methods."""
    assert b.inputs == a.inputs and b.outputs == a.outputs
    assert [(r.antecedent, r.consequents, r.weight) for r in b.rules] == [
        (r.antecedent, r.consequents, r.weight) for r in a.rules
    ]
    for v in a.outputs:
        ma, mb = a.methods_for(v.name), b.methods_for(v.name)
        assert ma.defuzzification == mb.defuzzification
        if ma.defuzzification not in ("wtaver", "wtsum"):
            assert ma.aggregation == mb.aggregation and ma.implication == mb.implication
    if methods:
        assert (a.methods.and_, a.methods.or_) == (b.methods.and_, b.methods.or_)
    back = loads_rulebase(dumps_rulebase(b))  # and the rule file again
    assert back.outputs == b.outputs and back.inputs == b.inputs


def test_fll_round_trips_pwl_sugeno_and_per_output_methods():
    for name in ("pwl", "sugeno3", "per_output_methods"):
        rb = _fixture(name)
        text = dumps_fll(rb)
        back = loads_fll(text, source=f"{name}.fll")
        _same(rb, back)
        for v in rb.outputs:  # fuzzylite stores every output's resolution
            assert back.methods_for(v.name).resolution == rb.methods_for(v.name).resolution
    assert "Discrete" in dumps_fll(_fixture("pwl"))
    assert "defuzzifier: WeightedAverage TakagiSugeno" in dumps_fll(_fixture("sugeno3"))


def test_fll_sugeno_means_the_same_to_pyfuzzylite():
    """The FLL we write for a Sugeno rule base, read by pyfuzzylite's own importer, gives the
    weighted average our rule base defines (pyfuzzylite is the oracle here)."""
    import fuzzylite as fl

    rb = _fixture("sugeno3")
    engine = fl.FllImporter().from_string(dumps_fll(rb))
    x = points(rb, 50, 3)
    for i, var in enumerate(rb.inputs):
        engine.input_variable(var.name).value = x[:, i]
    engine.process()
    theirs = np.asarray(engine.output_variable("power").value, dtype=float)
    ours, empty, _ = evaluate_with_defaults(rb, x)
    keep = ~empty[:, 0]
    assert keep.mean() > 0.5
    assert np.allclose(ours[keep, 0], theirs[keep], rtol=0, atol=1e-9 * 100)


def test_fcl_round_trips_singletons_and_sugeno():
    rb = _fixture("singleton_cogs")
    text = dumps_fcl(rb)
    assert "METHOD : COGS;" in text and "TERM closed := 0;" in text
    back = loads_fcl(text, source="s.fcl")
    assert back.outputs == rb.outputs and back.rules == rb.rules
    # a point list shaped like a trap is read back as that trap: the same function
    for a, b in zip(rb.inputs, back.inputs):
        x = np.linspace(*a.range, 2001)
        for ta, tb in zip(a.terms, b.terms):
            assert np.array_equal(evaluate_term(ta, x), evaluate_term(tb, x))
    rb = _fixture("sugeno3")
    text = dumps_fcl(rb, approximate_terms=1e-3)  # its inputs have gauss terms
    assert "METHOD : COGF;" in text and "ACCU : SUM;" in text
    back = loads_fcl(text, source="s.fcl")
    assert back.outputs == rb.outputs


def test_fis_round_trips_sugeno():
    rb = _fixture("sugeno3")
    # FIS has no pwl: the fixture's pwl input term becomes a trap of the same shape first
    mid = tuple(dataclasses.replace(v, default=sum(v.range) / 2) for v in rb.outputs)
    rb = rb.replace(inputs=tuple(_no_pwl(v) for v in rb.inputs), outputs=mid)
    text = dumps_fis(rb)
    assert "Type='sugeno'" in text and "'linear',[-2 -5 -0.2 20]" in text
    _same(rb, loads_fis(text, source="s.fis"))


def _no_pwl(var):
    terms = []
    for t in var.terms:
        if t.kind == "pwl":
            xs = [x for x, _ in t.points]
            ys = [y for _, y in t.points]
            assert ys in ([1.0, 0.0], [0.0, 1.0], [1.0, 1.0, 0.0], [0.0, 1.0, 1.0])
            lo, hi = var.range
            if ys[0] == 1.0:
                t = t.replace(kind="trap", params={"a": lo, "b": lo, "c": xs[-2], "d": xs[-1]},
                              points=())  # fmt: skip
            else:
                t = t.replace(kind="trap", params={"a": xs[0], "b": xs[1], "c": hi, "d": hi},
                              points=())  # fmt: skip
        terms.append(t)
    return dataclasses.replace(var, terms=tuple(terms))


def test_what_a_format_cannot_say_is_refused_in_one_line():
    with pytest.raises(SpecError, match="FIS has one aggregation method for all outputs"):
        dumps_fis(_fixture("per_output_methods"))
    with pytest.raises(SpecError, match="an FCL RULEBLOCK has one ACCU"):
        dumps_fcl(_fixture("per_output_methods"))
    with pytest.raises(SpecError, match="fuzzylite has no singleton term"):
        dumps_fll(_fixture("singleton_cogs"))
    with pytest.raises(SpecError, match="a pwl term has no MATLAB FIS membership function"):
        dumps_fis(_fixture("pwl"))
    with pytest.raises(SpecError, match="gauss is not piecewise linear"):
        dumps_fcl(_fixture("sugeno3"))
    with pytest.raises(SpecError, match="expected a tolerance"):
        dumps_fcl(_fixture("sugeno3"), approximate_terms=0)


def test_headers_name_the_rule_file_only(tmp_path):
    rb = _fixture("singleton_cogs").replace(source="/home/someone/secret/plant/valve.toml")
    for text in (dumps_fcl(rb), dumps_fll(rb.replace(outputs=_fixture("pwl").outputs,
                                                     rules=_fixture("pwl").rules,
                                                     inputs=_fixture("pwl").inputs))):  # fmt: skip
        assert "valve.toml" in text and "/home/someone" not in text and "secret" not in text


@pytest.mark.parametrize("tol", [1e-2, 1e-3])
def test_fcl_approximation_is_within_its_stated_error(tol):
    """Each approximated term, read back from the FCL, is within TOL of the original on 10^5
    random points (an independent check of the header's measured worst error)."""
    rb = _fixture("sugeno3")
    text = dumps_fcl(rb, approximate_terms=tol)
    m = re.search(r"measured worst error ([0-9.e-]+) in membership degree", text)
    assert m and 0 < float(m.group(1)) <= tol
    assert f"over {APPROX_CHECK_POINTS} points per term" in text
    back = loads_fcl(text, source="a.fcl")
    rng = np.random.default_rng(0)
    worst = 0.0
    for orig, new in zip(rb.inputs, back.inputs):
        x = rng.uniform(*orig.range, 100_000)
        for a, b in zip(orig.terms, new.terms):
            err = np.abs(evaluate_term(a, x) - evaluate_term(b, x)).max()
            worst = max(worst, float(err))
    assert worst <= 1.05 * tol  # the header's figure is measured on its own grid
    assert worst >= 0.2 * tol  # and it is not a vacuous bound
