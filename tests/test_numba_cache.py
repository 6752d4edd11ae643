"""Numba cache invalidation: only kernel sources (and the modules they import) drop the caches."""

import os

import pytest

from vids.model._cache import invalidate_stale_caches, kernel_sources

KERNEL = ("from numba import njit\n\nfrom vids.core.consts import LIMIT\n\n\n"
          "@njit(cache=True)\ndef f(x):\n    return min(x, LIMIT)\n")
FILES = {
    "core/kern.py": KERNEL,
    "core/consts.py": "LIMIT = 3.0\n",  # read by the kernel: frozen into its machine code
    "core/plain.py": "def g(x):\n    return x + 1\n",
    "other/kern2.py": "import numba\n\n\n@numba.jit(nopython=True, cache=True)\ndef h(x):\n    return x\n",
    "other/cli.py": "from vids.core import plain\n",
}
PACKAGES = ("core", "other")


@pytest.fixture
def tree(tmp_path):
    """A fake package tree whose caches (one per package) are newer than every source."""
    for rel, text in FILES.items():
        (tmp_path / rel).parent.mkdir(exist_ok=True)
        (tmp_path / rel).write_text(text)
        os.utime(tmp_path / rel, (1000.0, 1000.0))
    for pkg in PACKAGES:
        cache = tmp_path / pkg / "__pycache__"
        cache.mkdir()
        for name in ("x.f-5.py311.nbi", "x.f-5.py311.1.nbc"):
            (cache / name).write_bytes(b"")
            os.utime(cache / name, (2000.0, 2000.0))
    return tmp_path


def _caches(root):
    return sorted(p.name for pkg in PACKAGES for p in (root / pkg / "__pycache__").iterdir())


def _touch(root, rel):
    os.utime(root / rel, (3000.0, 3000.0))


def test_kernel_sources_are_the_numba_files_and_their_imports(tree):
    assert [p.relative_to(tree).as_posix() for p in kernel_sources(tree, PACKAGES)] == [
        "core/consts.py", "core/kern.py", "other/kern2.py"]


def test_fresh_caches_are_kept(tree):
    assert not invalidate_stale_caches(tree, PACKAGES)
    assert len(_caches(tree)) == 4


@pytest.mark.parametrize("rel", ["core/plain.py", "other/cli.py"])
def test_touching_a_file_without_kernels_keeps_the_caches(tree, rel):
    _touch(tree, rel)
    assert not invalidate_stale_caches(tree, PACKAGES)
    assert len(_caches(tree)) == 4


@pytest.mark.parametrize("rel", ["core/kern.py", "other/kern2.py", "core/consts.py"])
def test_touching_a_kernel_source_drops_every_cache_of_the_set(tree, rel):
    _touch(tree, rel)
    assert invalidate_stale_caches(tree, PACKAGES)
    assert _caches(tree) == []  # all packages' caches: kernels inline across files


def test_no_caches_no_work(tree):
    for pkg in PACKAGES:
        for p in (tree / pkg / "__pycache__").iterdir():
            p.unlink()
    _touch(tree, "core/kern.py")
    assert not invalidate_stale_caches(tree, PACKAGES)


def test_the_real_tree_counts_kernels_not_the_rest():
    names = {f"{p.parent.name}/{p.name}" for p in kernel_sources()}
    assert {"pipeline/kernel.py", "estimate/ukf.py", "fleet/kernel.py", "model/mlp.py"} <= names
    assert not names & {"pipeline/profiles.py", "pipeline/training.py", "fleet/run.py", "model/_cache.py"}
