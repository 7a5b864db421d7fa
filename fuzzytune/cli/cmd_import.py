"""``fuzzytune import``: a MATLAB ``.fis``, fuzzylite ``.fll`` or IEC 61131-7 ``.fcl`` file
-> a fuzzytune rule file (TOML).

::

    fuzzytune import FILE.{fis,fll,fcl} --out RULEFILE.toml [--format fis|fll|fcl] [--force]
                     [--block NAME]

The rule file written is validated, evaluates like the source (``docs/interchange.md``) and
starts with comments saying where it came from and every mapping that was applied. What
cannot be mapped is refused with one line ``file:line: construct`` (exit code 2). An .fcl
file holding several FUNCTION_BLOCKs (several systems) is read one block at a time, named by
``--block``; without it such a file is refused with the blocks' names.
"""

from __future__ import annotations

import argparse
from pathlib import Path

FORMATS = ("fis", "fll", "fcl")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import",
        help="convert a MATLAB .fis, fuzzylite .fll or IEC 61131-7 .fcl file into a rule file",
        description=(
            "Read a Mamdani system from a MATLAB Fuzzy Logic Toolbox .fis, a fuzzylite .fll or "
            "an IEC 61131-7 .fcl file and write it as a fuzzytune rule file (TOML). Anything "
            "that has no exact fuzzytune meaning is refused with one line naming the file, "
            "the line and the construct."
        ),
    )
    p.add_argument("file", metavar="FILE", help="the .fis, .fll or .fcl file to import")
    p.add_argument("--out", metavar="RULEFILE", required=True, help="rule file to write (TOML)")
    p.add_argument("--format", choices=FORMATS, help="format of FILE (default: from its extension)")
    p.add_argument(
        "--force", action="store_true", help="replace an existing RULEFILE (never FILE itself)"
    )
    p.add_argument(
        "--block",
        metavar="NAME",
        help="the FUNCTION_BLOCK to import from an .fcl file that holds several (required then)",
    )
    p.set_defaults(func=run, _parser=p)


def run(args: argparse.Namespace) -> int:
    from fuzzytune import _files

    fmt = args.format or Path(args.file).suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        args._parser.error(
            f"cannot tell the format of {args.file!r} from its extension; give --format "
            f"{'|'.join(FORMATS)}"
        )
    if args.block is not None and fmt != "fcl":
        args._parser.error(f"--block names an FCL FUNCTION_BLOCK; {args.file!r} is read as {fmt}")
    # Before anything is read or converted: never onto FILE (also through a symlink or a hard
    # link), an existing RULEFILE only with --force.
    _files.check_output(args.out, inputs=[args.file], force=args.force, what="--out")
    # A FIFO, device or folder is refused without blocking, an oversized file without reading.
    from fuzzytune.formats.toml import MAX_RULEFILE_BYTES

    _files.check_file(args.file, what=f"{fmt} file", max_bytes=MAX_RULEFILE_BYTES)
    if fmt == "fis":
        from fuzzytune.formats.fis import fis_to_toml

        text = fis_to_toml(args.file)
    elif fmt == "fll":
        from fuzzytune.formats.fll import fll_to_toml

        text = fll_to_toml(args.file)
    else:
        from fuzzytune.formats.fcl import fcl_to_toml

        text = fcl_to_toml(args.file, block=args.block)
    from fuzzytune.formats.toml import loads_rulebase

    rb = loads_rulebase(text, source=args.out)  # checked before it is written
    # unique temporary file beside RULEFILE (O_EXCL), fsync, rename; mode 0o666 & ~umask;
    # a full disk is one line naming RULEFILE, which keeps its old content or stays absent
    _files.atomic_write(args.out, text, what="--out")
    print(
        f"wrote {args.out}: {rb.name}, inputs {', '.join(rb.input_names)}; outputs "
        f"{', '.join(rb.output_names)}; {len(rb.rules)} rules (from {fmt} {args.file})"
    )
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        if line.startswith(("# dialect:", "# note:", "#   ")):  # the tool whose defaults apply
            print(f"  {line[2:]}")
    return 0
