"""Tolerances of the engine tests with and without the compiled kernel.

With numba the kernel runs every exact mode and the tests check it to round-off. Without it
(not installed, or ``FUZZYTUNE_NO_NUMBA=1``) the outputs the kernel would run are sampled by
the fallback (``fuzzytune.engines.sampled``), whose stated bound is one sample step: the
tests then check that bound instead of exactness (:func:`fallback_step`), and tests of exact
tie decisions, which no sampler can make, are skipped (:data:`needs_kernel`).
"""

from __future__ import annotations

import pytest

from fuzzytune.engines import _kernels
from fuzzytune.engines.fast import FastEngine

KERNEL = _kernels.AVAILABLE

#: mark for tests of the kernel's exact tie rules (a sampler decides ties on its samples)
needs_kernel = pytest.mark.skipif(
    not KERNEL, reason="exact tie decisions of the compiled kernel (numba not available)"
)


def fallback_step(engine: FastEngine, output: str) -> float:
    """The sample step of ``output`` when the no-numba fallback samples it in place of the
    kernel, else 0 (exact modes, and outputs that are sampled with or without numba)."""
    out = engine._outputs[engine.output_names.index(output)]
    if out.mode != "sampled" or not out.piecewise_linear:
        return 0.0
    return (out.hi - out.lo) / (out.resolution - 1)
