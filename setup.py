"""Build hook: copy the example files into the package (``fuzzytune/_examples``).

Everything else is declared in ``pyproject.toml``. The rule files, head files and the small
dataset live at the top of the checkout (``rulebases/``, ``heads/``,
``datasets/vergence-small/``), where the README and the tests use them; a wheel carries a
copy under ``fuzzytune/_examples/`` so that ``fuzzytune demo``, ``fuzzytune recordings list``
and ``fuzzytune examples DIR`` work outside a checkout (``fuzzytune/resources.py`` finds
either).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
# folder in the checkout -> folder under fuzzytune/_examples/, and the files taken
EXAMPLES = {
    "rulebases": ("rulebases", ("*.toml",)),
    "heads": ("heads", ("*.toml",)),
    "datasets/vergence-small": ("datasets/vergence-small", ("**/*",)),
    "datasets/sources/oak-d": ("datasets/sources/oak-d", ("*",)),
    "datasets/auto-mpg": ("datasets/auto-mpg", ("*.csv", "*.toml", "*.md")),
}


class BuildPyWithExamples(build_py):
    """``build_py`` that also copies the example files into the built package."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:  # an editable install reads them from the checkout
            return
        target = Path(self.build_lib) / "fuzzytune" / "_examples"
        for src_rel, (dst_rel, patterns) in EXAMPLES.items():
            src = ROOT / src_rel
            if not src.is_dir():
                raise SystemExit(f"setup.py: {src} is missing (a source checkout or sdist?)")
            for pattern in patterns:
                for path in sorted(src.glob(pattern)):
                    if path.is_file() and "__pycache__" not in path.parts:
                        dst = target / dst_rel / path.relative_to(src)
                        dst.parent.mkdir(parents=True, exist_ok=True)
                        shutil.copy2(path, dst)


setup(cmdclass={"build_py": BuildPyWithExamples})
