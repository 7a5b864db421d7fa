"""The tuner's parameter map on the kinds of issue 20: linear coefficients and Sugeno /
singleton values are tunable; pwl points and per-output methods are kept as they are."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from fuzzytune.evaluation._params import (
    ParamMap,
    default_spec,
    round_rulebase,
    rulebase_hash,
)
from fuzzytune.formats.toml import load_rulebase
from fuzzytune.rulebase.validate import check, errors

DATA = Path(__file__).resolve().parent / "data" / "rulebases"
SUGENO3 = load_rulebase(DATA / "sugeno3.toml")
PWL = load_rulebase(DATA / "pwl.toml")


def test_linear_coefficients_and_constants_are_parameters():
    """Every linear coefficient (named by its input), the constant and each constant's value."""
    pm = ParamMap(SUGENO3, default_spec())
    names = set(pm.names)
    for t in ("low", "mid", "high"):
        pre = f"outputs.power.terms.{t}."
        assert {pre + "coefficients.error", pre + "coefficients.rate"} <= names
        assert {pre + "coefficients.outside", pre + "constant"} <= names
    assert "outputs.power.terms.off.value" in names
    assert not any(".points" in n for n in names)  # pwl points are not tuned
    assert pm.decode(pm.x0) == SUGENO3


def test_a_decoded_coefficient_lands_in_its_slot():
    """Changing one entry of x changes exactly that coefficient, in input order."""
    pm = ParamMap(SUGENO3, default_spec())
    x = pm.x0.copy()
    x[pm.names.index("outputs.power.terms.mid.coefficients.rate")] = -3.25
    x[pm.names.index("outputs.power.terms.mid.constant")] = 40.0
    rb = pm.decode(x)
    assert rb.variable("power").term("mid").coefficients == (-3.0, -3.25, -0.5, 40.0)
    assert rb.variable("outside").term("freezing").points == (
        SUGENO3.variable("outside").term("freezing").points
    )
    assert errors(check(rb)) == []


def test_coefficient_bounds_scale_with_the_units():
    """Default bounds of a coefficient: at least the output span over the input's span."""
    pm = ParamMap(SUGENO3, default_spec())
    bounds = dict(zip(pm.names, pm.bounds))
    lo, hi = bounds["outputs.power.terms.low.coefficients.outside"]  # -0.2; 100 % / 50 degC
    assert (lo, hi) == (-0.2 - 2.0, -0.2 + 2.0)


def test_pwl_rule_base_keeps_its_points_through_decode():
    """A rule base with pwl terms: the other parameters move, the points stay."""
    pm = ParamMap(PWL, default_spec())
    x = pm.x0 + 0.01 * np.sign(pm.x0 + 0.5)
    rb = pm.decode(x)
    for var in PWL.inputs + PWL.outputs:
        for t in var.terms:
            assert rb.variable(var.name).term(t.name).points == t.points


def test_round_rulebase_keeps_points_and_rounds_coefficients_by_their_units():
    """Rounding keeps pwl points and per-output methods; a coefficient is rounded as an output
    value over its input's span (5 digits of 100 % over 20 K: 0.001 %/K steps)."""
    power = SUGENO3.variable("power")
    t = power.term("low").replace(coefficients=(-2.123456789, -5.0, -0.2, 20.000012))
    rb = SUGENO3.replace(
        outputs=(dataclasses.replace(power, terms=(power.terms[0], t, *power.terms[2:])),)
    )
    out = round_rulebase(rb)
    assert out.variable("power").term("low").coefficients == (-2.1235, -5.0, -0.2, 20.0)
    assert out.variable("outside").term("freezing").points == (
        rb.variable("outside").term("freezing").points
    )


def test_rulebase_hash_sees_points_coefficients_and_overrides():
    """Two rule bases differing only in a pwl point, a coefficient or an output's own method
    hash differently."""
    base = rulebase_hash(SUGENO3)
    power, outside = SUGENO3.variable("power"), SUGENO3.variable("outside")
    t = power.term("low").replace(coefficients=(-2.0, -5.0, -0.2, 21.0))
    other = SUGENO3.replace(
        outputs=(dataclasses.replace(power, terms=(power.terms[0], t, *power.terms[2:])),)
    )
    assert rulebase_hash(other) != base
    f = outside.term("freezing").replace(points=((-20.0, 1.0), (0.5, 1.0), (10.0, 0.0)))
    moved = SUGENO3.replace(
        inputs=(*SUGENO3.inputs[:2], dataclasses.replace(outside, terms=(f, outside.terms[1])))
    )
    assert rulebase_hash(moved) != base
    own = SUGENO3.replace(outputs=(dataclasses.replace(power, defuzzification="wtsum"),))
    assert rulebase_hash(own) != base


def test_coverage_grid_includes_the_pwl_corners():
    """The tuner's coverage grid holds every pwl x inside the range (where gaps begin)."""
    from fuzzytune.evaluation.tune import CoverageCheck

    grid = CoverageCheck(PWL, min_firing=0.01, points=64).grid(PWL)
    xs = set(grid[:, 0].tolist())
    assert {2.0, 3.0, 4.0, 5.0, 7.0, 8.0} <= xs  # 12 lies outside [0, 10]
    assert 12.0 not in xs
