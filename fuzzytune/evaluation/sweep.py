"""The method sweep: every aggregation x defuzzification combination and the baselines.

:func:`sweep` replays the rule base with every requested combination (by default all
4 x 5 = 20) and the baselines (ref. [5] hill climb, disparity search, oracle) against every
sweep recording from many seeded random starts, and returns one tidy DataFrame with a row per
episode. :func:`summarize` ranks the combinations.

Work is split into one task per controller (all recordings and starts of a task run in
lockstep, one engine call per move), executed serially, on local processes or on a Dask
cluster (:mod:`fuzzytune.evaluation._parallel`). Starts depend only on
``(seed, recording, start index)``, so every controller sees the same starts and the table is
identical whatever the parallelism, except the timing column ``compute_s_per_step``.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from fuzzytune.control.base import BatchController
from fuzzytune.control.disparity import DisparityController
from fuzzytune.control.hillclimb import HillClimbController
from fuzzytune.control.oracle import OracleController
from fuzzytune.engines.fast import folded_default_warnings
from fuzzytune.errors import DatasetError, FuzzytuneError, SpecError
from fuzzytune.evaluation._parallel import check_scheduler, run_tasks
from fuzzytune.evaluation.metrics import summarize_metrics, trajectory_metric_arrays
from fuzzytune.evaluation.replay import (
    ReplayConfig,
    SweepTable,
    load_sweep_table,
    replay,
    start_angles_deg,
)
from fuzzytune.recordings.catalog import find_recordings  # re-exported (its home: the catalog)
from fuzzytune.rulebase.model import (
    AGGREGATION_METHODS,
    DEFUZZIFICATION_METHODS,
    MAMDANI_DEFUZZIFICATION,
    RuleBase,
)

__all__ = [
    "sweep",
    "summarize",
    "ControllerSpec",
    "BASELINES",
    "find_recordings",
    "load_tables",
    "run_controller",
    "EPISODE_KEY",
]

log = logging.getLogger(__name__)

BASELINES = ("hillclimb", "disparity", "oracle")
#: Columns that identify an episode (sort order of the sweep table).
EPISODE_KEY = ("controller", "aggregation", "defuzzification", "recording", "start_index")
_ORDER = {name: i for i, name in enumerate(("fuzzy", *BASELINES))}
_DEFAULT_CONFIG = ReplayConfig()
_SMALL_SWEEP_EPISODES = 2000


@dataclass(frozen=True)
class ControllerSpec:
    """A picklable description of a controller to build in a worker.

    Attributes
    ----------
    kind : {"fuzzy", "hillclimb", "disparity", "oracle"}
    rulebase : RuleBase or None
        For ``"fuzzy"``.
    aggregation, defuzzification : str
        For ``"fuzzy"``; empty for baselines.
    options : mapping
        Keyword arguments of the controller's class.
    """

    kind: str
    rulebase: RuleBase | None = None
    aggregation: str = ""
    defuzzification: str = ""
    options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        """Unique name, also used to seed per-episode noise."""
        if self.kind == "fuzzy":
            return f"fuzzy:{self.aggregation}/{self.defuzzification}"
        return self.kind

    def build(self) -> BatchController:
        """Instantiate the controller.

        Raises
        ------
        SpecError
            Unknown controller kind, or an option the controller does not take.
        """
        import inspect

        cls = self._class()
        opts = dict(self.options)
        params = inspect.signature(cls.__init__).parameters
        taken = {"rb", "aggregation", "defuzzification", "name"} if self.kind == "fuzzy" else set()
        known = [p for p in params if p not in ("self", *taken)]
        bad = [k for k in opts if k not in known]
        if bad:
            raise SpecError(
                f"{self.kind} controller: unknown option(s) {', '.join(map(repr, bad))}; "
                f"known: {', '.join(known)}"
            )
        if self.kind == "fuzzy":
            from fuzzytune.control.fuzzy import FuzzyController

            if self.rulebase is None:
                raise SpecError("a fuzzy controller spec needs a rule base")
            return FuzzyController(
                self.rulebase,
                aggregation=self.aggregation,
                defuzzification=self.defuzzification,
                name=self.label,
                **opts,
            )
        return cls(**opts)

    def _class(self) -> type[Any]:
        from fuzzytune.control.fuzzy import FuzzyController

        classes: dict[str, type] = {
            "fuzzy": FuzzyController,
            "hillclimb": HillClimbController,
            "disparity": DisparityController,
            "oracle": OracleController,
        }
        if self.kind not in classes:
            raise SpecError(
                f"unknown controller {self.kind!r}; known: fuzzy, {', '.join(BASELINES)}"
            )
        return classes[self.kind]


@dataclass(frozen=True)
class _Task:
    spec: ControllerSpec
    tables: tuple[SweepTable, ...]
    starts: tuple[np.ndarray, ...]
    config: ReplayConfig
    seed: int


def run_controller(
    spec: ControllerSpec,
    tables: Sequence[SweepTable],
    starts_deg: Sequence[np.ndarray],
    *,
    config: ReplayConfig = _DEFAULT_CONFIG,
    seed: int = 0,
) -> pd.DataFrame:
    """Replay one controller on all tables and return its episode rows (see :func:`sweep`)."""
    return _rows(spec, spec.build(), tables, starts_deg, config=config, seed=seed)


def _rows(
    spec: ControllerSpec,
    controller: BatchController,
    tables: Sequence[SweepTable],
    starts_deg: Sequence[np.ndarray],
    *,
    config: ReplayConfig,
    seed: int,
) -> pd.DataFrame:
    result = replay(controller, tables, starts_deg, config=config, seed=seed)
    parts: list[dict[str, np.ndarray]] = []
    for k, table in enumerate(tables):
        sel = result.table_index == k
        n = int(sel.sum())
        if not n:
            continue
        m = trajectory_metric_arrays(
            result.theta_deg[sel],
            result.steps[sel],
            result.applied_deg[sel],
            result.clipped[sel],
            result.clipped_low[sel],
            result.zncc[sel],
            ground_truth_deg=table.ground_truth_deg,
            f_px=table.f_px,
            sweep_theta_deg=table.theta_deg,
            sweep_zncc=table.zncc,
            stop_deg=config.stop_deg,
        )
        head = {
            "controller": np.full(n, spec.kind, dtype=object),
            "aggregation": np.full(n, spec.aggregation, dtype=object),
            "defuzzification": np.full(n, spec.defuzzification, dtype=object),
            "recording": np.full(n, table.recording_id, dtype=object),
            "scene": np.full(n, table.scene, dtype=object),
            "experiment": np.full(n, table.experiment, dtype=object),
            "split": np.full(n, table.split, dtype=object),
            "start_index": result.start_index[sel],
        }
        tail = {"stopped": result.stopped[sel], "compute_s_per_step": result.compute_s[sel]}
        parts.append({**head, **m, **tail})
    if not parts:
        return pd.DataFrame()
    return pd.DataFrame({key: np.concatenate([p[key] for p in parts]) for key in parts[0]})


def _run_task(task: _Task) -> tuple[pd.DataFrame, dict[str, int]]:
    """One controller's rows, and the engine's counts ``{"points", "defaulted"}`` (fuzzy)."""
    # the engine's own "declared default" warnings are dropped: the sweep reports the counts
    with folded_default_warnings():
        controller = task.spec.build()
        df = _rows(
            task.spec, controller, task.tables, task.starts, config=task.config, seed=task.seed
        )
    stats = getattr(getattr(controller, "engine", None), "stats", None)
    counts = {"points": 0, "defaulted": 0}
    if stats is not None:
        counts = {"points": int(stats.points), "defaulted": int(sum(stats.defaulted.values()))}
    return df, counts


def load_tables(
    recordings: Iterable[Any], *, split: str | None = None, with_disparity: bool = False
) -> list[SweepTable]:
    """Sweep tables from paths, Recordings or SweepTables; run recordings are skipped.

    Parameters
    ----------
    recordings : path, recording or iterable of them
        Recording folders, folders of recordings, dataset folders, ``Recording`` objects,
        open datasets or recordings already located by
        :func:`fuzzytune.recordings.catalog.select`, and :class:`SweepTable` objects (kept as
        they are).
    split : str, optional
        Keep only tables of this split (``"train"``/``"test"``).
    with_disparity : bool
        Measure the match of every frame (``disparity_px``, ``disparity_deg``,
        ``match_confidence``, ...) on the stored images with :mod:`fuzzytune.observation`,
        for tables that lack it (frames measured this way replace a logged ``disparity_px``,
        so the replay sees exactly what the head loop computes).

    Notes
    -----
    Each recording's split is the catalog's (:meth:`~fuzzytune.recordings.catalog.Located.
    split_with`); this function never reads a manifest or a split file.
    """
    import dataclasses

    from fuzzytune.recordings import catalog
    from fuzzytune.recordings.format import read_recording

    if split is not None and split not in catalog.SPLITS:
        raise DatasetError(f"unknown split {split!r}; known: {', '.join(catalog.SPLITS)}")
    selector = catalog.Selector()  # each dataset read once for all the items
    items: list[SweepTable | catalog.Located] = []
    for item in (
        [recordings] if isinstance(recordings, SweepTable) else catalog.one_or_many(recordings)
    ):
        if isinstance(item, SweepTable):
            items.append(item)
        else:
            items.extend(catalog.select(item, selector=selector))
    tables: list[SweepTable] = []
    for item in items:
        if isinstance(item, SweepTable):
            tables.append(item)
            continue
        if item.recording is not None:
            rec = item.recording
            if rec.kind != "sweep":
                log.info("%s: a %s recording, skipped by the sweep", rec.path, rec.kind)
                continue
            table = SweepTable.from_recording(rec, recording_id=rec.path.name)
        else:
            rec = read_recording(item.path)
            if rec.kind != "sweep":
                log.info("%s: a %s recording, skipped by the sweep", item.path, rec.kind)
                continue
            table = load_sweep_table(item.path)
        own = item.split_with(rec.meta)
        if table.split != own:
            table = dataclasses.replace(table, split=own)
        if with_disparity and not table.has_match and (not split or table.split == split):
            table = _with_frame_match(table, rec)
        tables.append(table)
    if split:
        if tables and not any(t.split == split for t in tables):
            folders = [i.path for i in items if not isinstance(i, SweepTable)]
            raise DatasetError(catalog.split_problem(split, [t.split for t in tables], folders))
        tables = [t for t in tables if t.split == split]
    ids = [t.recording_id for t in tables]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise DatasetError(f"recording id(s) used twice: {', '.join(dupes)}")
    return tables


def _with_frame_match(table: SweepTable, rec: Any) -> SweepTable:
    """The match columns (and ``disparity_px``) of every frame, from the stored images through
    :func:`fuzzytune.observation.observe_recording` (the head loop's path; cached)."""
    from fuzzytune.control.base import MATCH_FIELDS
    from fuzzytune.observation import observe_recording

    if not getattr(rec, "has_frames", False):
        return table
    try:
        cols = observe_recording(rec)
    except DatasetError as err:
        log.warning("%s: no match measurement from the frames: %s", table.recording_id, err)
        return table
    theta = rec.theta_deg()
    first = {float(t): i for i, t in reversed(list(enumerate(theta)))}
    rows = np.array([first[float(t)] for t in table.theta_deg])
    return table.with_match({k: cols[k][rows] for k in ("disparity_px", *MATCH_FIELDS)})


def _resolve_rulebase(rulefile_or_rb: Any) -> RuleBase:
    if isinstance(rulefile_or_rb, RuleBase):
        return rulefile_or_rb
    from fuzzytune.formats.toml import load_rulebase

    return load_rulebase(rulefile_or_rb)


def _check_methods(names: Sequence[str], known: Sequence[str], what: str) -> list[str]:
    if isinstance(names, str):
        names = [names]  # "sum", not the letters s, u, m
    if not names:
        raise SpecError(f"no {what} method given; known: {', '.join(known)}")
    bad = [n for n in names if n not in known]
    if bad:
        raise SpecError(f"unknown {what} {', '.join(map(repr, bad))}; known: {', '.join(known)}")
    return list(names)


def sweep(
    rulefile_or_rb: str | os.PathLike[str] | RuleBase | None,
    recordings: Iterable[Any],
    *,
    aggregations: Sequence[str] = AGGREGATION_METHODS,
    defuzzifications: Sequence[str] = MAMDANI_DEFUZZIFICATION,
    baselines: bool | Sequence[str] | Mapping[str, Mapping[str, Any]] = True,
    starts: int = 100,
    seed: int = 0,
    scheduler: Any = None,
    progress: bool = True,
    split: str | None = None,
    config: ReplayConfig = _DEFAULT_CONFIG,
    controller_options: Mapping[str, Any] | None = None,
) -> pd.DataFrame:
    """Replay every method combination and the baselines over recordings; a row per episode.

    Parameters
    ----------
    rulefile_or_rb : path, RuleBase or None
        The rule base (None: baselines only).
    recordings : path, recording or iterable of them
        Sweep recordings: folders, folders of recordings, ``Recording`` or
        :class:`~fuzzytune.evaluation.replay.SweepTable` objects (run recordings are skipped).
    aggregations, defuzzifications : str or sequence of str
        Methods to combine (default: all 4 x 5).
    baselines : bool, sequence of names or mapping name -> options
        ``True``: hill climb, disparity search (on recordings with a disparity) and oracle.
    starts : int
        Random symmetric starts per recording.
    seed : int
        Seed of the starts (and of optional ZNCC noise).
    scheduler : None, "serial", "processes", address or distributed.Client
        Where the tasks run (:func:`fuzzytune.evaluation._parallel.run_tasks`); ``None``:
        local processes, or this process for small sweeps (< 2000 episodes). The results
        are the same either way.
    progress : bool
        tqdm progress bar.
    split : str, optional
        Only recordings of this split.
    config : ReplayConfig
        Step budget, stop rule, lookup and servo limits.
    controller_options : mapping, optional
        Extra keyword arguments of :class:`~fuzzytune.control.fuzzy.FuzzyController`
        (e.g. ``feature_map``).

    Returns
    -------
    DataFrame
        Columns ``controller, aggregation, defuzzification, recording, scene, experiment, split,
        start_index, start_deg, final_deg, steps, gt_deg, iters_1px, iters_2px,
        final_error_deg, final_error_px, success, false_fixation, overshoots, zncc_start,
        zncc_final, zncc_max, zncc_ratio, reversals, travel_deg, clip_events,
        clip_low_events, stopped, compute_s_per_step`` (metrics:
        :mod:`fuzzytune.evaluation.metrics`), sorted by :data:`EPISODE_KEY`.
    """
    if isinstance(starts, bool) or not isinstance(starts, int | np.integer) or starts < 1:
        raise FuzzytuneError(f"sweep needs an integer starts >= 1, got {starts!r}")
    check_scheduler(scheduler)
    specs: list[ControllerSpec] = []
    if rulefile_or_rb is not None:
        rb = _resolve_rulebase(rulefile_or_rb)
        aggs = _check_methods(aggregations, AGGREGATION_METHODS, "aggregation")
        defs = _check_methods(defuzzifications, DEFUZZIFICATION_METHODS, "defuzzification")
        opts: Mapping[str, Any] = dict(controller_options or {})
        specs += [ControllerSpec("fuzzy", rb, a, d, options=opts) for a in aggs for d in defs]
    if baselines is True:
        base: Mapping[str, Mapping[str, Any]] = {b: {} for b in BASELINES}
    elif baselines is False:
        base = {}
    elif isinstance(baselines, Mapping):
        base = baselines
    else:
        base = {b: {} for b in baselines}
    for name, opts in base.items():
        if name not in BASELINES:
            raise SpecError(f"unknown baseline {name!r}; known: {', '.join(BASELINES)}")
        specs.append(ControllerSpec(name, options=dict(opts)))
    if not specs:
        raise FuzzytuneError("sweep: nothing to run (no rule base and no baselines)")
    for spec in specs:
        # here, not in a worker: a bad feature name or option is one clear line, and
        # before any recording is read
        spec.build()
    need_disp = any(s.kind == "disparity" for s in specs) or _uses_disparity(specs)
    tables = load_tables(recordings, split=split, with_disparity=need_disp)
    if not tables:
        raise DatasetError(
            "sweep: no sweep recording found" + (f" in split {split!r}" if split else "")
        )
    starts_deg = [start_angles_deg(t, starts, seed, limits=config.limits) for t in tables]
    tasks: list[_Task] = []
    for spec in specs:
        keep = list(range(len(tables)))
        if spec.kind == "disparity" or (spec.kind == "fuzzy" and _uses_disparity([spec])):
            match = spec.kind == "fuzzy" and _uses_disparity([spec], match_only=True)
            keep = [
                i for i, t in enumerate(tables) if t.has_disparity and (t.has_match or not match)
            ]
            skipped = [tables[i].recording_id for i in range(len(tables)) if i not in keep]
            if skipped:
                log.warning(
                    "%s skipped on %d recording(s) without a disparity measurement: %s",
                    spec.label,
                    len(skipped),
                    ", ".join(skipped),
                )
            if not keep:
                continue
        tasks.append(
            _Task(
                spec,
                tuple(tables[i] for i in keep),
                tuple(starts_deg[i] for i in keep),
                config,
                seed,
            )
        )
    n_episodes = sum(len(s) for task in tasks for s in task.starts)
    if scheduler is None and n_episodes < _SMALL_SWEEP_EPISODES:
        scheduler = "serial"  # starting processes would cost more than it saves
    results = run_tasks(_run_task, tasks, scheduler=scheduler, progress=progress)
    _warn_defaulted([(task.spec.label, counts) for task, (_, counts) in zip(tasks, results)])
    parts = [p for p, _ in results if len(p)]
    if not parts:
        raise DatasetError("sweep: no episode ran (no recording suits the controllers)")
    df = pd.concat(parts, ignore_index=True)
    return _sort(df)


def _warn_defaulted(counted: Sequence[tuple[str, dict[str, int]]]) -> None:
    """One warning for every controller whose engine returned the declared default.

    Controllers with the same counts (typically every ``min`` aggregation pair of a rule base,
    empty everywhere) share one line instead of one line each.
    """
    groups: dict[tuple[int, int], list[str]] = {}
    for label, counts in counted:
        if counts.get("defaulted"):
            groups.setdefault((counts["defaulted"], counts["points"]), []).append(label)
    for (defaulted, points), labels in groups.items():
        each = " each" if len(labels) > 1 else ""
        log.warning(
            "%s: %d of %d evaluations%s had an empty aggregate and returned the output's "
            "declared default (a gap in rule coverage, or this method pair on this rule base)",
            ", ".join(labels),
            defaulted,
            points,
            each,
        )


def _uses_disparity(specs: Sequence[ControllerSpec], *, match_only: bool = False) -> bool:
    """Some fuzzy spec has an input that needs the match (``match_only``: other than
    ``disparity_px``, i.e. the calibrated match fields)."""
    from fuzzytune.control.features import lookup_feature

    for s in specs:
        if s.kind != "fuzzy" or s.rulebase is None:
            continue
        fmap = dict(s.options.get("feature_map") or {})
        for var in s.rulebase.inputs:
            name = fmap.get(var.name, var.name)
            feat = lookup_feature(name)
            if feat is not None and feat.needs_disparity:
                if match_only and feat.name == "disparity_px":
                    continue
                return True
    return False


def _sort(df: pd.DataFrame) -> pd.DataFrame:
    order = df["controller"].map(lambda c: _ORDER.get(c, len(_ORDER)))
    df = df.assign(_o=order).sort_values(
        ["_o", "aggregation", "defuzzification", "recording", "start_index"], kind="stable"
    )
    return df.drop(columns="_o").reset_index(drop=True)


def summarize(df: pd.DataFrame, *, by: Sequence[str] | None = None) -> pd.DataFrame:
    """Rank the combinations (and baselines) of a sweep table.

    One row per ``(controller, aggregation, defuzzification)`` (or ``by``), ranked by
    success rate (descending), then median iterations to 1 px, then median final error.
    Columns: ``rank``, the group keys, ``label``, ``episodes``, ``success_rate``,
    ``iters_1px_median``, ``iters_1px_p95``, ``iters_2px_median``, ``iters_2px_p95``,
    ``steps_median``, ``final_error_px_median``, ``final_error_px_p95``,
    ``false_fixation_rate``, ``zncc_ratio_median``, ``overshoots_mean``, ``reversals_mean``,
    ``travel_deg_median``, ``clip_events_mean``, ``compute_us_per_step``.
    """
    keys = list(by or ("controller", "aggregation", "defuzzification"))
    missing = [k for k in keys if k not in df]
    if missing:
        raise FuzzytuneError(f"summarize: the table has no column(s) {', '.join(missing)}")
    s = summarize_metrics(df, keys)
    if {"controller", "aggregation", "defuzzification"} <= set(keys):
        s.insert(
            len(keys),
            "label",
            [
                f"{c} {a}/{d}" if a or d else str(c)
                for c, a, d in zip(s["controller"], s["aggregation"], s["defuzzification"])
            ],
        )
    s = s.sort_values(
        ["success_rate", "iters_1px_median", "final_error_px_median"],
        ascending=[False, True, True],
        na_position="last",
        kind="stable",
    ).reset_index(drop=True)
    s.insert(0, "rank", np.arange(1, len(s) + 1))
    return s
