"""The whole fuzzytune workflow on the bundled defaults, ending in one offline HTML report.

``run_demo`` is what ``fuzzytune demo`` (and ``make demo``) runs:

1. validate the rule file (``rulebases/vergence-paper.toml``);
2. draw its membership functions, control surface and rule table;
3. sweep the 20 aggregation x defuzzification combinations and the baselines over the
   bundled TEST recordings (closed-loop replay);
4. tune the rule base on the TRAIN split with a small budget and write the tuned rule file
   (only numbers change; the tuner reports train and test side by side) -- and likewise a
   second design, ``rulebases/vergence-disparity.toml``, whose input is the signed disparity
   of the central window (the paper's two inputs cannot tell the direction, see issue 5);
5. export each tuned controller as a frozen artifact and check it;
6. run each frozen controller closed loop on the simulated head: CANopen over python-can's
   virtual bus to four simulated CiA 402 drives, the simulator as the cameras;
7. write ``index.html`` with the tables and PNG plots.

This module sits at the top layer (with ``cli``): it imports every other part and owns no
algorithm of its own. Progress is reported through the ``on_stage`` callback and the
libraries' own tqdm bars; nothing is printed here.
"""

from __future__ import annotations

import html
import json
import logging
import math
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from fuzzytune import __version__
from fuzzytune.errors import FuzzytuneError, SpecError

logger = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RULEFILE = REPO_ROOT / "rulebases" / "vergence-paper.toml"
DEFAULT_DISPARITY_RULEFILE = REPO_ROOT / "rulebases" / "vergence-disparity.toml"
DEFAULT_TRANSFER_RULEFILE = REPO_ROOT / "rulebases" / "vergence-transfer.toml"
DEFAULT_HEAD = REPO_ROOT / "heads" / "sim-head.toml"

