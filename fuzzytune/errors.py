"""Every exception fuzzytune raises, in one tree.

::

    FuzzytuneError
     ├─ SpecError(ValueError)        a rule file or rule base is wrong; .issues, .path, .source
     │   └─ TomlSyntaxError          the TOML itself does not parse (line and column)
     ├─ EngineError                  evaluation refused (NaN input, out of range under "error", ...)
     ├─ DatasetError(ValueError)     a recording is malformed (file, row, what was expected)
     ├─ ExportError                  a frozen artifact is tampered with, or of an unknown version
     │   └─ TableSizeError           the lookup table would exceed its size limit; .reachable_bound
     ├─ TuneError                    a tuning spec or run cannot proceed
 ├─ VisionError(ValueError)      an image measurement got bad input (shape, NaN, window off image)
 ├─ SimError(ValueError)         the virtual head got a bad scene, option or geometry
 ├─ PlantError(ValueError)       a plant (closed-loop model) cannot be built, reset or stepped
     └─ HeadError                    the robot head (CAN, drives, cameras)
         ├─ HeadInitError            bring-up failed (NMT, power state machine, PDO mapping)
         ├─ HeadFaultError           a drive reported a fault (EMCY); .code, .text
         ├─ HeadTimeoutError         a deadline passed (also a TimeoutError)
         └─ SafetyStop               the safety guard stopped the head; .reason

Every message is one line that names the file, the place (key path, row, line) and what
was expected; the CLI prints ``str(err)`` and exits with code 2.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "FuzzytuneError",
    "Issue",
    "SpecError",
    "TomlSyntaxError",
    "EngineError",
    "DatasetError",
    "ExportError",
    "TableSizeError",
    "TuneError",
    "VisionError",
    "SimError",
    "PlantError",
    "HeadError",
    "HeadInitError",
    "HeadFaultError",
    "HeadTimeoutError",
    "SafetyStop",
]


class FuzzytuneError(Exception):
    """Base class of every error raised by fuzzytune."""


@dataclass(frozen=True)
class Issue:
    """One problem found in a rule file.

    Attributes
    ----------
    path : str
        TOML key path, e.g. ``inputs.zncc.terms.low``; empty for file-level issues.
    message : str
        What is wrong, what was expected and what was found.
    source : str
        File name, or ``""`` for a rule base built in memory.
    line : int or None
        1-based line number in the file when it can be found.
    severity : str
        ``"error"`` or ``"warning"``.
    """

    path: str
    message: str
    source: str = ""
    line: int | None = None
    severity: str = "error"

    def __str__(self) -> str:
        where = self.source or "<rulebase>"
        if self.line is not None:
            where = f"{where}:{self.line}"
        prefix = "warning: " if self.severity == "warning" else ""
        path = f"{self.path}: " if self.path else ""
        return f"{where}: {prefix}{path}{self.message}"


class SpecError(FuzzytuneError, ValueError):
    """A rule base or rule file is invalid.

    ``issues`` holds every problem found (errors and warnings); ``str(err)`` is one line per
    error.
    """

    def __init__(self, issues: list[Issue] | str, *, path: str = "", source: str = "") -> None:
        if isinstance(issues, str):
            issues = [Issue(path=path, message=issues, source=source)]
        self.issues = list(issues)
        first = self.issues[0] if self.issues else Issue(path=path, message="", source=source)
        self.path = first.path
        self.source = first.source
        errors = [i for i in self.issues if i.severity == "error"] or self.issues
        super().__init__("\n".join(str(i) for i in errors))


class TomlSyntaxError(SpecError):
    """The TOML text does not parse; the message carries line and column."""


class EngineError(FuzzytuneError, ValueError):
    """The engine refuses to evaluate (bad input under the declared policy)."""


class DatasetError(FuzzytuneError, ValueError):
    """A recording or dataset is malformed."""


class ExportError(FuzzytuneError):
    """A frozen controller artifact cannot be written or loaded."""


class TableSizeError(ExportError):
    """A lookup table cannot reach its error bound within its size limit.

    ``reachable_bound`` is the smallest bound the last table that fitted would be accepted
    with (output units; ``nan`` when nothing fitted), ``table_shape`` that table's knots per
    axis, ``error`` its measured maximum error.
    """

    def __init__(
        self,
        message: str,
        *,
        reachable_bound: float = float("nan"),
        table_shape: tuple[int, ...] = (),
        error: float = float("nan"),
    ) -> None:
        super().__init__(message)
        self.reachable_bound = reachable_bound
        self.table_shape = table_shape
        self.error = error


class TuneError(FuzzytuneError, ValueError):
    """A tuning specification or run is invalid."""


class VisionError(FuzzytuneError, ValueError):
    """An image measurement (ZNCC, depth, disparity) got input it cannot use."""


class SimError(FuzzytuneError, ValueError):
    """The virtual head cannot be built or rendered as asked (scene, option, geometry)."""


class PlantError(FuzzytuneError, ValueError):
    """A plant (closed-loop model) that cannot be built, reset or stepped as asked."""


class HeadError(FuzzytuneError):
    """Base class of robot-head errors."""


class HeadInitError(HeadError):
    """The head could not be brought up."""


class HeadFaultError(HeadError):
    """A drive reported a fault; ``code`` is the CiA 301/402 error code, ``text`` its meaning."""

    def __init__(self, message: str, *, code: int = 0, text: str = "") -> None:
        super().__init__(message)
        self.code = code
        self.text = text


class HeadTimeoutError(HeadError, TimeoutError):
    """A deadline passed while talking to the head."""


class SafetyStop(HeadError):
    """The safety guard stopped the head; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason
