"""pytest configuration shared by the suite: the header says where the run ran."""

from __future__ import annotations

from _machine import describe


def pytest_report_header(config) -> list[str]:
    return describe()
