"""numba's cache for the kernels of this package, kept fresh across its modules.

numba stamps a cached function with the hash of its own source file only, but a compiled
kernel here carries the code of the functions it calls from the package's other modules (and
Brenner's factor from :mod:`dem_drum.brenner`): an edit of ``laws.py`` alone would leave
``driver.run_steps`` loaded from a stale cache.  :func:`install` (called by the package before
its modules are imported) adds the hash of all those sources to the stamp of every function
defined in this folder, so that any edit recompiles every kernel, as when they were one file.
The cache files stay where numba puts them (``__pycache__`` beside the sources, or
``$NUMBA_CACHE_DIR``).  Where numba's caching internals differ from what this expects, nothing
is installed and numba's own per-file stamp applies.
"""

from __future__ import annotations

import functools
import hashlib
import os

_DIR = os.path.dirname(os.path.abspath(__file__))
_BRENNER = os.path.join(os.path.dirname(os.path.dirname(_DIR)), "brenner.py")


def _sources() -> list[str]:
    return sorted(os.path.join(_DIR, f) for f in os.listdir(_DIR) if f.endswith(".py")) + [_BRENNER]


@functools.lru_cache(maxsize=None)
def _digest_of(stats: tuple) -> str:
    h = hashlib.sha256()
    for path, _, _ in stats:
        h.update(os.path.basename(path).encode() + b"\0")
        with open(path, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()


def sources_digest() -> str:
    """sha256 of the package's kernel sources and of ``brenner.py``."""
    stats = []
    for path in _sources():
        st = os.stat(path)
        stats.append((path, st.st_mtime_ns, st.st_size))
    return _digest_of(tuple(stats))


def install() -> bool:
    """Put a locator in front of numba's cache locators for the functions of this folder: the
    locator numba would choose, with :func:`sources_digest` added to its source stamp.  Returns
    whether it is in place."""
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl")
        base = caching._CacheLocator
        classes = impl._locator_classes
    except (ImportError, AttributeError):                # pragma: no cover - other numba internals
        return False
    if any(getattr(c, "_dem_drum_kernels", False) for c in classes):
        return True
    others = list(classes)

    class PackageStampedLocator(base):
        _dem_drum_kernels = True

        def __init__(self, inner):
            self._inner = inner

        def ensure_cache_path(self):
            self._inner.ensure_cache_path()

        def get_cache_path(self):
            return self._inner.get_cache_path()

        def get_disambiguator(self):
            return self._inner.get_disambiguator()

        def get_source_stamp(self):
            return self._inner.get_source_stamp(), sources_digest()

        @classmethod
        def from_function(cls, py_func, py_file):
            if os.path.dirname(os.path.abspath(py_file)) != _DIR:
                return None
            for other in others:
                inner = other.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
            return None

    classes.insert(0, PackageStampedLocator)
    return True
