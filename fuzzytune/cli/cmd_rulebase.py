"""``fuzzytune validate | eval | plot``: check, evaluate and draw rule files.

``-`` as the rule file reads it from stdin (``validate -``, ``eval - --set ...``,
``plot - --out DIR``); ``eval --csv -`` reads the points from stdin (not both at once).
``--json`` prints one JSON document on stdout; summaries and notes go to stderr.
Every rule file is evaluated and drawn through :func:`fuzzytune.engines.engine_for`, the one
engine choice (``ChainEngine`` for stages, ``StatefulEngine`` for ``hold_previous`` outputs and
formulas reading outputs: ``eval --csv`` rows in file order are then time steps).
"""

from __future__ import annotations

import argparse
import csv
import difflib
import io
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fuzzytune import _files
from fuzzytune.errors import DatasetError, Issue, SpecError
from fuzzytune.rulebase.model import AGGREGATION_METHODS, DEFUZZIFICATION_METHODS, RuleBase

if TYPE_CHECKING:  # numpy is imported by the commands that compute, not for --help
    import numpy as np

EXIT_OK = 0
EXIT_ERRORS = 1
EXIT_BAD_INPUT = 2

STDIN = "-"
STDIN_SOURCE = "<stdin>"
#: Largest ``eval --csv`` points file read (bytes).
MAX_POINTS_BYTES = 256 * 1024 * 1024


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "validate",
        help="check rule files: every problem, one line each",
        description="Check rule files and print every problem as 'file:line: key.path: "
        "message'. Exit 1 when any file has errors, 0 otherwise (warnings do not fail "
        "unless --strict).",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="rule files (.toml; '-' reads stdin)")
    p.add_argument("--strict", action="store_true", help="treat warnings as errors")
    p.add_argument("-q", "--quiet", action="store_true", help="do not print warnings")
    p.add_argument(
        "--json", action="store_true", help="print every file's issues as one JSON document"
    )
    p.set_defaults(func=run_validate)

    p = sub.add_parser(
        "eval",
        help="evaluate a rule file at given inputs",
        description="Evaluate a rule file at one point (--set NAME=VALUE for every input) or "
        "at every row of a CSV file (--csv; --set then fixes inputs the CSV lacks).",
    )
    p.add_argument("file", metavar="FILE", help="rule file (.toml; '-' reads stdin)")
    p.add_argument(
        "--set",
        dest="sets",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="an input value (repeat for each input)",
    )
    p.add_argument(
        "--csv",
        metavar="POINTS.csv",
        help="CSV with one column per input ('-' reads stdin); results go to stdout as CSV",
    )
    p.add_argument("--explain", action="store_true", help="print each rule's firing strength")
    p.add_argument("--aggregation", choices=AGGREGATION_METHODS, help="override the file's")
    p.add_argument("--defuzzification", choices=DEFUZZIFICATION_METHODS, help="override the file's")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=run_eval)

    p = sub.add_parser(
        "plot",
        help="write PNGs of a rule file: terms, control surface, rule table",
        description="Draw a rule file's terms, control surface and rule table as PNG files in "
        "the folder --out (created if needed; files of an earlier plot are replaced).",
    )
    p.add_argument("file", metavar="FILE", help="rule file (.toml; '-' reads stdin)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--json", action="store_true", help="print the written files as JSON")
    p.set_defaults(func=run_plot)


# ---------------------------------------------------------------------------------------------
# reading a rule file argument ('-' = stdin)
# ---------------------------------------------------------------------------------------------


def read_stdin_text(what: str, *, max_bytes: int, error: type = SpecError) -> str:
    """The whole of stdin as UTF-8 text, bounded and checked like a file."""
    stream = getattr(sys.stdin, "buffer", None)
    if stream is None:
        raise _files.make_error(error, STDIN_SOURCE, what, "stdin is not available")
    data = _files.read_stream_bytes(stream, what=what, max_bytes=max_bytes, error=error)
    return _files.decode_text(data, source=STDIN_SOURCE, what=what, error=error)


def check_rule_arg(name: str) -> tuple[RuleBase | None, list[Issue]]:
    """:func:`~fuzzytune.formats.toml.check_file`, or of stdin for ``-``."""
    from fuzzytune.formats.toml import MAX_RULEFILE_BYTES, check_file, check_text

    if name != STDIN:
        return check_file(name)
    try:
        text = read_stdin_text("rule file", max_bytes=MAX_RULEFILE_BYTES)
    except SpecError as err:
        return None, list(err.issues)
    return check_text(text, STDIN_SOURCE)


