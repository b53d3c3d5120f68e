"""An axial density mode imposed on a running state (``dem-drum reseed``).

``initial.modulation`` seeds a mode into the fresh wall monolayer at t = 0.  A fresh layer is
not the state whose stability the seed measures: in the coupled water the lifted fraction and
the water's lead relax over the side wall's viscous spin-up time R²/(j₁,₁²ν) ≈ 10 s, and a
seeded rate measured over the first seconds is a rate of that transient.  This module imposes
the same mode on a *late* state instead — a checkpoint of a run whose water and layer have
settled — so that the settled state's σ(q, f) is read over the seconds after it.

**The axial map.**  Every bead keeps its radial and azimuthal position and its velocities; its
axial coordinate z (periodic section, length L, q = 2πn/L) is replaced by the ζ that solves

    z = ζ + (a/q) sin(qζ + φ),                                                         (R1)

a monotone map of the circle onto itself for 0 < a < 1 (dz/dζ = 1 + a cos(qζ + φ) ≥ 1 − a > 0),
solved by Newton's iteration to 10⁻¹³ L.  Beads that had the line density n(z) then have

    n'(ζ) = n(z(ζ)) · dz/dζ = n(z(ζ)) · (1 + a cos(qζ + φ)),                           (R2)

the earlier density multiplied by the seed's modulation: each radial population (wall layer,
lifted beads) carries it, the bead count and the mean are unchanged, and no bead moves by more
than a/q axially.  The default phase φ is the phase ψ of the state's own mode q (the beads'
S = Σ e^{−iqz_j} = (N A/2) e^{iψ}), so that the seed adds to what is already there:
A' ≈ A + a to first order in a.

**The overlaps.**  Where (R2) compresses the layer, neighbours come closer by up to a factor
1/(1 + a) along the axis: at a = 0.1 an overlap of up to 9 % of a diameter, which the contact
law would release as a burst of elastic energy.  They are removed before the state is handed
on, by Jacobi sweeps of the projection of Jakobsen's position-based relaxation (T. Jakobsen,
"Advanced character physics", GDC 2001; the position step of position-based dynamics, Müller
et al., J. Vis. Commun. Image R. 18, 109 (2007)): each sweep moves both beads of every pair
whose overlap δ = rᵢ + rⱼ − |xᵢ − xⱼ| exceeds the tolerance apart by δ/2 each along their line
of centres; a bead in wall contact (ρ ≥ R − δ_w − r − 10⁻³ r, δ_w the roughness) is then put
back on its own radius ρ, so that it slides along the wall and its wall contact is unchanged
(a bead that a running contact has pressed beyond the wall, ρ + r > R, is held at ρ = R − r:
the new state starts a run, and a starting state lies within the wall);
any other bead is kept inside the wall's contact radius R − δ_w − r.  The sweeps stop when no
pair overlaps by more than the tolerance: the largest pair overlap of the state before the
map, or 10⁻³ of the smallest radius, whichever is larger — the new state is no more compressed
than the old.  The mode amplitude after the relaxation is measured and reported (the sweeps
move beads by a fraction of a diameter, so it stays close to A + a).

**What is kept and what is dropped.**  Velocities and angular velocities are kept, so are
the wall's and the end plugs' tangential springs (a wall contact persists through a move along
the wall), the water (the coupled fluid's state, unchanged: it has not seen the move), the step
count and the last fluid rate of the kicks.  The bead pairs' tangential springs are dropped,
because the pairs are new: the neighbour list is rebuilt and the contact forces are evaluated
at the new positions by the numba engine (its ``set_state`` of a starting state), with the
wall's rate of the checkpoint's time.  That first evaluation has no springs; the next step's
uses the kept wall springs.  The result is a full checkpoint of the same run, step and time,
which ``dem-drum run CONFIG --branch-from`` continues (the branch's output records the seed in
its ``reseed_*`` attributes).

Assumptions: a periodic section (a closed tube's plugs would need the map to fix both ends;
refused); 0 < a < 1 and, for the relaxation to converge, a local packing below the wall
layer's jamming — the sweeps are capped and fail with a one-line error naming ``--amplitude``.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ..errors import InputError
from .initial import close_pairs

log = logging.getLogger(__name__)

#: fraction of a radius within which a bead counts as being in wall contact
WALL_CONTACT_TOL = 1e-3
#: floor of the overlap tolerance, as a fraction of the smallest radius
OVERLAP_FLOOR = 1e-3
#: the relaxation's default sweep budget: a state whose own overlap is 1 µm took 2,673 sweeps
#: (36,264 beads, a = 0.1); one sweep costs about 45 ms there
MAX_SWEEPS = 5000


def mode_of(z: np.ndarray, q: float) -> tuple[float, float]:
    """(relative amplitude A, phase ψ) of the beads' axial density mode q: the line density is
    (N/L)(1 + A cos(qz + ψ)) to first order, S = Σ e^{−iqz_j} = (N A / 2) e^{iψ}."""
    s = np.exp(-1j * q * np.asarray(z, dtype=np.float64)).sum()
    return float(2.0 * abs(s) / len(z)), float(np.angle(s))


def seed_map(z: np.ndarray, length: float, q: float, amplitude: float, phase: float) -> np.ndarray:
    """The ζ of (R1) for every z, wrapped into [0, L): Newton's iteration from ζ = z."""
    a = float(amplitude)
    if not 0.0 < a < 1.0:
        raise InputError(f"--amplitude: must be in (0, 1), got {amplitude!r}")
    z = np.asarray(z, dtype=np.float64)
    zeta = z.copy()
    for _ in range(100):
        arg = q * zeta + phase
        step = (zeta + (a / q) * np.sin(arg) - z) / (1.0 + a * np.cos(arg))
        zeta -= step
        if np.max(np.abs(step), initial=0.0) < 1e-13 * length:
            break
    else:  # pragma: no cover - the map is monotone, Newton converges quadratically
        raise InputError(f"--amplitude: the axial map did not converge for a = {a!r}")
    out = np.mod(zeta, length)
    out[out >= length] = 0.0
    return out


