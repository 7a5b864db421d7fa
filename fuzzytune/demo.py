"""The whole fuzzytune workflow on the bundled defaults, ending in one offline HTML report.

``run_demo`` is what ``fuzzytune demo`` (and ``make demo``) runs, in numbered stages
(:func:`stage_names`; every stage reports its start and its own time):

1. ``validate`` the rule file (``rulebases/vergence-paper.toml``);
2. ``plots``: its membership functions, control surface and rule table;
3. ``sweep`` the 20 aggregation x defuzzification combinations and the baselines over the
   bundled TEST recordings (closed-loop replay, the same seeded starts for every controller);
4. per design (the paper's rule file, then ``rulebases/vergence-disparity.toml``, whose input
   is the signed disparity of the central window): ``tune`` it on the TRAIN split with a
   small budget and write the tuned rule file (only numbers change), ``export`` it as a
   frozen artifact and check it, ``run`` it closed loop on the simulated head (CANopen over
   python-can's virtual bus to four simulated CiA 402 drives, the simulator as the cameras);
5. ``compare``: untuned, tuned and baseline controllers on train and test with the sweep's
   starts, so that every table of the report counts the same episodes;
6. ``report``: ``index.html`` (relative links only) with the tables, captioned PNG plots
   and links to every file made.

Every controller has one name everywhere (:func:`controller_name`): ``vergence-paper
sum/centroid`` (a rule file's stem and its methods), ``vergence-paper tuned sum/centroid``,
``hillclimb [5]``, ``disparity search``, ``oracle``.

This module sits at the top layer (with ``cli``): it imports every other part and owns no
algorithm of its own. Progress is reported through the ``on_stage`` callback and the
libraries' own tqdm bars; nothing is printed here.
"""

from __future__ import annotations

import html
import json
import logging
import math
import os
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from fuzzytune import __version__, _files
from fuzzytune.errors import FuzzytuneError, SpecError
from fuzzytune.resources import example_path

logger = logging.getLogger(__name__)

# the checkout's files, or the copies inside an installed package (fuzzytune.resources)
DEFAULT_RULEFILE = example_path("rulebases/vergence-paper.toml")
DEFAULT_DISPARITY_RULEFILE = example_path("rulebases/vergence-disparity.toml")
DEFAULT_TRANSFER_RULEFILE = example_path("rulebases/vergence-transfer.toml")
DEFAULT_HEAD = example_path("heads/sim-head.toml")

# The budgets of the two modes. "quick" is for the end-to-end test (about a minute and a half);
# "full" is the README's `make demo` (its time is measured in the README).
BUDGETS: dict[str, dict[str, Any]] = {
    "full": {
        "sweep_starts": 100,
        "tune_maxiter": 12,
        "tune_popsize": 8,
        "tune_starts": 20,
        "run_steps": 30,
    },
    "quick": {
        "sweep_starts": 8,
        "tune_maxiter": 2,
        "tune_popsize": 3,
        "tune_starts": 4,
        "run_steps": 12,
    },
}

RANKING_COLUMNS = [
    "rank",
    "controller",
    "episodes",
    "success_rate",
    "iters_1px_median",
    "iters_1px_p95",
    "final_error_px_median",
    "false_fixation_rate",
    "zncc_ratio_median",
]
COMPARISON_COLUMNS = [
    "controller",
    "split",
    "episodes",
    "success_rate",
    "iters_1px_median",
    "iters_1px_p95",
    "final_error_px_median",
]
#: Every entry the demo (and its app stages) writes into its folder: the CLI replaces a folder
#: holding only these as a whole, and refuses one holding anything else.
DEMO_ENTRIES = (
    "index.html",
    "summary.json",
    "plots",
    "sweep",
    "inputs",
    "compare",
    "paper",
    "disparity",
    "transfer",
    "apps",
)
#: Baseline controllers of the sweep -> their one name in every table.
BASELINE_NAMES = {"hillclimb": "hillclimb [5]", "disparity": "disparity search", "oracle": "oracle"}
#: The engine's note about an empty aggregate (said once, in the report).
_EMPTY_AGGREGATE = "had an empty aggregate"


def controller_name(
    controller: str, aggregation: Any = None, defuzzification: Any = None, *, design: str = ""
) -> str:
    """The one name of a controller in the demo's tables, plots and console output.

    ``design`` is a rule file's stem, with `` tuned`` for a tuned rule base
    (``"vergence-paper tuned"``); fuzzy controllers add their methods, baselines have fixed
    names (:data:`BASELINE_NAMES`).
    """
    if controller in BASELINE_NAMES:
        return BASELINE_NAMES[controller]
    methods = f"{aggregation}/{defuzzification}" if aggregation or defuzzification else ""
    return " ".join(part for part in (design or controller, methods) if part)


@dataclass(frozen=True)
class StageEvent:
    """A stage started (``done`` False) or ended (``done`` True, with its ``elapsed_s``)."""

    index: int
    total: int
    name: str
    detail: str
    done: bool = False
    elapsed_s: float = 0.0


def stage_names(designs: Sequence[str] = ("paper", "disparity", "transfer")) -> list[str]:
    """Every stage of :func:`run_demo`, in order (the ``k/N`` of its progress lines)."""
    per_design = [f"{step} {d}" for d in designs for step in ("tune", "export", "run")]
    return ["validate", "plots", "sweep", *per_design, "compare", "report"]


