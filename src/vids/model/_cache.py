"""Guard against stale numba caches across modules of the detection core.

numba keys a cached kernel on its *own* source file only; a kernel that inlines
functions from other files (``pipeline.kernel.step`` calls into estimate,
detect and model; ``fleet.kernel`` runs ``pipeline.kernel.run``) would keep
using old machine code after one of those files changes.  At import, if a
*kernel source* of these packages is newer than the oldest cache file of the
set, all of the set's cache files are removed, so numba recompiles (only ever
in a development checkout; an installed package is never edited).  Errors
(read-only install) are ignored.

A kernel source is a file with numba-compiled code (its text holds one of
:data:`KERNEL_MARKERS`), or a module of the set that such a file imports
(numba freezes the globals a kernel reads, such as imported constants, into
its machine code).  Editing any other file (profiles,
training, the command line) keeps the caches.

>>> is_kernel_text("from numba import njit\\n\\n@njit(cache=True)\\ndef f(x):\\n    return x\\n")
True
>>> is_kernel_text("def f(x):\\n    return x  # plain Python, no numba\\n")
False
>>> imported_modules("from vids.model.mlp import mlp_forward\\nfrom vids.pipeline import kernel as K\\n")
[('model', 'mlp', ('mlp_forward',)), ('pipeline', '', ('kernel',))]
"""

from __future__ import annotations

import re
from pathlib import Path

_SELF = Path(__file__).resolve()
_ROOT = _SELF.parents[1]
_PACKAGES = ("model", "estimate", "detect", "pipeline", "fleet")

#: text that marks a file as holding numba-compiled code
KERNEL_MARKERS = ("@njit", "@jit", "@numba.", "numba.njit", "numba.jit", "prange",
                  "@vectorize", "@guvectorize", "@cfunc", "@stencil")

_FROM = re.compile(r"^[ \t]*from[ \t]+vids\.(\w+)(?:\.(\w+))?[ \t]+import[ \t]+\(?([\w ,\t]*)", re.M)
_IMPORT = re.compile(r"^[ \t]*import[ \t]+vids\.(\w+)(?:\.(\w+))?", re.M)


def is_kernel_text(text: str) -> bool:
    """True if a source file's text holds numba-compiled code (one of :data:`KERNEL_MARKERS`).

    >>> is_kernel_text("for i in prange(n):")
    True
    """
    return any(marker in text for marker in KERNEL_MARKERS)


def imported_modules(text: str) -> list[tuple[str, str, tuple[str, ...]]]:
    """The ``vids`` modules a source imports: ``(package, module or "", imported names)``.

    Only the first line of a parenthesised import list is read for names (enough to
    find ``from vids.pkg import submodule``); the module itself is always found.

    >>> imported_modules("import vids.estimate.kf\\n")
    [('estimate', 'kf', ())]
    """
    found = [(m[1], m[2] or "", tuple(n.split(" as ")[0].strip() for n in m[3].split(",") if n.strip()))
             for m in _FROM.finditer(text)]
    return found + [(m[1], m[2] or "", ()) for m in _IMPORT.finditer(text)]


def _dependencies(text: str, root: Path, packages) -> list[Path]:
    """The files of the set that a source imports: ``vids.pkg.mod`` is ``pkg/mod.py``; from
    ``from vids.pkg import a, b``, the submodules ``pkg/a.py``, and ``pkg/__init__.py`` for
    any other name."""
    out = []
    for pkg, mod, names in imported_modules(text):
        if pkg not in packages:
            continue
        if mod:
            out.append(root / pkg / f"{mod}.py")
            continue
        subs = [root / pkg / f"{n}.py" for n in names]
        out.extend(p for p in subs if p.is_file())
        if not names or not all(p.is_file() for p in subs):
            out.append(root / pkg / "__init__.py")
    return [p for p in out if p.is_file()]


def kernel_sources(root: Path = _ROOT, packages=_PACKAGES) -> list[Path]:
    """The set's files with numba-compiled code, and the set's modules that those import.

    One level of imports: a kernel reads the globals of its own module, some of them
    imported from another (whose own imports it never sees).  This module is no
    kernel source (its text names the markers).

    >>> "profiles.py" in {p.name for p in kernel_sources()}
    False
    >>> "kernel.py" in {p.name for p in kernel_sources()}
    True
    """
    root = Path(root)
    kernels = {}
    for pkg in packages:
        for p in sorted((root / pkg).glob("*.py")):
            if p == _SELF:
                continue
            text = p.read_text(encoding="utf-8", errors="replace")
            if is_kernel_text(text):
                kernels[p] = text
    deps = {d for text in kernels.values() for d in _dependencies(text, root, packages) if d != _SELF}
    return sorted(set(kernels) | deps)


def cache_files(root: Path = _ROOT, packages=_PACKAGES) -> list[Path]:
    """The numba cache files (``.nbi`` index, ``.nbc`` code) of the set's packages."""
    return [p for pkg in packages for p in (Path(root) / pkg / "__pycache__").glob("*.nb[ic]")]


def invalidate_stale_caches(root: Path = _ROOT, packages=_PACKAGES) -> bool:
    """Remove the set's numba cache files if a kernel source is newer than them; True if removed.

    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as empty:
    ...     invalidate_stale_caches(Path(empty), ("model",))  # no sources, no caches
    False
    """
    try:
        caches = cache_files(root, packages)
        if not caches:
            return False
        sources = kernel_sources(root, packages)
        if not sources:
            return False
        if max(p.stat().st_mtime for p in sources) <= min(p.stat().st_mtime for p in caches):
            return False
        for p in caches:
            p.unlink(missing_ok=True)
        return True
    except OSError:
        return False


invalidate_stale_caches()