def max_pair_overlap(pos: np.ndarray, radius: np.ndarray, R: float, L: float) -> float:
    """The largest rᵢ + rⱼ − |xᵢ − xⱼ| over all bead pairs of the periodic section (0 when none
    overlaps)."""
    i, j, _, dist = close_pairs(pos, radius, R, L, periodic=True)
    return float(max(0.0, np.max(radius[i] + radius[j] - dist, initial=0.0)))


def relax_overlaps(pos: np.ndarray, radius: np.ndarray, *, R: float, L: float, roughness: float,
                   tolerance: float, max_sweeps: int = MAX_SWEEPS) -> tuple[np.ndarray, int, float]:
    """(positions, sweeps, largest pair overlap left) after the Jacobi projection of the
    module docstring; beads in wall contact keep their radius ρ (at most R − r), the others
    stay inside the wall's contact radius.  InputError naming ``--amplitude`` when ``max_sweeps`` do not bring
    every overlap under ``tolerance``."""
    x = np.array(pos, dtype=np.float64)
    r = np.asarray(radius, dtype=np.float64)
    rho0 = np.hypot(x[:, 0], x[:, 1])
    contact = R - roughness - r
    on_wall = rho0 >= contact - WALL_CONTACT_TOL * r
    # a running contact may press a bead beyond R (its overlap with the wall above the
    # roughness); the new state is a starting state (|x_perp| + r <= R): such a bead is
    # held at R - r, the deepest wall contact a starting state may have
    rho_keep = np.minimum(rho0, R - r)
    rho_cap = np.where(on_wall, rho_keep, np.maximum(contact, 0.0))

    def onto_radii(x):
        rho = np.hypot(x[:, 0], x[:, 1])
        scale = np.where(on_wall, rho_keep / np.maximum(rho, 1e-300),
                         np.minimum(1.0, rho_cap / np.maximum(rho, 1e-300)))
        x[:, 0] *= scale
        x[:, 1] *= scale

    onto_radii(x)
    worst = math.inf
    for sweep in range(max_sweeps + 1):
        i, j, d, dist = close_pairs(x, r, R, L, periodic=True)
        ov = r[i] + r[j] - dist
        bad = ov > tolerance
        worst = float(max(0.0, np.max(ov, initial=0.0)))
        if not bad.any():
            return x, sweep, worst
        if sweep == max_sweeps:
            break
        i, j, d, dist, ov = i[bad], j[bad], d[bad], dist[bad], ov[bad]
        u = d / np.maximum(dist, 1e-300)[:, None]
        push = 0.5 * ov[:, None] * u
        dx = np.zeros_like(x)
        np.add.at(dx, i, -push)
        np.add.at(dx, j, push)
        x += dx
        onto_radii(x)
        z = np.mod(x[:, 2], L)
        z[z >= L] = 0.0
        x[:, 2] = z
    raise InputError(f"--amplitude: the seeded layer's overlaps did not relax within {max_sweeps} sweeps "
                     f"(largest {worst:.3g} m against a tolerance of {tolerance:.3g} m): give a smaller "
                     "amplitude, or more sweeps (--max-sweeps) when the largest overlap is still falling")


