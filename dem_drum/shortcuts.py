r"""The error of the shortcuts that buy speed, measured on a scene against a tight reference.

A shortcut is any setting that makes a step cheaper or longer at the price of accuracy: the
time-step safety (dt = ``time.safety``·t_c, docs/dem.md), a softer contact (``contact.stiffness``
k_n: t_c ∝ k_n^{−1/2}, so dt grows as the spring softens), Brenner's factor from a table
(``forces.brenner_table``).  Each variant of a scene is run from the same initial state for the
same simulated time, and the statistics of the wall layer that decide the ring physics are
compared with the variant of smallest step (the reference):

* **the wall-gap distribution**: the surface-to-wall gap g_i = R − |x_⊥,i| − r_i of every bead at
  every sample after the transient; its mean, 10 / 50 / 90 % quantiles, and the fraction of beads
  on the wall (g < r);
* **detachment and flight**: a bead *leaves* the wall when g rises through r (one radius) and is
  *back* when g falls below r/2 (hysteresis, so that the rattle of a bead on the wall is not
  counted); per flight the largest gap d_max (the seed's single-particle observable, Fig. 5) and
  the lab-frame angle φ_det = atan2(y, x) at departure (gravity along −y).  Reported: the flights
  per bead per second, the mean and 90 % quantile of d_max over the completed flights, the mean
  φ_det.

The seeded mode's growth rate over a short window comes from ``dem-drum dispersion`` with the
same overrides (``scripts/shortcut_errors.py`` lists the commands).  Differences below the
statistical noise are not errors: the noise floor is measured as the difference that the
smallest perturbation makes (the closed form of Brenner's factor against its table, ≤ 2e-9 apart
in the drag: the wall layer is chaotic, so within the run the two trajectories part, while their
statistics should not).
"""

from __future__ import annotations

import logging
import math
import time
from typing import Optional, Sequence

import numpy as np

from .config import Config

__all__ = ["WallTracker", "wall_statistics", "relative_errors"]

log = logging.getLogger(__name__)

#: the statistics compared between variants (keys of :func:`wall_statistics`' result)
COMPARED = ("gap_mean_m", "gap_q10_m", "gap_q50_m", "gap_q90_m", "on_wall_fraction", "flights_per_bead_s",
            "dmax_mean_m", "dmax_q90_m", "detach_angle_deg")


class WallTracker:
    """Accumulates the wall-gap distribution and the flights of beads leaving the wall from
    samples of the positions (module docstring)."""

    def __init__(self, radius: np.ndarray, tube_radius: float, gap_bins: np.ndarray):
        self.r = np.asarray(radius, dtype=np.float64)
        self.R = float(tube_radius)
        self.bins = np.asarray(gap_bins, dtype=np.float64)
        self.hist = np.zeros(self.bins.size - 1, np.int64)
        self.n_samples = 0
        self.gap_sum = 0.0
        self.on_wall = 0
        self.flying = np.zeros(self.r.size, bool)
        self.peak = np.zeros(self.r.size)
        self.counted = np.zeros(self.r.size, bool)     # in a flight that began inside the window
        self.dmax: list = []
        self.departures: list = []
        self.t0: Optional[float] = None
        self.t1 = 0.0

    def sample(self, t: float, x: np.ndarray) -> None:
        """One sample at time t of the positions x (N, 3) in the original bead order."""
        g = self.R - np.hypot(x[:, 0], x[:, 1]) - self.r
        if self.t0 is None:
            self.t0 = t
            self.flying = g > self.r           # a flight under way at the start is not counted
        self.t1 = t
        self.n_samples += 1
        self.gap_sum += float(g.sum())
        self.on_wall += int((g < self.r).sum())
        self.hist += np.histogram(np.clip(g, self.bins[0], self.bins[-1] * (1 - 1e-12)), self.bins)[0]
        leave = (~self.flying) & (g > self.r)
        land = self.flying & (g < 0.5 * self.r)
        cont = self.flying & ~land
        self.peak[cont] = np.maximum(self.peak[cont], g[cont])
        done = land & self.counted
        if done.any():
            self.dmax.extend(self.peak[done].tolist())
        self.counted[land] = False
        if leave.any():
            self.departures.extend(np.degrees(np.arctan2(x[leave, 1], x[leave, 0])).tolist())
            self.peak[leave] = g[leave]
            self.counted[leave] = True
        self.flying = cont | leave

    def _quantile(self, q: float) -> float:
        c = np.cumsum(self.hist)
        if c[-1] == 0:
            return float("nan")
        k = int(np.searchsorted(c, q * c[-1]))
        return float(0.5 * (self.bins[k] + self.bins[k + 1]))

    def result(self) -> dict:
        n = self.r.size
        span = max(self.t1 - (self.t0 or 0.0), 1e-300)
        d = np.asarray(self.dmax)
        return {
            "samples": self.n_samples,
            "window_s": [self.t0, self.t1],
            "gap_mean_m": self.gap_sum / max(self.n_samples * n, 1),
            "gap_q10_m": self._quantile(0.10),
            "gap_q50_m": self._quantile(0.50),
            "gap_q90_m": self._quantile(0.90),
            "on_wall_fraction": self.on_wall / max(self.n_samples * n, 1),
            "flights": int(d.size),
            "flights_per_bead_s": len(self.departures) / (n * span),
            "dmax_mean_m": float(d.mean()) if d.size else float("nan"),
            "dmax_q90_m": float(np.quantile(d, 0.9)) if d.size else float("nan"),
            "detach_angle_deg": float(np.mean(self.departures)) if self.departures else float("nan"),
        }


