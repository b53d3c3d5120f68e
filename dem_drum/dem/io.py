"""HDF5 output (schema version 1, ``docs/hdf5_schema.md``), checkpoints, and VTU/XDMF export.

* :class:`OutputWriter` — the run's ``OUT.h5``: root attributes (schema, version, resolved
  config as YAML, …), ``/timeseries`` (one row per output instant; every dataset resizable
  along axis 0 and chunked; ``t`` and ``step`` are HDF5 dimension scales attached to axis 0 of
  the others), ``/snapshots`` (bead positions/velocities, float32).  ``mode="append"`` reopens
  an existing file for ``--resume`` and drops the rows written after the checkpoint.  The root
  attribute ``complete`` is False while a run is in progress and set True when it finishes.
* :func:`write_checkpoint` / :func:`read_checkpoint` — ``OUT.ckpt.h5``: the engine's full state
  (``Engine.get_state()``, every array stored with its exact dtype, so a restart is
  bit-identical), simulated time, step, time step, the schedule position (the schedule is a
  function of t, so step and t pin it down) and the config.  Written atomically: a temporary
  file in the same directory, then ``os.replace`` — a crash mid-write leaves the previous
  checkpoint intact.
* :func:`read_output` — a dict of numpy arrays (``timeseries``, ``snapshots``, ``attrs``) and
  ``config`` (a :class:`~dem_drum.config.Config`).
* :func:`export_vtk` — one ``.vtu`` per snapshot (meshio; points with ``radius``, ``velocity``
  and ``speed`` point data), a ``.pvd`` collection of them and an ``.xdmf`` time series that
  reads the snapshots straight from ``OUT.h5`` — open either in ParaView.

A missing file, a file that is not a dem_drum output or a schema-version mismatch raise
:class:`~dem_drum.errors.InputError` (exit status 2).
"""

from __future__ import annotations

import datetime as _dt
import logging
import os
import pathlib
from typing import Optional, Union
from xml.sax.saxutils import quoteattr

import numpy as np

from .. import __version__
from ..errors import InputError

__all__ = ["SCHEMA", "SCHEMA_VERSION", "CHECKPOINT_SCHEMA", "OutputWriter", "write_checkpoint", "read_checkpoint",
           "read_output", "export_vtk", "checkpoint_path", "config_path", "axial_profile"]

log = logging.getLogger(__name__)

SCHEMA = "dem_drum.output"
SCHEMA_VERSION = 1
CHECKPOINT_SCHEMA = "dem_drum.checkpoint"
CHECKPOINT_VERSION = 1

PathLike = Union[str, os.PathLike]

#: time-series datasets beyond t/step: name -> (dtype, description)
_SERIES = {
    "frequency": (np.float64, "tube rotation frequency f(t) [Hz]"),
    "fluid_frequency": (np.float64, "fluid solid-body rotation frequency ω_f/2π [Hz] (= frequency for rigid rotation)"),
    "kinetic_energy": (np.float64, "translational + rotational kinetic energy, lab frame [J]"),
    "max_overlap": (np.float64, "largest bead–bead or bead–wall overlap [m]"),
    "contact_count": (np.int64, "number of bead–bead contacts"),
    "wall_contact_count": (np.int64, "number of beads touching the wall (−1: not reported by the engine)"),
    "mean_wall_gap": (np.float64, "mean surface-to-wall gap R − |x_⊥| − r [m]"),
}


def checkpoint_path(out_path: PathLike) -> pathlib.Path:
    """``OUT.ckpt.h5`` for ``OUT.h5``."""
    p = pathlib.Path(out_path)
    return p.with_name(p.stem + ".ckpt.h5") if p.suffix == ".h5" else p.with_name(p.name + ".ckpt.h5")


def config_path(out_path: PathLike) -> pathlib.Path:
    """``OUT.yaml`` (the resolved config next to ``OUT.h5``)."""
    p = pathlib.Path(out_path)
    return p.with_name(p.stem + ".yaml") if p.suffix == ".h5" else p.with_name(p.name + ".yaml")


