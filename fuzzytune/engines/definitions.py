"""The engine's shared definitions: the tolerances of "maximal" and the exact output kinds.

``docs/engine.md`` ("Semantics") states what they mean; every engine module takes them from
here (the compiled kernel, the sampled fallback, the outputs).
"""

from __future__ import annotations

__all__ = [
    "MAX_RTOL",
    "TIE_XTOL",
    "MAX_SAMPLED_RESOLUTION",
    "PIECEWISE_LINEAR_KINDS",
    "TRAP_KINDS",
]

#: Relative tolerance of "maximal" for mom/som/lom: mu >= (1 - MAX_RTOL) * max(mu).
MAX_RTOL = 1e-12
#: Abscissa tolerance of the maximal set, relative to the output span: a maximal interval
#: shorter than this is a point (for mom), so breakpoints that coincide up to round-off never
#: make a ~1e-15-long "plateau" outweigh an isolated peak.
TIE_XTOL = 1e-9
#: Most samples a sampled output may use when ``max_error`` asks for more than the rule file.
MAX_SAMPLED_RESOLUTION = 2_000_001
#: Output-term kinds integrated exactly (their implied sets are piecewise linear): each is a
#: point list to the kernel and the additive mode (trap/tri their four corners).
PIECEWISE_LINEAR_KINDS = ("trap", "tri", "pwl")
#: The kinds given by four corners ``a <= b <= c <= d`` (vectorised input blocks, live path).
TRAP_KINDS = ("trap", "tri")
