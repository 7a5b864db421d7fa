"""Where a test run ran: CPU model, cores, numpy's and OpenCV's versions and SIMD paths.

``make test`` prints this first (``python tests/_machine.py``) and pytest puts it in its header
(``tests/conftest.py``), so a red run on another machine says where it ran. Never fails: a
missing library or file is reported as such.
"""

from __future__ import annotations

import os
import platform
import re
import sys


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else ``platform.processor()``)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.lower().startswith(("model name", "hardware", "cpu model")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def opencv_build() -> str:
    """OpenCV's version, its SIMD baseline and dispatched paths, and whether they are on."""
    try:
        import cv2
    except ImportError:
        return "OpenCV not installed"
    info = cv2.getBuildInformation()
    found = {}
    for key in ("Baseline", "Dispatched code generation"):
        m = re.search(rf"^\s*{key}:\s*(.*)$", info, re.MULTILINE)
        found[key] = m.group(1).strip() if m else "?"
    return (
        f"OpenCV {cv2.__version__}: baseline {found['Baseline']}; dispatched "
        f"{found['Dispatched code generation']}; optimised={cv2.useOptimized()}, "
        f"threads={cv2.getNumThreads()}"
    )


def numpy_build() -> str:
    """numpy's version and the SIMD extensions its dispatcher found on this CPU."""
    try:
        import numpy as np
    except ImportError:
        return "numpy not installed"
    try:
        from numpy._core._multiarray_umath import __cpu_features__ as feats
    except ImportError:  # numpy < 2
        from numpy.core._multiarray_umath import __cpu_features__ as feats
    on = [k for k, v in feats.items() if v and k.startswith(("AVX", "SSE", "NEON", "ASIMD"))]
    return f"numpy {np.__version__}: CPU features {' '.join(on) or 'none'}"


def describe() -> list[str]:
    """One line each: machine, numpy, OpenCV."""
    return [
        f"machine: {cpu_model()}, {os.cpu_count()} cores, {platform.system()} "
        f"{platform.machine()}, Python {sys.version.split()[0]}",
        numpy_build(),
        opencv_build(),
    ]


if __name__ == "__main__":
    for line in describe():
        print(f"==> {line}")