@dataclass
class DemoResult:
    """What the demo produced.

    Attributes
    ----------
    out_dir : Path
        The output folder.
    report : Path
        ``index.html`` in ``out_dir``.
    ranking : pandas.DataFrame
        The sweep's ranking of the method combinations and baselines (test split), with the
        one ``controller`` name of each row.
    tuning_table : pandas.DataFrame or None
        Train/test metrics of untuned, tuned and baseline controllers (the sweep's starts).
    runs : list of dict
        Summary of each design's closed-loop run on the simulated CAN head.
    timings_s : dict of str to float
        Wall time of each stage.
    notes : list of str
        What the engine noted once for the whole demo (e.g. method pairs whose aggregate
        was always empty).
    """

    out_dir: Path
    report: Path
    ranking: pd.DataFrame
    tuning_table: pd.DataFrame | None
    runs: list[dict[str, Any]]
    timings_s: dict[str, float] = field(default_factory=dict)
    validation: list[str] = field(default_factory=list)
    exports: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    episodes_per_controller: int = 0


def _noop(event: StageEvent) -> None:
    return None


class _NoteCollector(logging.Filter):
    """Keeps the sweep's per-combination "empty aggregate" warnings out of the console."""

    def __init__(self) -> None:
        super().__init__()
        self.notes: list[str] = []

    def filter(self, record: logging.LogRecord) -> bool:
        message = record.getMessage()
        if _EMPTY_AGGREGATE in message:
            self.notes.append(message)
            return False
        return True


@contextmanager
def _collect_notes(collector: _NoteCollector) -> Iterator[None]:
    target = logging.getLogger("fuzzytune.evaluation.sweep")
    target.addFilter(collector)
    try:
        yield
    finally:
        target.removeFilter(collector)


def _rel(path: str | os.PathLike[str], out: Path) -> str:
    """``path`` relative to the report's folder, ``/``-separated (never absolute)."""
    return Path(os.path.relpath(Path(path).resolve(), out.resolve())).as_posix()


def _copy_input(src: Path, out: Path) -> Path:
    """A copy of an input file in ``out/inputs/`` (the report links it, not the original)."""
    dst = out / "inputs" / src.name
    dst.parent.mkdir(parents=True, exist_ok=True)
    # atomic (temporary file, rename): a planted link at dst is replaced, never followed
    _files.atomic_write(dst, _files.read_bytes(src, what="input", max_bytes=1 << 30))
    return dst


def _write_csv(df: pd.DataFrame, path: Path) -> None:
    """A table written whole and renamed: a kill or a full disk never leaves a torn CSV."""
    _files.atomic_write(path, df.to_csv(index=False), what="table")


def _remove_stale(target: Path) -> None:
    """Remove an earlier demo's file or folder; a symbolic link is removed, never followed."""
    if target.is_symlink() or (target.exists() and not target.is_dir()):
        target.unlink()
    elif target.is_dir():
        shutil.rmtree(target)


def _designs(
    rulefile: str | Path, disparity: str | Path | None, transfer: str | Path | None
) -> dict[str, Path]:
    """The designs a demo runs, by name (``None`` skips one)."""
    designs = {"paper": Path(rulefile)}
    if disparity is not None:
        designs["disparity"] = Path(disparity)
    if transfer is not None:
        designs["transfer"] = Path(transfer)
    return designs


def input_paths(
    *,
    rulefile: str | Path = DEFAULT_RULEFILE,
    dataset: str | Path | None = None,
    head: str | Path = DEFAULT_HEAD,
    disparity_rulefile: str | Path | None = DEFAULT_DISPARITY_RULEFILE,
    transfer_rulefile: str | Path | None = DEFAULT_TRANSFER_RULEFILE,
) -> list[Path]:
    """Every file and folder :func:`run_demo` reads with these arguments (its defaults
    included): what an output folder must not be, hold or lie inside."""
    from fuzzytune.recordings.catalog import bundled_dataset_dir

    designs = _designs(rulefile, disparity_rulefile, transfer_rulefile)
    data_dir = Path(dataset) if dataset is not None else bundled_dataset_dir()
    return [*designs.values(), data_dir, Path(head)]


