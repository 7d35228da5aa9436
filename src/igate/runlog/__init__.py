"""igate.runlog: the run-record format (see schema.py for the layout and time definitions)."""

from igate.runlog.reader import Run, load_run, read_table
from igate.runlog.schema import SCHEMA_VERSION, TABLES, TIME_DEFINITIONS
from igate.runlog.writer import RunLogError, RunWriter, TableWriter

__all__ = [
    "Run", "RunLogError", "RunWriter", "SCHEMA_VERSION", "TABLES", "TIME_DEFINITIONS",
    "TableWriter", "load_run", "read_table",
]
