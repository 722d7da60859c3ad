"""Results of a batch and their HDF5 form (dimension scales, `units` on every dataset, provenance).

`write_results` / `open_results` are symmetric; the file opens as it is with
`xarray.open_dataset(path, engine="h5netcdf")`. Files are written to a temporary name and renamed into
place, so a failed or interrupted write never leaves a damaged results file.
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import h5py
import numpy as np

from ..errors import FileError
from ..numerics.buckling import FLAG_MEANINGS, FLAG_VALUES, SUMMARY_KEYS, buckling_data
from .files import atomic_path, check_writable

if TYPE_CHECKING:
    from ..model.case import Case

FORMAT = "wormti-results"
FORMAT_VERSION = 5
"""2, 3, 4, 5: add the datasets of ADDED (older files open with them NaN); 4: the rotation's (ROTATION_DATASETS), 5:
its start and ramp (ROTATION_TIMING)."""

# dataset -> (dims, units, long name)
SCHEMA: dict[str, tuple[tuple[str, ...], str, str]] = {
    "wob_n": (("instance", "time_s"), "N", "weight on bit"),
    "top_velocity_m_s": (("instance", "time_s"), "m/s", "velocity of the top of the string (positive downhole)"),
    "top_displacement_m": (("instance", "time_s"), "m", "displacement of the top of the string (positive downhole)"),
    "stuck_fraction": (("instance", "time_s"), "1", "fraction of nodes stuck (v = 0)"),
    "max_velocity_m_s": (("instance", "md_m"), "m/s", "max |v| over [t_on, t_end]"),
    "rms_velocity_m_s": (("instance", "md_m"), "m/s", "RMS velocity over [t_on, t_end]"),
    "max_acceleration_m_s2": (("instance", "md_m"), "m/s2", "max |a| over [t_on, t_end]"),
    "rms_acceleration_m_s2": (("instance", "md_m"), "m/s2", "RMS acceleration over [t_on, t_end]"),
    "max_tension_n": (("instance", "md_m"), "N", "max node tension over [t_on, t_end]"),
    "min_tension_n": (("instance", "md_m"), "N", "min node tension over [t_on, t_end]"),
    "tension_fluctuation_n": (("instance", "md_m"), "N", "max T - min T over the evaluation window"),
    "max_velocity_eval_m_s": (("instance", "md_m"), "m/s", "max |v| over the evaluation window"),
    "rms_velocity_eval_m_s": (("instance", "md_m"), "m/s", "RMS velocity over the evaluation window"),
    "max_acceleration_eval_m_s2": (("instance", "md_m"), "m/s2", "max |a| over the evaluation window"),
    "rms_acceleration_eval_m_s2": (("instance", "md_m"), "m/s2", "RMS acceleration over the evaluation window"),
    "max_tension_eval_n": (("instance", "md_m"), "N", "max node tension over the evaluation window"),
    "min_tension_eval_n": (("instance", "md_m"), "N", "min node tension over the evaluation window"),
    "effective_friction": (("instance", "md_m"), "1",
                           "effective axial friction over the evaluation window: sum of axial friction / sum of "
                           "contact force (a turning string: the axial component of the wall friction)"),
    "buckling_state": (("instance", "md_m"), "1",
                       "buckling state of the node at the evaluation window's minimum tension (-1: no node)"),
    "sinusoidal_critical_n": (("instance", "md_m"), "N", "critical compression for sinusoidal buckling"),
    "helical_critical_n": (("instance", "md_m"), "N", "critical compression for helical buckling"),
    "yield_force_n": (("instance", "md_m"), "N", "pipe-body yield force"),
    "helical_fraction": (("instance", "md_m"), "1",
                         "fraction of the evaluation window the node spends helically buckled (NaN: not recorded)"),
    "static_tension_n": (("instance", "md_m"), "N", "initial static node tension"),
    "static_normal_force_n_per_m": (("instance", "md_m"), "N/m", "initial static contact force per length"),
    "wob_mean_n": (("instance",), "N", "mean WOB over the evaluation window"),
    "wob_std_n": (("instance",), "N", "standard deviation of WOB over the evaluation window"),
    "wob_min_n": (("instance",), "N", "min WOB over the evaluation window"),
    "wob_max_n": (("instance",), "N", "max WOB over the evaluation window"),
    "delta_wob_n": (("instance",), "N", "mean WOB gain against the instance's tools-off baseline"),
    "wob_drift_n": (("instance",), "N", "mean WOB of the evaluation window's second half minus its first half"),
    "steady": (("instance",), "1", "1 when |wob_drift_n| <= max(2 % |wob_mean_n|, 500 N), 0 if not, NaN unknown"),
    "baseline_wob_mean_n": (("instance",), "N", "mean WOB of the instance's tools-off baseline"),
    "max_tension_string_n": (("instance",), "N", "max tension anywhere along the string"),
    "max_tension_fluctuation_n": (("instance",), "N", "largest tension fluctuation along the string"),
    "max_acceleration_string_m_s2": (("instance",), "m/s2", "largest |a| along the string"),
    "max_tension_string_eval_n": (("instance",), "N", "max tension anywhere along the string, evaluation window"),
    "max_acceleration_string_eval_m_s2": (("instance",), "m/s2", "largest |a| along the string, evaluation window"),
    "effective_friction_string": (("instance",), "1", "effective axial friction of the whole string, evaluation "
                                  "window (a turning string: the axial component)"),
    "sinusoidal_length_m": (("instance",), "m", "length buckled sinusoidally (not helically) at the window's "
                            "minimum tension"),
    "helical_length_m": (("instance",), "m", "length buckled helically at the window's minimum tension"),
    "deepest_helical_md_m": (("instance",), "m", "deepest helically buckled node at the window's minimum tension "
                             "(NaN: none)"),
    "max_compression_ratio": (("instance",), "1", "max over the string of the window's largest compression / F_h"),
    "max_yield_ratio": (("instance",), "1", "max over the string of the window's largest |tension| / yield force"),
    "yielded": (("instance",), "1", "1 where the pipe body yields somewhere in the evaluation window"),
    "hook_load_n": (("instance",), "N", "hook load of the initial state: its default top force (negative = a push)"),
    "top_force_n": (("instance",), "N", "top force applied (positive pulls)"),
    "top_displacement_initial_m": (("instance",), "m", "initial static top displacement"),
    "is_baseline": (("instance",), "1", "1 for a tools-off baseline instance"),
    "baseline_index": (("instance",), "1", "instance index of this instance's tools-off baseline"),
    "friction_static": (("instance",), "1", "static friction coefficient"),
    "friction_dynamic": (("instance",), "1", "dynamic friction coefficient"),
    "pressure_amplitude_pa": (("instance",), "Pa", "pulse pressure amplitude P0"),
    "frequency_hz": (("instance",), "Hz", "pulse frequency"),
    "drag_n_s_m2": (("instance",), "N s/m2", "viscous mud drag c"),
    "pulse_speed_m_s": (("instance",), "m/s", "pressure-wave speed in the pipe"),
    "start_s": (("instance",), "s", "pulse generator start t_on"),
    "eval_start_s": (("instance",), "s", "start of the evaluation window (t_on + settle)"),
    "n_shakers": (("instance",), "1", "number of shakers"),
    "shaker_positions_m": (("instance", "shaker"), "m", "shaker centre measured depths (NaN = none)"),
    # the string's rotation (engineering.md §18); NaN for an instance that does not turn
    "surface_torque_n_m": (("instance", "time_s"), "N m", "surface torque: the top drive's torque on the string "
                           "(positive in the sense of positive rotation)"),
    "top_rotation_rad": (("instance", "time_s"), "rad", "rotation of the top of the string since t = 0"),
    "bit_rotation_rad": (("instance", "time_s"), "rad", "angle of the bit relative to the top's initial one: the "
                         "initial twist plus the rotation since t = 0 (the toolface)"),
    "top_omega_rad_s": (("instance", "time_s"), "rad/s", "angular velocity of the top of the string"),
    "bit_omega_rad_s": (("instance", "time_s"), "rad/s", "angular velocity of the bit"),
    "max_omega_rad_s": (("instance", "md_m"), "rad/s", "max |omega| over the evaluation window"),
    "rms_omega_rad_s": (("instance", "md_m"), "rad/s", "RMS angular velocity over the evaluation window"),
    "surface_torque_mean_n_m": (("instance",), "N m", "mean surface torque over the evaluation window"),
    "surface_torque_max_n_m": (("instance",), "N m", "peak surface torque max |M| over the evaluation window"),
    "toolface_excursion_deg": (("instance",), "deg", "toolface excursion at the bit: max |theta_bit - "
                               "theta_bit(window start)| over the evaluation window"),
    "rocking_amplitude_deg": (("instance",), "deg", "rocking amplitude of the top drive (NaN: not rocking)"),
    "rocking_period_s": (("instance",), "s", "rocking period of the top drive (NaN: not rocking)"),
    "rotary_speed_rpm": (("instance",), "1/min", "rotary speed of the top drive under rotation.top = constant "
                         "(drilling.rpm; NaN: not turning at constant speed)"),
    "rotation_start_s": (("instance",), "s", "time the top drive starts to turn (rotation.start_s; NaN: not turning)"),
    "rotation_ramp_s": (("instance",), "s", "time over which the top's speed or rocking amplitude ramps up "
                        "(rotation.ramp_s; NaN: not turning)"),
}
STRING_VARS = {"arrangement": "tool arrangement", "normal_force_sign": "contact-force reading",
               "case_name": "case name", "initial_state": "starting protocol (static_limit or sliding)",
               "rotation_top": "top drive boundary (fixed, constant or rocking)",
               "rotation_bit": "bit's torsional boundary (free, motor or rotating)"}
STRING_DEFAULTS = {"rotation_top": "fixed", "rotation_bit": "free"}
"""The value of a string variable a file written before it was added holds for every instance."""
SCALARS_FOR_SUMMARY = ("wob_mean_n", "wob_std_n", "wob_min_n", "wob_max_n", "delta_wob_n", "baseline_wob_mean_n",
                       "wob_drift_n", "effective_friction_string")
ADDED: dict[str, int] = {k: 2 for k in ("wob_drift_n", "steady", "max_velocity_eval_m_s", "rms_velocity_eval_m_s",
                         "max_acceleration_eval_m_s2", "rms_acceleration_eval_m_s2", "max_tension_eval_n",
                         "min_tension_eval_n", "effective_friction", "max_tension_string_eval_n",
                         "max_acceleration_string_eval_m_s2", "effective_friction_string")}
ADDED.update({k: 3 for k in ("buckling_state", "sinusoidal_critical_n", "helical_critical_n", "yield_force_n",
                             "helical_fraction", *SUMMARY_KEYS)})
ROTATION_SERIES = ("surface_torque_n_m", "top_rotation_rad", "bit_rotation_rad", "top_omega_rad_s", "bit_omega_rad_s")
"""The series of a turning run (`RawRotation`'s fields of the same names)."""
ROTATION_SUMMARY = ("surface_torque_mean_n_m", "surface_torque_max_n_m", "toolface_excursion_deg")
"""The window scalars of a turning instance that `Results.summary` (and `wormti run`) give."""
ROTATION_TIMING = ("rotation_start_s", "rotation_ramp_s")
"""When a turning instance's top starts and how long it ramps (NaN where it does not turn)."""
ROTATION_DATASETS = (*ROTATION_SERIES, "max_omega_rad_s", "rms_omega_rad_s", *ROTATION_SUMMARY,
                     "rocking_amplitude_deg", "rocking_period_s", "rotary_speed_rpm", *ROTATION_TIMING)
"""The datasets of the string's rotation (engineering.md §18): NaN where an instance does not turn. A file of a run
in which nothing turns holds them without storage (HDF5's fill value NaN), so they cost nothing there."""
ADDED.update({k: 4 if k not in ROTATION_TIMING else 5 for k in ROTATION_DATASETS})
# ADDED: datasets added after format version 1 -> the version that added them: a file without them opens with NaN
# (the values were not recorded; written again, a NaN `buckling_state` becomes -1)
INT8 = ("buckling_state", "yielded")
"""Stored as int8 (NaN -> -1)."""


class ResultsError(FileError):
    """A results file that cannot be read; the message says what is wrong."""


@dataclass
class Results:
    """Coordinates `instance` (B,), `time_s` (S,), `md_m` (N,); `data` maps names of SCHEMA to arrays."""

    time_s: np.ndarray
    md_m: np.ndarray
    data: dict[str, np.ndarray]
    strings: dict[str, list[str]]
    attrs: dict[str, Any] = field(default_factory=dict)
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    """Swept keys along `instance` (sweep stores only)."""
    column_values: dict[str, list] = field(default_factory=dict)
    """For list-valued swept keys (stored as indices): the lists the indices point into."""

    @property
    def n_instances(self) -> int:
        return int(self.data["wob_n"].shape[0])

    def __getitem__(self, name: str) -> np.ndarray:
        return self.data[name]

    @classmethod
    def from_raw(cls, batch, raw, baseline_index, elapsed_s: float = float("nan"), arch: str = "cpu") -> Results:
        from ..numerics.outputs import reduce_outputs

        red = reduce_outputs(raw, np.asarray(baseline_index))
        cases = batch.cases
        B = len(cases)
        S = max([len(c.tools.shaker_positions_m) for c in cases] + [1])
        pos = np.full((B, S), np.nan)
        for i, c in enumerate(cases):
            pos[i, : len(c.tools.shaker_positions_m)] = c.tools.shaker_positions_m
        cells = np.stack([g.cell_m for g in batch.grids])
        data = {
            "wob_n": raw.wob_n, "top_velocity_m_s": raw.top_velocity_m_s,
            "top_displacement_m": raw.top_displacement_m, "stuck_fraction": raw.stuck_fraction,
            **{k: v for k, v in red.items()},
            **buckling_data(batch, red),
            "static_tension_n": np.stack([s.node_tension_n for s in batch.statics]),
            "static_normal_force_n_per_m": np.stack([s.normal_force_n for s in batch.statics]) / cells,
            "hook_load_n": batch.hook_load_n, "top_force_n": batch.top_force_n,
            "top_displacement_initial_m": batch.u0_top_m,
            "is_baseline": batch.is_baseline.astype(np.int8), "baseline_index": np.asarray(baseline_index),
            # the case's [friction] (the batch's are per node, engineering.md §13)
            "friction_static": np.array([c.friction.static for c in batch.cases]),
            "friction_dynamic": np.array([c.friction.dynamic for c in batch.cases]),
            "pressure_amplitude_pa": np.array([c.tools.pressure_amplitude_pa if c.tools.active else 0.0
                                               for c in cases]),
            "frequency_hz": np.array([c.tools.frequency_hz for c in cases]),
            "drag_n_s_m2": np.array([c.fluid.drag_n_s_m2 for c in cases]),
            "pulse_speed_m_s": np.array([c.fluid.pulse_speed_m_s for c in cases]),
            "start_s": np.array([c.tools.start_s for c in cases]),
            "eval_start_s": np.array([c.eval_start_s for c in cases]),
            "n_shakers": np.array([len(c.tools.shaker_positions_m) for c in cases], dtype=np.int32),
            "shaker_positions_m": pos,
            **rotation_data(batch, raw),
        }
        strings = {
            "arrangement": [c.tools.arrangement for c in cases],
            "normal_force_sign": [c.friction.normal_force_sign for c in cases],
            "case_name": [c.name for c in cases],
            "initial_state": [c.drilling.initial_state for c in cases],
            "rotation_top": [c.rotation.top for c in cases],
            "rotation_bit": [c.rotation.bit for c in cases],
        }
        time_s = np.arange(batch.n_samples) * batch.output_every * batch.time_step_s
        attrs = {"arch": arch, "elapsed_s": float(elapsed_s), "time_step_s": batch.time_step_s,
                 "friction_law": batch.law}
        grids = [g.s_m for g in batch.grids]
        md = grids[0].copy() if all(np.array_equal(g, grids[0]) for g in grids) else np.stack(grids)
        return cls(time_s=time_s, md_m=md, data=data, strings=strings, attrs=attrs)

    def turns(self, instance: int = 0) -> bool:
        """Whether the instance's string turns (has a torsional state: `model.rotation.Rotation.active`)."""
        from ..model.rotation import Rotation

        top, bit = (self.strings.get(k, [STRING_DEFAULTS[k]] * self.n_instances)[instance]
                    for k in ("rotation_top", "rotation_bit"))
        return Rotation(top=top, bit=bit).active

    def rotation_summary(self, instance: int = 0) -> dict[str, Any]:
        """A turning instance's rotation: the top's and the bit's boundary (with the rocking amplitude and period, or
        the rotary speed), the window's mean and peak surface torque (N m) and the toolface excursion (deg); {} for
        an instance that does not turn."""
        if not self.turns(instance):
            return {}
        top = self.strings["rotation_top"][instance]
        out: dict[str, Any] = {"rotation_top": top, "rotation_bit": self.strings["rotation_bit"][instance]}
        shown = {"rocking": ("rocking_amplitude_deg", "rocking_period_s"), "constant": ("rotary_speed_rpm",)}
        for k in (*shown.get(top, ()), *ROTATION_TIMING, *ROTATION_SUMMARY):
            v = float(self.data[k][instance])
            out[k] = None if np.isnan(v) else v
        # started from the sliding state at rest in rotation: a held top would keep its WOB exactly (tools off, the
        # same surface load), so the rotation's own gain is the tools-off run's WOB over it
        held = (self.strings.get("initial_state", ["static_limit"] * self.n_instances)[instance] == "sliding"
                and float(self.data["top_omega_rad_s"][instance][0]) == 0.0)
        out["held_top_wob_n"] = float(self.data["wob_n"][instance][0]) if held else None
        return out

    def summary(self, instance: int = 0) -> dict[str, float]:
        """Scalars of one instance (N), plus the hook load, the top force applied and the starting protocol; for a
        turning instance also its `rotation_summary`."""
        out: dict = {k: float(self.data[k][instance]) for k in SCALARS_FOR_SUMMARY}
        out["hook_load_n"] = float(self.data["hook_load_n"][instance])
        out["top_force_n"] = float(self.data["top_force_n"][instance])
        out["steady"] = bool(self.data["steady"][instance] == 1)
        out["effective_friction"] = out.pop("effective_friction_string")  # the string's (engineering.md §12)
        out["friction_dynamic"] = float(self.data["friction_dynamic"][instance])
        out["initial_state"] = self.strings.get("initial_state", ["static_limit"] * self.n_instances)[instance]
        for k in SUMMARY_KEYS:  # buckling and yield (engineering.md §14), from the window's tensions
            v = float(self.data[k][instance]) if k in self.data else float("nan")
            out[k] = (None if np.isnan(v) or v < 0 else bool(v)) if k == "yielded" else (None if np.isnan(v) else v)
        if "helical_fraction" in self.data:
            hf = np.asarray(self.data["helical_fraction"][instance], dtype=float)
            out["max_helical_fraction"] = None if np.all(np.isnan(hf)) else float(np.nanmax(hf))
        return {**out, **self.rotation_summary(instance)}


def rotation_data(batch, raw) -> dict[str, np.ndarray]:
    """The ROTATION_DATASETS of a batch run: the series and `numerics.outputs.reduce_rotation`'s reductions of
    `raw.rotation`, and the top's rocking or rotary speed, NaN where an instance does not turn (all of them NaN,
    as read-only views that hold no memory, where the batch has no torsional state)."""
    (B, S), N = raw.wob_n.shape, raw.final_v.shape[1]
    turns = np.array([c.rotation.active for c in batch.cases])
    rot = [c.rotation for c in batch.cases]
    top = np.array([r.top for r in rot])
    out = {"rocking_amplitude_deg": np.where(top == "rocking", np.degrees([r.amplitude_rad for r in rot]), np.nan),
           "rocking_period_s": np.where(top == "rocking", [r.period_s for r in rot], np.nan),
           "rotary_speed_rpm": np.where(top == "constant", [c.drilling.rpm for c in batch.cases], np.nan),
           "rotation_start_s": np.where(turns, [r.start_s for r in rot], np.nan),
           "rotation_ramp_s": np.where(turns, [r.ramp_s for r in rot], np.nan)}
    if raw.rotation is None or not turns.any():
        shapes = {"instance": B, "time_s": S, "md_m": N}
        return {**{k: np.broadcast_to(np.nan, tuple(shapes[d] for d in SCHEMA[k][0]))
                   for k in ROTATION_DATASETS if k not in out}, **out}
    from ..numerics.outputs import reduce_rotation

    rr = raw.rotation
    values = {**{k: getattr(rr, k) for k in ROTATION_SERIES}, **reduce_rotation(rr, raw.n_eval)}
    for k, v in values.items():
        v = np.asarray(v, dtype=float)
        out[k] = np.where(turns.reshape((B,) + (1,) * (v.ndim - 1)), v, np.nan)
    return out



def _write_coord(f: h5py.File, name: str, values: np.ndarray, units: str, long_name: str) -> h5py.Dataset:
    ds = f.create_dataset(name, data=values)
    ds.attrs["units"] = units
    ds.attrs["long_name"] = long_name
    ds.make_scale(name)
    return ds


def _write_var(f: h5py.File, name: str, arr: np.ndarray, dims: tuple[str, ...], units: str, long_name: str,
               scales: dict[str, h5py.Dataset]) -> h5py.Dataset:
    """One data variable with its `units`, `long_name`, dimension scales (large 2-D arrays gzipped) and, for
    `buckling_state`, the CF flag attributes."""
    ds = f.create_dataset(name, data=arr, compression="gzip" if np.ndim(arr) == 2 and np.size(arr) > 4096 else None)
    ds.attrs["units"] = units
    ds.attrs["long_name"] = long_name
    if name == "buckling_state":
        ds.attrs["flag_values"] = FLAG_VALUES
        ds.attrs["flag_meanings"] = FLAG_MEANINGS
    for axis, dim in enumerate(dims):
        ds.dims[axis].attach_scale(scales[dim])
    return ds


def _unrecorded(arr) -> bool:
    """Whether `arr` holds nothing but NaN (a dataset not recorded for any instance)."""
    arr = np.asarray(arr)
    if arr.dtype.kind != "f":
        return False
    if arr.size and all(st == 0 for st in arr.strides):  # a broadcast NaN (`rotation_data`): one value to look at
        return bool(np.isnan(arr.flat[0]))
    return bool(np.isnan(arr).all())


def _write_unrecorded(f: h5py.Group, name: str, shape: tuple[int, ...], dims: tuple[str, ...], units: str,
                      long_name: str, scales: dict[str, h5py.Dataset]) -> None:
    """A dataset with no storage: HDF5 gives its fill value, NaN, for every element (h5py and xarray read NaN)."""
    ds = f.create_dataset(name, shape=shape, dtype="f8", fillvalue=np.nan)
    ds.attrs["units"] = units
    ds.attrs["long_name"] = long_name
    for axis, dim in enumerate(dims):
        ds.dims[axis].attach_scale(scales[dim])


def _write_atomic(path: str | Path, fill) -> Path:
    """Create the HDF5 file at `path` whole or not at all: `fill(h5py.File)` writes a temporary file that is
    then renamed into place (`files.atomic_path`)."""
    path = check_writable(path)
    with atomic_path(path) as tmp, h5py.File(tmp, "w") as f:
        fill(f)
    return path


def _read_checked(path: str | Path, fmt: str, what: str, read):
    """`read(h5py.File)` of a wormti file of format `fmt`; ResultsError naming the file otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ResultsError(f"{what} file {str(path)!r} does not exist")
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != fmt:
                raise ResultsError(f"{str(path)!r} is not a wormti {what} file (no format = {fmt!r} attribute)")
            version = f.attrs.get("format_version", FORMAT_VERSION)
            if not isinstance(version, (int, np.integer)) or version > FORMAT_VERSION:
                raise ResultsError(f"{str(path)!r} has format version {version}, newer than this wormti reads "
                                   f"({FORMAT_VERSION}); upgrade wormti to open it")
            return read(f)
    except ResultsError:
        raise
    except (OSError, KeyError) as exc:
        why = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        raise ResultsError(f"{str(path)!r} is not a readable wormti {what} file ({why}); rerun to recreate it"
                           ) from None


def read_attrs(path: str | Path, optimization: bool = False) -> dict[str, Any]:
    """The attributes of a results / sweep store (or, with `optimization`, an optimisation record), without
    reading its datasets. Raises ResultsError as `open_results` does."""
    fmt, what = (OPT_FORMAT, "optimization") if optimization else (FORMAT, "results")
    return _read_checked(path, fmt, what, lambda f: {k: (v.decode() if isinstance(v, bytes) else v)
                                                     for k, v in f.attrs.items()})


def _stamp(f: h5py.Group, fmt: str, attrs: dict[str, Any]) -> None:
    f.attrs["format"] = fmt
    f.attrs["format_version"] = FORMAT_VERSION
    f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
    for k, v in attrs.items():
        f.attrs[k] = v


def write_results(path: str | Path, results: Results, extra_attrs: dict[str, Any] | None = None,
                  columns: dict[str, tuple[np.ndarray, str, dict]] | None = None) -> Path:
    """Write `results` to HDF5 at `path` atomically (temporary name, then rename).

    `columns`: extra 1-D datasets along `instance` (name -> (values, units, attrs)), e.g. swept keys.
    """
    attrs = {**results.attrs, **(extra_attrs or {})}
    return _write_atomic(path, lambda f: write_group(f, results, attrs, columns))


def write_group(f: h5py.Group, results: Results, attrs: dict[str, Any],
                columns: dict[str, tuple[np.ndarray, str, dict]] | None = None) -> None:
    """Write the datasets and attributes of `results` into an open HDF5 file or group.

    A 1-D `md_m` (shared grid) becomes the `md_m` dimension scale; a 2-D one (instances on different
    grids, NaN-padded) becomes dataset `node_md_m` (instance, node) on a `node` index scale.
    """
    shared_grid = np.ndim(results.md_m) == 1
    scales = {
        "instance": _write_coord(f, "instance", np.arange(results.n_instances), "1", "instance index"),
        "time_s": _write_coord(f, "time_s", results.time_s, "s", "time"),
        "shaker": _write_coord(f, "shaker", np.arange(results.data["shaker_positions_m"].shape[1]), "1",
                               "shaker slot"),
    }
    if shared_grid:
        scales["md_m"] = _write_coord(f, "md_m", results.md_m, "m", "measured depth of the node")
    else:
        scales["md_m"] = _write_coord(f, "node", np.arange(results.md_m.shape[1]), "1", "node index")
        ds = f.create_dataset("node_md_m", data=results.md_m)
        ds.attrs["units"] = "m"
        ds.attrs["long_name"] = "measured depth of the node (NaN = beyond this instance's string)"
        ds.dims[0].attach_scale(scales["instance"])
        ds.dims[1].attach_scale(scales["md_m"])
    for name, arr in results.data.items():
        dims, units, long_name = SCHEMA[name]
        if name in ROTATION_DATASETS and _unrecorded(arr):
            _write_unrecorded(f, name, np.shape(arr), dims, units, long_name, scales)
            continue
        if name in INT8:  # a padded sweep store's NaN -> -1
            arr = np.where(np.isnan(arr), -1, arr).astype(np.int8) if np.issubdtype(np.asarray(arr).dtype,
                                                                                     np.floating) else arr
            arr = np.asarray(arr, dtype=np.int8)
        _write_var(f, name, arr, dims, units, long_name, scales)
    for name, vals in results.strings.items():
        ds = f.create_dataset(name, data=np.array(vals, dtype=object), dtype=h5py.string_dtype())
        ds.attrs["units"] = "1"
        ds.attrs["long_name"] = STRING_VARS[name]
        ds.dims[0].attach_scale(scales["instance"])
    for name, (vals, units, cattrs) in (columns or {}).items():
        if vals.dtype == object:
            ds = f.create_dataset(name, data=vals, dtype=h5py.string_dtype())
        else:
            ds = f.create_dataset(name, data=vals)
        ds.attrs["units"] = units
        ds.attrs["long_name"] = cattrs.get("long_name", f"swept case key {name}")
        for k, v in cattrs.items():
            if k != "long_name":
                ds.attrs[k] = v
        ds.attrs["swept_key"] = 1
        ds.dims[0].attach_scale(scales["instance"])
    _stamp(f, FORMAT, attrs)


def open_results(path: str | Path) -> Results:
    """Read a results file written by `write_results`. Raises ResultsError with a clear message."""
    return _read_checked(path, FORMAT, "results", read_group)


def missing_datasets(f: h5py.Group) -> list[str]:
    """The datasets a results group must hold (every SCHEMA entry, time_s, md_m) that `f` lacks."""
    return [k for k in (*SCHEMA, "time_s") if k not in f and k not in ADDED] + (
        [] if "md_m" in f or "node_md_m" in f else ["md_m"])


def read_group(f: h5py.Group) -> Results:
    missing = missing_datasets(f)
    if missing:
        raise KeyError(f"missing dataset(s) {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}")
    data = {k: f[k][()] for k in SCHEMA if k in f}
    for k in ADDED:  # an older file: not recorded, NaN of the dataset's shape
        if k not in data:
            dims = SCHEMA[k][0]
            shape = tuple(data["wob_n"].shape[0] if d == "instance" else f[d].shape[0] if d in f
                          else f["node"].shape[0] for d in dims)
            data[k] = np.full(shape, np.nan)
    strings = {k: [s.decode() if isinstance(s, bytes) else str(s) for s in f[k][()]] for k in STRING_VARS if k in f}
    for k, default in STRING_DEFAULTS.items():  # an older file: nothing turned
        strings.setdefault(k, [default] * data["wob_n"].shape[0])
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    for k in ("format", "format_version", "created"):
        attrs.pop(k, None)
    md = f["md_m"][()] if "md_m" in f else f["node_md_m"][()]
    res = Results(time_s=f["time_s"][()], md_m=md, data=data, strings=strings, attrs=attrs)
    res.columns = {k: f[k][()] for k in f if f[k].attrs.get("swept_key", 0) == 1}
    res.columns = {k: (np.array([x.decode() if isinstance(x, bytes) else x for x in v], dtype=object)
                       if v.dtype == object else v) for k, v in res.columns.items()}
    for k in res.columns:
        v = f[k].attrs.get("values")
        if v is not None:
            res.column_values[k] = json.loads(v.decode() if isinstance(v, bytes) else v)
    return res


CASE_ATTRS = ("case_toml", "base_case_toml")
"""The attributes that store a file's resolved case (file units, TOML): a run's own, a sweep store's base case."""


def stored_case_toml(attrs: dict[str, Any]) -> str | None:
    """The resolved case stored in a file's attributes (`CASE_ATTRS`, the first present), None if none is."""
    return next((attrs[k] for k in CASE_ATTRS if attrs.get(k)), None)


def stored_case(res: Results) -> Case:
    """The Case stored with a results file (a sweep store: its base case), rebuilt from its resolved TOML.
    ResultsError when the file stores none or it no longer loads."""
    import tomllib

    from ..model.casefile import CaseError, build_case, resolve

    text = stored_case_toml(res.attrs)
    if not text:
        raise ResultsError("this file stores no case (attribute case_toml / base_case_toml is missing)")
    try:
        raw = resolve(tomllib.loads(text))
    except (tomllib.TOMLDecodeError, CaseError) as exc:
        raise ResultsError(f"the stored case does not load: {exc}") from None
    try:
        return build_case(raw)
    except CaseError as exc:
        raise ResultsError(f"the stored case cannot be rebuilt ({exc})") from None


# ----------------------------------------------------------------------------- optimisation files

OPT_FORMAT = "wormti-optimization"


def write_optimization(path: str | Path, tables: dict[str, tuple[tuple[str, ...], np.ndarray, str]],
                       attrs: dict[str, Any], runs: Results | None = None) -> Path:
    """Write an optimisation record atomically: `tables` name -> (dims, values, units) on dimension scales
    named by the dims (created as index scales), `attrs` as file attributes, and the WOB runs of the start
    and best layouts (a Results) in group `runs`."""

    def fill(f: h5py.File) -> None:
        sizes: dict[str, int] = {}
        for dims, vals, _ in tables.values():
            for ax, dim in enumerate(dims):
                sizes[dim] = max(sizes.get(dim, 0), np.shape(vals)[ax])
        scales = {d: _write_coord(f, d, np.arange(n), "1", f"{d} index") for d, n in sizes.items()}
        for name, (dims, vals, units) in tables.items():
            vals = np.asarray(vals)
            if vals.dtype == object or vals.dtype.kind == "U":
                ds = f.create_dataset(name, data=vals.astype(object), dtype=h5py.string_dtype())
            else:
                ds = f.create_dataset(name, data=vals)
            ds.attrs["units"] = units
            for ax, dim in enumerate(dims):
                ds.dims[ax].attach_scale(scales[dim])
        if runs is not None:
            write_group(f.create_group("runs"), runs, runs.attrs)
        _stamp(f, OPT_FORMAT, attrs)

    return _write_atomic(path, fill)


def open_optimization(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any], Results | None]:
    """(tables, attrs, runs) of an optimisation file written by `write_optimization`."""

    def read(f: h5py.File):
        tables = {k: f[k][()] for k in f if isinstance(f[k], h5py.Dataset)}
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
        return tables, attrs, (read_group(f["runs"]) if "runs" in f else None)

    return _read_checked(path, OPT_FORMAT, "optimisation", read)