def axial_profile(z: np.ndarray, length: float, bins: int, periodic: bool) -> np.ndarray:
    """Bead counts in ``bins`` equal axial bins over [0, L] as stored in the output (int32):
    :func:`dem_drum.analysis.axial_profile` (one binning rule, the stored ``bin_edges``;
    periodic z wrapped into [0, L), between plugs z outside [0, L] — rounding only — counted in
    the end bins)."""
    from ..analysis import axial_profile as _profile

    return _profile(z, length, bins, periodic=periodic).astype(np.int32)


def _h5py():
    import h5py

    return h5py


def _open_checked(path: PathLike, mode: str, schema: str, version: int):
    h5py = _h5py()
    path = pathlib.Path(path)
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if path.is_dir():
        raise InputError(f"{path}: is a directory, not an HDF5 file")
    try:
        f = h5py.File(path, mode)
    except OSError as e:
        raise InputError(f"{path}: not an HDF5 file ({e.__class__.__name__})") from None
    got = f.attrs.get("schema")
    if isinstance(got, bytes):
        got = got.decode()
    if got != schema:
        f.close()
        raise InputError(f"{path}: not a {schema} file (schema attribute {got!r})")
    ver = int(f.attrs.get("schema_version", -1))
    if ver != version:
        f.close()
        raise InputError(f"{path}: {schema} schema version {ver}, this dem_drum reads version {version}")
    return f


# ------------------------------------------------------------------------------------------
# the output file
# ------------------------------------------------------------------------------------------


#: the coupled fluid's time series (``fluid_series``): name, unit, description
_FLUID_SERIES = (
    ("kinetic_energy", "J", "(rho/2) integral of |u|^2 over the tube: the water's motion relative to rigid rotation"),
    ("wall_axial_velocity_rms", "m/s", "rms over theta and z of u_z at the node nearest one bead radius from the wall"),
    ("axial_momentum", "kg m/s", "rho integral of u_z"),
    ("fluid_dt", "s", "the water's step (the sub-cycling's, as it stood at this row); NaN in rows written "
                      "before the file recorded it"),
)


