"""fuzzylite's output locks: lock-range (a clip) read where it changes nothing, refused where
it would; lock-previous (a state across calls) refused in one line (fuzzytune.formats._locks).
Checked against pyfuzzylite 8 (GPL: test oracle only)."""

from __future__ import annotations

import warnings
from pathlib import Path

import fuzzylite as fl
import numpy as np
import pytest

from fuzzytune.engines.fast import FastEngine
from fuzzytune.errors import FuzzytuneError
from fuzzytune.formats.fcl import loads_fcl
from fuzzytune.formats.fll import fll_to_toml, loads_fll

SUGENO = """Engine: locks
InputVariable: x
  enabled: true
  range: 0.000 1.000
  lock-range: true
  term: lo Triangle 0.000 0.000 1.000
  term: hi Triangle 0.000 1.000 1.000
OutputVariable: y
  enabled: true
  range: 0.000 1.000
  lock-range: true
  aggregation: none
  defuzzifier: WeightedAverage TakagiSugeno
  default: nan
  lock-previous: false
  term: a Constant 0.200
  term: b Linear 0.500 0.400
RuleBlock: rules
  enabled: true
  conjunction: none
  disjunction: none
  implication: none
  activation: General
  rule: if x is lo then y is a
  rule: if x is hi then y is b
"""


def _pyfuzzylite(text: str, x: np.ndarray) -> np.ndarray:
    engine = fl.FllImporter().from_string(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        engine.input_variable("x").value = x
        engine.process()
    return np.asarray(engine.output_variable("y").value, dtype=float)


def fll_to_toml_text(text: str, tmp: Path) -> str:
    path = tmp / "locks.fll"
    path.write_text(text)
    return fll_to_toml(path)


def test_lock_range_that_cannot_clip_is_read_and_noted(tmp_path):
    """Values 0.2 and 0.4 .. 0.9 lie in [0, 1]: their weighted average too; fuzzylite's clip
    changes nothing and the outputs agree."""
    rb = loads_fll(SUGENO, source="locks.fll")
    x = np.linspace(0.0, 1.0, 21)
    assert np.allclose(FastEngine(rb).evaluate_array(x[:, None])[:, 0], _pyfuzzylite(SUGENO, x))
    header = " ".join(line.lstrip("# ") for line in fll_to_toml_text(SUGENO, tmp_path).splitlines())
    assert "lock-range (clip to the range) has no effect" in header


def test_lock_range_that_would_clip_is_refused():
    """With b = 0.5 x + 0.8 (up to 1.3) fuzzylite clips the output to 1 where fuzzytune would
    not: refused, naming the line of the lock."""
    text = SUGENO.replace("Linear 0.500 0.400", "Linear 0.500 0.800")
    assert _pyfuzzylite(text, np.array([1.0]))[0] == 1.0  # fuzzylite clips 1.3
    with pytest.raises(FuzzytuneError) as info:
        loads_fll(text, source="locks.fll")
    message = str(info.value)
    assert message.startswith("locks.fll:11: output 'y': lock-range clips the output to [0, 1]")
    assert "(value 1.3)" in message and "\n" not in message
    wtsum = SUGENO.replace("WeightedAverage", "WeightedSum")
    with pytest.raises(FuzzytuneError, match="a weighted sum of its terms can leave"):
        loads_fll(wtsum, source="locks.fll")


def test_lock_previous_is_read_as_hold_previous():
    text = SUGENO.replace("lock-previous: false", "lock-previous: true")
    rb = loads_fll(text, source="locks.fll")  # issue 20: fuzzytune.engines.stateful
    assert [v.hold_previous for v in rb.outputs] == [True]


FCL = """FUNCTION_BLOCK locks
VAR_INPUT
    x : REAL;
END_VAR
VAR_OUTPUT
    y : REAL;
END_VAR
FUZZIFY x
    RANGE := (0 .. 1);
    TERM lo := (0, 1) (1, 0);
    TERM hi := (0, 0) (1, 1);
END_FUZZIFY
DEFUZZIFY y
    RANGE := (0 .. 1);
    TERM a := (0, 0) (0.5, 1) (1, 0);
    METHOD : COG;
    LOCK : RANGE;
END_DEFUZZIFY
RULEBLOCK rules
    AND : MIN;
    ACT : MIN;
    ACCU : MAX;
    RULE 1 : IF x IS lo THEN y IS a;
END_RULEBLOCK
END_FUNCTION_BLOCK
"""


def test_fcl_lock_range_on_a_mamdani_output_changes_nothing():
    rb = loads_fcl(FCL, source="locks.fcl")
    assert rb.outputs[0].name == "y"
    held = loads_fcl(FCL.replace("LOCK : RANGE", "LOCK : PREVIOUS"), source="locks.fcl")
    assert held.outputs[0].hold_previous  # issue 20: read as hold_previous