# The budgets of the two modes. "quick" is for the end-to-end test (well under a minute);
# "full" is the README's `make demo` (a few minutes on 2 cores).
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
    "label",
    "success_rate",
    "iters_1px_median",
    "iters_1px_p95",
    "iters_2px_median",
    "final_error_deg_median",
    "final_error_px_median",
    "false_fixation_rate",
    "zncc_ratio_median",
]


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
        The sweep's ranking of the method combinations and baselines (test split).
    tuning_table : pandas.DataFrame or None
        Train/test metrics of untuned, tuned and baseline controllers, per design.
    runs : list of dict
        Summary of each design's closed-loop run on the simulated CAN head.
    timings_s : dict of str to float
        Wall time of each stage.
    """

    out_dir: Path
    report: Path
    ranking: pd.DataFrame
    tuning_table: pd.DataFrame | None
    runs: list[dict[str, Any]]
    timings_s: dict[str, float] = field(default_factory=dict)
    validation: list[str] = field(default_factory=list)
    exports: list[dict[str, Any]] = field(default_factory=list)


def _noop(stage: str, detail: str) -> None:
    return None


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
    on_stage: Callable[[str, str], None] = _noop,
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
        ``on_stage(stage, detail)`` is called at the start and end of every stage.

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
    from fuzzytune.recordings.catalog import bundled_dataset_dir
    from fuzzytune.recordings.format import read_recording

    if mode not in BUDGETS:
        raise FuzzytuneError(f"unknown demo mode {mode!r}; known: {', '.join(sorted(BUDGETS))}")
    budget = BUDGETS[mode]
    out = Path(out_dir)
    for stale in ("plots", "sweep", "index.html", "summary.json"):
        target = out / stale
        if target.is_dir():
            shutil.rmtree(target)
        elif target.exists():
            target.unlink()
    out.mkdir(parents=True, exist_ok=True)
    rulefile = Path(rulefile)
    data_dir = Path(dataset) if dataset is not None else bundled_dataset_dir()
    timings: dict[str, float] = {}

    def stage(name: str, detail: str) -> float:
        on_stage(name, detail)
        return time.perf_counter()

    # 1. validate -------------------------------------------------------------------------
    t0 = stage("validate", str(rulefile))
    rb, issues = check_file(rulefile)
    if rb is None or any(i.severity == "error" for i in issues):
        raise SpecError(issues or f"{rulefile}: cannot be read", source=str(rulefile))
    validation = [str(i) for i in issues]
    timings["validate"] = time.perf_counter() - t0
    on_stage("validate", f"clean ({len(validation)} warnings)")

    # 2. rule-base plots ------------------------------------------------------------------
    t0 = stage("plots", "membership functions, control surface, rule table")
    rb_plots = save_rulebase_plots(rb, out / "plots" / "untuned")
    timings["plots"] = time.perf_counter() - t0

    # 3. method sweep on the test split -----------------------------------------------------
    t0 = stage("sweep", f"20 combinations + baselines, test split, {budget['sweep_starts']} starts")
    tables = load_tables([data_dir], split="test", with_disparity=True)
    if not tables:
        raise FuzzytuneError(f"{data_dir}: no sweep recordings in the test split")
    episodes = sweep(
        rb,
        tables,
        starts=budget["sweep_starts"],
        seed=0,
        scheduler=None if workers > 1 else "serial",
        progress=progress,
    )
    sweep_dir = out / "sweep"
    sweep_dir.mkdir(parents=True, exist_ok=True)
    episodes.to_csv(sweep_dir / "episodes.csv", index=False)
    ranking = summarize(episodes)
    ranking.to_csv(sweep_dir / "ranking.csv", index=False)
    curves = {t.recording_id: (t.theta_deg, t.zncc) for t in tables}
    truth = {t.recording_id: t.ground_truth_deg for t in tables}
    sweep_plots = save_sweep_plots(episodes, curves, sweep_dir, ground_truth_deg=truth)
    timings["sweep"] = time.perf_counter() - t0
    on_stage("sweep", f"{len(episodes)} episodes in {timings['sweep']:.1f} s")

    # 4-6. tune, export and run each design ------------------------------------------------
    designs = {"paper": rulefile}
    if disparity_rulefile is not None:
        designs["disparity"] = Path(disparity_rulefile)
    if transfer_rulefile is not None:
        designs["transfer"] = Path(transfer_rulefile)
    config = load_head_config(head)
    outcomes: dict[str, dict[str, Any]] = {}
    for design, design_file in designs.items():
        d_out = out / design
        if d_out.exists():
            shutil.rmtree(d_out)
        d_out.mkdir(parents=True)

        t0 = stage("tune", f"{design}: {design_file.name} on the train split")
        tuned_path = d_out / "tuned.toml"
        result = tune(
            design_file,
            [data_dir],
            maxiter=budget["tune_maxiter"],
            popsize=budget["tune_popsize"],
            starts=budget["tune_starts"],
            seed=0,
            workers=workers,
            out=tuned_path,
            report=d_out / "tuning",
            progress=progress,
        )
        timings[f"tune {design}"] = time.perf_counter() - t0
        on_stage(
            "tune",
            f"{design}: objective {result.fun_initial:.3f} -> {result.fun:.3f} "
            f"({result.nfev} evaluations, {timings[f'tune {design}']:.1f} s)",
        )

        t0 = stage("export", f"{design}: frozen controller of the tuned rule base")
        artifact = d_out / "controller.json"
        frozen_result = freeze(result.rulebase, artifact, source=tuned_path)
        check = check_artifact(artifact, points=2000, rulebase=result.rulebase, seed=1)
        export = {
            "design": design,
            "artifact": str(artifact.relative_to(out)),
            "inputs": ", ".join(result.rulebase.input_names),
            "table_shape": "x".join(str(n) for n in frozen_result.table_shape),
            "stated_max_error_deg": frozen_result.max_error,
            "bound_deg": frozen_result.bound,
            "checked_max_error_deg": getattr(check, "max_error", math.nan),
            "content_sha256": frozen_result.content_sha256,
        }
        timings[f"export {design}"] = time.perf_counter() - t0
        on_stage(
            "export",
            f"{design}: table {export['table_shape']}, max error {frozen_result.max_error:.4f}",
        )

        t0 = stage("run", f"{design}: frozen controller -> CANopen virtual bus -> 4 drives")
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
            "scene": config.sim.scene if scene is None else scene,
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
            "recording": str(Path(run.recording).relative_to(out)),
            "can_log": str(Path(run.can_log).relative_to(out)) if run.can_log else "",
            "message": run.message,
        }
        run_plot = _plot_run(Path(run.recording), d_out / "run" / "trajectory.png")
        timings[f"run {design}"] = time.perf_counter() - t0
        on_stage(
            "run",
            f"{design}: {run.reason} after {run.steps} steps at {run.final_theta_deg:.2f} deg "
            f"(error {run_summary['final_error_deg']:.2f} deg)",
        )
        table = result.table
        if table is not None:
            table = table.assign(design=design)
        outcomes[design] = {
            "result": result,
            "table": table,
            "export": export,
            "run": run_summary,
            "plots": [Path(p) for p in result.paths.values() if str(p).endswith(".png")],
            "run_plot": run_plot,
        }

    # 7. report -------------------------------------------------------------------------------
    tables = [o["table"] for o in outcomes.values() if o["table"] is not None]
    tuning_table = pd.concat(tables, ignore_index=True) if tables else None
    head_table = _by_head(outcomes, data_dir, budget["sweep_starts"], sweep, summarize)
    images: dict[str, list[Path]] = {
        "Rule base (untuned)": rb_plots,
        "Method sweep (test split)": sweep_plots,
    }
    for design, o in outcomes.items():
        images[f"Tuning: {design}"] = o["plots"]
    images["Closed loop on the simulated CAN head"] = [
        o["run_plot"] for o in outcomes.values() if o["run_plot"]
    ]
    exports = [o["export"] for o in outcomes.values()]
    runs = [o["run"] for o in outcomes.values()]
    report = _write_html(
        out,
        rulefile=rulefile,
        data_dir=data_dir,
        mode=mode,
        validation=validation,
        ranking=ranking,
        tunings={d: o["result"] for d, o in outcomes.items()},
        tuning_table=tuning_table,
        head_table=head_table,
        exports=exports,
        runs=runs,
        images=images,
        timings=timings,
    )
    (out / "summary.json").write_text(
        json.dumps(
            {
                "version": __version__,
                "mode": mode,
                "timings_s": timings,
                "exports": exports,
                "runs": runs,
                "tuning": {
                    d: {"fun_initial": o["result"].fun_initial, "fun": o["result"].fun}
                    for d, o in outcomes.items()
                },
            },
            indent=2,
            default=float,
        ),
        encoding="utf-8",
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
    )


def _plot_run(recording: Path, path: Path) -> Path | None:
    """Angle and ZNCC against the step of a run recording."""
    from fuzzytune.plots.recording import save_recording_plot
    from fuzzytune.recordings.format import read_recording

    rec = read_recording(recording)
    if rec.steps.empty or not rec.steps["zncc"].notna().any():
        return None
    return save_recording_plot(rec, path)


def _table_html(df: pd.DataFrame | None, columns: list[str] | None = None) -> str:
    if df is None or len(df) == 0:
        return "<p><em>no rows</em></p>"
    if columns:
        df = df[[c for c in columns if c in df.columns]]
    return df.to_html(index=False, float_format=lambda v: f"{v:.3g}", border=0, classes="t")


def _by_head(outcomes, data_dir, starts, sweep, summarize) -> pd.DataFrame | None:
    """Success and iterations per (split, head) of every tuned design, or None without heads."""
    from fuzzytune.errors import DatasetError
    from fuzzytune.evaluation.replay import ReplayConfig
    from fuzzytune.recordings.catalog import open_dataset

    try:
        head = {e.name: e.head for e in open_dataset(data_dir)}
    except DatasetError:
        return None
    if not any(head.values()):
        return None
    frames = []
    for design, o in outcomes.items():
        rb = o["result"].rulebase
        df = sweep(
            rb,
            [data_dir],
            aggregations=rb.methods.aggregation,
            defuzzifications=rb.methods.defuzzification,
            baselines=False if frames else ["disparity"],
            starts=starts,
            progress=False,
            config=ReplayConfig(lookup="linear"),
        )
        df.loc[df["controller"] == "fuzzy", "controller"] = f"{design} tuned"
        frames.append(df)
    df = pd.concat(frames, ignore_index=True)
    df["head"] = df["recording"].map(head)
    cols = ["split", "head", "controller", "episodes", "success_rate", "iters_1px_median"]
    cols += ["iters_1px_p95", "final_error_px_median"]
    table = summarize(df, by=["split", "head", "controller"])[cols]
    return table.sort_values(["split", "head", "controller"], ascending=[False, True, True])


def _write_html(
    out: Path,
    *,
    rulefile: Path,
    data_dir: Path,
    mode: str,
    validation: list[str],
    ranking: pd.DataFrame,
    tunings: dict[str, Any],
    tuning_table: pd.DataFrame | None,
    exports: list[dict[str, Any]],
    runs: list[dict[str, Any]],
    images: dict[str, list[Path]],
    timings: dict[str, float],
    head_table: pd.DataFrame | None = None,
) -> Path:
    esc = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>fuzzytune demo report</title><style>{_CSS}</style></head><body>",
        "<h1>fuzzytune demo report</h1>",
        f"<p>fuzzytune {esc(__version__)} &middot; mode <b>{esc(mode)}</b> &middot; rule file "
        f"<code>{esc(str(rulefile))}</code> &middot; dataset <code>{esc(str(data_dir))}</code>"
        "</p>",
        "<h2>1. Validation</h2>",
        "<p>The rule file is valid.</p>"
        if not validation
        else "<ul>" + "".join(f"<li><code>{esc(v)}</code></li>" for v in validation) + "</ul>",
        "<h2>2. Method sweep on the test split</h2>",
        "<p>Closed-loop replay of every aggregation &times; defuzzification combination of the "
        "paper's rule base and the baselines (ref. [5] hill climb, disparity search, oracle) "
        "from the same random starts. Success = final residual disparity &le; 1 px; "
        "iterations = images taken until within 1 px and staying there (successful "
        "episodes). The paper reports 4&ndash;5 iterations.</p>",
        _table_html(ranking, RANKING_COLUMNS),
        "<h2>3. Tuning on the train split</h2>",
    ]
    for design, res in tunings.items():
        tuned = Path(res.paths.get("rulefile", ""))
        rel = tuned.resolve().relative_to(out.resolve()) if tuned.name else ""
        parts.append(
            f"<p><b>{esc(design)}</b>: objective {res.fun_initial:.4g} &rarr; {res.fun:.4g} in "
            f"{res.nfev} evaluations ({esc(res.message)}); tuned rule file "
            f"<a href='{esc(str(rel))}'>{esc(str(rel))}</a>.</p>"
        )
        parts.extend(f"<p class='warn'>{esc(w)}</p>" for w in res.warnings)
    parts += [
        "<p>Train and held-out test side by side (the tuner saw only the train split).</p>",
        _table_html(tuning_table),
        *(
            [
                "<p>By head: the dataset is split by head, so the test heads are cameras the "
                "tuner never saw (every tuned design and the disparity search, linear "
                "lookup).</p>",
                _table_html(head_table),
            ]
            if head_table is not None
            else []
        ),
        "<h2>4. Frozen controllers</h2>",
        _table_html(pd.DataFrame(exports)),
        "<h2>5. Closed loop on the simulated CAN head</h2>",
        "<p>The frozen controller drives four simulated CiA 402 drives over CANopen on "
        "python-can's virtual bus; the simulator renders the cameras at the encoder "
        "angles. Each run left a recording and a candump CAN log.</p>",
        _table_html(pd.DataFrame(runs)),
        "<h2>Pictures</h2>",
    ]
    for title, paths in images.items():
        if not paths:
            continue
        parts.append(f"<h3>{esc(title)}</h3><div class='imgs'>")
        for p in paths:
            rel = Path(p).resolve().relative_to(out.resolve())
            parts.append(
                f"<figure><img src='{esc(str(rel))}'><figcaption>{esc(str(rel))}"
                "</figcaption></figure>"
            )
        parts.append("</div>")
    parts.append("<h2>Timings (s)</h2>")
    parts.append(_table_html(pd.DataFrame([{k: round(v, 2) for k, v in timings.items()}])))
    parts.append("</body></html>")
    path = out / "index.html"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


_CSS = """
body { font-family: sans-serif; margin: 2em; max-width: 1200px; }
table.t { border-collapse: collapse; font-size: 0.85em; margin: 0.5em 0 1.5em; display: block;
  overflow-x: auto; max-width: 100%; }
table.t th, table.t td { padding: 3px 8px; border-bottom: 1px solid #ddd; text-align: right; }
table.t th { background: #f3f3f3; }
.imgs { display: flex; flex-wrap: wrap; gap: 1em; }
figure { margin: 0; } figure img { max-width: 560px; border: 1px solid #eee; }
.warn { color: #a40; }
"""
