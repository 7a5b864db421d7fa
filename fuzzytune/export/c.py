"""A frozen controller artifact -> one C99 header + one C99 source, dependency-free.

The generated code is the frozen runtime's multilinear table lookup (``docs/frozen.md``,
"Interpolation") with the same input policy: a NaN input is refused (no output), an input
outside the table range is clipped to it and reported (``clip``) or refused (``error``);
``+-inf`` count as outside. No allocation, no recursion, ``const`` tables, and no library
call: ``<math.h>`` is included for the ``NAN`` constant only (no ``-lm`` needed).

Generated API for a controller called ``NAME`` (a C identifier made from the rule base's
name, or ``name=``)::

    #define NAME_N_INPUTS k            /* inputs[] in this order: NAME_IN_<INPUT> */
    #define NAME_N_OUTPUTS m
    int NAME_eval(const double *inputs, double *outputs);  /* NAME_OK | NAME_CLIPPED, or
                                         NAME_REFUSED_NAN / NAME_REFUSED_RANGE (no output) */
    double NAME_step(const double *inputs);  /* single-output: the output, NaN if refused */
    extern const char NAME_SHA256[];         /* the artifact's content_sha256 */

The artifact is read through :func:`fuzzytune.frozen.load` (format, version, hash and
golden vectors verified) and the documented JSON fields; every number is written with
``repr`` so the C tables hold the artifact's doubles exactly.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fuzzytune import __version__, _files
from fuzzytune import frozen as runtime
from fuzzytune.errors import ExportError

__all__ = [
    "CSources",
    "generate_c",
    "export_c",
    "c_identifier",
    "c_name_problem",
    "check_c_name",
    "check_c_variables",
    "C_KEYWORDS",
]

C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary "
    # C11 and C23 keywords, and C++'s (the header may be included from C++)
    "_Alignas _Alignof _Atomic _Generic _Noreturn _Static_assert _Thread_local alignas "
    "alignof bool constexpr false nullptr static_assert thread_local true typeof "
    "typeof_unqual class delete namespace new operator private protected public template "
    "this throw try catch virtual".split()
)
#: Longest symbol prefix (C99 guarantees 31 significant characters of an external name;
#: the longest generated one is ``NAME_SHA256``).
MAX_NAME_LENGTH = 24
_PER_LINE = 4


@dataclass(frozen=True)
class CSources:
    """Generated code: ``header`` (``NAME.h``) and ``source`` (``NAME.c``) texts."""

    name: str
    header: str
    source: str


def c_identifier(name: str) -> str:
    """A C identifier from ``name``: non-alphanumerics become ``_`` (runs of them one ``_``),
    lower case; a name :func:`c_name_problem` refuses gets a ``fz_`` prefix (and is cut to
    :data:`MAX_NAME_LENGTH`)."""
    ident = re.sub(r"[^A-Za-z0-9]+", "_", name).strip("_").lower() or "controller"
    ident = ident[:MAX_NAME_LENGTH].rstrip("_")
    if c_name_problem(ident) is not None:
        ident = ("fz_" + ident)[:MAX_NAME_LENGTH].rstrip("_")
    return ident


def c_name_problem(name: str) -> str | None:
    """Why ``name`` cannot prefix the generated C symbols, or None when it can.

    A prefix is a C identifier of at most :data:`MAX_NAME_LENGTH` characters that starts with
    a letter (a leading underscore is reserved to the implementation: ``_math`` makes the
    header guard ``_MATH_H``, which is ``<math.h>``'s own), has no ``__`` (reserved), is not
    a C (C99 to C23) or C++ keyword, and whose upper-case macros ``NAME_...`` do not enter
    ``<math.h>``'s reserved ``FP_``/``MATH_`` prefixes.
    """
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name):
        if name.startswith("_"):
            return "starts with '_' (identifiers starting with '_' are reserved in C)"
        return "is not a C identifier (letters, digits and '_', starting with a letter)"
    if "__" in name:
        return "contains '__' (reserved in C and C++)"
    if len(name) > MAX_NAME_LENGTH:
        return f"is longer than {MAX_NAME_LENGTH} characters"
    if name in C_KEYWORDS:
        return "is a C keyword"
    up = name.upper() + "_"
    if up.startswith(("FP_", "MATH_")):
        return "makes macros FP_... or MATH_..., reserved by <math.h>"
    return None


def check_c_name(name: str, *, what: str = "--name") -> str:
    """``name`` if it can prefix the C symbols, else a one-line :class:`ExportError`."""
    problem = c_name_problem(name)
    if problem is not None:
        raise ExportError(f"{what} {name!r} {problem}; choose another C symbol prefix")
    return name


def check_c_variables(inputs: list[str], outputs: list[str], *, where: str) -> None:
    """Refuse variable names whose C macros (``NAME_IN_X``, ``NAME_OUT_Y``) would collide."""
    for label, group in (("input", inputs), ("output", outputs)):
        seen: dict[str, str] = {}
        for n in group:
            macro = c_identifier(n).upper()
            if macro in seen:
                raise ExportError(
                    f"{where}: {label}s {seen[macro]!r} and {n!r} both become the C macro "
                    f"suffix {macro} (C macros are upper case); rename one"
                )
            seen[macro] = n


def _num(x: float) -> str:
    text = repr(float(x))
    if not np.isfinite(x):
        raise ExportError(f"non-finite table value {text} cannot be written as C")
    return text


def _array(values: np.ndarray) -> str:
    items = [_num(v) for v in np.asarray(values, dtype=np.float64).ravel()]
    rows = [", ".join(items[i : i + _PER_LINE]) for i in range(0, len(items), _PER_LINE)]
    return "{\n    " + ",\n    ".join(rows) + "\n}"


def _comment(text: str) -> str:
    return text.replace("*/", "* /")


def generate_c(artifact: str | os.PathLike[str], *, name: str | None = None) -> CSources:
    """Generate C99 for a frozen artifact (verified on load).

    Parameters
    ----------
    artifact : path-like
        A frozen controller JSON file (``fuzzytune export RULEFILE --out FILE``).
    name : str, optional
        Prefix of every generated symbol; default from the artifact's ``name``.

    Raises
    ------
    ExportError
        The artifact does not load (one line), or ``name`` is not a C identifier.
    """
    path = Path(artifact)
    ctrl: Any = runtime.load(path)  # format, version, hash, golden vectors
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:  # pragma: no cover - load() read it just now
        raise ExportError(f"{path}: cannot read: {err}") from None
    content = doc["content"]
    ident = c_identifier(content["name"]) if name is None else check_c_name(name)
    rules = isinstance(ctrl, runtime.RuleBaseController)
    held = list(ctrl.meta.get("hold_previous", [])) if rules else []
    check_c_variables(list(ctrl.input_names), list(ctrl.output_names), where=str(path))
    if rules:
        values = np.zeros((1, 1))
        knots: list[np.ndarray] = []
        k, m = ctrl.n_inputs, ctrl.n_outputs
    else:
        values = runtime.decode_table(content["table"])
        knots = [np.asarray(v["knots"], dtype=np.float64) for v in content["inputs"]]
        k, m = len(knots), values.shape[-1]
    policy = content["out_of_range"]
    sha = doc["content_sha256"]
    up = ident.upper()
    in_names = [v["name"] for v in content["inputs"]]
    out_names = [v["name"] for v in content["outputs"]]
    accuracy = content["accuracy"]
    describe = "\n".join(
        f" *   inputs[{i}] {v['name']} [{_num(v['range'][0])}, {_num(v['range'][1])}] "
        f"{_comment(v.get('unit', ''))}".rstrip()
        for i, v in enumerate(content["inputs"])
    )
    describe_out = "\n".join(
        f" *   outputs[{j}] {v['name']} {_comment(v.get('unit', ''))}".rstrip()
        for j, v in enumerate(content["outputs"])
    )
    about = (
        f"/* {ident}: frozen fuzzy controller '{_comment(content['name'])}', generated by "
        f"fuzzytune {__version__}\n"
        f" * from {_comment(path.name)} (fuzzytune export --format c). Do not edit.\n"
        f" *\n"
        f" * artifact content_sha256: {sha}\n"
        f" * max error against the live engine: {_num(ctrl.max_error)} "
        f"(bound {_num(accuracy['bound'])}), output units\n"
        + (
            f" * rule base: {len(ctrl._rules.programs)} rules evaluated exactly (output modes "
            f"{', '.join(f'{o}={md}' for o, md in ctrl.modes.items())}; docs/frozen.md);\n"
            f" * static buffers: not reentrant (one caller at a time); link with -lm\n"
            if rules
            else f" * table: {' x '.join(str(len(kn)) for kn in knots)} knots, multilinear "
            f"interpolation (docs/frozen.md)\n"
        )
        + f" * out of range inputs: {policy}; NaN inputs: refused\n"
        f"{describe}\n{describe_out}\n */\n"
    )
    defines = [f"#define {up}_N_INPUTS {k}", f"#define {up}_N_OUTPUTS {m}"]
    defines += [f"#define {up}_IN_{c_identifier(n).upper()} {i}" for i, n in enumerate(in_names)]
    defines += [f"#define {up}_OUT_{c_identifier(n).upper()} {j}" for j, n in enumerate(out_names)]
    step_decl = (
        f"/* The single output, or NaN when {ident}_eval refuses (NaN input, or out of\n"
        f"   range under the 'error' policy): never drive a motor with NaN. */\n"
        f"double {ident}_step(const double *inputs);\n"
        if m == 1
        else ""
    )
    header = (
        f"{about}\n#ifndef {up}_H\n#define {up}_H\n\n"
        + "\n".join(defines)
        + f"\n\n#define {up}_OK 0\n"
        f"#define {up}_CLIPPED 1        /* an input was outside its range and was clipped */\n"
        f"#define {up}_REFUSED_NAN 2    /* an input is NaN: outputs not written */\n"
        f"#define {up}_REFUSED_RANGE 4  /* out of range under 'error': outputs not written */\n"
        + (
            f"#define {up}_DEFAULTED 8      /* no rule fired for an output: its default */\n"
            f"#define {up}_REFUSED_EMPTY 16 /* no rule fired, no default: outputs not written */\n"
            if rules
            else ""
        )
        + f"\n/* inputs[{up}_N_INPUTS] -> outputs[{up}_N_OUTPUTS]; returns a status above. */\n"
        + (
            f"/* Outputs that hold their previous value ({', '.join(held)}): a caller-owned\n"
            f"   state, one per controlled system; {ident}_state_init before the first step.\n"
            f"   {ident}_eval_state reads and updates it (where none of an output's rules\n"
            f"   fires: the output's last finite value; none yet: its default); a refused\n"
            f"   call leaves it as it was. {ident}_eval is one point from no previous value\n"
            f"   (a fresh state each call: it never holds). */\n"
            f"typedef struct {{\n    double previous[{up}_N_OUTPUTS]; /* NaN: none yet */\n"
            f"}} {ident}_state;\n"
            f"void {ident}_state_init({ident}_state *s);\n"
            f"int {ident}_eval_state({ident}_state *s, const double *inputs, double *outputs);\n"
            + (
                f"double {ident}_step_state({ident}_state *s, const double *inputs);\n"
                if m == 1
                else ""
            )
            if held
            else ""
        )
        + f"int {ident}_eval(const double *inputs, double *outputs);\n"
        f"{step_decl}"
        f"extern const char {ident}_SHA256[];\n"
        f"\n#endif /* {up}_H */\n"
    )
    if rules:
        source = _rules_source(ident, ctrl, about, sha)
        if m == 1:
            source += _step_function(ident, up, rules=True)
        return CSources(ident, header, source)
    strides = [m]
    for kn in reversed(knots[1:]):
        strides.insert(0, strides[0] * len(kn))
    parts = [
        about,
        f'#include "{ident}.h"\n#include <math.h> /* NAN only: no library function is called */\n',
        f'const char {ident}_SHA256[] = "{sha}";\n',
    ]
    for i, kn in enumerate(knots):
        parts.append(f"static const double {ident}_k{i}[{len(kn)}] = {_array(kn)};\n")
    parts.append(
        f"static const double *const {ident}_knots[{k}] = "
        f"{{{', '.join(f'{ident}_k{i}' for i in range(k))}}};\n"
        f"static const long {ident}_n[{k}] = {{{', '.join(str(len(kn)) for kn in knots)}}};\n"
        f"static const long {ident}_stride[{k}] = {{{', '.join(map(str, strides))}}};\n"
        f"static const double {ident}_table[{values.size}] = {_array(values)};\n"
    )
    error_policy = policy == "error"
    parts.append(
        f"""
/* Largest i with knots[i] <= x, capped at n - 2 (x already inside [knots[0], knots[n-1]]). */
static long {ident}_interval(const double *knots, long n, double x)
{{
    long lo = 0, hi = n - 1;
    while (hi - lo > 1) {{
        long mid = lo + (hi - lo) / 2;
        if (knots[mid] <= x) {{
            lo = mid;
        }} else {{
            hi = mid;
        }}
    }}
    return lo;
}}

int {ident}_eval(const double *inputs, double *outputs)
{{
    double x[{k}], t[{k}];
    long base[{k}];
    int status = {up}_OK;
    int a, j;
    unsigned long corner;
    for (a = 0; a < {k}; ++a) {{
        if (inputs[a] != inputs[a]) {{
            return {up}_REFUSED_NAN;
        }}
    }}
    for (a = 0; a < {k}; ++a) {{
        const double *kn = {ident}_knots[a];
        double lo = kn[0], hi = kn[{ident}_n[a] - 1];
        x[a] = inputs[a];
        if (x[a] < lo || x[a] > hi) {{
{
            "            return " + up + "_REFUSED_RANGE;"
            if error_policy
            else "            x[a] = x[a] < lo ? lo : hi;"
            + chr(10)
            + "            status |= "
            + up
            + "_CLIPPED;"
        }
        }}
    }}
    for (a = 0; a < {k}; ++a) {{
        const double *kn = {ident}_knots[a];
        long i = {ident}_interval(kn, {ident}_n[a], x[a]);
        t[a] = (x[a] - kn[i]) / (kn[i + 1] - kn[i]);
        base[a] = i;
    }}
    for (j = 0; j < {m}; ++j) {{
        outputs[j] = 0.0;
    }}
    for (corner = 0; corner < (1UL << {k}); ++corner) {{
        double w = 1.0;
        long offset = 0;
        for (a = 0; a < {k}; ++a) {{
            if ((corner >> a) & 1UL) {{
                w *= t[a];
                offset += (base[a] + 1) * {ident}_stride[a];
            }} else {{
                w *= 1.0 - t[a];
                offset += base[a] * {ident}_stride[a];
            }}
        }}
        for (j = 0; j < {m}; ++j) {{
            outputs[j] += w * {ident}_table[offset + j];
        }}
    }}
    return status;
}}
"""
    )
    if m == 1:
        parts.append(_step_function(ident, up, rules=False))
    return CSources(ident, header, "\n".join(parts))


def _step_function(ident: str, up: str, *, rules: bool) -> str:
    refused = f"{up}_REFUSED_NAN | {up}_REFUSED_RANGE" + (f" | {up}_REFUSED_EMPTY" if rules else "")
    return f"""
double {ident}_step(const double *inputs)
{{
    double out[1];
    int status = {ident}_eval(inputs, out);
    if (status & ({refused})) {{
        return NAN;
    }}
    return out[0];
}}
"""


# --------------------------------------------------------------------------- rule-base artifacts

#: Kind codes of ``NAME_mf`` (``_c_rules.RUNTIME``), in the runtime's ``MF_PARAMS`` order.
_KIND_CODES = {
    "gauss": 0,
    "gauss2": 1,
    "trap": 2,
    "tri": 3,
    "gbell": 4,
    "sigmoid": 5,
    "dsigmoid": 6,
    "psigmoid": 7,
    "s": 8,
    "z": 9,
    "pi": 10,
    "pwl": 11,
    "concave": 12,
    "cosine": 13,
    "spike": 14,
    "semiellipse": 15,
    "binary": 16,
    "arc": 17,
    "function": 18,  # its own generated C function (``NAME_formula``)
}
#: C of the formula tree's functions (``frozen.FORMULA_FUNCTIONS``), ``<math.h>`` C99
_C_FUNCTIONS = {
    "acos": "acos", "asin": "asin", "atan": "atan", "ceil": "ceil", "cos": "cos",
    "cosh": "cosh", "exp": "exp", "abs": "fabs", "fabs": "fabs", "floor": "floor",
    "log": "log", "log10": "log10", "round": "nearbyint", "sin": "sin", "sinh": "sinh",
    "sqrt": "sqrt", "tan": "tan", "tanh": "tanh", "log1p": "log1p", "acosh": "acosh",
    "asinh": "asinh", "atanh": "atanh", "pow": "pow", "atan2": "atan2", "fmod": "fmod",
}  # fmt: skip
_C_COMPARE = {"gt": ">", "ge": ">=", "eq": "==", "neq": "!=", "le": "<=", "lt": "<"}
#: helpers the formula code calls (each emitted only when used): numpy's semantics
_C_FORMULA_HELPERS = {
    "min": "static double {P}f_min(double a, double b)\n{{\n    return b < a ? b : a;\n}}\n",
    "max": "static double {P}f_max(double a, double b)\n{{\n    return b > a ? b : a;\n}}\n",
    # numpy's remainder: the sign of the divisor (npy_divmod)
    "%": (
        "static double {P}f_rem(double a, double b)\n{{\n    double r = fmod(a, b);\n"
        "    if (b == 0.0) {{\n        return r;\n    }}\n"
        "    if (r != 0.0) {{\n        if ((b < 0.0) != (r < 0.0)) {{\n            r += b;\n"
        "        }}\n        return r;\n    }}\n    return copysign(0.0, b);\n}}\n"
    ),
    "and": "static double {P}f_and(double a, double b)\n{{\n"
    "    return (a != 0.0 && b != 0.0) ? 1.0 : 0.0;\n}}\n",
    "or": "static double {P}f_or(double a, double b)\n{{\n"
    "    return (a != 0.0 || b != 0.0) ? 1.0 : 0.0;\n}}\n",
    "!": "static double {P}f_not(double a)\n{{\n    return a == 0.0 ? 1.0 : 0.0;\n}}\n",
}


def _formula_c(node: Any, P: str, used: set[str], names: dict[str, str] | None = None) -> str:
    """C99 expression of a validated formula tree (``frozen._formula_tree``) in ``x``: built
    from the tree node by node, never from text; every operand evaluated once. ``names``: a
    formula term's variables -> their C (``x[i]`` an input, ``y[j]`` an earlier output)."""
    tag = node[0]
    if tag == "num":
        return f"({_num(node[1])})"
    if tag == "var":
        return "x" if names is None else names[node[1]]
    if tag == "un":
        a = _formula_c(node[2], P, used, names)
        if node[1] == "!":
            used.add("!")
            return f"{P}f_not({a})"
        return f"(-{a})" if node[1] in ("-", ".-", "~") else f"(+{a})"
    if tag in ("bin", "seq"):
        ops, items = ([node[1]], [node[2], node[3]]) if tag == "bin" else (node[1], node[2])
        acc = _formula_c(items[0], P, used, names)
        for op, item in zip(ops, items[1:]):
            b = _formula_c(item, P, used, names)
            if op in ("+", "-", "*", "/"):
                acc = f"({acc} {op} {b})"
            elif op in ("^", "**"):
                acc = f"pow({acc}, {b})"
            else:
                used.add(op)
                acc = f"{P}f_{ {'%': 'rem', 'and': 'and', 'or': 'or'}[op] }({acc}, {b})"
        return acc
    name, args = node[1], [_formula_c(a, P, used, names) for a in node[2]]
    if name == "pi":
        return f"({_num(np.pi)})"
    if name in _C_COMPARE:
        return f"(({args[0]}) {_C_COMPARE[name]} ({args[1]}) ? 1.0 : 0.0)"
    if name in ("min", "max"):
        used.add(name)
        return f"{P}f_{name}({args[0]}, {args[1]})"
    return f"{_C_FUNCTIONS[name]}({', '.join(args)})"


_OP_CODES = {"is": 0, "not": 1, "and": 2, "or": 3}
_AGG = {"max": 0, "min": 1, "sum": 2, "probor": 3}
_DEFUZZ = {"centroid": 0, "bisector": 1, "mom": 2, "som": 3, "lom": 4, "mom_first": 5}
#: ``NAME_hedge`` and ``NAME_norm`` codes (``_c_rules.EXTRAS``)
_HEDGE_CODES = {"any": 0, "extremely": 1, "not": 2, "seldom": 3, "somewhat": 4, "very": 5}
_NORM_CODES = {
    name: i
    for i, name in enumerate(
        (*runtime.TNORMS, *runtime.SNORMS)  # min, prod, ... (0-6), max, probor, ... (7-14)
    )
}


def _hedge_table(o: str, hedges: list[tuple[str, ...]]) -> str:
    """``o`` + ``hedge_start``/``hedge_code``/``hedge_p``: each entry's hedges in the order they
    act (code 6 is ``power P``, its exponent in ``hedge_p``)."""
    flat = [h for hs in hedges for h in hs]
    codes = [_HEDGE_CODES.get(h, 6) for h in flat]
    powers = [runtime.hedge_power(h) or 0.0 for h in flat]
    starts = np.cumsum([0] + [len(hs) for hs in hedges]).tolist()
    return (
        f"static const long {o}hedge_start[{len(starts)}] = {_longs(starts)};\n"
        f"static const int {o}hedge_code[{max(len(codes), 1)}] = {_longs(codes)};\n"
        f"static const double {o}hedge_p[{max(len(codes), 1)}] = "
        f"{_array(np.array(powers or [0.0]))};\n"
    )


def _pair_hedged(o: str, q: str, value: str, P: str) -> str:
    """C statements: ``w`` = ``value``, with the conclusion hedges of entry ``q`` where it fired
    (each clipped to [0, 1], as ``Output.pair_strengths``)."""
    return (
        f"double w = {value};\n"
        f"            if (w > 0.0) {{\n"
        f"                long e;\n"
        f"                for (e = {o}hedge_start[{q}]; e < {o}hedge_start[{q} + 1]; ++e) {{\n"
        f"                    w = {P}clamp01({P}hedge({o}hedge_code[e], {o}hedge_p[e], w));\n"
        f"                }}\n            }}\n"
    )


def _longs(values: list[int]) -> str:
    items = [str(int(v)) for v in values] or ["0"]
    rows = [", ".join(items[i : i + 12]) for i in range(0, len(items), 12)]
    return "{\n    " + ",\n    ".join(rows) + "\n}"


def _pieces_sizes(out: Any) -> dict[str, int]:
    """Buffer sizes of one ``pieces`` output, as the kernel sizes them (defuzzify_points)."""
    nt = len(out.rules)
    total_k = int(out.offsets[-1])
    nk = int(out.knots.size)
    iv, _, _, events = out.pieces
    most = max([1, *np.diff(iv).tolist()])
    agg = _AGG[out.aggregation]
    max_events = nk + int(events) + 2
    cap = max_events * (max(most, 2) if agg <= 1 else 2) + 4
    return {
        "nt": nt,
        "total_k": total_k,
        "nk": nk,
        "entries": max(int(iv[-1]), 1),
        "max_events": max_events,
        "cap": cap,
        # probor + prod: no clip points, a segment per static interval, a factor per rule
        "fac": (
            (nk * (total_k + 1) if out.implication == "prod" else max_events * most)
            if agg == 3
            else 1
        ),
    }


def _rules_body(ident: str, ctrl: Any) -> tuple[str, list[str], int, set[str]]:
    """Definitions (tables, buffers, output functions) and the C lines of ``NAME_eval``'s
    output step, for a rule-base artifact."""
    rc = ctrl._rules
    P = f"{ident}_"
    parts: list[str] = []
    n_col = len(rc.columns)
    kinds = [_KIND_CODES[kind] for _, kind, _ in rc.columns]
    # a function column's params are its tree (code of its own below), none in the table
    plain = [[] if kind == "function" else p for _, kind, p in rc.columns]
    # four zeros of padding: the kinds' largest parameter count, so that no compiler sees a
    # read past the table on a path the kind code never takes (-Warray-bounds)
    flat = [float(v) for p in plain for v in p] + [0.0] * 4
    par_start = np.cumsum([0] + [len(p) for p in plain]).tolist()
    parts.append(
        f"static const int {P}term_kind[{max(n_col, 1)}] = {_longs(kinds)};\n"
        f"static const int {P}term_input[{max(n_col, 1)}] = "
        f"{_longs([a for a, _, _ in rc.columns])};\n"
        f"static const long {P}term_par_start[{n_col + 1}] = {_longs(par_start)};\n"
        f"static const double {P}term_par[{len(flat)}] = {_array(np.array(flat))};\n"
    )
    extras: set[str] = set()
    formula_helpers: set[str] = set()  # the _C_FORMULA_HELPERS emitted so far
    formulas = [(c, p) for c, (_, kind, p) in enumerate(rc.columns) if kind == "function"]
    if formulas:  # fuzzylite Function terms: C generated from each parsed tree
        extras.add("formula")
        used: set[str] = set()
        funcs = [
            f"static double {P}fn{c}(double x)\n{{\n    return {_formula_c(tree, P, used)};\n}}\n"
            for c, tree in formulas
        ]
        cases = "".join(f"    case {c}:\n        return {P}fn{c}(x);\n" for c, _ in formulas[:-1])
        formula_helpers |= used
        parts.append(
            "".join(_C_FORMULA_HELPERS[h].format(P=P) for h in sorted(used))
            + "".join(funcs)
            + f"static double {P}formula(long c, double x)\n{{\n"
            + (
                f"    switch (c) {{\n{cases}    default:\n        break;\n    }}\n"
                if cases
                else "    (void)c;\n"
            )
            + f"    return {P}fn{formulas[-1][0]}(x);\n}}\n"
        )
    if rc.hedged_columns:  # hedged input terms: codes in the order they act (right to left)
        extras |= {"hedge", "colhedge"}
        parts.append(_hedge_table(f"{P}col_", [tuple(reversed(h)) for h in rc.column_hedges]))
    if rc.and_norm is not None or rc.or_norm is not None:
        extras.add("norm")
    ops: list[int] = []
    args: list[int] = []
    starts = [0]
    depth_max = 1
    for prog in rc.programs:
        depth = 0
        for name, arg in prog.ops:
            ops.append(_OP_CODES[name])
            args.append(arg)
            depth += 1 if name == "is" else (0 if name == "not" else 1 - arg)
            depth_max = max(depth_max, depth)
        starts.append(len(ops))
    n_rules = len(rc.programs)
    parts.append(
        f"static const unsigned char {P}op[{len(ops)}] = {_longs(ops)};\n"
        f"static const long {P}arg[{len(ops)}] = {_longs(args)};\n"
        f"static const long {P}rule_start[{n_rules + 1}] = {_longs(starts)};\n"
        f"static const double {P}weight[{n_rules}] = {_array(rc.weights)};\n"
        f"static double {P}mu[{max(n_col + len(rc.degrees), 1)}];\n"
        f"static double {P}firing[{n_rules}];\n"
    )
    calls: list[str] = []
    for j, out in enumerate(rc.outputs):
        o = f"{P}o{j}_"
        if out.mode == "none":
            parts.append(
                f"static double {o}eval(const double *f, const double *x)\n{{\n    (void)f;\n"
                "    (void)x;\n    return NAN;\n}\n"
            )
            calls.append(f"{o}eval")
            continue
        pairs = [int(r) for r in out.pair_rules]
        parts.append(f"static const long {o}pairs[{len(pairs)}] = {_longs(pairs)};\n")
        hedged = any(out.hedges)
        if hedged:  # fuzzylite's conclusion hedges, per entry (version 3)
            extras.add("hedge")
            parts.append(_hedge_table(o, out.hedges))
        if out.mode not in ("sugeno", "singleton", "tsukamoto"):
            parts.append(f"static double {o}h[{len(pairs)}];\n")
        if hedged:
            gather = (
                f"    long s;\n    for (s = 0; s < {len(pairs)}; ++s) {{\n"
                f"        {_pair_hedged(o, 's', f'f[{o}pairs[s]]', P)}"
                f"        {o}h[s] = w;\n    }}\n"
            )
        else:
            gather = (
                f"    long s;\n    for (s = 0; s < {len(pairs)}; ++s) {{\n"
                f"        {o}h[s] = f[{o}pairs[s]];\n    }}\n"
            )
        if out.mode in ("sugeno", "singleton") and out.formulas:
            names = {n: f"x[{i}]" for i, n in enumerate(ctrl.input_names)}
            names.update({n: f"y[{q}]" for q, n in enumerate(ctrl.output_names[:j])})
            used_f: set[str] = set()
            parts.append(_formula_output_c(o, out, names, used_f, P=P, hedged=hedged))
            helpers = "".join(
                _C_FORMULA_HELPERS[h].format(P=P) for h in sorted(used_f - formula_helpers)
            )
            formula_helpers |= used_f
            parts.insert(0, helpers)  # before the first output function that calls them
            calls.append(f"{o}eval(@FIRING@, x, y, &fired)")
            continue
        if out.mode in ("sugeno", "singleton"):
            parts.append(_weighted_c(o, out, k_inputs=ctrl.n_inputs, P=P if hedged else ""))
            calls.append(f"{o}eval")
            continue
        if out.mode == "tsukamoto":
            extras.add("tsukamoto")
            parts.append(_tsukamoto_c(o, out, P=P, hedged=hedged))
            calls.append(f"{o}eval")
            continue
        if out.mode == "pieces":
            z = _pieces_sizes(out)
            iv, pz, pl, _ = out.pieces
            ne = z["entries"]
            parts.append(
                f"static const long {o}offsets[{z['nt'] + 1}] = {_longs(list(out.offsets))};\n"
                f"static const long {o}iv[{iv.size}] = {_longs(iv.tolist())};\n"
                f"static const long {o}pz[{2 * ne}] = {_longs(pz[:ne].ravel().tolist())};\n"
                f"static const double {o}pl[{6 * ne}] = {_array(pl[:ne])};\n"
                f"static const double {o}knots[{z['nk']}] = {_array(out.knots)};\n"
                f"static long {o}ti[{5 * z['nt']}], {o}ent[{z['nt']}], {o}active[{z['nt']}];\n"
                f"static double {o}wt[{z['nt']}], {o}lev[{z['total_k'] + z['nt']}], "
                f"{o}pre[{z['total_k'] + 2 * z['nt']}], {o}pprod[{z['total_k'] + 2 * z['nt']}];\n"
                f"static double {o}pc[{4 * z['cap']}], {o}port[{2 * z['cap']}], "
                f"{o}seg[{8 * z['max_events']}], {o}fac[{5 * z['fac']}];\n"
                f"static double {o}ya[{z['nt']}], {o}yb[{z['nt']}];\n"
                f"static unsigned char {o}ok[{z['cap']}];\n"
                f"static const {P}pieces_t {o}def = {{\n"
                f"    {z['nt']}, {z['nk']}, {z['total_k']}, {o}offsets, {o}iv, {o}pz, {o}pl, "
                f"{o}knots,\n"
                f"    {_num(out.lo)}, {_num(out.hi)}, {_AGG[out.aggregation]}, "
                f"{_DEFUZZ[out.defuzzification]}, {int(out.implication == 'prod')},\n"
                f"    {o}ti, {o}ent, {o}wt, {o}lev, {o}pre, {o}pprod, {o}pc, {o}port, {o}seg, "
                f"{o}fac, "
                f"{o}ya, {o}yb, {o}ok, {o}active\n}};\n"
                f"static double {o}eval(const double *f, const double *x)\n{{\n"
                f"    (void)x;\n{gather}"
                f"    return {P}pieces(&{o}def, {o}h);\n}}\n"
            )
            calls.append(f"{o}eval")
            continue
        # per set: the strengths of its rules combined (sum, max or min), or its one rule's
        n_sets = len(out.rules)
        set_start = np.cumsum([0] + [len(r) for r in out.rules]).tolist()
        combine = "sum" if (out.mode == "moments" or out.aggregation == "sum") else out.aggregation
        if combine == "sum":
            step = "acc += " + f"{o}h[q];"
        elif combine == "max":
            step = f"acc = {o}h[q] > acc ? {o}h[q] : acc;"
        else:
            step = f"acc = {o}h[q] < acc ? {o}h[q] : acc;"
        sets_code = (
            f"    for (s = 0; s < {n_sets}; ++s) {{\n"
            f"        long q;\n        double acc = {o}h[{o}set_start[s]];\n"
            f"        for (q = {o}set_start[s] + 1; q < {o}set_start[s + 1]; ++q) {{\n"
            f"            {step}\n        }}\n        {o}H[s] = acc;\n    }}\n"
        )
        parts.append(
            f"static const long {o}set_start[{n_sets + 1}] = {_longs(set_start)};\n"
            f"static double {o}H[{n_sets}];\n"
        )
        if out.mode == "moments":
            parts.append(
                f"static const double {o}area[{n_sets}] = {_array(out.area_arr)};\n"
                f"static const double {o}moment[{n_sets}] = {_array(out.moment_arr)};\n"
                f"static double {o}eval(const double *f, const double *x)\n{{\n    (void)x;\n"
                "    double area = 0.0, moment = 0.0;\n"
                f"{gather}{sets_code}"
                f"    for (s = 0; s < {n_sets}; ++s) {{\n"
                f"        area += {o}H[s] * {o}area[s];\n"
                f"        moment += {o}H[s] * {o}moment[s];\n"
                f"    }}\n    return area > 0.0 ? moment / area : NAN;\n}}\n"
            )
            calls.append(f"{o}eval")
            continue
        r = out.resolution
        prod = out.implication == "prod"
        imp = (
            f"{o}mu[s * {r} + i] * {o}H[s]"
            if prod
            else (f"({o}mu[s * {r} + i] < {o}H[s] ? {o}mu[s * {r} + i] : {o}H[s])")
        )
        agg = out.aggregation
        norms = out.implication not in runtime.IMPLICATIONS or agg not in runtime.AGGREGATIONS
        skip = ""
        if norms:
            # fuzzylite's reading (SampledSet._aggregate_norms): T(h, mu) clipped, then the
            # S fold from 0 in set order (plain probor: a + b - ab, no log1p); a set of
            # strength 0 implies 0 under every t-norm and S(acc, 0) = acc (0 is every
            # s-norm's identity; hamacher_sum to one ulp), so unfired sets are skipped
            extras.add("norm")
            if agg != "min":
                skip = (
                    f"            if ({o}H[s] == 0.0) {{\n                continue;\n"
                    "            }\n"
                )
            m_i = f"{o}mu[s * {r} + i]"
            if out.implication not in runtime.IMPLICATIONS:
                imp = f"{P}clamp01({P}norm({_NORM_CODES[out.implication]}, {o}H[s], {m_i}))"
            init, final = "0.0", "acc"
            acc_step = {
                "sum": "acc = acc + v;",
                "probor": "acc = acc + v - acc * v;",
                "max": "acc = v > acc ? v : acc;",
                "min": "acc = s == 0 ? v : (v < acc ? v : acc);",
            }.get(agg, f"acc = {P}norm({_NORM_CODES[agg]}, acc, v);")
        elif agg == "sum":
            init, acc_step, final = "0.0", "acc += v;", "acc"
        elif agg == "probor":
            init, acc_step, final = "0.0", "acc += log1p(-v);", "-expm1(acc)"
        elif agg == "max":
            init, acc_step, final = "0.0", "acc = s == 0 ? v : (v > acc ? v : acc);", "acc"
        else:
            init, acc_step, final = "0.0", "acc = s == 0 ? v : (v < acc ? v : acc);", "acc"
        parts.append(
            f"static const double {o}u[{r}] = {_array(out.universe)};\n"
            f"static const double {o}mu[{n_sets * r}] = {_array(out.mu)};\n"
            f"static double {o}y[{r}], {o}cum[{r}];\n"
            f"static double {o}eval(const double *f, const double *x)\n{{\n"
            f"    long i;\n    (void)x;\n{gather}{sets_code}"
            f"    for (i = 0; i < {r}; ++i) {{\n        double acc = {init};\n"
            f"        for (s = 0; s < {n_sets}; ++s) {{\n{skip}            double v = {imp};\n"
            f"            {acc_step}\n        }}\n"
            f"        {o}y[i] = {final};\n    }}\n"
            f"    return {P}defuzz_samples({_DEFUZZ[out.defuzzification]}, {o}u, {o}y, {r}, "
            f"{o}cum);\n}}\n"
        )
        calls.append(f"{o}eval")
    modes = {o.mode for o in rc.outputs} | extras
    return "\n".join(parts), calls, depth_max, modes


def _tsukamoto_c(o: str, out: Any, *, P: str, hedged: bool) -> str:
    """A Tsukamoto output in C: sum over the fired entries of w z(w), / sum w (wtaver)."""
    kinds = [_KIND_CODES[kind] for kind, _ in out.tsukamoto]
    flat = [float(v) for _, params in out.tsukamoto for v in params]
    par_start = np.cumsum([0] + [len(p) for _, p in out.tsukamoto]).tolist()
    starts = np.cumsum([0] + [len(r) for r in out.rules]).tolist()
    n_t = len(out.rules)
    weight = (
        _pair_hedged(o, "q", f"f[{o}pairs[q]]", P) if hedged else f"double w = f[{o}pairs[q]];\n"
    )
    result = "weighted" if out.defuzzification.startswith("wtsum") else "weighted / total"
    return (
        f"static const int {o}kind[{n_t}] = {_longs(kinds)};\n"
        f"static const long {o}par_start[{n_t + 1}] = {_longs(par_start)};\n"
        f"static const double {o}par[{len(flat)}] = {_array(np.array(flat))};\n"
        f"static const long {o}term_start[{n_t + 1}] = {_longs(starts)};\n"
        f"static double {o}eval(const double *f, const double *x)\n{{\n"
        f"    long t, q;\n    double total = 0.0, weighted = 0.0;\n    (void)x;\n"
        f"    for (t = 0; t < {n_t}; ++t) {{\n"
        f"        for (q = {o}term_start[t]; q < {o}term_start[t + 1]; ++q) {{\n"
        f"            {weight}"
        f"            total += w;\n"
        f"            if (w > 0.0) {{\n"
        f"                weighted += w * {P}tsukamoto({o}kind[t], {o}par + {o}par_start[t], w, "
        f"{_num(out.lo)}, {_num(out.hi)}, {int(out.fl6)});\n"
        f"            }}\n        }}\n    }}\n"
        f"    return total > 0.0 ? {result} : NAN;\n}}\n"
    )


def _formula_output_c(
    o: str, out: Any, names: dict[str, str], used: set[str], *, P: str, hedged: bool
) -> str:
    """A Sugeno output with formula terms (wtaver/wtsum): ``o_eval(f, x, y, &fired)``, each
    formula's C generated from its tree, reading the inputs ``x`` and the earlier outputs'
    final values ``y``; only the rules that fired count (a formula may be nan elsewhere)."""
    n_t = len(out.rules)
    sizes = [len(r) for r in out.rules]
    starts = np.cumsum([0] + sizes).tolist()
    w_line = (
        _pair_hedged(o, "q", f"f[{o}pairs[q]]", P) if hedged else f"double w = f[{o}pairs[q]];\n"
    )
    cases = []
    for t in range(n_t):
        if t in out.formulas:
            z = _formula_c(out.formulas[t], P, used, names)
        else:  # c_1 x_1 + ... + c_k x_k, left to right, then c_0 (the runtime's order)
            z = "0.0"
            for i, c in enumerate(out.coefficients[t][:-1].tolist()):
                z = f"({z} + {_num(c)} * x[{i}])"
            z = f"({z} + {_num(float(out.coefficients[t][-1]))})"
        cases.append(f"    case {t}:\n        return {z};\n")
    head = f"static double {o}z(long t, const double *x, const double *y)\n{{\n"
    head += "    (void)x;\n    (void)y;\n"
    if n_t > 1:
        head += f"    switch (t) {{\n{''.join(cases[:-1])}    default:\n        break;\n    }}\n"
    else:
        head += "    (void)t;\n"
    zfun = head + cases[-1].split("\n", 1)[1] + "}\n"
    result = "moment / total" if out.defuzzification == "wtaver" else "moment"
    return (
        zfun + f"static const long {o}term_start[{n_t + 1}] = {_longs(starts)};\n"
        f"static double {o}eval(const double *f, const double *x, const double *y, int *fired)\n"
        f"{{\n    long t, q;\n    double total = 0.0, moment = 0.0;\n"
        f"    for (t = 0; t < {n_t}; ++t) {{\n        double z = 0.0;\n        int zdone = 0;\n"
        f"        for (q = {o}term_start[t]; q < {o}term_start[t + 1]; ++q) {{\n"
        f"            {w_line}"
        f"            if (w > 0.0) {{\n"
        f"                if (!zdone) {{\n                    z = {o}z(t, x, y);\n"
        f"                    zdone = 1;\n                }}\n"
        f"                moment += w * z;\n            }}\n"
        f"            total += w;\n        }}\n    }}\n"
        f"    *fired = total > 0.0;\n"
        f"    return total > 0.0 ? {result} : NAN;\n}}\n"
    )


def _weighted_c(o: str, out: Any, *, k_inputs: int, P: str = "") -> str:
    """A Sugeno (wtaver/wtsum) or singleton (COGS, maxima, wtaver/wtsum) output in C."""
    n_t = len(out.rules)
    sizes = [len(r) for r in out.rules]
    starts = np.cumsum([0] + sizes).tolist()
    k1 = k_inputs + 1
    # the pair's strength (P given: with its conclusion hedges)
    w_line = _pair_hedged(o, "q", f"f[{o}pairs[q]]", P) if P else f"double w = f[{o}pairs[q]];\n"
    head = (
        f"static const long {o}term_start[{n_t + 1}] = {_longs(starts)};\n"
        f"static const double {o}coef[{n_t * k1}] = {_array(out.coefficients)};\n"
        f"static double {o}eval(const double *f, const double *x)\n{{\n"
        f"    long t, q, i;\n    double total = 0.0, moment = 0.0;\n"
    )
    zcode = (
        f"        double z = 0.0;\n"
        f"        for (i = 0; i < {k_inputs}; ++i) {{\n"
        f"            z = z + {o}coef[t * {k1} + i] * x[i];\n        }}\n"
        f"        z = z + {o}coef[t * {k1} + {k_inputs}];\n"
    )
    if out.defuzzification in ("wtaver", "wtsum"):
        result = "moment / total" if out.defuzzification == "wtaver" else "moment"
        return (
            head + f"    for (t = 0; t < {n_t}; ++t) {{\n{zcode}"
            f"        for (q = {o}term_start[t]; q < {o}term_start[t + 1]; ++q) {{\n"
            f"            {w_line}"
            f"            total += w;\n            moment += w * z;\n        }}\n    }}\n"
            f"    return total > 0.0 ? {result} : NAN;\n}}\n"
        )
    agg = out.aggregation
    if agg == "max":
        init, step, final = "f[{o}pairs[q0]]", "h = w > h ? w : h;", "h"
    elif agg == "min":
        init, step, final = "f[{o}pairs[q0]]", "h = w < h ? w : h;", "h"
    elif agg == "sum":
        init, step, final = "0.0", "h += w;", "h"
    else:
        init, step, final = "0.0", "h += log1p(-w);", "-expm1(h)"
    init = init.replace("{o}", o)
    first = "q0 + 1" if agg in ("max", "min") else "q0"
    if P and agg in ("max", "min"):  # hedged: every entry through w_line (the same extremum)
        init, first = ("-HUGE_VAL" if agg == "max" else "HUGE_VAL"), "q0"
    body = (
        f"    static double ht[{n_t}], v[{n_t}];\n    double top = 0.0;\n"
        f"    for (t = 0; t < {n_t}; ++t) {{\n{zcode}"
        f"        long q0 = {o}term_start[t];\n        double h = {init};\n"
        f"        for (q = {first}; q < {o}term_start[t + 1]; ++q) {{\n"
        f"            {w_line}            {step}\n        }}\n"
        f"        ht[t] = {final};\n        v[t] = z;\n"
        f"        top = ht[t] > top ? ht[t] : top;\n    }}\n"
    )
    if out.defuzzification == "centroid":
        tail = (
            f"    for (t = 0; t < {n_t}; ++t) {{\n        total += ht[t];\n"
            f"        moment += ht[t] * v[t];\n    }}\n"
            f"    return total > 0.0 ? moment / total : NAN;\n}}\n"
        )
    else:
        pick = {
            "som": "if (count == 0 || v[t] < best) {\n                best = v[t];\n            }",
            "lom": "if (count == 0 || v[t] > best) {\n                best = v[t];\n            }",
            "mom": "best += v[t];",
        }[out.defuzzification]
        result = "best / (double)count" if out.defuzzification == "mom" else "best"
        tail = (
            f"    {{\n        double best = 0.0, thr = top * (1.0 - 1e-12);\n"
            f"        long count = 0;\n        if (!(top > 0.0)) {{\n            return NAN;\n"
            f"        }}\n        for (t = 0; t < {n_t}; ++t) {{\n"
            f"            if (ht[t] < thr) {{\n                continue;\n            }}\n"
            f"            {pick}\n            ++count;\n        }}\n"
            f"        (void)total;\n        (void)moment;\n        return {result};\n    }}\n}}\n"
        )
    return head + body + tail


def _rules_source(ident: str, ctrl: Any, about: str, sha: str) -> str:
    """The whole ``NAME.c`` of a rule-base artifact."""
    from fuzzytune.export import _c_rules

    rc = ctrl._rules
    P = f"{ident}_"
    up = ident.upper()
    body, calls, depth_max, modes = _rules_body(ident, ctrl)
    head, pieces, samples, kernel = (part.replace("@P@", P) for part in _c_rules.sections())
    gl_x, gl_w = np.polynomial.legendre.leggauss(6)
    nx = np.zeros((6, 6))
    nw = np.zeros((6, 6))
    for n in range(1, 7):
        nx[n - 1, :n], nw[n - 1, :n] = np.polynomial.legendre.leggauss(n)
    consts = (
        f"#define {P}MAX_RTOL 1e-12\n#define {P}TIE_XTOL 1e-9\n#define {P}BISECTION_STEPS 1100\n"
        f"#define {P}PI 3.141592653589793\n"
    )
    runtime_parts = [head]
    for extra in ("hedge", "norm", "tsukamoto"):  # version 3, only where used
        if extra in modes:
            runtime_parts.append(_c_rules.EXTRAS[extra].replace("@P@", P))
    if "pieces" in modes:
        runtime_parts.append(pieces)
    if "sampled" in modes:
        runtime_parts.append(samples)
    if "pieces" in modes:
        rows_x = ",\n    ".join("{" + ", ".join(_num(v) for v in row) + "}" for row in nx)
        rows_w = ",\n    ".join("{" + ", ".join(_num(v) for v in row) + "}" for row in nw)
        runtime_parts.insert(
            0,
            f"static const double {P}GL_X[6] = {_array(gl_x)};\n"
            f"static const double {P}GL_W[6] = {_array(gl_w)};\n"
            f"static const double {P}GL_NX[6][6] = {{\n    {rows_x}\n}};\n"
            f"static const double {P}GL_NW[6][6] = {{\n    {rows_w}\n}};\n",
        )
        runtime_parts.append(kernel)
    k, m = ctrl.n_inputs, ctrl.n_outputs
    lo = [ctrl.input_ranges[n][0] for n in ctrl.input_names]
    hi = [ctrl.input_ranges[n][1] for n in ctrl.input_names]
    defaults = [o.default for o in rc.outputs]
    error_policy = ctrl.out_of_range == "error"
    out_lines = []
    stateful = ctrl.stateful
    any_formula = any(o.formulas for o in rc.outputs)
    for j, call in enumerate(calls):
        d = defaults[j]
        empty = (  # no rule fired (and nothing held): the default, or refused
            [f"y[{j}] = {_num(d)};", f"status |= {up}_DEFAULTED;"]
            if d is not None
            else [f"return {up}_REFUSED_EMPTY;"]
        )
        if rc.outputs[j].hold:  # lock-previous: the previous value first (NaN: none yet)
            empty = [
                f"if (s->previous[{j}] == s->previous[{j}]) {{",
                f"    y[{j}] = s->previous[{j}];",
                "} else {",
                *(f"    {line}" for line in empty),
                "}",
            ]
        if "@FIRING@" in call:  # a formula output says itself whether a rule fired
            first = f"    y[{j}] = {call.replace('@FIRING@', P + 'firing')};\n    if (!fired) {{\n"
        else:
            first = f"    y[{j}] = {call}({P}firing, x);\n    if (y[{j}] != y[{j}]) {{\n"
        then = "".join(f"        {line}\n" for line in empty)
        out_lines.append(f"{first}{then}    }}\n")
    if stateful:  # the last finite value of each output (fuzzylite's lock-previous)
        out_lines.append(
            f"    for (j = 0; j < {m}; ++j) {{\n        if (isfinite(y[j])) {{\n"
            "            s->previous[j] = y[j];\n        }\n    }\n"
        )
    range_action = (
        f"            return {up}_REFUSED_RANGE;\n"
        if error_policy
        else f"            x[a] = x[a] < {P}lo[a] ? {P}lo[a] : {P}hi[a];\n"
        f"            status |= {up}_CLIPPED;\n"
    )
    n_col = len(rc.columns)
    formula_line = (
        f"        if ({P}term_kind[c] == 18) {{\n"
        f"            {P}mu[c] = {P}clamp01({P}formula(c, x[{P}term_input[c]]));\n"
        f"        }} else {{\n"
        if "formula" in modes
        else ""
    )
    formula_end = "        }\n" if "formula" in modes else ""
    col_hedges = (
        f"        for (i = {P}col_hedge_start[c]; i < {P}col_hedge_start[c + 1]; ++i) {{\n"
        f"            {P}mu[c] = {P}hedge({P}col_hedge_code[i], {P}col_hedge_p[i], {P}mu[c]);\n"
        "        }\n"
        if "colhedge" in modes
        else ""
    )
    and_name, or_name = rc.raw["and"], rc.raw["or"]
    if rc.and_norm is not None:
        and_c = f"{P}norm({_NORM_CODES[and_name]}, v, w)"
    else:
        and_c = "v * w" if rc.and_prod else "v < w ? v : w"
    if rc.or_norm is not None:
        or_c = f"{P}norm({_NORM_CODES[or_name]}, v, w)"
    else:
        or_c = "v + w - v * w" if rc.or_probor else "v > w ? v : w"
    degrees_code, rule_loop = _degrees_c(ident, rc)
    signature = (
        f"int {ident}_eval_state({ident}_state *s, const double *inputs, double *outputs)"
        if stateful
        else f"int {ident}_eval(const double *inputs, double *outputs)"
    )
    fired_decl = "\n    int fired = 0;" if any_formula else ""
    evaluate = f"""
static const double {P}lo[{k}] = {_array(np.array(lo))};
static const double {P}hi[{k}] = {_array(np.array(hi))};

{signature}
{{
    double x[{k}], y[{m}], stack[{depth_max}] = {{0.0}}; /* gcc -O1/-O2 -Werror: initialised */
    int status = {up}_OK;{fired_decl}
    long a, c, r, i, j{", ri" if rc.degrees else ""};
    for (a = 0; a < {k}; ++a) {{
        if (inputs[a] != inputs[a]) {{
            return {up}_REFUSED_NAN;
        }}
    }}
    for (a = 0; a < {k}; ++a) {{
        x[a] = inputs[a];
        if (x[a] < {P}lo[a] || x[a] > {P}hi[a]) {{
{range_action}        }}
    }}
    for (c = 0; c < {n_col}; ++c) {{
{formula_line}        {P}mu[c] = {P}mf({P}term_kind[c], {P}term_par + {P}term_par_start[c],
                         {P}term_par_start[c + 1] - {P}term_par_start[c], x[{P}term_input[c]]);
{formula_end}{col_hedges}    }}
{rule_loop}
        for (i = {P}rule_start[r]; i < {P}rule_start[r + 1]; ++i) {{
            long n = {P}arg[i];
            switch ({P}op[i]) {{
            case 0:
                stack[top++] = {P}mu[n];
                break;
            case 1:
                stack[top - 1] = 1.0 - stack[top - 1];
                break;
            default: {{
                double v = stack[top - n];
                int is_and = {P}op[i] == 2;
                for (j = top - n + 1; j < top; ++j) {{
                    double w = stack[j];
                    if (is_and) {{
                        v = {and_c};
                    }} else {{
                        v = {or_c};
                    }}
                }}
                top -= n - 1;
                stack[top - 1] = v;
                break;
            }}
            }}
        }}
        {P}firing[r] = stack[0] * {P}weight[r];
    }}
{"".join(out_lines)}    for (j = 0; j < {m}; ++j) {{
        outputs[j] = y[j];
    }}
    return status;
}}
"""
    parts = [
        about,
        f'#include "{ident}.h"\n'
        "#include <math.h> /* exp, log1p, expm1, pow, sqrt, isfinite: link with -lm */\n",
        f'const char {ident}_SHA256[] = "{sha}";\n',
        consts,
        *runtime_parts,
        body,
        degrees_code,
        evaluate,
    ]
    if stateful:
        parts.append(_state_functions(ident, up, m))
    return "\n".join(parts)


def _state_functions(ident: str, up: str, m: int) -> str:
    """``NAME_state_init``, the stateless ``NAME_eval`` (one point from no previous value:
    a fresh state) and, for one output, ``NAME_step_state``."""
    step = (
        f"""
double {ident}_step_state({ident}_state *s, const double *inputs)
{{
    double out[1];
    int status = {ident}_eval_state(s, inputs, out);
    if (status & ({up}_REFUSED_NAN | {up}_REFUSED_RANGE | {up}_REFUSED_EMPTY)) {{
        return NAN;
    }}
    return out[0];
}}
"""
        if m == 1
        else ""
    )
    return f"""
void {ident}_state_init({ident}_state *s)
{{
    long j;
    for (j = 0; j < {m}; ++j) {{
        s->previous[j] = NAN;
    }}
}}

int {ident}_eval(const double *inputs, double *outputs)
{{
    {ident}_state s;
    {ident}_state_init(&s);
    return {ident}_eval_state(&s, inputs, outputs);
}}
{step}"""


def _degrees_c(ident: str, rc: Any) -> tuple[str, str]:
    """A chained rule base's stages in C: the rules in stage order and ``NAME_degrees``, which
    fills the degree columns of ``NAME_mu`` (``content.degrees``) before each stage's first
    rule; and the head of ``NAME_eval``'s rule loop. Plain rule bases: no code, rule order."""
    P = f"{ident}_"
    n_rules = len(rc.programs)
    if not rc.degrees:
        return "", f"    for (r = 0; r < {n_rules}; ++r) {{\n        long top = 0;"
    order = rc.order  # the rules in stage order (frozen._RuleContent)
    # per degree: the position in `order` where its stage starts, its rules, its merge
    pos_of = {id(d): pos for pos, ds in rc.fill_at.items() for d in ds}
    at = [pos_of[id(d)] for d in rc.degrees]
    feeding = [q for d in rc.degrees for q in d.rules]
    starts = np.cumsum([0] + [len(d.rules) for d in rc.degrees]).tolist()
    n_deg = len(rc.degrees)
    code = (
        f"static const long {P}order[{n_rules}] = {_longs(order)};\n"
        f"static const long {P}deg_at[{n_deg}] = {_longs(at)};\n"
        f"static const long {P}deg_column[{n_deg}] = {_longs([d.column for d in rc.degrees])};\n"
        f"static const unsigned char {P}deg_probor[{n_deg}] = "
        f"{_longs([int(d.probor) for d in rc.degrees])};\n"
        f"static const long {P}deg_start[{n_deg + 1}] = {_longs(starts)};\n"
        f"static const long {P}deg_rules[{max(len(feeding), 1)}] = {_longs(feeding)};\n"
        "\n/* the degrees read by the stage that starts at position pos of the rule order: each "
        "the max or\n   probor of the firing strengths of its rules (all of earlier stages) */\n"
        f"static void {P}degrees(long pos)\n{{\n    long d, q;\n"
        f"    for (d = 0; d < {n_deg}; ++d) {{\n        double v = 0.0;\n"
        f"        if ({P}deg_at[d] != pos) {{\n            continue;\n        }}\n"
        f"        for (q = {P}deg_start[d]; q < {P}deg_start[d + 1]; ++q) {{\n"
        f"            double f = {P}firing[{P}deg_rules[q]];\n"
        f"            v = {P}deg_probor[d] ? v + f - v * f : (f > v ? f : v);\n        }}\n"
        f"        {P}mu[{P}deg_column[d]] = v;\n    }}\n}}\n"
    )
    loop = (
        f"    for (ri = 0; ri < {n_rules}; ++ri) {{\n        long top = 0;\n"
        f"        r = {P}order[ri];\n        {P}degrees(ri);"
    )
    return code, loop


def export_c(
    artifact: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    name: str | None = None,
    force: bool = False,
) -> tuple[Path, Path]:
    """Write ``NAME.h`` and ``NAME.c`` for ``artifact`` into ``out_dir`` (created).

    An existing ``NAME.h``/``NAME.c`` is replaced only with ``force``; the artifact itself is
    never replaced. Both files are written atomically (unique temporary file, then rename).
    """
    code = generate_c(artifact, name=name)
    out = Path(out_dir)
    header = out / f"{code.name}.h"
    source = out / f"{code.name}.c"
    for target in (header, source):
        _files.check_output(
            target, inputs=[artifact], force=force, what="C output", error=ExportError
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
        _files.atomic_write(header, code.header, error=ExportError)
        _files.atomic_write(source, code.source, error=ExportError)
    except OSError as err:
        raise ExportError(f"{out}: cannot write the C files: {err.strerror or err}") from None
    return header, source