def run_demo(
    out_dir: str | Path,
    *,
    mode: str = "full",
    rulefile: str | Path = DEFAULT_RULEFILE,
    dataset: str | Path | None = None,
    head: str | Path = DEFAULT_HEAD,
    scene: str | None = None,
    disparity_rulefile: str | Path | None = DEFAULT_DISPARITY_RULEFILE,
    transfer_rulefile: str | Path | None = DEFAULT_TRANSFER_RULEFILE,
    run_start_deg: float = 0.0,
    progress: bool = True,
    workers: int = 2,
    on_stage: Callable[[StageEvent], None] = _noop,
) -> DemoResult:
    """Run the whole workflow and write an HTML report.

    Parameters
    ----------
    out_dir : path
        Output folder; created, and emptied of an earlier demo's files.
    mode : {"full", "quick"}
        Budgets of :data:`BUDGETS`.
    rulefile, dataset, head : path
        The rule file, dataset folder (default: the bundled one) and head config.
    scene : str, optional
        Simulated scene of the closed-loop run (default: the head config's).
    disparity_rulefile : path or None
        A second design tuned, exported and run beside the paper's: the rule base on the
        signed disparity of the central window (``None`` skips it).
    transfer_rulefile : path or None
        A third design, in degrees and match confidence: the one that carries to other heads
        (``rulebases/vergence-transfer.toml``; ``None`` skips it). The dataset is split by
        head, so its test rows are heads the tuner never saw.
    run_start_deg : float
        Per-camera angle the closed-loop runs start from (0 = parallel).
    progress : bool
        Show tqdm progress bars of the sweep and the tuner.
    workers : int
        Local processes for the sweep and the tuner's population.
    on_stage : callable
        Called with a :class:`StageEvent` at the start and the end of every stage of
        :func:`stage_names`.

    Returns
    -------
    DemoResult
    """
    from fuzzytune.evaluation.sweep import load_tables, summarize, sweep
    from fuzzytune.evaluation.tune import tune
    from fuzzytune.export.freeze import check_artifact, freeze
    from fuzzytune.formats.toml import check_file
    from fuzzytune.frozen import load as load_frozen
    from fuzzytune.hardware.config import load_head_config
    from fuzzytune.hardware.loop import run_head
    from fuzzytune.plots.rulebase import save_rulebase_plots
    from fuzzytune.plots.sweep import save_sweep_plots
    from fuzzytune.recordings.catalog import bundled_dataset_dir, select
    from fuzzytune.recordings.format import read_recording
    from fuzzytune.sim import head_cameras  # noqa: F401 - registers cameras.source = "sim"

    if mode not in BUDGETS:
        raise FuzzytuneError(f"unknown demo mode {mode!r}; known: {', '.join(sorted(BUDGETS))}")
    budget = BUDGETS[mode]
    starts = int(budget["sweep_starts"])
    out = Path(out_dir)
    rulefile = Path(rulefile)
    data_dir = Path(dataset) if dataset is not None else bundled_dataset_dir()
    designs = _designs(rulefile, disparity_rulefile, transfer_rulefile)
    # Before anything is removed or computed: the output folder is not, does not contain and
    # does not lie inside an input (rule files, dataset, head).
    _files.check_output(
        out, inputs=[*designs.values(), data_dir, Path(head)], force=True, what="--out",
        folder=True,
    )  # fmt: skip
    for stale in ("plots", "sweep", "inputs", "compare", "index.html", "summary.json", *designs):
        _remove_stale(out / stale)
    out.mkdir(parents=True, exist_ok=True)
    plan = stage_names(list(designs))
    timings: dict[str, float] = {}
    notes = _NoteCollector()
    started: dict[str, float] = {}

    def begin(name: str, detail: str) -> None:
        started[name] = time.perf_counter()
        on_stage(StageEvent(plan.index(name) + 1, len(plan), name, detail))

    def end(name: str, detail: str) -> None:
        timings[name] = time.perf_counter() - started[name]
        on_stage(StageEvent(plan.index(name) + 1, len(plan), name, detail, True, timings[name]))

    stem = {d: f.stem for d, f in designs.items()}

    # 1. validate -------------------------------------------------------------------------
    begin("validate", _shown(rulefile))
    rb, issues = check_file(rulefile)
    if rb is None or any(i.severity == "error" for i in issues):
        raise SpecError(issues or f"{rulefile}: cannot be read", source=str(rulefile))
    validation = [str(i) for i in issues]
    inputs = {"rule file": _copy_input(rulefile, out)}
    end("validate", f"valid ({len(validation)} warnings)")

    # 2. rule-base plots ------------------------------------------------------------------
    begin("plots", "membership functions, control surface, rule table")
    rb_plots = save_rulebase_plots(rb, out / "plots" / "untuned")
    end("plots", f"{len(rb_plots)} PNGs in {_rel(out / 'plots' / 'untuned', out)}/")

    # 3. method sweep on the test split -----------------------------------------------------
    # The catalog locates the dataset's recordings and their splits once; every stage below
    # (sweep, tuning, comparison, the by-head table) uses what it found.
    located = select([data_dir])
    test_tables = load_tables(located, split="test", with_disparity=True)
    if not test_tables:
        raise FuzzytuneError(f"{data_dir}: no sweep recordings in the test split")
    scheduler = None if workers > 1 else "serial"
    begin(
        "sweep",
        f"20 combinations + 3 baselines, {starts} starts on each of the "
        f"{len(test_tables)} test sweeps",
    )
    with _collect_notes(notes):
        episodes = sweep(
            rb, test_tables, starts=starts, seed=0, scheduler=scheduler, progress=progress
        )
    episodes = _named(episodes, design=stem["paper"])
    sweep_dir = out / "sweep"
    sweep_dir.mkdir(parents=True, exist_ok=True)
    _write_csv(episodes, sweep_dir / "episodes.csv")
    ranking = summarize(episodes, by=["name"]).rename(columns={"name": "controller"})
    _write_csv(ranking, sweep_dir / "ranking.csv")
    curves = {t.recording_id: (t.theta_deg, t.zncc) for t in test_tables}
    truth = {t.recording_id: t.ground_truth_deg for t in test_tables}
    sweep_plots = save_sweep_plots(
        _for_plots(episodes),
        curves,
        sweep_dir,
        ground_truth_deg=truth,
        fuzzy=_methods(rb),
        labels={
            "fuzzy": controller_name("fuzzy", *_methods(rb), design=stem["paper"]),
            "baseline": BASELINE_NAMES["hillclimb"],
        },
    )
    per_controller = int(ranking["episodes"].max())
    said = f"; {len(notes.notes)} notes on empty aggregates, in the report" if notes.notes else ""
    end("sweep", f"{len(episodes)} episodes ({per_controller} per controller){said}")

    # 4. tune, export and run each design ------------------------------------------------
    config = load_head_config(head)
    inputs["head"] = _copy_input(Path(head), out)
    outcomes: dict[str, dict[str, Any]] = {}
    for design, design_file in designs.items():
        d_out = out / design
        _remove_stale(d_out)
        d_out.mkdir(parents=True)
        if design != "paper":
            inputs[f"rule file ({design})"] = _copy_input(design_file, out)
        spec_file = design_file.with_name(design_file.stem + ".tune.toml")
        if spec_file.is_file():
            inputs[f"tuning spec ({design})"] = _copy_input(spec_file, out)

        name = f"tune {design}"
        begin(name, f"{design_file.name} on the train split ({budget['tune_maxiter']} generations)")
        tuned_path = d_out / "tuned.toml"
        result = tune(
            design_file,
            located,
            maxiter=budget["tune_maxiter"],
            popsize=budget["tune_popsize"],
            starts=budget["tune_starts"],
            seed=0,
            workers=workers,
            out=tuned_path,
            report=d_out / "tuning",
            progress=progress,
            evaluate=False,  # the compare stage measures every controller on the same starts
        )
        end(
            name,
            f"objective {result.fun_initial:.3f} -> {result.fun:.3f} ({result.nfev} evaluations)",
        )

        name = f"export {design}"
        begin(name, "frozen controller of the tuned rule base")
        artifact = d_out / "controller.json"
        frozen_result = freeze(result.rulebase, artifact, source=tuned_path)
        check = check_artifact(artifact, points=2000, rulebase=result.rulebase, seed=1)
        export = {
            "design": design,
            "controller": controller_name(
                "fuzzy", *_methods(result.rulebase), design=f"{stem[design]} tuned"
            ),
            "artifact": _rel(artifact, out),
            "inputs": ", ".join(result.rulebase.input_names),
            "table_shape": "x".join(str(n) for n in frozen_result.table_shape),
            "stated_max_error_deg": frozen_result.max_error,
            "bound_deg": frozen_result.bound,
            "checked_max_error_deg": getattr(check, "max_error", math.nan),
            "content_sha256": frozen_result.content_sha256,
        }
        end(name, f"table {export['table_shape']}, max error {frozen_result.max_error:.4f} deg")

        name = f"run {design}"
        begin(name, "frozen controller -> CANopen virtual bus -> 4 simulated drives")
        run = run_head(
            load_frozen(artifact),
            config,
            d_out / "run",
            scene=scene,
            arm=True,  # the simulated drives on the virtual bus: nothing physical moves
            max_steps=budget["run_steps"],
            start_theta_deg=run_start_deg,
        )
        gt = read_recording(run.recording).ground_truth_deg
        run_summary = {
            "design": design,
            "controller": export["controller"],
            "scene": (config.sim.scene if config.sim else "") if scene is None else scene,
            "start_deg": run_start_deg,
            "reason": run.reason,
            "steps": run.steps,
            "final_theta_deg": run.final_theta_deg,
            "ground_truth_deg": ", ".join(f"{g:.3f}" for g in gt),
            "final_error_deg": min((abs(run.final_theta_deg - g) for g in gt), default=math.nan),
            "lost_frames": run.lost_frames,
            "clipped_steps": run.clipped_steps,
            "median_loop_overhead_ms": (
                1e3 * float(pd.Series(run.compute_s).median()) if run.compute_s else math.nan
            ),
            "recording": _rel(run.recording, out),
            "can_log": _rel(run.can_log, out) if run.can_log else "",
            "message": run.message,
        }
        run_plot = _plot_run(Path(run.recording), d_out / "run" / "trajectory.png")
        end(
            name,
            f"{run.reason} after {run.steps} steps at {run.final_theta_deg:.2f} deg "
            f"(error {run_summary['final_error_deg']:.2f} deg)",
        )
        outcomes[design] = {
            "result": result,
            "export": export,
            "run": run_summary,
            "plots": [Path(p) for p in result.paths.values() if str(p).endswith(".png")],
            "run_plot": run_plot,
            "report_md": Path(result.paths["report"]) if result.paths.get("report") else None,
        }

    # 5. train and test on the sweep's starts ---------------------------------------------
    begin("compare", f"untuned, tuned and baselines on train and test, {starts} starts each")
    train_tables = load_tables(located, split="train", with_disparity=True)
    paper_untuned = controller_name("fuzzy", *_methods(rb), design=stem["paper"])
    parts = [episodes[(episodes["controller"] != "fuzzy") | (episodes["name"] == paper_untuned)]]
    with _collect_notes(notes):
        if train_tables:
            base_train = sweep(
                None, train_tables, starts=starts, seed=0, scheduler=scheduler, progress=False
            )
            parts.append(_named(base_train, design=""))
        for design, o in outcomes.items():
            pair = (("", o["result"].initial_rulebase), (" tuned", o["result"].rulebase))
            for tag, design_rb in pair:
                tables = train_tables + test_tables
                if design == "paper" and not tag:
                    tables = train_tables  # its test episodes are the sweep's own
                if not tables:
                    continue
                agg, defuzz = _methods(design_rb)
                part = sweep(
                    design_rb,
                    tables,
                    aggregations=[agg],
                    defuzzifications=[defuzz],
                    baselines=False,
                    starts=starts,
                    seed=0,
                    scheduler=scheduler,
                    progress=False,
                )
                parts.append(_named(part, design=stem[design] + tag))
    both = pd.concat(parts, ignore_index=True)
    compare_dir = out / "compare"
    compare_dir.mkdir(parents=True, exist_ok=True)
    _write_csv(both, compare_dir / "episodes.csv")
    order = list(dict.fromkeys(both["name"]))
    tuning_table = summarize(both, by=["name", "split"]).rename(columns={"name": "controller"})
    tuning_table = _in_order(tuning_table, order)
    _write_csv(tuning_table, compare_dir / "train_test.csv")
    compare_plot = _plot_comparison(tuning_table, compare_dir / "success_iterations.png")
    head_table = _by_head(both, located, order)
    if head_table is not None:
        _write_csv(head_table, compare_dir / "by_head.csv")
    per_train = starts * len(train_tables)
    end("compare", f"{len(both)} episodes: per controller {per_train} train, {per_controller} test")

    # 6. report ---------------------------------------------------------------------------
    begin("report", "index.html")
    exports = [o["export"] for o in outcomes.values()]
    runs = [o["run"] for o in outcomes.values()]
    summary_path = out / "summary.json"
    report = _write_html(
        out,
        rulefile=rulefile,
        data_dir=data_dir,
        mode=mode,
        starts=starts,
        test_tables=[t.recording_id for t in test_tables],
        train_tables=[t.recording_id for t in train_tables],
        validation=validation,
        ranking=ranking,
        notes=notes.notes,
        outcomes=outcomes,
        stems=stem,
        tuning_table=tuning_table,
        head_table=head_table,
        exports=exports,
        runs=runs,
        inputs=inputs,
        rb_plots=rb_plots,
        sweep_plots=sweep_plots,
        compare_plot=compare_plot,
        timings=timings,
        plan=plan,
        summary_path=summary_path,
    )
    end("report", _rel(report, out))
    _files.atomic_write(
        summary_path,
        json.dumps(
            {
                "version": __version__,
                "mode": mode,
                "episodes_per_controller": per_controller,
                "timings_s": timings,
                "exports": exports,
                "runs": runs,
                "notes": notes.notes,
                "tuning": {
                    d: {
                        "fun_initial": o["result"].fun_initial,
                        "fun": o["result"].fun,
                        "stop": o["result"].message,
                    }
                    for d, o in outcomes.items()
                },
            },
            indent=2,
            default=float,
        ),
    )
    return DemoResult(
        out_dir=out,
        report=report,
        ranking=ranking,
        tuning_table=tuning_table,
        runs=runs,
        timings_s=timings,
        validation=validation,
        exports=exports,
        notes=list(notes.notes),
        episodes_per_controller=per_controller,
    )


