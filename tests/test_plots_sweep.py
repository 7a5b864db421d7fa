"""Sweep figures: honest colour scales, also when nothing succeeded."""

from __future__ import annotations

import numpy as np
import pandas as pd

from fuzzytune.plots.sweep import plot_method_heatmap
from fuzzytune.rulebase.model import AGGREGATION_METHODS, MAMDANI_DEFUZZIFICATION


def _episodes(success: float) -> pd.DataFrame:
    rows = []
    for a in AGGREGATION_METHODS:
        for d in MAMDANI_DEFUZZIFICATION:
            for k in range(4):
                ok = k < round(4 * success)
                rows.append(
                    {
                        "controller": "fuzzy",
                        "aggregation": a,
                        "defuzzification": d,
                        "iters_1px": 3.0 if ok else np.nan,
                        "success": ok,
                    }
                )
    return pd.DataFrame(rows)


def test_success_scale_is_0_to_100_percent_whatever_the_values():
    """A sweep topping out at 25 % does not look like a perfect one: the scale ends at 100 %."""
    fig = plot_method_heatmap(_episodes(0.25))
    iters, success = fig.axes[0].images[0], fig.axes[1].images[0]
    assert success.get_clim() == (0.0, 1.0)
    assert iters.get_clim()[0] == 0.0
    np.testing.assert_allclose(success.get_array(), 0.25)


def test_heatmap_when_no_episode_succeeded():
    """No success anywhere: iterations are all n/a, the figure is still drawn."""
    fig = plot_method_heatmap(_episodes(0.0))
    texts = [t.get_text() for t in fig.axes[0].texts]
    assert texts == ["n/a"] * (len(AGGREGATION_METHODS) * len(MAMDANI_DEFUZZIFICATION))
    assert fig.axes[1].images[0].get_clim() == (0.0, 1.0)
