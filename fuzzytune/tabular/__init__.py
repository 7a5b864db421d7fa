"""Tabular logs (CSV, Parquet) as data for any rule file: the data description and its table.

``load_description`` reads a ``*.data.toml`` (:mod:`fuzzytune.tabular.description`),
``load_log`` the tables it names (:mod:`fuzzytune.tabular.table`). docs/data.md.
"""

from fuzzytune.tabular.description import DataDescription, load_description
from fuzzytune.tabular.table import LogData, load_log

__all__ = ["DataDescription", "LogData", "load_description", "load_log"]
