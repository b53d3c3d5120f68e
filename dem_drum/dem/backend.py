"""Taichi initialisation for the DEM, idempotent.

``init_taichi(arch, precision, debug)`` calls ``ti.init`` only when Taichi is not running yet
or when the requested arch / default float type / debug flag differ from the running ones
(re-initialising destroys every existing field, so engines created before a change of
precision or arch become invalid).  Nothing is initialised at import time; the running
configuration is read back from Taichi itself (no module-level state here).
"""

from __future__ import annotations

import logging

from ..errors import DemDrumError

__all__ = ["init_taichi", "real_type"]

log = logging.getLogger(__name__)

_ARCHES = ("cpu", "gpu", "cuda")


def _target(arch: str):
    import taichi as ti

    if arch not in _ARCHES:
        raise DemDrumError(f"unknown arch {arch!r} (known: cpu, gpu)")
    if arch in ("gpu", "cuda"):
        if not ti.lang.misc.is_arch_supported(ti.cuda):
            raise DemDrumError("--arch gpu needs CUDA, which is not available here (no driver/GPU); use --arch cpu")
        return ti.cuda
    return ti.cpu


def real_type(precision: str):
    """The Taichi float type for ``precision`` ('f32' or 'f64')."""
    import taichi as ti

    if precision == "f64":
        return ti.f64
    if precision == "f32":
        return ti.f32
    raise DemDrumError(f"precision must be 'f32' or 'f64', got {precision!r}")


def init_taichi(arch: str = "cpu", precision: str = "f64", debug: bool = False) -> None:
    """Initialise Taichi for ``arch`` ('cpu' or 'gpu'), default float ``precision``
    ('f32'/'f64') and ``debug`` (Taichi's bounds checks), unless it already runs so.

    Raises :class:`DemDrumError` when 'gpu' is asked for and CUDA is unavailable."""
    import taichi as ti
    from taichi.lang import impl

    target = _target(arch)
    fp = real_type(precision)
    runtime = impl.get_runtime()
    if runtime.prog is not None:
        cfg = impl.current_cfg()
        want_arch = ti.x64 if target == ti.cpu else target
        same_arch = cfg.arch == want_arch or (target == ti.cpu and cfg.arch in (ti.x64, ti.arm64))
        if same_arch and cfg.default_fp == fp and bool(cfg.debug) == bool(debug):
            return
        log.info("re-initialising taichi (arch/precision/debug changed); existing fields are destroyed")
    ti.init(arch=target, default_fp=fp, default_ip=ti.i32, debug=bool(debug), log_level=ti.WARN,
            offline_cache=True)