def _methods(rb: Any) -> tuple[str, str]:
    return str(rb.methods.aggregation), str(rb.methods.defuzzification)


def _named(df: pd.DataFrame, *, design: str) -> pd.DataFrame:
    """Episodes with their one ``name`` column; baselines' empty method columns get ``-``
    (so that a reader of the CSV sees one type per column, no DtypeWarning)."""
    names = [
        controller_name(c, a if isinstance(a, str) else None, d if isinstance(d, str) else None,
                        design=design)
        for c, a, d in zip(df["controller"], df["aggregation"], df["defuzzification"])
    ]  # fmt: skip
    out = df.assign(name=names)
    for col in ("aggregation", "defuzzification"):
        out[col] = out[col].where(out[col].map(lambda v: isinstance(v, str) and v != ""), "-")
    return out


def _for_plots(episodes: pd.DataFrame) -> pd.DataFrame:
    """The sweep plots read the library's own columns (baselines' methods empty)."""
    df = episodes.copy()
    for col in ("aggregation", "defuzzification"):
        df[col] = df[col].where(df[col] != "-")
    return df


#: Columns of the by-head table.
HEAD_COLUMNS = [
    "split",
    "head",
    "controller",
    "episodes",
    "success_rate",
    "iters_1px_median",
    "iters_1px_p95",
    "final_error_px_median",
]


