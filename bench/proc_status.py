"""This process's memory as Linux reports it in /proc/self/status (the benches' one reader of it)."""
from __future__ import annotations


def status_kb(field: str) -> int:
    """A field of /proc/self/status in kB: VmRSS (resident now), VmHWM (the resident peak)."""
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"no {field} in /proc/self/status (not Linux?)")
