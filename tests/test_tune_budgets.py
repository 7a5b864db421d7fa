"""Named tuning budgets, the expected-duration warning and --lookup of `fuzzytune tune`."""

from __future__ import annotations

import logging

import pytest
from _tune_helpers import ParamDistance, line_rulebase

from fuzzytune.cli.main import main
from fuzzytune.errors import TuneError
from fuzzytune.evaluation._params import ParamMap, TuneSpec
from fuzzytune.evaluation.tune import BUDGETS, expected_evaluations, tune


def test_budgets_are_ordered_and_set_the_optimiser():
    small, default, large = (BUDGETS[k] for k in ("small", "default", "large"))
    cost = {
        k: expected_evaluations(30, maxiter=b["maxiter"], popsize=b["popsize"])
        for k, b in BUDGETS.items()
    }
    assert cost["small"] < cost["default"] < cost["large"]
    assert small["starts"] < default["starts"] < large["starts"]
    assert expected_evaluations(30, maxiter=60, popsize=6) == 6 * 30 * 61 + 1


def test_small_budget_and_duration_warning(caplog):
    """budget="small" bounds the run (popsize 4 x n x (15 + 1) evaluations at most) and the
    expected duration is logged before the optimiser starts."""
    rb = line_rulebase(shift_deg=1.0)
    obj = ParamDistance({"step.pos.b": 3.0})
    n = len(ParamMap(rb, TuneSpec(all_mf=True)).names)
    with caplog.at_level(logging.WARNING, logger="fuzzytune.evaluation.tune"):
        res = tune(rb, objective=obj, budget="small", polish="none", progress=False, seed=1)
    bound = expected_evaluations(n, maxiter=15, popsize=4)
    msgs = [r.getMessage() for r in caplog.records if "expected up to" in r.getMessage()]
    assert len(msgs) == 1 and f"up to {bound} evaluations" in msgs[0]
    assert res.nit <= 15 and res.nfev <= bound
    # explicit arguments win over the budget
    res1 = tune(
        rb, objective=obj, budget="large", maxiter=1, popsize=2, polish="none", progress=False
    )
    assert res1.nit <= 1 and res1.nfev <= expected_evaluations(n, maxiter=1, popsize=2)


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"budget": "huge"}, "unknown budget 'huge'; known: small, default, large"),
        ({"lookup": "cubic"}, "unknown lookup 'cubic'; known: nearest, linear"),
    ],
)
def test_bad_budget_or_lookup_is_one_tune_error(kw, message):
    with pytest.raises(TuneError, match=message):
        tune(line_rulebase(), objective=ParamDistance({}), progress=False, **kw)


def test_cli_tune_defaults_and_choices(capsys):
    with pytest.raises(SystemExit):
        main(["tune", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--budget {small,default,large,spec}" in text
    assert "--lookup {nearest,linear}" in text
    assert "default -1: all cores, as fuzzytune sweep" in text
    with pytest.raises(SystemExit) as exc:
        main(["tune", "x.toml", "--recordings", "r", "--out", "o.toml", "--budget", "huge"])
    assert exc.value.code == 2
    assert "invalid choice: 'huge'" in capsys.readouterr().err


class Slow(ParamDistance):
    """A picklable objective that takes ~4 ms."""

    def __call__(self, rb):
        import time

        time.sleep(0.004)
        return super().__call__(rb)


def test_a_budget_fits_maxiter_into_its_time(monkeypatch, caplog):
    """A budget's max_s lowers maxiter when one timed evaluation says it would not fit; an
    explicit maxiter is kept."""
    import fuzzytune.evaluation.tune as tmod

    monkeypatch.setitem(tmod.BUDGETS, "small", {**tmod.BUDGETS["small"], "max_s": 1.0})
    rb = line_rulebase(shift_deg=1.0)
    obj = Slow({"step.pos.b": 3.0})
    with caplog.at_level(logging.WARNING, logger="fuzzytune.evaluation.tune"):
        res = tune(rb, objective=obj, budget="small", polish="none", progress=False, seed=2)
    # 4 x 18 candidates x >= 4 ms = >= 0.29 s per generation: 0.8 s fits at most 1 generation
    assert any("maxiter 15 -> 1" in r.getMessage() for r in caplog.records)
    assert res.nit <= 1
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="fuzzytune.evaluation.tune"):
        res = tune(rb, objective=obj, budget="small", maxiter=2, polish="none", progress=False)
    assert not any("maxiter 15 ->" in r.getMessage() for r in caplog.records)
    assert res.nit <= 2