class OutputWriter:
    """Writer for ``OUT.h5`` (schema version 1).

    ``mode="create"`` makes a new file (refuses an existing one: the runner decides about
    overwriting before); ``mode="append"`` reopens one for a resume and, when ``truncate_step``
    is given, drops time-series rows and snapshots with a step beyond it.
    """

    def __init__(self, path: PathLike, cfg=None, radius: Optional[np.ndarray] = None, *, mode: str = "create",
                 dt: Optional[float] = None, truncate_step: Optional[int] = None, attrs: Optional[dict] = None,
                 fluid_grid: Optional[tuple] = None):
        h5py = _h5py()
        self.path = pathlib.Path(path)
        if mode == "create":
            from ..config import dump_config

            if cfg is None or radius is None:
                raise ValueError("create mode needs cfg and radius")
            try:
                self.f = h5py.File(self.path, "w-")
            except (OSError, FileExistsError) as e:
                raise InputError(f"{self.path}: cannot create ({e})") from None
            radius = np.asarray(radius, dtype=np.float64)
            n = len(radius)
            bins = cfg.output.bins
            a = self.f.attrs
            a["schema"] = SCHEMA
            a["schema_version"] = SCHEMA_VERSION
            a["dem_drum_version"] = __version__
            a["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            a["config_yaml"] = dump_config(cfg)
            a["n_beads"] = n
            a["tube_radius"] = cfg.tube.radius
            a["tube_length"] = cfg.tube.length
            a["periodic"] = bool(cfg.tube.periodic)
            a["complete"] = False
            if dt is not None:
                a["dt"] = float(dt)
            for k, v in (attrs or {}).items():
                a[k] = v
            ts = self.f.create_group("timeseries")
            t = ts.create_dataset("t", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
            step = ts.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
            t.attrs["units"] = "s"
            t.make_scale("t")
            step.make_scale("step")
            for name, (dtype, desc) in _SERIES.items():
                ds = ts.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(1024,))
                ds.attrs["description"] = desc
                ds.dims[0].attach_scale(t)
                ds.dims[0].attach_scale(step)
            prof = ts.create_dataset("profile", shape=(0, bins), maxshape=(None, bins), dtype=np.int32,
                                     chunks=(max(1, min(256, 65536 // bins)), bins))
            prof.attrs["bin_edges"] = np.linspace(0.0, cfg.tube.length, bins + 1)
            prof.attrs["length"] = cfg.tube.length
            prof.attrs["description"] = "bead counts in equal axial bins over [0, L]"
            prof.dims[0].attach_scale(t)
            prof.dims[0].attach_scale(step)
            sn = self.f.create_group("snapshots")
            st = sn.create_dataset("t", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(64,))
            ss = sn.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(64,))
            st.make_scale("t")
            ss.make_scale("step")
            for name, unit in (("position", "m"), ("velocity", "m/s")):
                ds = sn.create_dataset(name, shape=(0, n, 3), maxshape=(None, n, 3), dtype=np.float32,
                                       chunks=(1, max(n, 1), 3))
                ds.attrs["units"] = unit
                ds.dims[0].attach_scale(st)
                ds.dims[0].attach_scale(ss)
            sn.create_dataset("radius", data=radius).attrs["units"] = "m"
            if fluid_grid is not None:
                self._create_fluid(fluid_grid)
        elif mode == "append":
            self.f = _open_checked(self.path, "r+", SCHEMA, SCHEMA_VERSION)
            self.f.attrs["complete"] = False
            if cfg is not None:  # a resume may change RESUME_MUTABLE keys (a longer duration): store what runs now
                from ..config import dump_config

                self.f.attrs["config_yaml"] = dump_config(cfg)
            if "fluid_series" in self.f:
                for name, unit, desc in _FLUID_SERIES:
                    if name not in self.f["fluid_series"]:
                        self._fluid_series_dataset(name, unit, desc)
            if truncate_step is not None:
                self.truncate_after(truncate_step)
        else:
            raise ValueError(f"mode must be 'create' or 'append', not {mode!r}")
        self.bins = self.f["timeseries/profile"].shape[1]
        self.n = self.f["snapshots/position"].shape[1]

    def _create_fluid(self, grid) -> None:
        """The coupled fluid's groups (``fluid.model`` other than rigid): ``fluid_series`` (at the
        time-series cadence) and ``fluid_snapshots`` (at the snapshot cadence), on the solver's
        grid ``(r, theta, z)`` [m, rad, m]."""
        r, th, z = (np.asarray(a, dtype=np.float64) for a in grid)
        fs = self.f.create_group("fluid_series")
        t = fs.create_dataset("t", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(1024,))
        st = fs.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(1024,))
        t.attrs["units"] = "s"
        t.make_scale("t")
        st.make_scale("step")
        for name, unit, desc in _FLUID_SERIES:
            self._fluid_series_dataset(name, unit, desc)
        g = self.f.create_group("fluid_snapshots")
        for name, a, unit in (("r", r, "m"), ("theta", th, "rad"), ("z", z, "m")):
            g.create_dataset(name, data=a).attrs["units"] = unit
        t = g.create_dataset("t", shape=(0,), maxshape=(None,), dtype=np.float64, chunks=(64,))
        st = g.create_dataset("step", shape=(0,), maxshape=(None,), dtype=np.int64, chunks=(64,))
        t.make_scale("t")
        st.make_scale("step")
        nr, nt, nz = r.size, th.size, z.size
        for name, shape, desc in (
                ("velocity", (3, nr, nt, nz), "u (u_r, u_theta, u_z) relative to rigid rotation, tube frame"),
                ("mean_velocity", (3, nr, nz), "u averaged over theta"),
                ("volume_fraction", (nr, nt, nz), "bead volume fraction (beads spread with the coupling kernel)")):
            ds = g.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape, dtype=np.float32,
                                  chunks=(1,) + shape)
            ds.attrs["units"] = "" if name == "volume_fraction" else "m/s"
            ds.attrs["description"] = desc
            ds.dims[0].attach_scale(t)
            ds.dims[0].attach_scale(st)

    def _fluid_series_dataset(self, name: str, unit: str, desc: str) -> None:
        """A ``fluid_series`` column as long as its ``t`` (NaN-filled: a file written by a version
        without it, appended to by a resume), with t and step as its scales."""
        fs = self.f["fluid_series"]
        n = fs["t"].shape[0]
        ds = fs.create_dataset(name, shape=(n,), maxshape=(None,), dtype=np.float64, chunks=(1024,),
                               fillvalue=np.nan)
        ds.attrs["units"], ds.attrs["description"] = unit, desc
        ds.dims[0].attach_scale(fs["t"])
        ds.dims[0].attach_scale(fs["step"])

    def append_fluid_row(self, t: float, step: int, values: dict) -> None:
        """One row of ``fluid_series`` (keys of :data:`_FLUID_SERIES`)."""
        fs = self.f["fluid_series"]
        self._grow(fs["t"], float(t))
        self._grow(fs["step"], int(step))
        for name, _, _ in _FLUID_SERIES:
            self._grow(fs[name], float(values[name]))

    def append_fluid_snapshot(self, t: float, step: int, velocity, volume_fraction) -> None:
        """One ``fluid_snapshots`` entry: u (3, nr, nθ, nz) and the beads' volume fraction."""
        g = self.f["fluid_snapshots"]
        u = np.asarray(velocity, dtype=np.float32)
        self._grow(g["t"], float(t))
        self._grow(g["step"], int(step))
        self._grow(g["velocity"], u)
        self._grow(g["mean_velocity"], u.mean(axis=2))
        self._grow(g["volume_fraction"], np.asarray(volume_fraction, dtype=np.float32))

    @property
    def has_fluid(self) -> bool:
        return "fluid_series" in self.f

    # --------------------------------------------------------------------------------------
    def _grow(self, ds, value) -> None:
        i = ds.shape[0]
        ds.resize(i + 1, axis=0)
        ds[i] = value

    def append_row(self, t: float, step: int, frequency: float, profile: np.ndarray, observables: dict,
                   fluid_frequency: Optional[float] = None) -> None:
        """One time-series row.  ``observables``: kinetic_energy, max_overlap, contact_count,
        mean_wall_gap (as returned by ``Engine.observables()``)."""
        ts = self.f["timeseries"]
        self._grow(ts["t"], float(t))
        self._grow(ts["step"], int(step))
        self._grow(ts["frequency"], float(frequency))
        self._grow(ts["fluid_frequency"], float(frequency if fluid_frequency is None else fluid_frequency))
        for k in ("kinetic_energy", "max_overlap", "contact_count", "mean_wall_gap"):
            self._grow(ts[k], observables[k])
        self._grow(ts["wall_contact_count"], observables.get("wall_contact_count", -1))
        prof = np.asarray(profile, dtype=np.int32)
        if prof.shape != (self.bins,):
            raise ValueError(f"profile must have {self.bins} bins, got {prof.shape}")
        self._grow(ts["profile"], prof)

    def append_snapshot(self, t: float, step: int, position: np.ndarray, velocity: np.ndarray) -> None:
        """One bead snapshot (stored as float32)."""
        sn = self.f["snapshots"]
        self._grow(sn["t"], float(t))
        self._grow(sn["step"], int(step))
        self._grow(sn["position"], np.asarray(position, dtype=np.float32))
        self._grow(sn["velocity"], np.asarray(velocity, dtype=np.float32))

    def truncate_after(self, step: int, groups=("timeseries", "snapshots")) -> None:
        """Drop time-series rows and snapshots whose step exceeds ``step`` (they were written
        after the checkpoint a resume starts from)."""
        groups = tuple(groups) + tuple("fluid_series" if g == "timeseries" else "fluid_snapshots"
                                       for g in groups if ("fluid_series" in self.f))
        for grp in groups:
            g = self.f[grp]
            steps = g["step"][...]
            keep = int(np.searchsorted(steps, step, side="right"))
            if keep < len(steps):
                log.info("%s: dropping %d %s rows after step %d", self.path, len(steps) - keep, grp, step)
                for name, ds in g.items():
                    if isinstance(ds, type(g)):
                        continue
                    if name != "radius" and ds.shape and ds.maxshape[0] is None:
                        ds.resize(keep, axis=0)

    @property
    def last_step(self) -> Optional[int]:
        s = self.f["timeseries/step"]
        return int(s[-1]) if s.shape[0] else None

    def flush(self) -> None:
        self.f.flush()

    def close(self, complete: bool = False) -> None:
        if self.f:
            if complete:
                self.f.attrs["complete"] = True
                self.f.attrs["finished"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            self.f.close()
            self.f = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close(False)


# ------------------------------------------------------------------------------------------
# reading
# ------------------------------------------------------------------------------------------


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    if isinstance(v, np.generic):
        return v.item()
    return v


def read_output(path: PathLike, snapshots: bool = True) -> dict:
    """Read ``OUT.h5`` into ``dict(attrs, config, timeseries, snapshots, fluid_series,
    fluid_snapshots)`` (numpy arrays under the schema's names; ``config`` a Config; the fluid
    groups empty for a rigid-fluid run).  ``snapshots=False`` skips the bead and the fluid's
    field arrays."""
    from ..config import config_from_dict
    import yaml

    with _open_checked(path, "r", SCHEMA, SCHEMA_VERSION) as f:
        attrs = {k: _attr(v) for k, v in f.attrs.items()}
        ts = {k: f["timeseries"][k][...] for k in f["timeseries"]}
        ts_attrs = {k: _attr(v) for k, v in f["timeseries/profile"].attrs.items()
                    if k in ("bin_edges", "length")}
        sn = {}
        for k in f["snapshots"]:
            if k in ("position", "velocity") and not snapshots:
                continue
            sn[k] = f["snapshots"][k][...]
        fs = {k: f["fluid_series"][k][...] for k in f["fluid_series"]} if "fluid_series" in f else {}
        fsn = {}
        if "fluid_snapshots" in f:
            for k in f["fluid_snapshots"]:
                if k in ("velocity", "volume_fraction") and not snapshots:
                    continue
                fsn[k] = f["fluid_snapshots"][k][...]
    ts["bin_edges"] = np.asarray(ts_attrs.get("bin_edges"))
    try:
        cfg = config_from_dict(yaml.safe_load(attrs["config_yaml"]), f"{path}:config_yaml")
    except Exception as e:  # noqa: BLE001 - a config this version cannot read is an input error
        raise InputError(f"{path}: stored config cannot be loaded: {e}") from None
    return dict(attrs=attrs, config=cfg, timeseries=ts, snapshots=sn, fluid_series=fs, fluid_snapshots=fsn)


# ------------------------------------------------------------------------------------------
# checkpoints
# ------------------------------------------------------------------------------------------


def _write_tree(group, d: dict) -> None:
    for k, v in d.items():
        k = str(k)
        if isinstance(v, dict):
            _write_tree(group.create_group(k), v)
        elif isinstance(v, str):
            group.attrs[k] = v
        elif v is None:
            group.attrs[k] = "__none__"
        else:
            a = np.asarray(v)
            # large arrays losslessly compressed (lzf + shuffle: the contact-history arrays are
            # mostly zeros; 343k beads: 235 MB -> 36 MB for ~2 s); small ones stored plainly
            kw = dict(compression="lzf", shuffle=True) if a.nbytes > (1 << 20) and a.ndim > 0 else {}
            group.create_dataset(k, data=a, **kw)


def _read_tree(group) -> dict:
    h5py = _h5py()
    out = {}
    for k, v in group.items():
        if isinstance(v, h5py.Group):
            out[k] = _read_tree(v)
        else:
            a = v[()]
            out[k] = a if isinstance(a, np.ndarray) else np.asarray(a)
    for k, v in group.attrs.items():
        v = _attr(v)
        out[k] = None if v == "__none__" else v
    return out


def write_checkpoint(path: PathLike, state: dict, *, step: int, t: float, dt: float, cfg, extra: Optional[dict] = None) -> pathlib.Path:
    """Write a checkpoint atomically (temp file in the same directory + ``os.replace``).
    ``state`` is ``Engine.get_state()`` (nested dicts of arrays allowed; dtypes kept)."""
    from ..config import dump_config

    h5py = _h5py()
    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with h5py.File(tmp, "w") as f:
            a = f.attrs
            a["schema"] = CHECKPOINT_SCHEMA
            a["schema_version"] = CHECKPOINT_VERSION
            a["dem_drum_version"] = __version__
            a["created"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
            a["step"] = int(step)
            a["t"] = float(t)
            a["dt"] = float(dt)
            a["config_yaml"] = dump_config(cfg)
            for k, v in (extra or {}).items():
                a[k] = v
            _write_tree(f.create_group("state"), state)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_checkpoint(path: PathLike) -> dict:
    """``dict(state, step, t, dt, config_yaml, attrs)`` from a checkpoint file."""
    with _open_checked(path, "r", CHECKPOINT_SCHEMA, CHECKPOINT_VERSION) as f:
        attrs = {k: _attr(v) for k, v in f.attrs.items()}
        state = _read_tree(f["state"])
    return dict(state=state, step=int(attrs["step"]), t=float(attrs["t"]), dt=float(attrs["dt"]),
                config_yaml=attrs["config_yaml"], attrs=attrs)


# ------------------------------------------------------------------------------------------
# export for ParaView
# ------------------------------------------------------------------------------------------


def _xdmf(h5name: str, times: np.ndarray, n: int) -> str:
    grids = []
    for i, t in enumerate(times):
        def slab(ds):
            return (f'<DataItem ItemType="HyperSlab" Dimensions="1 {n} 3" Type="HyperSlab">'
                    f'<DataItem Dimensions="3 3" Format="XML">{i} 0 0 1 1 1 1 {n} 3</DataItem>'
                    f'<DataItem Dimensions="{len(times)} {n} 3" NumberType="Float" Precision="4" Format="HDF">'
                    f'{h5name}:/snapshots/{ds}</DataItem></DataItem>')
        grids.append(
            f'<Grid Name="snapshot_{i:05d}" GridType="Uniform"><Time Value="{float(t)!r}"/>'
            f'<Topology TopologyType="Polyvertex" NumberOfElements="{n}" NodesPerElement="1"/>'
            f'<Geometry GeometryType="XYZ">{slab("position")}</Geometry>'
            f'<Attribute Name="velocity" AttributeType="Vector" Center="Node">{slab("velocity")}</Attribute>'
            f'<Attribute Name="radius" AttributeType="Scalar" Center="Node">'
            f'<DataItem Dimensions="{n}" NumberType="Float" Precision="8" Format="HDF">{h5name}:/snapshots/radius'
            f'</DataItem></Attribute></Grid>')
    return ('<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n<Xdmf Version="3.0">\n<Domain>\n'
            '<Grid Name="beads" GridType="Collection" CollectionType="Temporal">\n' + "\n".join(grids) +
            '\n</Grid>\n</Domain>\n</Xdmf>\n')


def export_vtk(h5path: PathLike, outdir: Optional[PathLike] = None, overwrite: bool = False) -> dict:
    """Write ``OUTDIR/<stem>_NNNNN.vtu`` (one per snapshot), ``OUTDIR/<stem>.pvd`` and
    ``OUTDIR/<stem>.xdmf`` (which reads the snapshots from ``h5path`` by relative path).
    ``outdir`` defaults to ``<stem>_vtk`` next to the file.  Refuses to overwrite existing
    files unless ``overwrite``.  Returns ``dict(vtu=[paths], pvd=path, xdmf=path)``."""
    import meshio

    h5path = pathlib.Path(h5path)
    data = read_output(h5path)
    sn = data["snapshots"]
    times = sn["t"]
    if len(times) == 0:
        raise InputError(f"{h5path}: holds no snapshots (output.snapshot_cadence longer than the run?)")
    stem = h5path.stem
    outdir = pathlib.Path(outdir) if outdir is not None else h5path.with_name(stem + "_vtk")
    outdir.mkdir(parents=True, exist_ok=True)
    names = [outdir / f"{stem}_{i:05d}.vtu" for i in range(len(times))]
    pvd = outdir / f"{stem}.pvd"
    xdmf = outdir / f"{stem}.xdmf"
    if not overwrite:
        existing = [p for p in names + [pvd, xdmf] if p.exists()]
        if existing:
            raise InputError(f"{existing[0]}: exists (give --overwrite to replace it)")
    radius = sn["radius"]
    n = len(radius)
    cells = [("vertex", np.arange(n, dtype=np.int64).reshape(-1, 1))]
    for i, p in enumerate(names):
        pos = np.asarray(sn["position"][i], dtype=np.float64)
        vel = np.asarray(sn["velocity"][i], dtype=np.float64)
        mesh = meshio.Mesh(pos, cells, point_data={"radius": radius, "velocity": vel,
                                                   "speed": np.linalg.norm(vel, axis=1)})
        mesh.write(p, file_format="vtu")
    _pvd(pvd, times, names)
    rel = os.path.relpath(h5path.resolve(), outdir.resolve())
    xdmf.write_text(_xdmf(rel, times, n), encoding="utf-8")
    log.info("exported %d snapshots of %d beads to %s", len(times), n, outdir)
    out = dict(vtu=names, pvd=pvd, xdmf=xdmf)
    if data.get("fluid_snapshots", {}).get("velocity") is not None:
        out.update(_export_water(data, outdir, stem, overwrite))
    return out


def _pvd(path, times, files) -> None:
    entries = "\n".join(f'    <DataSet timestep={quoteattr(repr(float(t)))} group="" part="0" file={quoteattr(p.name)}/>'
                        for t, p in zip(times, files))
    path.write_text('<?xml version="1.0"?>\n<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">\n'
                    f'  <Collection>\n{entries}\n  </Collection>\n</VTKFile>\n', encoding="utf-8")


def _export_water(data, outdir, stem, overwrite) -> dict:
    """The coupled water at its snapshots: ``<stem>_water_NNNNN.vtu`` (the solver's nodes as points,
    in the lab frame at the snapshot's wall angle, with ``velocity`` — the lab-frame water velocity
    ω_w ẑ × x + Q(φ)u —, ``u_relative`` — Q(φ)u, the motion relative to rigid rotation with the
    tube — and ``volume_fraction``) and ``<stem>_water.pvd``."""
    import meshio

    from .schedule import RotationSchedule

    g = data["fluid_snapshots"]
    times = np.asarray(g["t"])
    names = [outdir / f"{stem}_water_{i:05d}.vtu" for i in range(len(times))]
    pvd = outdir / f"{stem}_water.pvd"
    if not overwrite:
        existing = [p for p in names + [pvd] if p.exists()]
        if existing:
            raise InputError(f"{existing[0]}: exists (give --overwrite to replace it)")
    sched = RotationSchedule.from_config(data["config"].rotation)
    r, th, z = (np.asarray(g[k], dtype=np.float64) for k in ("r", "theta", "z"))
    R3, T3, Z3 = np.meshgrid(r, th, z, indexing="ij")
    cells = [("vertex", np.arange(R3.size, dtype=np.int64).reshape(-1, 1))]
    for i, p in enumerate(names):
        phi, om = float(sched.angle(times[i])), float(sched.omega(times[i]))
        ang = T3 + phi                                     # azimuth of the node in the lab
        u = np.asarray(g["velocity"][i], dtype=np.float64)
        c, s_ = np.cos(ang), np.sin(ang)
        ux = u[0] * c - u[1] * s_
        uy = u[0] * s_ + u[1] * c
        pts = np.column_stack([(R3 * c).ravel(), (R3 * s_).ravel(), Z3.ravel()])
        rel = np.column_stack([ux.ravel(), uy.ravel(), u[2].ravel()])
        lab = rel + np.column_stack([-om * pts[:, 1], om * pts[:, 0], np.zeros(len(pts))])
        pd = {"velocity": lab, "u_relative": rel}
        if "volume_fraction" in g:
            pd["volume_fraction"] = np.asarray(g["volume_fraction"][i], dtype=np.float64).ravel()
        meshio.Mesh(pts, cells, point_data=pd).write(p, file_format="vtu")
    _pvd(pvd, times, names)
    log.info("exported %d snapshots of the water (%d nodes) to %s", len(times), R3.size, outdir)
    return dict(water_vtu=names, water_pvd=pvd)
