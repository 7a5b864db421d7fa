"""Tiny synthetic tuning problems shared by the tuner tests (no bundled data needed)."""

from __future__ import annotations

import math

import numpy as np

from fuzzytune.evaluation.objectives import TuneData
from fuzzytune.evaluation.replay import SweepTable
from fuzzytune.rulebase.model import Is, Methods, Rule, RuleBase, Term, Variable

GT_DEG = 5.0
F_PX = 100.0


def line_rulebase(shift_deg: float = 0.0, spread: float = 1.0) -> RuleBase:
    """One input ``theta_deg`` in [0, 10] deg, one output ``step`` in [-10, 10] deg.

    Ideal controller for a target at 5 deg: ``step = theta - 5``. With ``shift_deg = 0`` and
    ``spread = 1`` the rule base approximates it; other values detune the output terms.
    """
    theta = Variable(
        "theta_deg",
        (0.0, 10.0),
        "deg",
        (
            Term("low", "gauss", {"mean": 0.0, "sigma": 1.5}),
            Term("mid", "gauss", {"mean": 5.0, "sigma": 1.5}),
            Term("high", "gauss", {"mean": 10.0, "sigma": 1.5}),
        ),
    )
    s = spread
    step = Variable(
        "step",
        (-10.0, 10.0),
        "deg",
        (
            Term(
                "neg",
                "trap",
                {"a": -10.0, "b": -10.0, "c": -5.0 * s + shift_deg, "d": -1.0 * s + shift_deg},
            ),
            Term(
                "zero",
                "trap",
                {
                    "a": -1.0 + shift_deg,
                    "b": -0.2 + shift_deg,
                    "c": 0.2 + shift_deg,
                    "d": 1.0 + shift_deg,
                },
            ),
            Term(
                "pos",
                "trap",
                {"a": 1.0 * s + shift_deg, "b": 5.0 * s + shift_deg, "c": 10.0, "d": 10.0},
            ),
        ),
        default=0.0,
    )
    rules = (
        Rule(Is("theta_deg", "low"), (("step", "neg"),), label="rules.list[0]"),
        Rule(Is("theta_deg", "mid"), (("step", "zero"),), label="rules.list[1]"),
        Rule(Is("theta_deg", "high"), (("step", "pos"),), label="rules.list[2]"),
    )
    return RuleBase(
        "line",
        (theta,),
        (step,),
        rules,
        Methods(aggregation="sum", defuzzification="centroid", resolution=401),
    )


def sweep_table(ident: str, gt_deg: float = GT_DEG, split: str = "train") -> SweepTable:
    """A sweep over [0, 10] deg whose ZNCC peaks at ``gt_deg``."""
    th = np.linspace(0.0, 10.0, 201)
    z = 0.5 + 0.45 * np.exp(-((th - gt_deg) ** 2) / 2.0)
    return SweepTable.from_arrays(
        th,
        z,
        recording_id=ident,
        f_px=F_PX,
        baseline_m=0.1,
        ground_truth_deg=(gt_deg,),
        split=split,
    )


def tune_data(ident: str, gt_deg: float = GT_DEG, split: str = "train") -> TuneData:
    t = sweep_table(ident, gt_deg, split)
    return TuneData(ident, split, t, None, t.ground_truth_deg, t.f_px, t.baseline_m)


class ParamDistance:
    """A cheap picklable objective: squared distance of two MF parameters to targets."""

    def __init__(self, targets: dict[str, float]) -> None:
        self.targets = targets

    def __call__(self, rb: RuleBase) -> float:
        total = 0.0
        for var in rb.inputs + rb.outputs:
            for t in var.terms:
                for k, v in t.params.items():
                    key = f"{var.name}.{t.name}.{k}"
                    if key in self.targets:
                        total += (v - self.targets[key]) ** 2
        return total + 1e-3 * math.sin(total)


class Plateau:
    """An objective whose best value (1) is reached at once and never improves."""

    def __call__(self, rb: RuleBase) -> float:
        return max(1.0, rb.outputs[0].term("pos").params["b"] ** 2 / 10.0)


def two_trap_rulebase(left_d: float = 6.0, right_a: float = 4.0) -> RuleBase:
    """One input ``x`` in [0, 10] with two shoulders ``L = trap(0, 0, 2, left_d)`` and
    ``R = trap(right_a, 8, 10, 10)``; two rules to the output terms ``neg`` / ``pos``.

    With the defaults the shoulders cross at x = 5 with membership 0.25 each (the weakest
    strongest-rule firing over the range); with ``left_d < right_a`` no rule fires in
    ``(left_d, right_a)``.
    """
    x = Variable(
        "x",
        (0.0, 10.0),
        "1",
        (
            Term("L", "trap", {"a": 0.0, "b": 0.0, "c": 2.0, "d": left_d}),
            Term("R", "trap", {"a": right_a, "b": 8.0, "c": 10.0, "d": 10.0}),
        ),
    )
    step = Variable(
        "step",
        (-1.0, 1.0),
        "deg",
        (
            Term("neg", "tri", {"a": -1.0, "b": -0.5, "c": 0.0}),
            Term("pos", "tri", {"a": 0.0, "b": 0.5, "c": 1.0}),
        ),
        default=0.0,
    )
    rules = (
        Rule(Is("x", "L"), (("step", "neg"),), label="rules.list[0]"),
        Rule(Is("x", "R"), (("step", "pos"),), label="rules.list[1]"),
    )
    return RuleBase("two-trap", (x,), (step,), rules, Methods(resolution=201))
