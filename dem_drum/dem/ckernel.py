r"""The C loops of the numba engine (``csrc/contact_rows.c``): build, cache and load.

Two functions: the contact rows (:data:`SYMBOL`, in place of ``nb_kernels._row``) and the
kicks + drift (:data:`KICK_SYMBOL`, in place of ``nb_kernels.kick_drift_beads``).  The numba
kernels call them through those symbols (numba ``ExternalFunction``s); :func:`load_rows`
registers the symbols once per process, before any kernel is compiled or loaded from numba's
cache:

* with the C functions, built by the machine's C compiler (``$CC``, else ``cc``/``gcc``) with
  ``-O3 -march=native -ffp-contract=off`` (SIMD for this CPU, but no FMA contraction and no
  fast-math: the results are bit-identical to the numba loops, see the C file's header), and
  cached as a shared library keyed by the source, the flags, the compiler and the CPU;
* or, when there is no compiler, the build fails, or ``DEM_DRUM_CKERNEL=0`` is set, with numba
  ``cfunc``s of the same signatures that return −1: the kernels then run their own loops, the
  same physics and the same bits, ~1.8× slower on a packed bed (docs/performance.md §0.1).

Why C and not numba for these loops: the contact law vectorises (gcc, AVX-512/AVX2) only once
the touching pairs are packed into arrays, and numba's packing loop costs more than the SIMD
gains; numba's per-bead loop is not vectorised at all (``docs/performance.md`` §0).  No new
Python dependency: ``ctypes`` loads the library and ``llvmlite`` (numba's own) maps the symbols.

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

__all__ = ["SYMBOL", "KICK_SYMBOL", "file_lock", "load_rows", "rows_signature", "kick_signature", "source_path", "build"]

log = logging.getLogger(__name__)

SYMBOL = "dem_drum_rows"
KICK_SYMBOL = "dem_drum_kick_drift"
#: no FMA contraction, no reassociation: the numba kernels' bits; -fno-math-errno and
#: -fno-trapping-math change no result, they let gcc vectorise sqrt, floor and the selects
CFLAGS = ("-O3", "-march=native", "-ffp-contract=off", "-fno-math-errno", "-fno-trapping-math", "-fPIC", "-shared")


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


def kick_signature():
    """numba signature of the C kick/drift: (b0, b1, two_kicks, 10 array addresses, n, h2, h, omf0,
    alf0, omf, alf, cth, sth, P, FL, m12, US, JS) → int64 (US, JS: the fluid seam's arrays in
    slot order)."""
    from numba import types

    a, f = types.intp, types.float64
    return types.int64(types.int64, types.int64, types.int64, a, a, a, a, a, a, a, a, a, a, types.int64,
                       f, f, f, f, f, f, f, f, a, a, a, a, a)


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
def file_lock(path):
    """An exclusive ``flock`` on the file ``path`` (created if absent) for the ``with`` block; no
    lock where ``fcntl`` does not exist."""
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
    with file_lock(out_dir / "build.lock"):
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
    log.info("built the C loops: %s", lib)
    return lib


def _numba_fallback_addresses() -> tuple[int, int]:
    """Functions of the C signatures that decline (−1): the numba loops then do the work."""
    from numba import cfunc

    @cfunc(rows_signature(), cache=True)
    def no_c_rows(b0, b1, x, v, w, vp, wp, rad, force, torque, hwall, hplug, nbr, ncnt, hist, cap, omw, dt, upd,
                  P, FL):
        return -1

    @cfunc(kick_signature(), cache=True)
    def no_c_kick(b0, b1, two, x, v, w, vp, wp, rad, force, torque, xref, DR, n, h2, h, omf0, alf0, omf, alf,
                  cth, sth, P, FL, m12, US, JS):
        return -1

    return no_c_rows.address, no_c_kick.address


_HANDLES: list = []          # the loaded library stays referenced for the life of the process


@functools.lru_cache(maxsize=None)
def load_rows() -> str:
    """Register :data:`SYMBOL` and :data:`KICK_SYMBOL` for the numba kernels (once per process);
    returns ``"c"`` when the C functions are in use, ``"numba"`` when the kernels will use their
    own loops."""
    import llvmlite.binding as llb

    kind, addrs = "numba", None
    if os.environ.get("DEM_DRUM_CKERNEL", "1").strip().lower() in ("0", "off", "no", "false"):
        log.info("C loops disabled by DEM_DRUM_CKERNEL; the numba loops are in use")
    else:
        try:
            lib = ctypes.CDLL(str(build()))
            fns = getattr(lib, SYMBOL), getattr(lib, KICK_SYMBOL)
            _HANDLES.append(lib)
            addrs, kind = tuple(ctypes.cast(fn, ctypes.c_void_p).value for fn in fns), "c"
        except (OSError, subprocess.SubprocessError, AttributeError) as exc:
            detail = getattr(exc, "stderr", None) or str(exc)
            log.warning("C loops unavailable (%s); using the numba loops (same results, slower)",
                        detail.strip().splitlines()[-1] if detail.strip() else type(exc).__name__)
    if addrs is None:
        addrs = _numba_fallback_addresses()
    llb.add_symbol(SYMBOL, addrs[0])
    llb.add_symbol(KICK_SYMBOL, addrs[1])
    return kind
