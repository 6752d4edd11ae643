"""Progress bars for long work (tqdm), quiet when stderr is not a terminal.

A bar is shown only when asked for (``enabled=True``) or, by default, when stderr
is a terminal; a disabled bar writes nothing, so piped or logged runs (and tests)
see the same output as without it.

>>> with progress_bar(3, "demo", enabled=False) as bar:
...     for _ in range(3):
...         bar.update(1)
>>> bar.disable
True
"""

from __future__ import annotations

import sys


def progress_bar(total: int, desc: str, enabled: bool | None = None, unit: str = "it"):
    """A tqdm bar on stderr with ``total`` steps of ``unit``; disabled (no output) unless stderr is a terminal.

    ``enabled`` True or False forces the bar on or off; None (default) asks whether stderr
    is a terminal.  The bar is cleared when closed (use it as a context manager).

    >>> bar = progress_bar(10, "rows", enabled=False, unit="row")
    >>> bar.update(4); bar.close()
    """
    from tqdm import tqdm

    on = sys.stderr.isatty() if enabled is None else enabled
    return tqdm(total=total, desc=desc, file=sys.stderr, disable=not on, leave=False, dynamic_ncols=True, unit=unit)


def bar_enabled(progress: bool) -> bool | None:
    """The ``enabled`` of :func:`progress_bar` for a function's ``progress`` flag.

    ``progress=False`` (library default) never shows a bar; ``progress=True`` (the
    command line) shows one when stderr is a terminal.

    >>> bar_enabled(False), bar_enabled(True)
    (False, None)
    """
    return None if progress else False
