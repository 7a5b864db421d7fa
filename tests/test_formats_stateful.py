"""Outputs that keep their previous value (``hold_previous``: fuzzylite's lock-previous, FCL's
NC) and Takagi-Sugeno ``formula`` terms (fuzzylite's Function as a rule value), issue 20.

References: pyfuzzylite 8 (a test oracle only) fed OUR written FLL and run row by row, as
fuzzylite's FldExporter does; hand-computed forward fills and weighted averages.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import fuzzylite as fl
import numpy as np
import pytest

from fuzzytune.engines import engine_for
from fuzzytune.engines.fast import FastEngine
from fuzzytune.engines.stateful import StatefulEngine, hold_fill
from fuzzytune.errors import EngineError, FuzzytuneError, SpecError
from fuzzytune.formats.fcl import dumps_fcl, loads_fcl
from fuzzytune.formats.fis import dumps_fis
from fuzzytune.formats.fll import dumps_fll, loads_fll
from fuzzytune.formats.toml import dumps_rulebase, loads_rulebase

RULES = """
[methods]
defuzzification = "wtaver"

[inputs.u]
range = [0, 10]
terms.lo = { kind = "trap", a = 0, b = 0, c = 2, d = 4 }
terms.hi = { kind = "trap", a = 6, b = 8, c = 10, d = 10 }

[outputs.a]
range = [-1, 1]
hold_previous = true
terms.neg = { kind = "constant", value = -0.5 }
terms.pos = { kind = "linear", constant = 0.1, coefficients = { u = 0.05 } }

[outputs.f]
range = [-1, 1]
terms.s = { kind = "formula", formula = "sin(u)/u" }
terms.d = { kind = "formula", formula = "fabs(a - 0.25)" }

[rules]
list = [
    "if u is lo then a is neg and f is d",
    "if u is hi then a is pos and f is s",
]
"""


def _named_x(text: str) -> str:
    """RULES with the input called x (fuzzylite reserves x in a Function)."""
    for a, b in (("[inputs.u]", "[inputs.x]"), ("u = 0.05", "x = 0.05"), ("sin(u)/u", "sin(x)/x"),
                 ("if u is", "if x is")):  # fmt: skip
        text = text.replace(a, b)
    return text


def _rb(text: str = RULES):
    return loads_rulebase(text, source="s.toml")


def _pyfuzzylite_rows(rb, x: np.ndarray) -> np.ndarray:
    """pyfuzzylite 8 on our FLL, one row after the other (its state carried, as FldExporter)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        engine = fl.FllImporter().from_string(dumps_fll(rb))
    out = np.empty((len(x), len(rb.outputs)))
    for i, row in enumerate(x):
        for var, v in zip(rb.inputs, row):
            engine.input_variable(var.name).value = float(v)
        engine.process()
        out[i] = [np.asarray(engine.output_variable(v.name).value).ravel()[0] for v in rb.outputs]
    return out


def test_hold_previous_and_formulas_match_pyfuzzylite_row_by_row():
    rb = _rb()
    rng = np.random.default_rng(7)
    x = rng.uniform(0, 10, (400, 1))
    x[:3, 0] = [5.0, 4.5, 1.0]  # no rule fires first: nothing to hold yet
    ref = _pyfuzzylite_rows(rb, x)
    # no default: fuzzylite's nan where nothing is held; ours reports those rows as empty
    with pytest.raises(EngineError, match="no rule fired at row 0 and nothing is held"):
        StatefulEngine(rb).evaluate_array(x)
    held = rb.replace(outputs=tuple(dataclasses.replace(v, default=-1.0) for v in rb.outputs))
    y, defaulted = StatefulEngine(held).evaluate_rows(x)
    assert defaulted[:2, 0].all() and not defaulted[2:, 0].any()
    assert np.isnan(ref[:2, 0]).all()
    np.testing.assert_allclose(y[2:, 0], ref[2:, 0], rtol=0, atol=1e-12)
    fired_f = ~np.isnan(ref[:, 1])
    np.testing.assert_allclose(y[fired_f, 1], ref[fired_f, 1], rtol=0, atol=1e-12)


def test_hold_fill_is_fuzzylites_rule_by_hand():
    value = np.array([np.nan, 2.0, np.nan, np.inf, np.nan, np.nan, 5.0, np.nan])
    empty = np.array([True, False, True, False, True, True, False, True])
    got, still = hold_fill(value, empty)
    # the last FINITE value is held (inf is taken where it fired, but not kept)
    assert got[1:].tolist() == [2.0, 2.0, np.inf, 2.0, 2.0, 5.0, 5.0]
    assert still.tolist() == [True] + [False] * 7
    got, still = hold_fill(value, empty, previous=9.0)
    assert got[0] == 9.0 and not still.any()


def test_live_steps_keep_the_previous_value_and_reset_clears_it():
    rb = _rb()
    rb = rb.replace(outputs=tuple(dataclasses.replace(v, default=-1.0) for v in rb.outputs))
    e = StatefulEngine(rb)
    first = e.step_all(u=9.0)
    assert first["a"] == pytest.approx(0.1 + 0.05 * 9.0)
    assert e.step_all(u=5.0)["a"] == first["a"]  # no rule fires: held
    e.reset()
    assert e.step_all(u=5.0)["a"] == -1.0  # nothing held: the default
    # a batch is a pure function of its rows: it neither reads nor changes the live state
    e.step_all(u=9.0)
    assert StatefulEngine(rb).evaluate_array(np.array([[5.0]]))[0, 0] == -1.0
    assert e.evaluate_array(np.array([[5.0]]))[0, 0] == -1.0
    assert e.previous["a"] == first["a"]