def _eval_config(cfg, t: float):
    """The config whose starting-state force evaluation uses the wall's rate at time t."""
    from .schedule import RotationSchedule

    f = float(RotationSchedule.from_config(cfg.rotation).frequency(t))
    return cfg.replace(**{"rotation.kind": "constant", "rotation.frequency": f})


def reseed_state(cfg, ck: dict, *, q: float, amplitude: float, phase=None, max_sweeps: int = MAX_SWEEPS):
    """(new full state, record) for the checkpoint dict ``ck`` (``dem_drum.dem.io.read_checkpoint``)
    of a run with config ``cfg``: the mode q [1/m] imposed with relative amplitude ``amplitude``
    and phase ``phase`` (default: the state's own phase of q), as the module docstring says.
    The record holds the amplitudes and phases before and after, the largest axial shift, the
    relaxation's sweeps and overlaps."""
    from .factory import make_engine

    if not cfg.tube.periodic:
        raise InputError("tube.periodic: a mode can be imposed on a periodic section only")
    L, R = float(cfg.tube.length), float(cfg.tube.radius)
    n_mode = q * L / (2.0 * math.pi)
    if abs(n_mode - round(n_mode)) > 1e-6 * max(1.0, n_mode) or round(n_mode) < 1:
        raise InputError(f"--q: {q:g} 1/m does not fit the periodic length {L:g} m")
    old = ck["state"]
    pos = np.array(old["position"], dtype=np.float64)
    radius = np.asarray(old["radius"], dtype=np.float64)
    z0 = np.mod(pos[:, 2], L)
    a0, psi0 = mode_of(z0, q)
    phi = psi0 if phase is None else float(phase)
    if not math.isfinite(phi):
        raise InputError(f"--phase: must be finite, got {phase!r}")
    new = pos.copy()
    new[:, 2] = seed_map(z0, L, q, amplitude, phi)
    shift = new[:, 2] - z0
    shift -= L * np.round(shift / L)
    pressed = int(np.count_nonzero(np.hypot(pos[:, 0], pos[:, 1]) + radius > R))
    ov_before = max_pair_overlap(pos, radius, R, L)
    tol = max(ov_before, OVERLAP_FLOOR * float(radius.min()))
    ov_mapped = max_pair_overlap(new, radius, R, L)
    new, sweeps, ov_after = relax_overlaps(new, radius, R=R, L=L, roughness=float(cfg.tube.roughness),
                                           tolerance=tol, max_sweeps=max_sweeps)
    a1, psi1 = mode_of(new[:, 2], q)
    t = float(ck["t"])
    eng = make_engine(_eval_config(cfg, t), len(radius), arch="cpu")
    eng.set_state({"position": new, "velocity": np.asarray(old["velocity"], dtype=np.float64),
                   "angular_velocity": np.asarray(old["angular_velocity"], dtype=np.float64), "radius": radius})
    state = eng.get_state()
    # the wall's and plugs' springs, kept bead by bead (internal arrays are in slot order)
    slot_old = np.asarray(old["slot_bead"], dtype=np.int64) if "slot_bead" in old else np.arange(len(radius))
    slot_new = np.asarray(state["slot_bead"], dtype=np.int64)
    for key in ("wall_history", "plug_history"):
        h_old = np.asarray(old[key], dtype=np.float64)
        by_bead = np.empty_like(h_old)
        by_bead[slot_old] = h_old
        state[key] = by_bead[slot_new].reshape(np.shape(state[key]))
    for key in ("step", "last_omega_fluid", "rebuilds", "sorts", "dt"):
        if key in old:
            state[key] = old[key]
    if "fluid" in old:
        state["fluid"] = old["fluid"]
    record = {
        "reseed_mode": int(round(n_mode)), "reseed_q_per_m": float(q), "reseed_amplitude": float(amplitude),
        "reseed_phase": float(phi), "reseed_t": t, "reseed_step": int(ck["step"]),
        "reseed_amplitude_before": a0, "reseed_phase_before": psi0,
        "reseed_amplitude_after": a1, "reseed_phase_after": psi1,
        "reseed_max_shift_m": float(np.max(np.abs(shift))),
        "reseed_overlap_before_m": ov_before, "reseed_overlap_mapped_m": ov_mapped,
        "reseed_overlap_after_m": ov_after, "reseed_overlap_tolerance_m": tol, "reseed_sweeps": int(sweeps),
        "reseed_pressed_beads": pressed,
    }
    log.info("mode %d (q = %.6g 1/m): A %.4g -> %.4g (requested +%.4g), %d relaxation sweeps, largest "
             "overlap %.3g -> %.3g m", record["reseed_mode"], q, a0, a1, amplitude, sweeps, ov_mapped, ov_after)
    return state, record


