"""Numba cache stamps for kernels that inline kernels of other lpvlane modules.

Numba's on-disk cache (``cache=True``) is invalidated only when the file of the cached function
itself changes. The plant kernel inlines the tyre kernels of :mod:`lpvlane.vehicle.tyre`, and
the compiled closed loop inlines the road, camera, estimator, membership and plant kernels: an
edit of ``tyre.py`` would otherwise leave a cached plant or loop running the OLD tyre code (it
did during development: a stale loop ran the previous four-tyre call 2.4x slower). For the
modules in :data:`DEPENDENT` the cache stamp is the own file's plus a stamp of every module in
:data:`KERNEL_MODULES`, so any edit there recompiles them. Other functions keep numba's default.

Import this module before the ``@njit(cache=True)`` decorators of a DEPENDENT module run.
"""

from __future__ import annotations

import functools
import hashlib
import os

from numba.core import caching

_PKG = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Source files (relative to the package) whose kernels the dependent kernels inline.
#: Every lpvlane module with numba kernels is listed (``tests/plant/test_numba_cache.py``
#: checks it): a kernel the loop calls from a module missing here ran stale after its edit.
KERNEL_MODULES: tuple[str, ...] = (
    "_linalg_kernels.py", "vehicle/tyre.py", "plant/kernel.py", "road/_kernel.py",
    "lpv/membership.py", "lpv/_polytope_kernel.py", "control/estimator.py",
    "control/stiffness.py", "control/feedforward.py", "control/lateral.py",
    "control/speed.py", "control/yaw_observer.py", "sim/_loop_kernel.py",
)
#: Modules whose cached kernels are stamped with all of KERNEL_MODULES.
DEPENDENT: frozenset[str] = frozenset(
    os.path.join(_PKG, p) for p in ("plant/kernel.py", "sim/_loop_kernel.py"))


@functools.lru_cache(maxsize=None)
def _file_hash(path: str, mtime_ns: int, size: int) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def dependency_stamp() -> str:
    """Hash over the contents of :data:`KERNEL_MODULES` (missing files count by name)."""
    h = hashlib.sha256()
    for rel in KERNEL_MODULES:
        path = os.path.join(_PKG, rel)
        try:
            st = os.stat(path)
            h.update(f"{rel}:{_file_hash(path, st.st_mtime_ns, st.st_size)}".encode())
        except OSError:
            h.update(f"{rel}:missing".encode())
    return h.hexdigest()


class _DependentMixin:
    def get_source_stamp(self):  # type: ignore[no-untyped-def]
        return (super().get_source_stamp(), dependency_stamp())  # type: ignore[misc]

    @classmethod
    def from_function(cls, py_func, py_file):  # type: ignore[no-untyped-def]
        if os.path.abspath(py_file) not in DEPENDENT:
            return None
        return super().from_function(py_func, py_file)  # type: ignore[misc]


def _base(name: str):
    """numba's locator class ``name`` (``_name`` in numba < 0.61), or None."""
    return getattr(caching, name, None) or getattr(caching, "_" + name, None)


def install() -> None:
    """Put the dependent locators first in numba's locator list (idempotent).

    Uses numba's (private) locator list, ``CacheImpl`` in numba 0.68 (``_CacheImpl`` before);
    if neither exists the default stamps stay (then clear ``__pycache__`` after kernel edits).
    """
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    classes = getattr(impl, "_locator_classes", None)
    if not isinstance(classes, list) or any(c in _INSTALLED for c in classes):
        return
    for name in ("InTreeCacheLocator", "UserProvidedCacheLocator"):
        base = _base(name)
        if base is not None:
            cls = type("Dependent" + name, (_DependentMixin, base), {"__module__": __name__})
            _INSTALLED.append(cls)
            classes.insert(0, cls)


_INSTALLED: list[type] = []


install()
