"""``fuzzytune tune``: fit a rule base to recordings, write the tuned file and a report."""

from __future__ import annotations

import argparse
import json
import logging
import sys

from fuzzytune.cli._args import SEED_MAX, int_in

__all__ = ["register"]

#: Files the tuning report writes into ``--report`` (besides its ``*.png`` plots).
REPORT_FILES = ("report.md", "result.json")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``tune`` sub-command."""
    p = subparsers.add_parser(
        "tune",
        help="tune a rule base on the train split of recordings",
        description=(
            "Tune MF parameters (and optionally rule consequents and methods) of RULEFILE with "
            "differential evolution on the TRAIN recordings, then report train and held-out "
            "test metrics next to the untuned rule base and the baselines. What may change is "
            "read from --spec, else from RULEFILE's sibling NAME.tune.toml, else every MF "
            "parameter."
        ),
    )
    p.add_argument("rulefile", metavar="RULEFILE", help="rule file (TOML)")
    p.add_argument(
        "--recordings",
        nargs="+",
        metavar="DIR",
        help="recording folders or dataset folders (train split used for tuning); or --data / "
        "--plant for any other controller",
    )
    p.add_argument("--out", required=True, metavar="TUNED.toml", help="tuned rule file to write")
    p.add_argument(
        "--force", action="store_true", help="replace an existing --out file (never an input)"
    )
    p.add_argument("--spec", metavar="X.tune.toml", help="tuning spec")
    p.add_argument("--objective", choices=("closed-loop", "imitation", "mixed"))
    p.add_argument("--maxiter", type=int_in(1, 10**6), help="generations of differential evolution")
    p.add_argument(
        "--popsize", type=int_in(1, 10**4), help="population multiplier (population = N x params)"
    )
    p.add_argument(
        "--budget",
        choices=("small", "default", "large", "spec"),
        default="default",
        help="named budget of generations, population and starts (default: 'default', "
        "about 1.5 min for the bundled disparity design on 2 cores; 'small' ~10x cheaper, "
        "'large' ~5x more; 'spec': the spec's own [tune.optimizer] settings); --maxiter, "
        "--popsize, --patience and --starts override it",
    )
    p.add_argument(
        "--lookup",
        choices=("nearest", "linear"),
        help="closed-loop replay lookup: recorded angle nearest to the head's, or linear "
        "interpolation (default: the spec's, else linear)",
    )
    p.add_argument(
        "--workers",
        type=int_in(-1, 4096),
        default=-1,
        help="local processes (default -1: all cores, as fuzzytune sweep; 1: serial)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="dask.distributed scheduler address; work is sent to it as pickles, so use only "
        "a scheduler you trust on a network you trust",
    )
    p.add_argument(
        "--seed", type=int_in(0, SEED_MAX), help="random seed (default: the spec's, else 0)"
    )
    p.add_argument("--starts", type=int_in(1, 10**6), help="closed-loop start angles per sweep")
    p.add_argument("--polish", choices=("L-BFGS-B", "Powell", "Nelder-Mead", "none"))
    p.add_argument(
        "--patience", type=int_in(1, 10**6), help="early stop after N generations w/o gain"
    )
    p.add_argument("--checkpoint", metavar="F.json", help="checkpoint file (JSON)")
    p.add_argument("--resume", action="store_true", help="continue from --checkpoint")
    p.add_argument("--report", metavar="DIR", help="folder for report.md and its plots")
    p.add_argument("--no-baselines", action="store_true", help="leave baselines out of the table")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    from fuzzytune.cli._generic import add_target_args

    add_target_args(p)
    p.set_defaults(func=_run_guarded)


def _run_guarded(args: argparse.Namespace) -> int:
    from fuzzytune.evaluation._parallel import terminate_as_interrupt

    # SIGTERM like Ctrl-C: the workers are stopped, one line, exit 130
    with terminate_as_interrupt():
        return _run(args)


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before any work, outputs that would replace or land among the inputs."""
    from pathlib import Path

    from fuzzytune import _files
    from fuzzytune.errors import TuneError

    rule = Path(args.rulefile)
    spec = Path(args.spec) if args.spec else rule.with_name(rule.stem + ".tune.toml")
    inputs = [rule, *([spec] if args.spec or spec.exists() else []), *args.recordings]
    _files.check_output(args.out, inputs=inputs, force=args.force, what="--out", error=TuneError)
    if args.checkpoint:
        _files.check_output(
            args.checkpoint,
            inputs=[*inputs, args.out],
            force=True,  # a checkpoint is rewritten every generation by design
            what="--checkpoint",
            error=TuneError,
        )
    if args.report:
        _files.check_output(
            args.report, inputs=inputs, force=True, what="--report", folder=True, error=TuneError
        )
        # The tuned file and the checkpoint may live in the report folder, but not under the
        # names the report writes.
        report = Path(args.report)
        for flag, path in (("--out", args.out), ("--checkpoint", args.checkpoint)):
            if path and Path(path).parent.resolve() == report.resolve():
                name = Path(path).name
                if name in REPORT_FILES or name.endswith(".png"):
                    raise TuneError(
                        f"{path}: {flag}: the report in {args.report} writes a file of this "
                        "name; choose another name or folder"
                    )


def _run(args: argparse.Namespace) -> int:
    from fuzzytune.cli._generic import _refuse_chained, run_tune, wants_generic
    from fuzzytune.errors import TuneError
    from fuzzytune.evaluation.report import markdown_table
    from fuzzytune.evaluation.tune import tune

    if wants_generic(args):
        return run_tune(args)
    if not args.recordings:
        raise TuneError(
            "tune needs what to tune on: --recordings DIR (the stereo head), --data "
            "FILE.data.toml (a log) or --plant SPEC (a closed loop)"
        )
    if args.resume and not args.checkpoint:
        raise TuneError("--resume needs --checkpoint FILE")
    _check_outputs(args)
    _refuse_chained(args.rulefile, "tune")
    if not args.quiet:
        logging.basicConfig(level=logging.WARNING, format="fuzzytune: %(levelname)s: %(message)s")
    result = tune(
        args.rulefile,
        args.recordings,
        spec=args.spec,
        objective=args.objective,
        maxiter=args.maxiter,
        popsize=args.popsize,
        seed=args.seed,
        workers=args.workers,
        scheduler=args.scheduler,
        polish=args.polish,
        patience=args.patience,
        checkpoint=args.checkpoint,
        resume=args.resume,
        out=args.out,
        report=args.report,
        progress=not args.quiet,
        starts=args.starts,
        baselines=not args.no_baselines,
        budget=None if args.budget == "spec" else args.budget,
        lookup=args.lookup,
    )
    if args.json:
        summary = result.summary()
        if result.table is not None:
            summary["table"] = json.loads(result.table.to_json(orient="records"))
        from fuzzytune.cli._output import dumps

        print(dumps(summary, indent=1))  # strict JSON: NaN/inf as null
        return 0
    print(
        f"objective {result.fun_initial:.4g} -> {result.fun:.4g}  "
        f"({result.nit} generations, {result.nfev} evaluations, {result.elapsed_s:.1f} s; "
        f"{result.message})"
    )
    if result.coverage:
        c = result.coverage
        print(
            f"rule coverage {c['before']:.3g} -> {c['after']:.3g} "
            f"(weakest strongest-rule firing; required >= {c['min_firing']:.3g})"
        )
    print(f"tuned rule file: {result.paths.get('rulefile')}")
    if result.paths.get("report"):
        print(f"report: {result.paths['report']}")
    if result.table is not None and len(result.table):
        print(markdown_table(result.table))
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    return 0
