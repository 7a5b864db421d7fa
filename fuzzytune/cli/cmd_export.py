"""``fuzzytune export``: freeze a rule file into a verified lookup-table artifact, or check one.

::

    fuzzytune export RULEFILE --out FILE [--force] [--json] [--evaluator auto|table|rulebase]
                     [--max-error-deg E | --max-error-rel 0.001] [--aggregation A]
                     [--defuzzification D] [--range NAME=LOW:HIGH ...] [--seed N]
    fuzzytune export RULEFILE --format c --out DIR [--name NAME] [--force] [...]
    fuzzytune export --check FILE [--points N] [--rulefile RULEFILE] [--seed N] [--json]

``--out`` is a file; it may not be the rule file (or a link to it), and an existing file is
replaced only with ``--force``. ``--json`` prints the result as one JSON document on stdout
(progress goes to stderr).

``--check`` loads the artifact (hash, version and golden vectors verified), re-evaluates
random points against the live engine built from the embedded rule description (or from
``--rulefile``, with the artifact's resolved methods) and prints the error; exit code 1 when
the error exceeds the artifact's bound.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from fuzzytune import _files
from fuzzytune.cli._args import SEED_MAX, int_in
from fuzzytune.rulebase.model import AGGREGATION_METHODS, DEFUZZIFICATION_METHODS

EXIT_CHECK_FAILED = 1
INTERCHANGE = ("fis", "fll", "fcl")
#: Largest artifact ``--check`` opens (bytes; a 10^6-knot table is about 25 MB of JSON).
MAX_ARTIFACT_BYTES = 512 * 1024 * 1024


def _num(value: float) -> float | None:
    """A float for strict JSON (NaN/inf -> null)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _range_arg(text: str) -> tuple[str, tuple[float, float]]:
    name, sep, rest = text.partition("=")
    lo, sep2, hi = rest.partition(":")
    try:
        if not (sep and sep2 and name):
            raise ValueError
        low, high = float(lo), float(hi)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected NAME=LOW:HIGH (e.g. depth=0:4), got {text!r}"
        ) from None
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise argparse.ArgumentTypeError(f"expected finite LOW < HIGH, got {text!r}")
    return name, (low, high)


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}")
    return value


def _fraction(text: str) -> float:
    value = _positive_float(text)
    if not value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in (0, 1), got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="freeze a rule file into a lookup-table artifact, or --check one",
        description=(
            "Freeze RULEFILE into a versioned, hashed artifact that fuzzytune.frozen runs with "
            "numpy only (table error against the live engine <= --max-error-deg), or --check "
            "an artifact against the live engine."
        ),
    )
    p.add_argument(
        "rulefile",
        nargs="?",
        metavar="RULEFILE",
        help="rule file (TOML) to freeze (chained rule files too: rules with a stage)",
    )
    p.add_argument("--out", metavar="FILE", help="artifact to write (JSON)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument(
        "--json",
        action="store_true",
        help="print the result as one JSON document (progress goes to stderr)",
    )
    p.add_argument(
        "--max-error-deg",
        type=_positive_float,
        default=None,
        metavar="E",
        help="bound on the table error in output units (default: --max-error-rel of the range)",
    )
    p.add_argument(
        "--max-error-rel",
        type=_fraction,
        default=1e-3,
        metavar="R",
        help="bound on the table error relative to the output's range span (default 0.001)",
    )
    p.add_argument(
        "--evaluator",
        choices=("auto", "table", "rulebase"),
        default="auto",
        help="table: a lookup table; rulebase: the membership functions and rules themselves "
        "(exact, any number of inputs); auto (default): a table for up to 3 inputs when it "
        "meets the bound, else the rule base",
    )
    p.add_argument("--aggregation", choices=AGGREGATION_METHODS, help="override the rule file's")
    p.add_argument(
        "--defuzzification", choices=DEFUZZIFICATION_METHODS, help="override the rule file's"
    )
    p.add_argument(
        "--range",
        dest="ranges",
        action="append",
        type=_range_arg,
        default=[],
        metavar="NAME=LOW:HIGH",
        help="table range of an input (needed when its declared range is infinite)",
    )
    p.add_argument(
        "--max-table-points",
        type=_positive_int,
        default=1_000_000,
        metavar="N",
        help="largest table allowed (default 1000000)",
    )
    p.add_argument(
        "--seed", type=int_in(0, SEED_MAX), default=None, help="seed of the random check points"
    )
    p.add_argument(
        "--format",
        choices=("frozen", *INTERCHANGE, "c"),
        default="frozen",
        help="frozen (JSON artifact, default); fis/fll/fcl (the rule file for MATLAB, "
        "fuzzylite, a PLC: --out FILE); c (freeze, then NAME.h + NAME.c: --out DIR; RULEFILE "
        "may also be a frozen .json artifact)",
    )
    p.add_argument("--name", dest="c_name", metavar="NAME", help="with --format c: C symbol prefix")
    p.add_argument(
        "--approximate-terms",
        type=_fraction,
        default=None,
        metavar="TOL",
        help="with --format fcl: write non-piecewise-linear terms as point lists within TOL "
        "membership degrees (the measured worst error goes into the file's header)",
    )
    p.add_argument("--check", metavar="FILE", help="verify FILE and re-evaluate random points")
    p.add_argument(
        "--rulefile",
        dest="check_rulefile",
        metavar="RULEFILE",
        help="with --check: compare against this rule file instead of the embedded rules",
    )
    p.add_argument(
        "--points",
        type=_positive_int,
        default=10_000,
        metavar="N",
        help="random points for --check (default 10000)",
    )
    p.set_defaults(func=run, _parser=p)