def gap_bins(cfg: Config) -> np.ndarray:
    """Bins of the gap histogram: 0.1 µm wide from −r/10 (an overlap) to 2r, 10 µm beyond, up to
    the tube's radius (the quantiles of a wall layer fall in the fine part)."""
    r = cfg.bead.radius
    fine = np.arange(-0.1 * r, 2.0 * r, 1e-7)
    coarse = np.arange(fine[-1] + 1e-5, cfg.tube.radius + 1e-5, 1e-5)
    return np.concatenate([fine, coarse])


def wall_statistics(cfg: Config, *, transient: float, duration: float, cadence: float,
                    progress=None) -> dict:
    """Run ``cfg`` from its initial state for ``duration`` s at its rotation frequency (rigid
    water: the statistics are of the DEM's shortcuts) and return the wall statistics of the
    samples every ``cadence`` s after ``transient`` s (:class:`WallTracker`), with the step, the
    steps run and the CPU and wall seconds.  ``progress(t)`` is called after each sample."""
    from .dem.factory import make_engine
    from .dem.initial import initial_state

    if not (0.0 <= transient < duration):
        raise ValueError("wall_statistics: need 0 <= transient < duration")
    st = initial_state(cfg)
    eng = make_engine(cfg, len(st["radius"]))
    eng.set_state(st)
    dt = float(eng.dt)
    every = max(1, int(round(cadence / dt)))
    nsteps = int(math.ceil(duration / dt))
    w = 2.0 * math.pi * cfg.rotation.frequency
    tr = WallTracker(st["radius"], cfg.tube.radius, gap_bins(cfg))
    c0, t0 = time.process_time(), time.perf_counter()
    done = 0
    while done < nsteps:
        k = min(every, nsteps - done)
        ws = np.full(k, w)
        eng.advance(ws, ws)
        done += k
        t = done * dt
        if t >= transient:
            tr.sample(t, eng.positions())
        if progress is not None:
            progress(t)
    out = tr.result()
    out.update(dt_s=dt, steps=done, n_beads=int(eng.n), cpu_s=time.process_time() - c0,
               wall_s=time.perf_counter() - t0, sample_every_steps=every)
    return out


def relative_errors(rows: Sequence[dict], reference: dict, keys: Sequence[str] = COMPARED) -> list:
    """Each row's statistics against the reference's: (value − ref)/|ref| per key (the angle:
    the difference in degrees)."""
    out = []
    for row in rows:
        e = {}
        for k in keys:
            a, b = row.get(k), reference.get(k)
            if a is None or b is None or not (np.isfinite(a) and np.isfinite(b)):
                e[k] = float("nan")
            elif k == "detach_angle_deg":
                e[k] = float(a - b)
            else:
                e[k] = float((a - b) / abs(b)) if b != 0 else float("nan")
        out.append(e)
    return out