def load_rule_arg(name: str) -> RuleBase:
    """:func:`~fuzzytune.formats.toml.load_rulebase`, or from stdin for ``-``."""
    from fuzzytune.formats.toml import load_rulebase, loads_rulebase

    if name != STDIN:
        return load_rulebase(name)
    from fuzzytune.formats.toml import MAX_RULEFILE_BYTES

    return loads_rulebase(read_stdin_text("rule file", max_bytes=MAX_RULEFILE_BYTES), STDIN_SOURCE)


def _issue_json(issue: Issue) -> dict[str, Any]:
    return {
        "severity": issue.severity,
        "line": issue.line,
        "path": issue.path,
        "message": issue.message,
        "text": str(issue),
    }


# ---------------------------------------------------------------------------------------------
# validate
# ---------------------------------------------------------------------------------------------


TUNE_SUFFIX = ".tune.toml"


def _spec_target(spec: Path) -> Path:
    return spec.with_name(spec.name[: -len(TUNE_SUFFIX)] + ".toml")


def _check_tune_spec(spec: Path) -> str | None:
    """A ``*.tune.toml`` is a tuning spec: check it, and that it fits its rule file."""
    from fuzzytune.errors import FuzzytuneError
    from fuzzytune.evaluation._params import ParamMap, load_tune_spec
    from fuzzytune.formats.toml import load_rulebase

    try:
        parsed = load_tune_spec(spec)
        target = _spec_target(spec)
        if not target.is_file():
            return f"{spec}: a tuning spec needs its rule file beside it, {target.name}; not found"
        ParamMap(load_rulebase(target), parsed)
    except FuzzytuneError as err:
        return str(err)
    return None


def run_validate(args: argparse.Namespace) -> int:
    if args.files.count(STDIN) > 1:
        raise SpecError("give '-' (stdin) once", source=STDIN_SOURCE)
    n_err = n_warn = 0
    failed = 0
    report: list[dict[str, Any]] = []
    emit = (lambda *_a, **_k: None) if args.json else print
    for name in args.files:
        if str(name).endswith(TUNE_SUFFIX):
            problem = _check_tune_spec(Path(name))
            if problem:
                n_err += 1
                failed += 1
                emit(problem)
            else:
                emit(f"{name}: ok (tuning spec of {_spec_target(Path(name)).name})")
            report.append(
                {
                    "file": name,
                    "kind": "tune spec",
                    "ok": problem is None,
                    "issues": [{"severity": "error", "text": problem}] if problem else [],
                }
            )
            continue
        _, issues = check_rule_arg(name)
        errors = [i for i in issues if i.severity == "error"]
        warnings = [i for i in issues if i.severity != "error"]
        n_err += len(errors)
        n_warn += len(warnings)
        for issue in issues:
            if issue.severity == "error" or not args.quiet:
                emit(issue)
        bad = bool(errors or (args.strict and warnings))
        if bad:
            failed += 1
        elif not issues:
            emit(f"{name}: ok")
        shown = [i for i in issues if i.severity == "error" or not args.quiet]
        report.append(
            {
                "file": name,
                "kind": "rule file",
                "ok": not bad,
                "issues": [_issue_json(i) for i in shown],
            }
        )
    if args.json:
        doc = {
            "files": report,
            "errors": n_err,
            "warnings": n_warn,
            "failed": failed,
            "strict": bool(args.strict),
        }
        print(json.dumps(doc, indent=2))
    summary = (
        f"{len(args.files)} file(s): {n_err} error(s), {n_warn} warning(s)"
        f"{f', {failed} failed' if failed else ''}"
    )
    print(summary, file=sys.stderr)
    return EXIT_ERRORS if failed else EXIT_OK


# ---------------------------------------------------------------------------------------------
# eval
# ---------------------------------------------------------------------------------------------