def _by_head(episodes: pd.DataFrame, located: list[Any], order: list[str]) -> pd.DataFrame | None:
    """Success and iterations per (split, head, controller) of the comparison's episodes.

    ``located``: the recordings as :func:`fuzzytune.recordings.catalog.select` found them.
    None when the dataset's manifest names no heads (an older dataset).
    """
    from fuzzytune.evaluation.sweep import summarize

    head_of = {loc.entry.name: loc.entry.head for loc in located if loc.entry is not None}
    if not any(head_of.values()):
        return None
    df = episodes.assign(head=episodes["recording"].map(head_of).fillna(""))
    table = summarize(df, by=["split", "head", "name"]).rename(columns={"name": "controller"})
    rank = {name: i for i, name in enumerate(order)}
    table = table.assign(
        _s=table["split"].map({"train": 0, "test": 1}).fillna(2),
        _c=table["controller"].map(rank),
    )
    table = table.sort_values(["_s", "head", "_c"], kind="stable").drop(columns=["_s", "_c"])
    return table[[c for c in HEAD_COLUMNS if c in table]].reset_index(drop=True)


def _in_order(table: pd.DataFrame, order: list[str]) -> pd.DataFrame:
    rank = {name: i for i, name in enumerate(order)}
    split_rank = {"train": 0, "test": 1}
    keyed = table.assign(
        _c=table["controller"].map(rank), _s=table["split"].map(split_rank).fillna(2)
    )
    return (
        keyed.sort_values(["_c", "_s"], kind="stable")
        .drop(columns=["_c", "_s", "rank"])
        .reset_index(drop=True)
    )


