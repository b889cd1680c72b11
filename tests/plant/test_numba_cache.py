"""The cache stamp of the inlining kernels covers every module that has numba kernels."""

from pathlib import Path

import lpvlane
from lpvlane.plant import _numba_cache


def test_every_kernel_module_is_stamped():
    # a kernel module missing from KERNEL_MODULES leaves a cached plant / loop running its old
    # code after an edit (it happened with control/lateral.py and control/yaw_observer.py)
    root = Path(lpvlane.__file__).parent
    with_kernels = {p.relative_to(root).as_posix() for p in root.rglob("*.py")
                    if "njit" in p.read_text() and p.name != "_numba_cache.py"}
    missing = with_kernels - set(_numba_cache.KERNEL_MODULES)
    assert not missing, f"add {sorted(missing)} to plant/_numba_cache.KERNEL_MODULES"
    for rel in _numba_cache.KERNEL_MODULES:
        assert (root / rel).is_file(), rel


def test_stamp_changes_with_a_kernel_module(monkeypatch):
    before = _numba_cache.dependency_stamp()
    target = Path(lpvlane.__file__).parent / "control" / "yaw_observer.py"
    # a different (mtime, size) key makes the stamp re-hash; content decides the stamp
    real = _numba_cache._file_hash

    def fake(path, mtime_ns, size):
        return "edited" if path == str(target) else real(path, mtime_ns, size)

    monkeypatch.setattr(_numba_cache, "_file_hash", fake)
    assert _numba_cache.dependency_stamp() != before
