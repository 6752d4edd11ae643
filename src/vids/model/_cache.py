"""Guard against stale numba caches across modules of the detection core.

numba keys a cached kernel on its *own* source file only; a kernel that inlines
functions from other files (``pipeline.kernel.step`` calls into estimate,
detect and model) would keep using old machine code after one of those files
changes.  At import, if any of these sources is newer than the oldest cache
file of the set, all of the set's cache files are removed, so numba recompiles
(only ever in a development checkout; an installed package is never edited).
Errors (read-only install) are ignored.
"""

from __future__ import annotations

from pathlib import Path

_ROOT = Path(__file__).resolve().parents[1]
_PACKAGES = ("model", "estimate", "detect", "pipeline")


def invalidate_stale_caches() -> bool:
    """Remove the set's numba cache files if a source is newer than them; True if removed."""
    try:
        sources = [p for pkg in _PACKAGES for p in (_ROOT / pkg).glob("*.py")]
        caches = [p for pkg in _PACKAGES for p in (_ROOT / pkg / "__pycache__").glob("*.nb[ic]")]
        if not caches or not sources:
            return False
        if max(p.stat().st_mtime for p in sources) <= min(p.stat().st_mtime for p in caches):
            return False
        for p in caches:
            p.unlink(missing_ok=True)
        return True
    except OSError:
        return False


invalidate_stale_caches()