def _plot_comparison(table: pd.DataFrame, path: Path) -> Path:
    from fuzzytune.plots.tuning import plot_metric_bars, save_figure

    fig = plot_metric_bars(
        table, title="train vs test, the same seeded starts for every controller"
    )
    save_figure(fig, path)
    return path


def _shown(path: Path) -> str:
    """A path for a human, never absolute: relative to the working folder when under it,
    else relative to the example files' root, else the file name."""
    resolved = path.resolve()
    for base in (Path.cwd(), example_path(".")):
        try:
            return resolved.relative_to(base.resolve()).as_posix()
        except ValueError:
            continue
    return path.name


def _plot_run(recording: Path, path: Path) -> Path | None:
    """Angle and ZNCC against the step of a run recording."""
    from fuzzytune.plots.recording import save_recording_plot
    from fuzzytune.recordings.format import read_recording

    rec = read_recording(recording)
    if rec.steps.empty or not rec.steps["zncc"].notna().any():
        return None
    return save_recording_plot(rec, path)


def _table_html(
    df: pd.DataFrame | None,
    columns: list[str] | None = None,
    *,
    links: tuple[str, ...] = (),
    percent: tuple[str, ...] = ("success_rate", "false_fixation_rate"),
) -> str:
    """A table; ``links`` columns hold relative paths shown as links, rates as percent."""
    if df is None or len(df) == 0:
        return "<p><em>no rows</em></p>"
    if columns:
        df = df[[c for c in columns if c in df.columns]]
    esc = html.escape
    head = "".join(f"<th>{esc(str(c))}</th>" for c in df.columns)
    rows = []
    for _, row in df.iterrows():
        cells = []
        for col in df.columns:
            v = row[col]
            if col in links and isinstance(v, str) and v:
                cells.append(f"<td><a href='{esc(v)}'>{esc(v)}</a></td>")
            elif col in percent and isinstance(v, float) and math.isfinite(v):
                cells.append(f"<td>{100 * v:.0f} %</td>")
            elif isinstance(v, float):
                cells.append(f"<td>{'–' if math.isnan(v) else f'{v:.3g}'}</td>")
            else:
                cells.append(f"<td>{esc(str(v))}</td>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return (
        f"<table class='t'><thead><tr>{head}</tr></thead><tbody>"
        + "".join(rows)
        + "</tbody></table>"
    )


# file name -> (alt text, caption); {design} is replaced by the design's rule file stem
_FIGURES: dict[str, tuple[str, str]] = {
    "variables.png": (
        "Membership functions of every input and output of the rule base",
        "The terms of each variable (like the paper's Fig. 3); the output's declared default "
        "is marked.",
    ),
    "surface-step.png": (
        "Control surface: the vergence step over ZNCC and depth",
        "The step the untuned rule base outputs over its two inputs (minus = verge); colour "
        "and height span the output's whole range.",
    ),
    "rule-table.png": (
        "The rule table: output term per ZNCC and depth term",
        "The rules as a grid like the paper's Table I, coloured by the output term's centroid.",
    ),
    "heatmap.png": (
        "Heatmaps of median iterations and success rate per aggregation and defuzzification",
        "Every aggregation × defuzzification pair of the paper's rule base on the test split: "
        "median iterations of the successful episodes (left) and success rate on a fixed 0-100 % "
        "scale (right; n/a: no success).",
    ),
    "scenes.png": (
        "ZNCC against vergence angle for each test scene, with start and final angles",
        "Per test scene, like the paper's Fig. 6: the ZNCC along the sweep (thin), the ground "
        "truth, the starts and where the rule file's own methods and hillclimb [5] ended.",
    ),
    "mfs_before_after.png": (
        "Membership functions of {design} before (dashed) and after tuning (solid)",
        "What tuning changed in {design}: untuned terms dashed, tuned terms solid.",
    ),
    "convergence.png": (
        "Objective per generation of the differential evolution for {design}",
        "Best and mean objective of the population per generation (lower is better); the "
        "dotted line is the untuned rule base.",
    ),
    "surface_before.png": (
        "Control surface of {design} before tuning",
        "{design} before tuning; the colour scale is the output's range, the same as after.",
    ),
    "surface_after.png": (
        "Control surface of {design} after tuning",
        "{design} after tuning, on the same colour scale as before.",
    ),
    "variables_tuned.png": (
        "Membership functions of the tuned {design}",
        "The tuned rule file's terms as the rule-file plots draw them.",
    ),
    "success_iterations.png": (
        "Bar charts of success rate and median iterations per controller, train and test",
        "Success rate on a 0-100 % axis (left) and median iterations to 1 px of the "
        "successful episodes (right), train and test side by side, the same starts for "
        "every controller.",
    ),
    "trajectory.png": (
        "Angle and ZNCC per step of the closed-loop run of {design} on the simulated CAN head",
        "The run of the frozen {design} on the simulated head: per-camera angle and ZNCC "
        "at every image, the ground truth marked.",
    ),
}