def reseed_checkpoint(src, out, *, q: float | None = None, mode: int | None = None, amplitude: float,
                      phase=None, overwrite: bool = False, max_sweeps: int = MAX_SWEEPS) -> dict:
    """Read the checkpoint ``src``, impose the mode (``mode`` n, q = 2πn/L, or ``q`` [1/m]) and
    write the new checkpoint ``out`` atomically (never over ``src``; over an existing ``out``
    only with ``overwrite``).  Returns the record of :func:`reseed_state` plus ``reseeded_from``."""
    import pathlib

    from ..config import config_from_dict, yaml_load
    from .io import read_checkpoint, write_checkpoint

    src, out = pathlib.Path(src), pathlib.Path(out)
    if not src.exists():
        raise InputError(f"{src}: no such checkpoint")
    if out.exists() and out.resolve() == src.resolve():
        raise InputError(f"{out}: is the source checkpoint; write the seeded state to another file")
    if out.exists() and not overwrite:
        raise InputError(f"{out}: exists; give --overwrite to replace it")
    if (q is None) == (mode is None):
        raise InputError("--mode/--q: give exactly one of them")
    ck = read_checkpoint(src)
    cfg = config_from_dict(yaml_load(ck["config_yaml"]), f"{src}:config_yaml")
    if mode is not None:
        if int(mode) != mode or mode < 1:
            raise InputError(f"--mode: must be an integer >= 1, got {mode!r}")
        q = 2.0 * math.pi * int(mode) / cfg.tube.length
    if not (math.isfinite(q) and q > 0):
        raise InputError(f"--q: must be positive, got {q!r}")
    state, record = reseed_state(cfg, ck, q=float(q), amplitude=amplitude, phase=phase, max_sweeps=max_sweeps)
    record["reseeded_from"] = str(src)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_checkpoint(out, state, step=ck["step"], t=ck["t"], dt=ck["dt"], cfg=cfg, extra=record)
    return record
