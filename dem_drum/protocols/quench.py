"""The quench (the seed's Figs. 4 and 5): the growth of the tracked mode after the quench in
one run (:func:`quench_run_analysis`, eq. 1) and σ(F) → f_c over the runs
(:func:`quench_summary`)."""

from __future__ import annotations

import math
from typing import Optional, Sequence

import numpy as np

from .. import analysis as an
from .sweep import _check_rebin

# --------------------------------------------------------------------------------------------
# Quench: analysis
# --------------------------------------------------------------------------------------------


def quench_run_analysis(data: dict, *, q_mode: float = an.SEED_Q_LOW, rebin: int = 1,
                        quench_time: Optional[float] = None, final_frequency: Optional[float] = None) -> dict:
    """Growth of mode q after the quench in one run: A(t) = relative amplitude of the mode
    (:func:`dem_drum.analysis.mode_amplitude` / mean count; q rounded to an allowed mode in a
    periodic tube), t measured from the quench, and the fit of eq. (1)
    (:func:`dem_drum.analysis.fit_growth_rate` with ``direction="growth"``: only growth counts
    as significant; a decaying initial structure gives σ ≤ 0, not significant).  Returns a JSON-ready dict (``t``, ``A`` as
    lists; ``fit`` None when fewer than 6 rows follow the quench or the fit fails)."""
    cfg = data.get("config")
    ts = data["timeseries"]
    L = an.output_length(data)
    periodic = an.output_periodic(data)
    tq = quench_time if quench_time is not None else (cfg.rotation.quench_time if cfg else 0.0)
    F = final_frequency if final_frequency is not None else (cfg.rotation.final_frequency if cfg else math.nan)
    t = np.asarray(ts["t"], dtype=np.float64)
    prof = np.asarray(ts["profile"], dtype=np.float64)
    _check_rebin(rebin, prof.shape[1])
    if rebin > 1:
        prof = an.rebin_profile(prof, rebin)
    q = an.nearest_allowed_q(q_mode, L, periodic)
    A = np.asarray(an.mode_amplitude(prof, L, q, relative=True), dtype=np.float64).reshape(-1)
    sel = t >= tq - 1e-9
    tt, AA = t[sel] - tq, A[sel]
    if tt.size > 1 and np.any(np.diff(tt) <= 0):  # e.g. rows repeated by a resume: keep the last
        keep = np.concatenate([np.diff(tt) > 0, [True]])
        tt, AA = tt[keep], AA[keep]
    out = {"path": data.get("path"), "f_final": float(F), "quench_time": float(tq), "q": float(q),
           "t": tt.tolist(), "A": AA.tolist(), "fit": None, "fit_error": None}
    try:
        out["fit"] = an.fit_growth_rate(tt, AA, direction="growth").to_dict()
    except ValueError as e:
        out["fit_error"] = str(e)
    if tt.size:
        out["final_summary"] = an.profile_summary(prof[sel][-1], L, periodic=periodic, q_mode=q)
    return out


def quench_summary(runs: Sequence[dict], *, bootstrap: int = 500) -> dict:
    """σ(F) of the runs that show significant growth (σ > 0), and the seed's parabola fit
    extrapolated to σ = 0 (:func:`dem_drum.analysis.critical_frequency_from_growth`).  With
    fewer than 3 growing runs (2 for a line) f_c is not computed (``f_c`` NaN, ``note`` says
    why)."""
    rows = []
    for r in runs:
        fit = r.get("fit")
        rows.append({"f_final": r["f_final"], "sigma": fit["sigma"] if fit else math.nan,
                     "sigma_err": fit["sigma_err"] if fit else math.nan,
                     "significant": bool(fit and fit["significant"]), "path": r.get("path")})
    rows.sort(key=lambda x: x["f_final"])
    grow = [x for x in rows if x["significant"] and x["sigma"] > 0 and x["sigma_err"] > 0]
    out = {"runs": rows, "f_c": math.nan, "f_c_err": math.nan, "fit": None, "note": None}
    if len(grow) >= 3:
        f = np.array([x["f_final"] for x in grow])
        s = np.array([x["sigma"] for x in grow])
        e = np.array([x["sigma_err"] for x in grow])
        fit = an.critical_frequency_from_growth(f, s, e, bootstrap=bootstrap)
        out.update(f_c=fit.f_c, f_c_err=fit.f_c_err, fit=fit.to_dict())
        if not math.isfinite(fit.f_c):
            out["note"] = "the parabola has no root where sigma decreases to 0"
    else:
        out["note"] = f"{len(grow)} run(s) with significant growth; the parabola needs at least 3"
    return out