def _figure_html(path: Path, out: Path, design: str = "") -> str:
    alt, caption = _FIGURES.get(
        path.name, (f"plot {path.stem.replace('_', ' ')}", path.stem.replace("_", " "))
    )
    alt, caption = alt.format(design=design), caption.format(design=design)
    rel = _rel(path, out)
    esc = html.escape
    return (
        f"<figure><a href='{esc(rel)}'><img src='{esc(rel)}' alt='{esc(alt)}'></a>"
        f"<figcaption>{esc(caption)} <span class='f'>{esc(rel)}</span></figcaption></figure>"
    )


def _link(path: Path | str, out: Path, text: str | None = None) -> str:
    rel = _rel(path, out)
    return f"<a href='{html.escape(rel)}'>{html.escape(text or rel)}</a>"


def _write_html(
    out: Path,
    *,
    rulefile: Path,
    data_dir: Path,
    mode: str,
    starts: int,
    test_tables: list[str],
    train_tables: list[str],
    validation: list[str],
    ranking: pd.DataFrame,
    notes: list[str],
    outcomes: dict[str, dict[str, Any]],
    stems: dict[str, str],
    tuning_table: pd.DataFrame | None,
    exports: list[dict[str, Any]],
    runs: list[dict[str, Any]],
    inputs: dict[str, Path],
    head_table: pd.DataFrame | None = None,
    rb_plots: list[Path],
    sweep_plots: list[Path],
    compare_plot: Path | None,
    timings: dict[str, float],
    plan: list[str],
    summary_path: Path,
) -> Path:
    from fuzzytune.evaluation.report import explain_stop

    esc = html.escape
    n_test = len(test_tables)
    episodes_line = (
        f"Every controller runs {starts} seeded random starts on each sweep recording: "
        f"{starts} &times; {n_test} = <b>{starts * n_test} episodes</b> per controller on the "
        f"test split ({esc(', '.join(test_tables))})"
        + (
            f" and {starts} &times; {len(train_tables)} = <b>{starts * len(train_tables)}</b> on "
            f"the train split"
            if train_tables
            else ""
        )
        + ". Start <i>i</i> of a recording is the same angle for every controller, so all "
        "tables below count the same episodes."
    )
    parts = [
        "<!doctype html><html lang='en'><head><meta charset='utf-8'>",
        "<meta name='viewport' content='width=device-width, initial-scale=1'>",
        f"<title>fuzzytune demo report</title><style>{_CSS}</style></head><body>",
        "<h1>fuzzytune demo report</h1>",
        f"<p>fuzzytune {esc(__version__)} &middot; mode <b>{esc(mode)}</b> &middot; rule file "
        f"{_link(inputs['rule file'], out, rulefile.name)} &middot; dataset "
        f"<code>{esc(_shown(data_dir))}</code> &middot; {os.cpu_count() or '?'} CPU cores "
        f"&middot; {sum(timings.values()):.0f} s in all</p>",
        f"<p class='note'>{episodes_line}</p>",
        "<h2>Files made</h2>",
        _files_html(out, inputs, outcomes, summary_path),
        "<h2>1. Validation</h2>",
        "<p>The rule file is valid.</p>"
        if not validation
        else "<ul>" + "".join(f"<li><code>{esc(v)}</code></li>" for v in validation) + "</ul>",
        "<h2>2. The rule base</h2>",
        "<div class='imgs'>" + "".join(_figure_html(p, out) for p in rb_plots) + "</div>",
        "<h2>3. Method sweep on the test split</h2>",
        "<p>Closed-loop replay of every aggregation &times; defuzzification pair of "
        f"<code>{esc(stems['paper'])}</code> and of the baselines (hillclimb [5]: the paper's "
        "ref. [5] hill climb; disparity search; oracle: steps to the sweep's best angle). "
        "Success = final residual disparity &le; 1 px; iterations = images until within 1 px "
        "and staying there, over the successful episodes. The paper reports 4&ndash;5 "
        "iterations.</p>",
        _table_html(ranking, RANKING_COLUMNS),
    ]
    if notes:
        parts.append(
            "<p class='note'>Noted by the engine, once for the whole demo: "
            + "; ".join(f"<code>{esc(n)}</code>" for n in notes)
            + ". Such a pair outputs the declared default whatever it sees: with "
            "<code>min</code> aggregation a single rule at zero strength empties the "
            "aggregate.</p>"
        )
    parts.append(
        "<div class='imgs'>" + "".join(_figure_html(p, out) for p in sweep_plots) + "</div>"
    )
    parts.append("<h2>4. Tuning on the train split</h2>")
    for design, o in outcomes.items():
        res = o["result"]
        tuned = res.paths.get("rulefile", "")
        stop = explain_stop(res.message, nit=res.nit)
        parts.append(
            f"<h3>{esc(stems[design])}</h3><p>Objective {res.fun_initial:.4g} (untuned) &rarr; "
            f"{res.fun:.4g} (tuned, lower is better) in {res.nfev} evaluations over {res.nit} "
            f"generations, {res.elapsed_s:.0f} s. Stop: {esc(stop)}. "
            + (f"Tuned rule file: {_link(tuned, out)}. " if tuned else "")
            + (f"Tuning report: {_link(o['report_md'], out)}." if o["report_md"] else "")
            + "</p>"
        )
        parts.extend(f"<p class='warn'>{esc(w)}</p>" for w in res.warnings)
        parts.append(
            "<div class='imgs'>"
            + "".join(_figure_html(p, out, stems[design]) for p in o["plots"])
            + "</div>"
        )
    parts += [
        "<h2>5. Train and test, side by side</h2>",
        "<p>The untuned and tuned rule bases and the baselines on both splits (the tuner saw "
        "only the train split). The test rows are the same episodes as in section 3.</p>",
        _table_html(tuning_table, COMPARISON_COLUMNS),
    ]
    if compare_plot is not None:
        parts.append(f"<div class='imgs'>{_figure_html(compare_plot, out)}</div>")
    if head_table is not None:
        parts += [
            "<p>By head: the dataset is split by head, so the test rows are cameras the tuner "
            "never saw. Same episodes as the table above, grouped by the head that recorded "
            "them.</p>",
            _table_html(head_table, HEAD_COLUMNS),
        ]
    parts += [
        "<h2>6. Frozen controllers</h2>",
        _table_html(pd.DataFrame(exports), links=("artifact",)),
        "<h2>7. Closed loop on the simulated CAN head</h2>",
        "<p>The frozen controller drives four simulated CiA 402 drives over CANopen on "
        "python-can's virtual bus; the simulator renders the cameras at the encoder "
        "angles. Each run left a recording (open it with <code>fuzzytune recordings info</code>) "
        "and a candump CAN log (python-can's and can-utils' tools read it).</p>",
        _table_html(pd.DataFrame(runs), links=("recording", "can_log")),
        "<div class='imgs'>"
        + "".join(
            _figure_html(o["run_plot"], out, stems[d]) for d, o in outcomes.items() if o["run_plot"]
        )
        + "</div>",
        "<h2>Timings</h2>",
        _table_html(
            pd.DataFrame(
                [
                    {"stage": f"{i}/{len(plan)} {name}", "seconds": round(timings[name], 1)}
                    for i, name in enumerate(plan, 1)
                    if name in timings
                ]
            )
        ),
        "</body></html>",
    ]
    path = out / "index.html"
    _files.atomic_write(path, "\n".join(parts))
    return path


