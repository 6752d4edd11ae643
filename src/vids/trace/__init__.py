"""Traces: one drive, one table (docs/design.md, "Trace")."""

from vids.trace.io import atomic_path, atomic_write, read_table, read_trace, require_file, write_table, write_trace
from vids.trace.schema import (
    ABSENT_OK, COMMANDS, EXTRA_CHANNELS, MEASUREMENTS, REQUIRED, SCHEMA, channels_of, complete_channels,
    sample_interval, validate_trace,
)

__all__ = [
    "ABSENT_OK", "COMMANDS", "EXTRA_CHANNELS", "MEASUREMENTS", "REQUIRED", "SCHEMA", "channels_of",
    "complete_channels", "atomic_path", "atomic_write",
    "read_table", "read_trace", "require_file", "sample_interval", "validate_trace", "write_table", "write_trace",
]
