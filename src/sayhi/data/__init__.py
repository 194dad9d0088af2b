"""Datasets of labelled interactions: format, I/O, splits and statistics."""

from sayhi.data._format import (
    FORMAT_VERSION,
    GENDERS,
    MANIFEST_COLUMNS,
    MIN_FRAMES,
    OPENERS,
    DatasetInfo,
    check_table,
)
from sayhi.data._interaction import Interaction
from sayhi.data._source import interaction_id_from_name, parse_source, source_of
from sayhi.data._splits import assign_splits
from sayhi.data._stats import PAPER_TABLE_I, ClassDistribution, class_distribution
from sayhi.data.io import Dataset, DatasetWriter, open_dataset, read_table, write_dataset

__all__ = [
    "FORMAT_VERSION", "GENDERS", "MANIFEST_COLUMNS", "MIN_FRAMES", "OPENERS",
    "PAPER_TABLE_I", "ClassDistribution", "Dataset", "DatasetInfo", "DatasetWriter",
    "Interaction", "assign_splits", "check_table", "class_distribution",
    "interaction_id_from_name", "open_dataset", "parse_source", "read_table", "source_of",
    "write_dataset",
]  # fmt: skip
