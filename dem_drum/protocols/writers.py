"""What the protocols write besides the runs: JSON (NaN → null, atomic), the sweep's and the
quench's HDF5 summaries and the markdown table of transitions."""

from __future__ import annotations

import json
import math
import os
from typing import Sequence

import numpy as np


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def write_json(path, obj) -> None:
    """Write ``obj`` as JSON (numpy converted, NaN/inf → null), atomically."""
    path = os.fspath(path)
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(_jsonable(obj), fh, indent=1)
    os.replace(tmp, path)


def write_report(outdir, stem: str, obj, table: str) -> None:
    """A script's result in ``outdir`` (created): ``stem``.json (:func:`write_json`) and
    ``stem``.md (the table), both written atomically."""
    outdir = os.fspath(outdir)
    os.makedirs(outdir, exist_ok=True)
    write_json(os.path.join(outdir, stem + ".json"), obj)
    path = os.path.join(outdir, stem + ".md")
    with open(path + ".tmp", "w", encoding="utf-8") as fh:
        fh.write(table)
    os.replace(path + ".tmp", path)


def write_sweep_h5(summary: dict, path) -> None:
    """Per-step results of a sweep as HDF5: datasets frequency, branch, a_rms_relative,
    homogeneous_level, q_dominant, end_accumulation, ring_count, mode_amplitude, n_rows,
    profiles (n_steps × bins, averaged counts), q and power (spectra of profile/mean)."""
    import h5py

    st = summary["steps"]
    with h5py.File(os.fspath(path), "w") as fh:
        fh.attrs["schema"] = "dem_drum.sweep_summary"
        fh.attrs["schema_version"] = 1
        fh.attrs["source"] = str(summary.get("path"))
        for k in ("length", "bins", "rebin", "average", "threshold", "q_mode"):
            fh.attrs[k] = summary[k]
        fh.attrs["periodic"] = bool(summary["periodic"])
        fh["frequency"] = np.array([s["frequency"] for s in st], dtype=np.float64)
        fh["branch"] = np.array([s["branch"] for s in st], dtype="S4")
        for k in ("a_rms_relative", "homogeneous_level", "q_dominant", "end_accumulation", "mode_amplitude",
                  "ring_spacing", "a_rms"):
            fh[k] = np.array([s.get(k, np.nan) for s in st], dtype=np.float64)
        fh["ring_count"] = np.array([s.get("ring_count", -1) for s in st], dtype=np.int64)
        fh["n_rows"] = np.array([s["n_rows"] for s in st], dtype=np.int64)
        fh["profiles"] = summary["profiles"]
        fh["q"] = summary["q"]
        fh["power"] = summary["power"]
        if summary.get("intensity_profiles") is not None:
            ip = [x if x is not None else np.full(summary["bins"], np.nan) for x in summary["intensity_profiles"]]
            fh["intensity_profiles"] = np.array(ip)


def transitions_markdown(summary: dict) -> str:
    """The table of transition frequencies (markdown) plus the per-step table."""
    lines = ["| branch | transition | between [Hz] | crossing f [Hz] | quantity |",
             "|---|---|---|---|---|"]
    for t in summary["transitions"]:
        lines.append(f"| {t['branch']} | {t['kind']} | {t['f_before']:.4g} → {t['f_after']:.4g} | "
                     f"{t['f_cross']:.4g} | {t['quantity']} |")
    if not summary["transitions"]:
        lines.append("| – | none: the order parameter never crosses the threshold | | | |")
    lines += ["", f"Threshold: relative A_rms > {summary['threshold']:g} × homogeneous (Poisson) level; "
              "end accumulation: |E| > 0.2.", "",
              "| step | branch | f [Hz] | rows | A_rms/mean | homog. level | q_dom [cm⁻¹] | E | rings "
              "| A_rms(I) | homog. A_rms(I) |",
              "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary["steps"]:
        if not s.get("reached"):
            lines.append(f"| {s['index']} | {s['branch']} | {s['frequency']:.4g} | 0 | not reached | | | | | | |")
            continue
        lines.append(f"| {s['index']} | {s['branch']} | {s['frequency']:.4g} | {s['n_rows']} | "
                     f"{s['a_rms_relative']:.4g} | {s['homogeneous_level']:.3g} | {s['q_dominant'] / 100:.3g} | "
                     f"{s['end_accumulation']:.3f} | {s['ring_count']} | {s.get('intensity_a_rms', math.nan):.4g} | "
                     f"{s.get('intensity_homogeneous_level', math.nan):.4g} |")
    return "\n".join(lines) + "\n"


def write_quench_h5(runs: Sequence[dict], qsum: dict, path) -> None:
    """σ(F) table and each run's A(t) as HDF5 (groups /runs/<F>)."""
    import h5py

    with h5py.File(os.fspath(path), "w") as fh:
        fh.attrs["schema"] = "dem_drum.quench_summary"
        fh.attrs["schema_version"] = 1
        fh.attrs["f_c"] = qsum["f_c"]
        fh.attrs["f_c_err"] = qsum["f_c_err"]
        rows = qsum["runs"]
        fh["f_final"] = np.array([x["f_final"] for x in rows], dtype=np.float64)
        fh["sigma"] = np.array([x["sigma"] for x in rows], dtype=np.float64)
        fh["sigma_err"] = np.array([x["sigma_err"] for x in rows], dtype=np.float64)
        fh["significant"] = np.array([x["significant"] for x in rows], dtype=bool)
        g = fh.create_group("runs")
        for r in runs:
            h = g.create_group(f"{r['f_final']:.6g}")
            h["t"] = np.asarray(r["t"], dtype=np.float64)
            h["A"] = np.asarray(r["A"], dtype=np.float64)
            h.attrs["q"] = r["q"]
