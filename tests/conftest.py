"""pytest configuration shared by the suite: the header says where the run ran.

``FUZZYTUNE_TEST_CV_OPTIMIZED=0`` runs the whole suite with OpenCV's optimised (SIMD) code
paths switched off (``cv2.setUseOptimized(False)``), as a CPU without them would run it.
"""

from __future__ import annotations

import os

from _machine import describe


def pytest_configure(config) -> None:
    if os.environ.get("FUZZYTUNE_TEST_CV_OPTIMIZED", "1") == "0":
        import cv2

        cv2.setUseOptimized(False)


def pytest_report_header(config) -> list[str]:
    return describe()
