"""``--set KEY=VALUE`` of the benchmarks: training keywords over the default's, each VALUE as JSON."""

from __future__ import annotations

import argparse
import json


def training_options(items, parser: argparse.ArgumentParser) -> dict:
    """The keywords of ``--set`` ``items``; a bad item is ``parser``'s usage error (exit status 2).

    >>> training_options(["cross_folds=4", "page_drift=0.3"], argparse.ArgumentParser())
    {'cross_folds': 4, 'page_drift': 0.3}
    """
    options = {}
    for item in items:
        key, sep, value = item.partition("=")
        try:
            options[key] = json.loads(value)
        except json.JSONDecodeError:
            sep = ""
        if not sep or not key:
            parser.error(f"--set {item}: expected KEY=VALUE, VALUE as JSON (a number, true, a list)")
    return options
