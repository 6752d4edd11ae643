"""Real vehicles: CAN logs and live CAN buses decoded into traces.

* :func:`ingest` reads a log (candump, ASC, BLF, TRC, MF4 ...) through a DBC and a
  signal mapping into a trace on a uniform grid (zero-order hold, no look-ahead).
* :data:`CARS` names built-in cars (an opendbc database plus a checked mapping);
  :func:`load_mapping` reads your own TOML mapping.
* :mod:`vids.can.live` decodes a live python-can bus with the same streaming
  kernel, so live samples equal the offline ingest of the same frames.

Examples
--------
>>> sorted(CARS)[0]
'lexus-ct-hybrid-2017'
>>> CARS["toyota-rav4-2017"].mapping.source("speed").message
'WHEEL_SPEEDS'
"""

from vids.can.cars import CARS, CarSpec, find_car
from vids.can.dbc import CHECKSUMS, load_dbc, resolve_includes
from vids.can.decode import FrameDecoder, compile_plan, decode_frame
from vids.can.ingest import IngestReport, IngestResult, ingest, ingest_frames, resolve_setup
from vids.can.live import LiveDecoder, monitor_bus, run_bus
from vids.can.logs import read_frames
from vids.can.mapping import ColumnSource, Mapping, format_mapping, load_mapping, parse_mapping
from vids.can.resample import GridSample, HoldParams, ZeroOrderHold, hold_flush, hold_step

__all__ = [
    "CARS", "CHECKSUMS", "CarSpec", "ColumnSource", "FrameDecoder", "GridSample", "HoldParams",
    "IngestReport", "IngestResult", "LiveDecoder", "Mapping", "ZeroOrderHold", "compile_plan", "decode_frame",
    "find_car", "format_mapping", "hold_flush", "hold_step", "ingest", "ingest_frames", "load_dbc", "load_mapping",
    "monitor_bus", "parse_mapping", "read_frames", "resolve_includes", "resolve_setup", "run_bus",
]
