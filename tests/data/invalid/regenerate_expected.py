"""Rewrite expected.toml from the current messages (review the diff before keeping it).

Run from the repository root: ``.venv/bin/python tests/data/invalid/regenerate_expected.py``.
"""

from __future__ import annotations

from pathlib import Path

import tomlkit

from fuzzytune.formats.toml import check_file

HERE = Path("tests/data/invalid")


def main() -> None:
    doc = tomlkit.document()
    doc.add(tomlkit.comment("Expected messages of every broken rule file in this folder, without"))
    doc.add(tomlkit.comment("the leading file name: str(issue) == '<path>' + entry. 'errors' and"))
    doc.add(tomlkit.comment("'warnings' are complete lists. Regenerate: regenerate_expected.py."))
    doc.add(tomlkit.nl())
    for path in sorted(HERE.glob("*.toml")):
        if path.name == "expected.toml":
            continue
        _, issues = check_file(path)
        entry = tomlkit.table()
        entry.add(tomlkit.comment(path.read_text().splitlines()[0].lstrip("# ")))
        for key, keep in (("errors", True), ("warnings", False)):
            arr = tomlkit.array()
            arr.extend(str(i)[len(str(path)) :] for i in issues if (i.severity == "error") == keep)
            arr.multiline(len(arr) > 0)
            entry[key] = arr
        doc[path.stem] = entry
    (HERE / "expected.toml").write_text(doc.as_string())


if __name__ == "__main__":
    main()
