"""This process's memory figures on Linux, for the leak and soak measurements.

Owns nothing else; imports only the standard library. Used by ``benchmarks/soak.py``,
``benchmarks/leak_cycles.py`` and ``tests/cosim/test_soak.py``.
"""

from __future__ import annotations

import os


def rss_bytes() -> int:
    """Resident set size of this process [B] (``/proc/self/statm``)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def map_count() -> int:
    """Number of memory mappings of this process (lines of ``/proc/self/maps``)."""
    with open("/proc/self/maps") as f:
        return sum(1 for _ in f)
