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

import numpy as np

from fuzzytune import __version__, _files
from fuzzytune import frozen as runtime
from fuzzytune.errors import ExportError

__all__ = ["CSources", "generate_c", "export_c", "c_identifier", "C_KEYWORDS"]

C_KEYWORDS = frozenset(
    "auto break case char const continue default do double else enum extern float for goto "
    "if inline int long register restrict return short signed sizeof static struct switch "
    "typedef union unsigned void volatile while _Bool _Complex _Imaginary".split()
)
_PER_LINE = 4


@dataclass(frozen=True)
class CSources:
    """Generated code: ``header`` (``NAME.h``) and ``source`` (``NAME.c``) texts."""

    name: str
    header: str
    source: str


def c_identifier(name: str) -> str:
    """A C identifier from ``name``: non-alphanumerics become ``_``, lower case; a leading
    digit or a C keyword gets a ``fz_`` prefix."""
    ident = re.sub(r"[^A-Za-z0-9_]", "_", name).strip("_").lower() or "controller"
    if ident[0].isdigit() or ident in C_KEYWORDS:
        ident = "fz_" + ident
    return ident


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
    ctrl = runtime.load(path)  # format, version, hash, golden vectors
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:  # pragma: no cover - load() read it just now
        raise ExportError(f"{path}: cannot read: {err}") from None
    content = doc["content"]
    ident = c_identifier(content["name"]) if name is None else name
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", ident) or ident in C_KEYWORDS:
        raise ExportError(f"{path}: --name {ident!r} is not a C identifier")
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
        f" * table: {' x '.join(str(len(kn)) for kn in knots)} knots, multilinear "
        f"interpolation (docs/frozen.md)\n"
        f" * out of range inputs: {policy}; NaN inputs: refused\n"
        f"{describe}\n{describe_out}\n */\n"
    )
    for group in (in_names, out_names):
        macros = [c_identifier(n).upper() for n in group]
        if len(set(macros)) != len(macros):
            raise ExportError(f"{path}: variable names {group} collide as C macro names")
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
        f"\n/* inputs[{up}_N_INPUTS] -> outputs[{up}_N_OUTPUTS]; returns a status above. */\n"
        f"int {ident}_eval(const double *inputs, double *outputs);\n"
        f"{step_decl}"
        f"extern const char {ident}_SHA256[];\n"
        f"\n#endif /* {up}_H */\n"
    )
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
        parts.append(
            f"""
double {ident}_step(const double *inputs)
{{
    double out[1];
    int status = {ident}_eval(inputs, out);
    if (status & ({up}_REFUSED_NAN | {up}_REFUSED_RANGE)) {{
        return NAN;
    }}
    return out[0];
}}
"""
        )
    return CSources(ident, header, "\n".join(parts))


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