def file_format(path: str | Path) -> str:
    """The wormti format of a file ('wormti-results' or 'wormti-optimization'); ResultsError otherwise."""
    path = Path(path)
    if not path.is_file():
        raise ResultsError(f"{str(path)!r} does not exist")
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
    except OSError:
        raise ResultsError(f"{str(path)!r} is not a readable HDF5 file (truncated or not written by wormti); "
                           "rerun the command that wrote it") from None
    if isinstance(fmt, bytes):
        fmt = fmt.decode()
    if fmt not in (FORMAT, OPT_FORMAT):
        raise ResultsError(f"{str(path)!r} is not a wormti results, sweep or optimisation file")
    return fmt


def file_kind(path: str | Path) -> str:
    """'run', 'sweep' or 'optimization': what a wormti file holds; ResultsError for any other file."""
    if file_format(path) == OPT_FORMAT:
        return "optimization"
    return "sweep" if "sweep_hash" in read_attrs(path) else "run"


def check_replaceable(path: str | Path, kind: str) -> None:
    """Refuse to overwrite an existing file at `path` unless it holds the same kind of wormti output
    ('run' or 'optimization'): a rerun replaces its own results, never a sweep store or a foreign file."""
    path = Path(path)
    if not path.is_file():
        return
    try:
        held = file_kind(path)
    except ResultsError:
        held = None
    if held != kind:
        what = {"sweep": "a sweep store", "run": "a run's results", "optimization": "an optimisation record",
                None: "a file not written by wormti (or a damaged one)"}[held]
        raise ResultsError(f"{str(path)!r} exists and holds {what}; choose another -o or delete it first")

