"""Report: the paper's protocol, tables and figures (``vids reproduce``)."""

from vids.report.protocol import ATTACKS, FULL, PAPER_TABLE3, QUICK, Protocol

__all__ = ["ATTACKS", "FULL", "PAPER_TABLE3", "QUICK", "Protocol", "reproduce", "run_reproduce"]


def __getattr__(name):
    if name in ("reproduce", "run_reproduce"):
        from vids.report import reproduce as _r

        return getattr(_r, name)
    raise AttributeError(name)
