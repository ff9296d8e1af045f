"""Reading and writing scans. A `Scan` keeps what its reader found so that the writer can give back
the same file with only the removed points missing (every other column, property and header kept)."""
from model.scan_io.formats import (FORMATS, SUPPORTED, detect_format, one_read_for_writes, probe_scan, read_scan,
                                   resolve_output_format, seen_index, write_scan)
from model.scan_io.scan import Scan, Station

__all__ = ["FORMATS", "SUPPORTED", "Scan", "Station", "detect_format", "one_read_for_writes", "probe_scan", "read_scan",
           "resolve_output_format", "seen_index", "write_scan"]