def _parse_sets(rb: RuleBase, sets: list[str]) -> dict[str, float]:
    values: dict[str, float] = {}
    for item in sets:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep:
            raise SpecError(
                f"--set {item!r}: expected NAME=VALUE, e.g. --set {rb.input_names[0]}=0.4",
                source=rb.source,
            )
        if name in values:
            raise SpecError(
                f"--set {item!r}: '{name}' is given twice; give each input once",
                source=rb.source,
            )
        if name not in rb.input_names:
            close = difflib.get_close_matches(name, rb.input_names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise SpecError(
                f"--set {item!r}: '{name}' is not an input{hint}; "
                f"inputs: {', '.join(rb.input_names)}",
                source=rb.source,
            )
        try:
            values[name] = float(text)
        except ValueError:
            raise SpecError(
                f"--set {item!r}: expected a number after '=', got {text!r}", source=rb.source
            ) from None
    return values


def _points_text(path: str) -> str:
    if path == STDIN:
        return read_stdin_text("points CSV", max_bytes=MAX_POINTS_BYTES, error=DatasetError)
    return _files.read_text(
        path, what="points CSV", max_bytes=MAX_POINTS_BYTES, error=DatasetError
    ).removeprefix("\ufeff")


def _read_points(path: str, rb: RuleBase, fixed: dict[str, float]) -> dict[str, np.ndarray]:
    import numpy as np

    text = _points_text(path)
    path = STDIN_SOURCE if path == STDIN else path
    try:
        with io.StringIO(text, newline="") as fh:
            reader = csv.DictReader(fh)
            header = [h.strip() for h in reader.fieldnames or []]  # "zncc, depth" is fine
            reader.fieldnames = header
            missing = [n for n in rb.input_names if n not in header and n not in fixed]
            if missing:
                raise DatasetError(
                    f"{path}: line 1: missing column(s) {', '.join(missing)} "
                    f"(inputs of {rb.name}: {', '.join(rb.input_names)}; or give --set)"
                )
            columns: dict[str, list[float]] = {n: [] for n in rb.input_names}
            for row in reader:
                line = reader.line_num
                if None in row or None in row.values():
                    got = len(header) + len(row.get(None) or []) - list(row.values()).count(None)
                    raise DatasetError(
                        f"{path}: line {line}: {got} field(s), expected {len(header)} "
                        f"(the header: {', '.join(header)})"
                    )
                for n in rb.input_names:
                    if n in header:
                        text = (row.get(n) or "").strip()
                        try:
                            value = float(text)
                        except ValueError:
                            raise DatasetError(
                                f"{path}: line {line}: column '{n}': expected a number, "
                                f"got {text!r}"
                            ) from None
                        if not math.isfinite(value):
                            raise DatasetError(
                                f"{path}: line {line}: column '{n}': expected a finite number, "
                                f"got {text!r}"
                            )
                        columns[n].append(value)
                    else:
                        columns[n].append(fixed[n])
    except csv.Error as err:
        raise DatasetError(f"{path}: line {reader.line_num}: bad CSV: {err}") from None
    if not columns[rb.input_names[0]]:
        raise DatasetError(f"{path}: no data rows after the header")
    return {n: np.asarray(v, dtype=np.float64) for n, v in columns.items()}


def _fmt(x: float) -> str:
    return f"{x:.6g}" if math.isfinite(x) else str(x)


def _explain_rows(rb: RuleBase, firing: np.ndarray, point: int) -> list[tuple[int, float, str]]:
    from fuzzytune.rulebase.grammar import format_rule

    return [(i, float(firing[point, i]), format_rule(r)) for i, r in enumerate(rb.rules)]


def run_eval(args: argparse.Namespace) -> int:
    import numpy as np

    from fuzzytune.engines import engine_for

    if args.file == STDIN and args.csv == STDIN:
        raise SpecError(
            "the rule file and --csv cannot both be read from stdin ('-')", source=STDIN_SOURCE
        )
    rb = load_rule_arg(args.file)
    fixed = _parse_sets(rb, args.sets)
    if args.csv:
        inputs: dict[str, Any] = _read_points(args.csv, rb, fixed)
    else:
        missing = [n for n in rb.input_names if n not in fixed]
        if missing:
            raise SpecError(
                f"give a value for every input: missing {', '.join(missing)} "
                f"(e.g. --set {missing[0]}=...), or use --csv",
                source=rb.source,
            )
        inputs = {n: np.asarray([fixed[n]]) for n in rb.input_names}
    # the one engine choice: ChainEngine for stages, StatefulEngine for hold_previous or
    # formulas reading outputs (--csv rows in file order are then time steps)
    engine = engine_for(rb, aggregation=args.aggregation, defuzzification=args.defuzzification)
    explanation = None
    if args.explain:
        outputs, explanation = engine.evaluate(inputs, explain=True)
    else:
        outputs = engine.evaluate(inputs)
        clipped_counts = {k: c for k, c in engine.stats.clipped.items() if c}
        if clipped_counts:  # the file's out_of_range = "clip" policy: say so, never silently
            print(
                "note: clipped to the range: "
                + ", ".join(f"{k} {c}x" for k, c in clipped_counts.items()),
                file=sys.stderr,
            )
    out = {k: np.atleast_1d(np.asarray(v, dtype=np.float64)) for k, v in outputs.items()}
    n = len(next(iter(inputs.values())))
    firing = None
    if explanation is not None:
        firing = np.atleast_2d(np.asarray(explanation.firing, dtype=np.float64))
    if args.json:
        points = []
        for p in range(n):
            rec: dict[str, Any] = {
                "inputs": {k: float(v[p]) for k, v in inputs.items()},
                "outputs": {k: float(v[p]) for k, v in out.items()},
            }
            if firing is not None:
                rec["firing"] = [
                    {"rule": i, "label": rb.rules[i].label, "strength": s, "text": t}
                    for i, s, t in _explain_rows(rb, firing, p)
                ]
                nrf = getattr(explanation, "no_rule_fired", None)
                if nrf is not None:
                    rec["no_rule_fired"] = bool(np.atleast_1d(nrf)[p])
            points.append(rec)
        from fuzzytune.cli._output import dumps

        print(dumps(points[0] if not args.csv else points))
        return EXIT_OK
    if args.csv:
        writer = csv.writer(sys.stdout, lineterminator="\n")
        writer.writerow([*rb.input_names, *rb.output_names])
        for p in range(n):
            writer.writerow(
                [_fmt(float(inputs[k][p])) for k in rb.input_names]
                + [_fmt(float(out[k][p])) for k in rb.output_names]
            )
    else:
        for name in rb.output_names:
            unit = rb.variable(name).unit
            print(f"{name} = {_fmt(float(out[name][0]))}" + (f" {unit}" if unit else ""))
    if firing is not None:
        for p in range(n):
            where = ", ".join(f"{k}={_fmt(float(v[p]))}" for k, v in inputs.items())
            stream = sys.stderr if args.csv else sys.stdout
            print(f"\nfiring strengths at {where}:", file=stream)
            print(f"{'#':>3}  {'strength':>8}  rule", file=stream)
            for i, s, text in _explain_rows(rb, firing, p):
                print(f"{i:>3}  {s:8.4f}  {text}", file=stream)
            nrf = getattr(explanation, "no_rule_fired", None)
            if nrf is not None and bool(np.atleast_1d(nrf)[p]):
                print("no rule fired: the declared default was returned", file=stream)
        clipped = getattr(explanation, "clipped", None)
        if clipped:
            items = clipped.items() if hasattr(clipped, "items") else []
            counts = {k: int(np.sum(v)) for k, v in items}
            if any(counts.values()):
                stream = sys.stderr if args.csv else sys.stdout
                print(
                    "clipped to the range: "
                    + ", ".join(f"{k} {c}x" for k, c in counts.items() if c),
                    file=stream,
                )
    return EXIT_OK


# ---------------------------------------------------------------------------------------------
# plot
# ---------------------------------------------------------------------------------------------


def run_plot(args: argparse.Namespace) -> int:
    from fuzzytune.plots.rulebase import save_rulebase_plots

    inputs = [] if args.file == STDIN else [args.file]
    _files.check_output(args.out, inputs=inputs, force=True, what="--out", folder=True)
    rb = load_rule_arg(args.file)
    try:
        paths = save_rulebase_plots(rb, Path(args.out))
    except OSError as err:
        where = err.filename or args.out
        print(
            f"fuzzytune: error: --out {args.out}: cannot write {where}: {err.strerror or err}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    if args.json:
        print(json.dumps({"rulefile": args.file, "files": [str(p) for p in paths]}, indent=2))
        return EXIT_OK
    for path in paths:
        print(path)
    return EXIT_OK
