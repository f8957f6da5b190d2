"""Signal data: readers for PJM regulation-signal files and the canonical long format."""

from agcctl.data.readers import RepairOptions, SignalData, read_signals, write_canonical

__all__ = ["RepairOptions", "SignalData", "read_signals", "write_canonical"]