def run(args: argparse.Namespace) -> int:
    parser: argparse.ArgumentParser = args._parser
    if args.check:
        if args.out:
            parser.error("--check and --out do not go together")
        if args.rulefile and args.check_rulefile:
            parser.error("give the rule file once (--rulefile RULEFILE)")
        args.rulefile = args.rulefile or args.check_rulefile
        return _check(args)
    if args.check_rulefile:
        parser.error("--rulefile goes with --check; to export, give RULEFILE first")
    if not args.rulefile:
        parser.error("give RULEFILE --out FILE, or --check FILE")
    if not args.out:
        parser.error("--out FILE is required to export")
    if args.approximate_terms is not None and args.format != "fcl":
        parser.error("--approximate-terms goes with --format fcl only")
    if args.c_name is not None and args.format != "c":
        parser.error("--name goes with --format c only")
    return _export(args)


def _export(args: argparse.Namespace) -> int:
    if getattr(args, "format", "frozen") in INTERCHANGE:
        return _export_interchange(args)
    if getattr(args, "format", "frozen") == "c":
        return _export_c(args)
    from fuzzytune.export.freeze import freeze
    from fuzzytune.formats.toml import load_rulebase

    # Never replace an input (the rule file itself) and an existing file only with --force.
    _files.check_output(args.out, inputs=[args.rulefile], force=args.force, what="--out")
    rb = load_rulebase(args.rulefile)
    say = sys.stderr if args.json else sys.stdout  # --json: stdout holds the JSON only
    bound = (
        f"{args.max_error_deg:g}"
        if args.max_error_deg is not None
        else f"{args.max_error_rel:g} of the output range"
    )
    plan = {
        "auto": f"a table over {', '.join(rb.input_names)} (error <= {bound}) if one fits, else "
        "the rule base itself",
        "table": f"a table over {', '.join(rb.input_names)} until its error is <= {bound}",
        "rulebase": "the rule base itself (memberships and rules, evaluated exactly)",
    }[args.evaluator]
    print(f"freezing {args.rulefile}: {plan}", file=say, flush=True)

    def progress(round_: int, knots: tuple[int, ...], error: float, evaluations: int) -> None:
        grid = " x ".join(str(n) for n in knots)
        print(
            f"  round {round_:2d}: table {grid:>13s}, max error {error:.4g}, "
            f"{evaluations} engine evaluations",
            file=say,
            flush=True,
        )

    result = freeze(
        rb,
        args.out,
        max_error_deg=args.max_error_deg,
        max_error_rel=args.max_error_rel,
        evaluator=args.evaluator,
        aggregation=args.aggregation,
        defuzzification=args.defuzzification,
        ranges=dict(args.ranges),
        source=args.rulefile,
        max_table_points=args.max_table_points,
        seed=0 if args.seed is None else args.seed,
        progress=progress,
    )
    grid = " x ".join(str(s) for s in result.table_shape[:-1])
    if args.json:
        doc = {
            "artifact": str(result.path),
            "rulefile": args.rulefile,
            "inputs": list(rb.input_names),
            "evaluator": result.evaluator,
            "why": result.reason,
            "modes": result.modes,
            "table_shape": list(result.table_shape[:-1]),
            "rounds": result.iterations,
            "max_error": _num(result.max_error),
            "bound": _num(result.bound),
            "check_points": result.n_check,
            "content_sha256": result.content_sha256,
            "seconds": _num(result.seconds),
        }
        print(json.dumps(doc, indent=2))
        return 0
    print(f"wrote {result.path}")
    if result.evaluator == "rulebase":
        modes = ", ".join(f"{k}: {v}" for k, v in result.modes.items())
        stages = len({r.stage for r in rb.rules})
        staged = f" in {stages} stages (chained)" if rb.chained else ""
        print(
            f"  rule base    {len(rb.rules)} rules{staged} over {', '.join(rb.input_names)} "
            f"({modes})"
        )
        print(f"  why          {result.reason}")
    else:
        print(
            f"  table        {grid} knots ({', '.join(rb.input_names)}), {result.iterations} rounds"
        )
    print(
        f"  max error    {result.max_error:.4g} (bound {result.bound:g}) over "
        f"{result.n_check} check points"
    )
    print(f"  sha256       {result.content_sha256}")
    print(f"  took         {result.seconds:.1f} s")
    return 0


