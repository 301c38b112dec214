"""Pose-path input: header-driven CSV files and YAML path specs, read into a `PosePath`.

A subpackage, one module per input format, so that a newcomer finds how a path is read by its
format: `posepath` (the `PosePath` every reader returns, the limits both readers apply,
`pose_rows`), `load` (`load_path`: the reader by suffix), `csvfile` (CSV tables), with the
header (`csvheader`), the data lines and their checks (`csvrows`), ``p[...]`` pose literals
(`poseliteral`) and ``# urik ...`` directives (`directives`) beside it, and `yamlpath` (YAML
specs, sampled segment by segment by `urik_cli.trajgen`).
"""

from .csvfile import parse_csv_text, pose_of_cells, read_csv_path
from .csvheader import ORIENTATION_COLUMNS, CsvHeader, parse_header
from .csvrows import check_times, parse_cells
from .load import load_path
from .poseliteral import parse_pose_literal
from .posepath import (
    BASE_TINY,
    FAR_LIMIT,
    MAX_ROTVEC,
    ORTHO_FIX,
    ORTHO_REFUSE,
    PosePath,
    check_base_units,
    check_pose_option,
    check_recorded_pose,
    pose_rows,
    reach_bound,
)
from .yamlpath import read_yaml_path

__all__ = [
    "PosePath",
    "load_path",
    "read_csv_path",
    "read_yaml_path",
    "parse_csv_text",
    "parse_header",
    "parse_pose_literal",
    "parse_cells",
    "check_times",
    "pose_of_cells",
    "CsvHeader",
    "pose_rows",
    "check_pose_option",
    "check_base_units",
    "reach_bound",
    "check_recorded_pose",
    "ORIENTATION_COLUMNS",
    "FAR_LIMIT",
    "BASE_TINY",
    "MAX_ROTVEC",
    "ORTHO_REFUSE",
    "ORTHO_FIX",
]
