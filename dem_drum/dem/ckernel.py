r"""The C contact rows of the numba engine (``csrc/contact_rows.c``): build, cache and load.

The numba kernels call the C function through the symbol :data:`SYMBOL` (a numba
``ExternalFunction``); :func:`load_rows` registers that symbol once per process, before any
kernel is compiled or loaded from numba's cache:

* with the C function, built by the machine's C compiler (``$CC``, else ``cc``/``gcc``) with
  ``-O3 -march=native -ffp-contract=off`` (SIMD for this CPU, but no FMA contraction and no
  fast-math: the results are bit-identical to the numba rows, see the C file's header), and
  cached as a shared library keyed by the source, the flags, the compiler and the CPU;
* or, when there is no compiler, the build fails, or ``DEM_DRUM_CKERNEL=0`` is set, with a
  numba ``cfunc`` of the same signature that returns −1: the kernels then run their own rows
  (``nb_kernels._row``), the same physics, the same bits, ~1.4× slower on dense packs.

Why C and not numba for this loop: the law vectorises (gcc, AVX-512/AVX2) only once the
touching pairs are packed into arrays, and numba's packing loop costs more than the SIMD gains
(``docs/performance.md`` §0).  No new Python dependency: ``ctypes`` loads the library and
``llvmlite`` (numba's own) maps the symbol.

The cache lives in ``$DEM_DRUM_CACHE`` or ``~/.cache/dem_drum`` (else the temporary folder),
written atomically under a file lock, so concurrent processes (pytest-xdist, dask workers)
build it once.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

__all__ = ["SYMBOL", "load_rows", "rows_signature", "source_path", "build"]

log = logging.getLogger(__name__)

SYMBOL = "dem_drum_rows"
CFLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-fPIC", "-shared")


def source_path() -> Path:
    return Path(__file__).with_name("csrc") / "contact_rows.c"


def rows_signature():
    """numba signature of the C function: (b0, b1, 13 array addresses, cap, omw, dt, upd, P, FL)
    → int64.  Addresses are passed as ``intp``: on LP64 (x86-64, aarch64) a pointer and an
    intp travel in the same register."""
    from numba import types

    a = types.intp
    return types.int64(types.int64, types.int64, a, a, a, a, a, a, a, a, a, a, a, a, a, types.int64,
                       types.float64, types.float64, types.int64, a, a)


def _cache_dir() -> Path:
    base = os.environ.get("DEM_DRUM_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "dem_drum")
    for d in (Path(base) / "ckernel", Path(tempfile.gettempdir()) / "dem_drum_ckernel"):
        try:
            d.mkdir(parents=True, exist_ok=True)
            if os.access(d, os.W_OK):
                return d
        except OSError:
            continue
    raise OSError("no writable cache folder for the C kernel")


def _cpu_key() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith(("flags", "Features")):
                    return line.strip()
    except OSError:
        pass
    return platform.processor()


@contextlib.contextmanager
def _locked(path: Path):
    try:
        import fcntl
    except ImportError:                        # pragma: no cover - not POSIX
        yield
        return
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def build(cc: str | None = None, out_dir: Path | None = None) -> Path:
    """Compile ``contact_rows.c`` (or reuse the cached library): returns the library's path;
    raises ``OSError``/``subprocess.CalledProcessError`` when it cannot be built."""
    cc = cc or os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise OSError("no C compiler (cc/gcc) on PATH and $CC unset")
    src = source_path().read_bytes()
    version = subprocess.run([cc, "--version"], capture_output=True, text=True, timeout=30, check=True).stdout
    key = hashlib.sha256(b"\0".join([src, " ".join(CFLAGS).encode(), version.encode(), _cpu_key().encode(),
                                     platform.machine().encode()])).hexdigest()[:20]
    out_dir = out_dir or _cache_dir()
    lib = out_dir / f"contact_rows-{key}.so"
    if lib.exists():
        return lib
    with _locked(out_dir / "build.lock"):
        if lib.exists():
            return lib
        tmp = out_dir / f".{lib.name}.{os.getpid()}.tmp"
        try:
            subprocess.run([cc, *CFLAGS, str(source_path()), "-o", str(tmp), "-lm"], capture_output=True,
                           text=True, timeout=300, check=True)
            os.replace(tmp, lib)
        finally:
            if tmp.exists():
                tmp.unlink()
    log.info("built the C contact rows: %s", lib)
    return lib


def _numba_fallback_address() -> int:
    from numba import cfunc

    @cfunc(rows_signature(), cache=True)
    def no_c_rows(b0, b1, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, cap, omw, dt, upd,
                  P, FL):
        return -1

    return no_c_rows.address


_HANDLES: list = []          # the loaded library stays referenced for the life of the process


@functools.lru_cache(maxsize=None)
def load_rows() -> str:
    """Register :data:`SYMBOL` for the numba kernels (once per process); returns ``"c"`` when
    the C rows are in use, ``"numba"`` when the kernels will use their own rows."""
    import llvmlite.binding as llb

    kind, addr = "numba", None
    if os.environ.get("DEM_DRUM_CKERNEL", "1").strip().lower() in ("0", "off", "no", "false"):
        log.info("C contact rows disabled by DEM_DRUM_CKERNEL; numba rows in use")
    else:
        try:
            lib = ctypes.CDLL(str(build()))
            fn = getattr(lib, SYMBOL)
            _HANDLES.append(lib)
            addr, kind = ctypes.cast(fn, ctypes.c_void_p).value, "c"
        except (OSError, subprocess.SubprocessError, AttributeError) as exc:
            detail = getattr(exc, "stderr", None) or str(exc)
            log.warning("C contact rows unavailable (%s); using the numba rows (same results, slower)",
                        detail.strip().splitlines()[-1] if detail.strip() else type(exc).__name__)
    if addr is None:
        addr = _numba_fallback_address()
    llb.add_symbol(SYMBOL, addr)
    return kind
