"""Chained rule bases: rules that test outputs, in stages (``Rule.stage``).

A rule of stage ``s > 0`` may test an output; ``out is t`` is then the aggregated firing of
the rules of stages ``< s`` that conclude ``out is t`` (evaluated by
:mod:`fuzzytune.engines.chain`; the semantics are in ``docs/rulefile.md``, "Chained rules").

Tools that chain (fuzzylite) instead activate the rules of a block **in order**: a rule that
tests an output sees the rules before it. :func:`assign_stages` cuts such an ordered list
into stages with exactly that meaning, and :func:`in_stage_order` gives the order in which
to write a staged rule base for such a tool (stable by stage: exact, because validation
forbids one stage to both test and conclude an output in different rules).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence
from typing import TypeVar

from fuzzytune.errors import SpecError
from fuzzytune.rulebase.model import Expr, Is, Not, Rule, RuleBase

__all__ = [
    "assign_stages",
    "in_stage_order",
    "refuse_chained",
    "tested_variables",
    "unfed_output",
]

T = TypeVar("T")


def tested_variables(expr: Expr) -> set[str]:
    """The variables an antecedent tests (without recursion)."""
    out: set[str] = set()
    stack = [expr]
    while stack:
        e = stack.pop()
        if isinstance(e, Is):
            out.add(e.variable)
        elif isinstance(e, Not):
            stack.append(e.expr)
        else:
            stack.extend(e.items)
    return out


def assign_stages(rules: Sequence[Rule], outputs: Iterable[str]) -> list[Rule]:
    """Stages for rules that a tool activates in order (fuzzylite's ``General`` activation).

    A rule starts a new stage when it tests an output and the current stage is 0, or tests
    an output another rule of the current stage concludes, or concludes an output another
    rule of the current stage tests. Then every rule that tests ``out`` sees, in stages
    below its own, exactly the rules before it that conclude ``out``, which is what the
    in-order tool computes. Rules that test no output before the first that does stay in
    stage 0; a list without output tests is returned unchanged.
    """
    out_names = set(outputs)
    stage = 0
    tested: set[str] = set()
    concluded: set[str] = set()
    staged = []
    for rule in rules:
        reads = tested_variables(rule.antecedent) & out_names
        writes = {o for o, _ in rule.consequents}
        if reads and (stage == 0 or reads & concluded or writes & tested):
            stage += 1
            tested, concluded = set(), set()
        elif stage and writes & tested:
            stage += 1
            tested, concluded = set(), set()
        tested |= reads
        concluded |= writes
        staged.append(dataclasses.replace(rule, stage=stage) if stage != rule.stage else rule)
    return staged


def unfed_output(rules: Sequence[Rule], outputs: Iterable[str]) -> tuple[int, str] | None:
    """The first rule (index, output) of an in-order list that tests an output no rule
    before it concludes (its degree would always be 0), or None."""
    out_names = set(outputs)
    concluded: set[str] = set()
    for k, rule in enumerate(rules):
        for name in sorted(tested_variables(rule.antecedent) & out_names):
            if name not in concluded:
                return k, name
        concluded |= {o for o, _ in rule.consequents}
    return None


def in_stage_order(items: Sequence[T], stages: Sequence[int]) -> list[T]:
    """``items`` sorted stably by their ``stages`` (for writers whose tools fire in order)."""
    order = sorted(range(len(items)), key=lambda i: stages[i])
    return [items[i] for i in order]


def refuse_chained(rb: RuleBase, command: str) -> None:
    """Raise a one-line :class:`~fuzzytune.errors.SpecError` when ``rb`` is chained, for a
    ``command`` (``sweep``, ``tune``) that does not evaluate chained rule bases yet."""
    first = next((k for k, r in enumerate(rb.rules) if r.stage), None)
    if first is None:
        return
    raise SpecError(
        f"fuzzytune {command} does not run chained rule bases yet (rules of stage 1 or later "
        f"test outputs; this one is of stage {rb.rules[first].stage}); fuzzytune eval, plot, "
        "export and sweep/tune with --data or --plant do, and so does "
        "fuzzytune.engines.engine_for",
        path=f"rules.list[{first}]",
        source=rb.source or rb.name,
    )