def _export_interchange(args: argparse.Namespace) -> int:
    import importlib

    from fuzzytune.formats.toml import load_rulebase

    # Never replace an input (the rule file itself) and an existing file only with --force.
    _files.check_output(args.out, inputs=[args.rulefile], force=args.force, what="--out")
    rb = load_rulebase(args.rulefile)
    overrides = {"aggregation": args.aggregation, "defuzzification": args.defuzzification}
    rb = rb.with_methods(**{k: v for k, v in overrides.items() if v is not None})
    module = importlib.import_module(f"fuzzytune.formats.{args.format}")
    extra = {"approximate_terms": args.approximate_terms} if args.approximate_terms else {}
    text = getattr(module, f"dumps_{args.format}")(rb, **extra)
    # the one safe writer: unique temporary file, fsync, rename; one line naming the file
    # when it fails (a full disk leaves the old file whole)
    from fuzzytune.errors import ExportError

    _files.atomic_write(args.out, text, what=f"{args.format} output", error=ExportError)
    print(f"wrote {args.out} ({args.format}) from {args.rulefile}")
    return 0


def _export_c(args: argparse.Namespace) -> int:
    """``--format c``: every name and output path is checked before anything is frozen or
    written; the artifact, then NAME.h and NAME.c go through the atomic writer."""
    import copy

    from fuzzytune.errors import ExportError
    from fuzzytune.export.c import c_identifier, check_c_name, check_c_variables, generate_c

    # 1. the names: --name, then the variables' C macros (q and Q collide as Q)
    if args.c_name is not None:
        check_c_name(args.c_name)
    out_dir = _files.check_output(
        args.out, inputs=[args.rulefile], force=False, what="--out", folder=True
    )
    from_artifact = args.rulefile.endswith(".json")
    if from_artifact:
        artifact = Path(args.rulefile)
        name = args.c_name
    else:
        from fuzzytune.formats.toml import load_rulebase

        rb = load_rulebase(args.rulefile)
        check_c_variables(list(rb.input_names), list(rb.output_names), where=args.rulefile)
        name = args.c_name or c_identifier(rb.name)
        artifact = out_dir / f"{name}.frozen.json"
    # 2. every output path, before anything is computed: never an input, never an existing
    # file without --force
    targets = [out_dir / f"{name}.h", out_dir / f"{name}.c"] if name else []
    if not from_artifact:
        targets.append(artifact)
    for target in targets:
        _files.check_output(
            target, inputs=[args.rulefile], force=args.force, what="C output", error=ExportError
        )
    # 3. freeze (atomic), generate the C in memory, then write it (atomic)
    existed = artifact.exists()
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ExportError(f"{out_dir}: cannot create the folder: {err.strerror}") from None
    if not from_artifact:
        frozen_args = copy.copy(args)
        frozen_args.out, frozen_args.format = str(artifact), "frozen"
        _export(frozen_args)
    try:
        code = generate_c(artifact, name=name)
        header, source = out_dir / f"{code.name}.h", out_dir / f"{code.name}.c"
        for target in (header, source):
            _files.check_output(
                target, inputs=[artifact], force=args.force, what="C output", error=ExportError
            )
        _files.atomic_write(header, code.header, what="C header", error=ExportError)
        _files.atomic_write(source, code.source, what="C source", error=ExportError)
    except BaseException:
        if not from_artifact and not existed:
            artifact.unlink(missing_ok=True)  # nothing half done is left behind
        raise
    print(f"wrote {header} and {source} (C99) from {artifact}")
    return 0


