"""The sweep replay as a plant: ``--plant replay:DATASET`` (docs/data.md).

The closed-loop replay of recorded sweeps (:mod:`fuzzytune.evaluation.replay`) behind the
plant protocol of :mod:`fuzzytune.plants.base`, one episode at a time: an episode is one
recording and one random symmetric start, its observations the rule file's vergence features
looked up at the head's angle (the same lookup, servo limits, stop rule and features as the
replay), its action the step (deg, minus = verge). With it, the generic ``sweep --plant`` and
``tune --plant`` run on recorded sweeps, and rank the combinations as ``sweep --recordings``
does (same episodes, same numbers: ``tests/test_plants_vergence.py``).

Episodes (seeds)
    The plant reads every sweep recording of ``DATASET`` (a dataset folder, a recording or a
    folder of them) with its split. Seed ``s`` is the ``s // N``-th start (the replay's
    :func:`~fuzzytune.evaluation.replay.start_angles_deg` with the option ``seed``) on the
    ``s % N``-th recording (``N`` recordings, sorted as the sweep reads them).
    :meth:`ReplayPlant.episode_seeds` gives a split's first ``n`` episodes, start-major
    (every recording's start 0, then every start 1, ...): the test side of a generic sweep
    or tuning run is the test recordings, its train side the train recordings.
Metrics
    Per episode, the replay's vergence metrics (:mod:`fuzzytune.evaluation.metrics`:
    ``success``, ``iters_1px``, ``final_error_px``, ...); per controller, the sweep's
    summaries (``success_rate``, ``iters_1px_median``, ``final_error_px_median``, ...) and
    its ranking (success rate, then median iterations to 1 px, then median final error).

Options (``replay:DATASET?key=value&...``): ``seed`` (0), ``max_steps`` (40), ``stop_deg``
(0.05), ``stop_count`` (2), ``lookup`` (linear | nearest), ``min_deg`` (0), ``max_deg``,
``max_step_deg``, ``on_min`` (clip | return) — those of ``sweep --recordings``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np

from fuzzytune.errors import DatasetError, PlantError
from fuzzytune.evaluation.metrics import summarize_metrics, trajectory_metric_arrays
from fuzzytune.evaluation.replay import (
    ReplayConfig,
    ServoLimits,
    SweepTable,
    _Lookup,
    _range_deg,
    episode_seed,
)
from fuzzytune.plants._vergence import VergenceInputs, metrics_row, one_batch
from fuzzytune.plants.specs import register_plant_kind
from fuzzytune.rulebase.model import RuleBase

__all__ = ["ReplayPlant", "RANKING"]

#: How the sweep ranks controllers: (summary column, ascending).
RANKING = (
    ("success_rate", False),
    ("iters_1px_median", True),
    ("final_error_px_median", True),
)


class ReplayPlant:
    """Recorded sweeps behind the plant protocol (see the module docstring).

    Parameters
    ----------
    recordings : path or sequence of SweepTable
    seed : int
        Seed of the start angles (``sweep --seed``).
    max_steps, stop_deg, stop_count, lookup : see :class:`ReplayConfig`
    min_deg, max_deg, max_step_deg, on_min : see :class:`ServoLimits`
    """

    ranking = RANKING
    #: The sweep's summaries an objective or ranking may use, and the ones maximised.
    metric_names = (
        "success_rate",
        "iters_1px_median",
        "iters_2px_median",
        "final_error_px_median",
        "final_error_px_p95",
        "false_fixation_rate",
        "steps_median",
        "zncc_ratio_median",
    )
    maximize = ("success_rate", "zncc_ratio_median")
    dt_s = 1.0  # one image per step: IAE-like metrics count images

    def __init__(
        self,
        recordings: str | Path | Sequence[SweepTable],
        *,
        seed: int = 0,
        max_steps: int = 40,
        stop_deg: float = 0.05,
        stop_count: int = 2,
        lookup: str = "linear",
        min_deg: float = 0.0,
        max_deg: float | None = None,
        max_step_deg: float | None = None,
        on_min: str = "clip",
    ) -> None:
        self.where = f"replay:{recordings}" if isinstance(recordings, str | Path) else "replay"
        self._source = recordings
        self.seed = int(seed)
        try:
            self.config = ReplayConfig(
                max_steps=int(max_steps),
                stop_deg=float(stop_deg),
                stop_count=int(stop_count),
                lookup=str(lookup),
                limits=ServoLimits(
                    min_deg=float(min_deg),
                    max_deg=None if max_deg is None else float(max_deg),
                    max_step_deg=None if max_step_deg is None else float(max_step_deg),
                    on_min=str(on_min),
                ),
            )
        except (TypeError, ValueError) as err:
            raise PlantError(f"{self.where}: {err}") from None
        self.max_steps = self.config.max_steps
        self._inputs = VergenceInputs()
        self.tables = self._load(with_disparity=False)
        self.action_names = ("step",)
        self._k = -1
        self._theta: list[float] = []

    def _load(self, *, with_disparity: bool) -> list[SweepTable]:
        from fuzzytune.evaluation.sweep import load_tables

        src = self._source
        if isinstance(src, str | Path):
            if not Path(src).exists():
                raise PlantError(f"{self.where}: no such recording or dataset folder")
            tables = load_tables(cast(Any, src), with_disparity=with_disparity)
        else:
            tables = load_tables(list(src), with_disparity=with_disparity)
        if not tables:
            raise DatasetError(f"{self.where}: no sweep recording found")
        return tables

    # -- the generic code's hooks ------------------------------------------------------------
    @property
    def observation_names(self) -> tuple[str, ...]:
        return self._inputs.names

    def bind(self, rb: RuleBase) -> None:
        """Observe ``rb``'s inputs; measure the match on the frames when they need it."""
        self._inputs.bind(rb, self.where)
        self.action_names = (self._inputs.output,)
        if self._inputs.needs_disparity and not all(t.has_match for t in self.tables):
            self.tables = self._load(with_disparity=True)

    def episode_seeds(self, split: str, n: int) -> list[int]:
        """The first ``n`` episodes of the recordings of ``split`` (start-major)."""
        mine = [i for i, t in enumerate(self.tables) if t.split == split]
        if not mine:
            raise PlantError(
                f"{self.where}: no {split} recording (splits: "
                f"{', '.join(sorted({t.split or '(none)' for t in self.tables}))})"
            )
        total = len(self.tables)
        return [(k // len(mine)) * total + mine[k % len(mine)] for k in range(int(n))]

    def summarize(self, episodes: Sequence[Any]) -> dict[str, float]:
        """The sweep's summaries (``fuzzytune.evaluation.metrics.summarize_metrics``)."""
        import pandas as pd

        rows = [e.metrics for e in episodes]
        if not rows or "success" not in rows[0]:
            return {}
        df = pd.DataFrame(rows).assign(_g=0)
        s = summarize_metrics(df, ["_g"]).iloc[0].to_dict()
        s.pop("_g", None)
        return {str(k): float(v) for k, v in s.items() if isinstance(v, int | float | np.number)}

    # -- the protocol ------------------------------------------------------------------------
    def reset(self, seed: int) -> dict[str, float]:
        seed = int(seed)
        if seed < 0:
            raise PlantError(f"{self.where}: episode seeds are >= 0, got {seed}")
        k, start = seed % len(self.tables), seed // len(self.tables)
        table = self.tables[k]
        lo, hi = _range_deg(table, self.config.limits)
        u = np.random.default_rng(episode_seed(self.seed, table.recording_id, start)).random()
        theta0 = float(lo + u * (hi - lo))
        self._k, self._lo, self._hi = k, lo, hi
        self._lookup = _Lookup([table], self.config.lookup)
        self._theta0 = theta0
        self._theta = [theta0]
        self._zncc: list[float] = []
        self._applied: list[float] = []
        self._clipped: list[bool] = []
        self._clipped_low: list[bool] = []
        self._still = 0
        self._inputs.reset()
        return self._observe()

    def _observe(self) -> dict[str, float]:
        cur = self._theta[-1]
        cols = self._lookup(np.zeros(1, dtype=np.int64), np.array([cur]))
        cols = {k: v for k, v in cols.items() if not k.startswith("_")}
        self._batch = one_batch(cols, cur)
        self._zncc.append(float(cols["zncc"][0]))
        return self._inputs.observe(self._batch)

    def step(self, actions: Mapping[str, float]) -> tuple[dict[str, float], bool]:
        if self._k < 0:
            raise PlantError(f"{self.where}: step before reset")
        s = self._inputs.take_step(actions, self._batch, self.where)
        cur = self._theta[-1]
        lim = self.config.limits
        c = False
        if lim.max_step_deg is not None:
            c = abs(s) > lim.max_step_deg
            s = float(np.clip(s, -lim.max_step_deg, lim.max_step_deg))
        target = cur - s
        low = target < self._lo
        c = c or low or target > self._hi
        target = float(np.clip(target, self._lo, self._hi))
        if lim.on_min == "return" and low:
            target = self._theta0
        move = cur - target
        self._applied.append(move)
        self._clipped.append(bool(c))
        self._clipped_low.append(bool(low))
        self._theta.append(target)
        self._still = self._still + 1 if abs(move) < self.config.stop_deg else 0
        obs = self._observe()
        done = self._still >= self.config.stop_count or len(self._applied) >= self.max_steps
        return obs, done

    def episode_metrics(self) -> dict[str, float]:
        """The replay's vergence metrics of the episode just run."""
        table = self.tables[self._k]
        T = self.max_steps
        steps = len(self._applied)

        def pad(values: list[Any], width: int, fill: Any) -> np.ndarray:
            a = np.full((1, width), fill, dtype=type(fill))
            a[0, : len(values)] = values
            return a

        m = trajectory_metric_arrays(
            pad(self._theta, T + 1, math.nan),
            np.array([steps]),
            pad(self._applied, T, math.nan),
            pad(self._clipped, T, False),
            pad(self._clipped_low, T, False),
            pad(self._zncc, T + 1, math.nan),
            ground_truth_deg=table.ground_truth_deg,
            f_px=table.f_px,
            sweep_theta_deg=table.theta_deg,
            sweep_zncc=table.zncc,
            stop_deg=self.config.stop_deg,
        )
        return metrics_row(m)


def _make(target: str, **options: Any) -> ReplayPlant:
    return ReplayPlant(target, **options)


register_plant_kind("replay", _make, "recorded sweeps, closed loop (fuzzytune.evaluation)")
