"""The one choice of engine for a rule base, wherever a rule file is evaluated.

A rule file means the same thing in ``fuzzytune eval``, ``plot``, ``freeze``, the closed-loop
controllers, sweeps, the tuner and the Python API, because each of them builds its engine with
:func:`engine_for`:

* an output with ``hold_previous`` or a ``formula`` term reading an output
  (:func:`~fuzzytune.engines.stateful.needs_state`) ->
  :class:`~fuzzytune.engines.stateful.StatefulEngine` (which composes
  :class:`~fuzzytune.engines.chain.ChainEngine` when the rules are also chained);
* rules in stages (``rb.chained``) -> :class:`~fuzzytune.engines.chain.ChainEngine`;
* else :class:`~fuzzytune.engines.fast.FastEngine`.

The three take the same options (``aggregation``, ``defuzzification``, ``compiled``,
``max_error``...) and share ``evaluate``/``evaluate_array``/``stats``/``modes``.
"""

from __future__ import annotations

from typing import Any

from fuzzytune.engines.chain import ChainEngine
from fuzzytune.engines.fast import FastEngine, cached_engine
from fuzzytune.engines.stateful import StatefulEngine, needs_state
from fuzzytune.rulebase.model import RuleBase

__all__ = ["Engine", "engine_for", "evaluate"]

#: What :func:`engine_for` returns.
Engine = FastEngine | ChainEngine | StatefulEngine


def engine_for(rb: RuleBase, **options: Any) -> Engine:
    """The engine that evaluates ``rb`` with every meaning it has (see the module doc).

    Parameters
    ----------
    rb : RuleBase
    **options
        Passed to the engine (``aggregation``, ``defuzzification``, ``compiled``...).

    Examples
    --------
    >>> from fuzzytune.rulebase.model import Is, Rule, RuleBase, Term, Variable
    >>> lo = Term("lo", "tri", {"a": 0, "b": 0, "c": 1})
    >>> x, y = Variable("x", (0.0, 1.0), terms=(lo,)), Variable("y", (0.0, 1.0), terms=(lo,))
    >>> rb = RuleBase("one", (x,), (y,), (Rule(Is("x", "lo"), (("y", "lo"),)),))
    >>> type(engine_for(rb)).__name__
    'FastEngine'
    """
    if needs_state(rb):
        return StatefulEngine(rb, **options)
    if rb.chained:
        return ChainEngine(rb, **options)
    return FastEngine(rb, **options)


def evaluate(
    rb: RuleBase,
    inputs: object,
    *,
    explain: bool = False,
    aggregation: str | None = None,
    defuzzification: str | None = None,
) -> Any:
    """One-shot convenience (``fuzzytune.evaluate``): ``engine_for(rb, **overrides)``'s
    ``evaluate(inputs)``.

    A plain rule base's engine is cached per rule-base content
    (:func:`~fuzzytune.engines.fast.cached_engine`); a chained or stateful one is built per
    call. With a ``hold_previous`` output, the rows of ``inputs`` are time steps in order
    from no previous value (:class:`~fuzzytune.engines.stateful.StatefulEngine`).

    Examples
    --------
    >>> from fuzzytune.rulebase.model import Is, Rule, RuleBase, Term, Variable
    >>> every = Term("any", "trap", {"a": 0, "b": 0, "c": 1, "d": 1})
    >>> x = Variable("x", (0.0, 1.0), terms=(every,))
    >>> y = Variable("y", (0.0, 4.0), terms=(Term("mid", "tri", {"a": 1, "b": 2, "c": 3}),))
    >>> rb = RuleBase("one", (x,), (y,), (Rule(Is("x", "any"), (("y", "mid"),)),))
    >>> evaluate(rb, {"x": 0.5})
    {'y': 2.0}
    """
    overrides = {"aggregation": aggregation, "defuzzification": defuzzification}
    if needs_state(rb) or rb.chained:
        return engine_for(rb, **overrides).evaluate(inputs, explain=explain)
    return cached_engine(rb, **overrides).evaluate(inputs, explain=explain)
