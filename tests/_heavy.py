"""The libraries the command line imports only when a command that needs them runs (shared by
tests/test_architecture.py and tests/test_cli_startup.py)."""

from __future__ import annotations

#: Libraries that cost tenths of a second to import (or pull in compiled code, threads, a
#: GUI backend): imported only by the commands that need them, when they run.
HEAVY: tuple[str, ...] = (
    "pandas",
    "pyarrow",
    "scipy",
    "cv2",
    "matplotlib",
    "numba",
    "llvmlite",
    "dask",
    "distributed",
    "can",
    "canopen",
    "tqdm",
    "skimage",
    "PIL",
    "skfuzzy",
)
#: tomlkit (the rule-file WRITER's library) is not needed to read a rule file: validate and
#: eval must not import it either (fuzzytune/formats/toml.py imports it in its writers).
READ_ONLY: tuple[str, ...] = ("tomlkit",)