def test_formula_terms_by_hand_and_their_validation():
    rb = _rb()
    rb = rb.replace(outputs=tuple(dataclasses.replace(v, default=-1.0) for v in rb.outputs))
    x = np.array([[1.0], [3.0], [7.0], [9.0]])
    y = engine_for(rb).evaluate_array(x)
    lo = np.interp(x[:, 0], [0, 2, 4], [1, 1, 0])
    hi = np.interp(x[:, 0], [6, 8, 10], [0, 1, 1])
    a = np.where(lo > 0, -0.5, 0.1 + 0.05 * x[:, 0])  # never both here
    f = (lo * np.abs(a - 0.25) + hi * np.sin(x[:, 0]) / x[:, 0]) / (lo + hi)
    np.testing.assert_allclose(y[:, 0], a, rtol=0, atol=1e-15)
    np.testing.assert_allclose(y[:, 1], f, rtol=0, atol=1e-15)
    # a formula of the inputs only runs in FastEngine; sin(x)/x at x = 0 (its rule does not
    # fire there) changes nothing
    only_inputs = _rb(RULES.replace("fabs(a - 0.25)", "u / 10").replace("hold_previous = true", ""))
    got = FastEngine(only_inputs).evaluate_array(np.array([[0.0]]))
    assert got[0, 1] == 0.0
    # reading an output: FastEngine refuses in one line, naming the engine that evaluates it
    with pytest.raises(EngineError, match="reads output.s. a, whose values this engine"):
        FastEngine(rb).evaluate_array(x)
    for bad, message in (
        ("fabs(a - 0.25)", None),
        ("fabs(f - 0.25)", "reads 'f': a Takagi-Sugeno formula reads the inputs and the outputs "
                           "declared before its own"),
        ("fabs(zz)", "reads 'zz'"),
        ("1 +", "column 4"),
    ):  # fmt: skip
        text = RULES.replace("fabs(a - 0.25)", bad)
        if message is None:
            _rb(text)
            continue
        with pytest.raises(SpecError, match=message):
            _rb(text)
    from fuzzytune.rulebase.validate import check

    said = [i.message for i in check(_rb(), coverage=False) if i.path == "outputs.a.hold_previous"]
    assert said and "rows in order are time steps (eval --csv" in said[0]
    with pytest.raises(SpecError, match="outputs.a.hold_previous: expected true or false"):
        _rb(RULES.replace("hold_previous = true", 'hold_previous = "yes"'))
    with pytest.raises(SpecError, match="'hold_previous' is for outputs only"):
        _rb(RULES.replace("range = [0, 10]", "range = [0, 10]\nhold_previous = true"))
    with pytest.raises(FuzzytuneError, match="a variable named 'x' with function terms"):
        dumps_fll(_rb(_named_x(RULES)))


def test_round_trips_and_refusals(tmp_path):
    rb = _rb()
    assert loads_rulebase(dumps_rulebase(rb), source="s.toml") == rb
    # FLL says both (lock-previous, Function)
    back = loads_fll(dumps_fll(rb), source="s.fll")
    assert back.outputs[0].hold_previous and back.outputs[1].terms == rb.outputs[1].terms
    assert [v.hold_previous for v in back.outputs] == [True, False]
    # FCL says NC (DEFAULT := NC; DEFAULT := d | NC with a default); not formula terms
    mamdani = loads_rulebase(
        """
[inputs.x]
range = [0, 10]
terms.lo = { kind = "tri", a = 0, b = 0, c = 5 }
[outputs.y]
range = [0, 1]
hold_previous = true
terms.s = { kind = "tri", a = 0, b = 0, c = 1 }
terms.b = { kind = "tri", a = 0, b = 1, c = 1 }
[rules]
list = ["if x is lo then y is s"]
""",
        source="m.toml",
    )
    for default in (None, 0.5):
        m = mamdani.replace(outputs=(dataclasses.replace(mamdani.outputs[0], default=default),))
        text = dumps_fcl(m)
        assert ("DEFAULT := NC;" if default is None else "DEFAULT := 0.5 | NC;") in text
        again = loads_fcl(text, source="m.fcl")
        assert again.outputs[0].hold_previous and again.outputs[0].default == default
    with pytest.raises(FuzzytuneError, match="a formula term .* has no IEC 61131-7 form"):
        dumps_fcl(rb)
    with pytest.raises(FuzzytuneError, match="outputs.y.hold_previous: FIS cannot say"):
        dumps_fis(mamdani)
    from fuzzytune.export.freeze import freeze

    # artifacts carry a held output (tests/test_frozen_stateful.py) but a table cannot
    with pytest.raises(
        FuzzytuneError, match=r"^m.toml: outputs.y.hold_previous: a table cannot hold"
    ):
        freeze(mamdani, tmp_path / "never-written.json", evaluator="table")
    assert not (tmp_path / "never-written.json").exists()
    assert not math.isnan(FastEngine(mamdani).evaluate_array(np.array([[1.0]]))[0, 0])