def _files_html(
    out: Path, inputs: dict[str, Path], outcomes: dict[str, dict[str, Any]], summary_path: Path
) -> str:
    items = [f"<li>{html.escape(k)}: {_link(v, out)}</li>" for k, v in inputs.items()]
    items += [
        f"<li>sweep: {_link(out / 'sweep' / 'episodes.csv', out)} (one row per episode), "
        f"{_link(out / 'sweep' / 'ranking.csv', out)}</li>",
        f"<li>train vs test: {_link(out / 'compare' / 'episodes.csv', out)}, "
        f"{_link(out / 'compare' / 'train_test.csv', out)}</li>",
    ]
    for design, o in outcomes.items():
        res, run = o["result"], o["run"]
        links = []
        if res.paths.get("rulefile"):
            links.append("tuned rule file " + _link(res.paths["rulefile"], out))
        if o["report_md"]:
            links.append("tuning report " + _link(o["report_md"], out))
        if res.paths.get("result_json"):
            links.append(_link(res.paths["result_json"], out))
        links.append("frozen artifact " + _link(out / o["export"]["artifact"], out))
        links.append("run recording " + _link(out / run["recording"] / "recording.json", out))
        links.append(_link(out / run["recording"] / "steps.csv", out))
        if run["can_log"]:
            links.append("CAN log " + _link(out / run["can_log"], out))
        items.append(f"<li>{html.escape(design)}: " + ", ".join(links) + "</li>")
    items.append(f"<li>everything above as JSON: {_link(summary_path, out)}</li>")
    return "<ul class='files'>" + "".join(items) + "</ul>"


_CSS = """
body { font-family: sans-serif; margin: 2em; max-width: 1200px; line-height: 1.4; }
table.t { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1.5em; display: block;
  overflow-x: auto; max-width: 100%; }
table.t th, table.t td { padding: 3px 8px; border-bottom: 1px solid #ddd; text-align: right; }
table.t th { background: #f3f3f3; }
table.t td:first-child, table.t th:first-child { text-align: left; }
.imgs { display: flex; flex-wrap: wrap; gap: 1.5em; }
figure { margin: 0; max-width: 560px; }
figure img { max-width: 560px; width: 100%; border: 1px solid #eee; }
figcaption { font-size: 0.85em; color: #333; }
.f { color: #888; font-family: monospace; }
.warn { color: #a40; }
.note { background: #f6f6ee; padding: 0.5em 0.8em; }
ul.files { font-size: 0.9em; }
"""
