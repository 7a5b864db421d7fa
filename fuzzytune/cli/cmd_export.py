"""``fuzzytune export``: freeze a rule file into a verified lookup-table artifact, or check one.

::

    fuzzytune export RULEFILE --out FILE [--max-error-deg 0.05] [--aggregation A]
                     [--defuzzification D] [--range NAME=LOW:HIGH ...] [--seed N]
    fuzzytune export --check FILE [--points N] [--rulefile RULEFILE] [--seed N]

``--check`` loads the artifact (hash, version and golden vectors verified), re-evaluates
random points against the live engine built from the embedded rule description (or from
``--rulefile``, with the artifact's resolved methods) and prints the error; exit code 1 when
the error exceeds the artifact's bound.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from fuzzytune.spec.model import AGGREGATION_METHODS, DEFUZZIFICATION_METHODS

EXIT_CHECK_FAILED = 1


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
    p.add_argument("rulefile", nargs="?", metavar="RULEFILE", help="rule file (TOML) to freeze")
    p.add_argument("--out", metavar="FILE", help="artifact to write (JSON)")
    p.add_argument(
        "--max-error-deg",
        type=_positive_float,
        default=0.05,
        metavar="E",
        help="bound on the table error in output units (default 0.05)",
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
    p.add_argument("--seed", type=int, default=None, help="seed of the random check points")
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
    return _export(args)


def _export(args: argparse.Namespace) -> int:
    from fuzzytune.export.freeze import freeze
    from fuzzytune.formats.toml import load_rulebase

    rb = load_rulebase(args.rulefile)
    print(
        f"freezing {args.rulefile}: refining a table over {', '.join(rb.input_names)} until "
        f"its error is <= {args.max_error_deg:g}",
        flush=True,
    )

    def progress(round_: int, knots: tuple[int, ...], error: float, evaluations: int) -> None:
        grid = " x ".join(str(n) for n in knots)
        print(
            f"  round {round_:2d}: table {grid:>13s}, max error {error:.4g}, "
            f"{evaluations} engine evaluations",
            flush=True,
        )

    result = freeze(
        rb,
        args.out,
        max_error_deg=args.max_error_deg,
        aggregation=args.aggregation,
        defuzzification=args.defuzzification,
        ranges=dict(args.ranges),
        source=args.rulefile,
        max_table_points=args.max_table_points,
        seed=0 if args.seed is None else args.seed,
        progress=progress,
    )
    grid = " x ".join(str(s) for s in result.table_shape[:-1])
    print(f"wrote {result.path}")
    print(f"  table        {grid} knots ({', '.join(rb.input_names)}), {result.iterations} rounds")
    print(
        f"  max error    {result.max_error:.4g} (bound {result.bound:g}) over "
        f"{result.n_check} check points"
    )
    print(f"  sha256       {result.content_sha256}")
    print(f"  took         {result.seconds:.1f} s")
    return 0


def _check(args: argparse.Namespace) -> int:
    from fuzzytune.export.freeze import check_artifact

    rb = None
    if args.rulefile:
        from fuzzytune.formats.toml import load_rulebase

        rb = load_rulebase(args.rulefile)
    res = check_artifact(
        Path(args.check), points=args.points, rulebase=rb, rulefile=args.rulefile, seed=args.seed
    )
    worst = ", ".join(f"{k}={v:.6g}" for k, v in res.worst_point.items())
    print(f"{res.path}: verified (format, version, SHA-256, golden vectors)")
    print(f"  against      {res.against}")
    if res.source_match is not None:
        state = "matches" if res.source_match else "DIFFERS FROM"
        print(f"  rule file    {state} the SHA-256 recorded at export")
    print(f"  knots        {res.n_knots}, max |table - engine| {res.knot_max_error:.4g}")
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