def _check(args: argparse.Namespace) -> int:
    from fuzzytune.errors import ExportError
    from fuzzytune.export.freeze import check_artifact

    _files.check_file(args.check, what="artifact", max_bytes=MAX_ARTIFACT_BYTES, error=ExportError)
    rb = None
    if args.rulefile:
        from fuzzytune.formats.toml import load_rulebase

        rb = load_rulebase(args.rulefile)
    res = check_artifact(
        Path(args.check), points=args.points, rulebase=rb, rulefile=args.rulefile, seed=args.seed
    )
    if args.json:
        doc = {
            "artifact": str(res.path),
            "ok": bool(res.ok),
            "against": res.against,
            "rulefile_matches": res.source_match,
            "points": res.n_points,
            "max_error": _num(res.max_error),
            "max_error_by_output": {k: _num(v) for k, v in res.max_error_by_output.items()},
            "worst_point": {k: _num(v) for k, v in res.worst_point.items()},
            "scalar_max_error": _num(res.scalar_max_error),
            "stated_max_error": _num(res.stated_max_error),
            "bound": _num(res.bound),
        }
        print(json.dumps(doc, indent=2))
        return 0 if res.ok else EXIT_CHECK_FAILED
    worst = ", ".join(f"{k}={v:.6g}" for k, v in res.worst_point.items())
    print(f"{res.path}: verified (format, version, SHA-256, golden vectors)")
    print(f"  against      {res.against}")
    if res.source_match is not None:
        state = "matches" if res.source_match else "DIFFERS FROM"
        print(f"  rule file    {state} the SHA-256 recorded at export")
    if res.n_knots:
        print(f"  knots        {res.n_knots}, max |table - engine| {res.knot_max_error:.4g}")
    else:
        print("  rule base    no table knots: the rules themselves, checked on random points")
    print(f"  points       {res.n_points} uniform random")
    for name, err in res.max_error_by_output.items():
        print(f"  max error    {name}: {err:.4g}")
    print(f"  worst at     {worst}")
    print(f"  scalar path  {res.scalar_max_error:.4g}")
    print(f"  stated       {res.stated_max_error:.4g} (bound {res.bound:g})")
    if not res.knots_ok:
        print(f"FAILED: {res.knot_message()}")
        return EXIT_CHECK_FAILED
    if not res.ok:
        print(f"FAILED: error {max(res.max_error, res.scalar_max_error):.4g} > bound {res.bound:g}")
        return EXIT_CHECK_FAILED
    print("OK")
    return 0
