"""Reading and writing scans. A `Scan` keeps what its reader found so that the writer can give back
the same file with only the removed points missing (every other column, property and header kept)."""
from model.scan_io.formats import FORMATS, detect_format, read_scan, write_scan
from model.scan_io.scan import Scan

__all__ = ["FORMATS", "Scan", "detect_format", "read_scan", "write_scan"]
