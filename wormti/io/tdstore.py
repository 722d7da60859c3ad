"""Torque-and-drag stores (HDF5): hook loads per row (bit depth x mode x friction factor) with the tension and
contact-force profiles of each row, measured points, dimension scales and `units` on every dataset.

Opens as it is with `xarray.open_dataset(path, engine="h5netcdf")`: dims `row`, `node` (profiles, NaN past
each row's bit; `buckling_state` int8 with CF `flag_values` / `flag_meanings`, -1 past the bit), `onset` (the
surface weight to helical buckling, when computed) and `point` (measured points, when given). Written
atomically (`results._write_atomic`).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from .results import _read_checked, _write_atomic, _write_coord, _write_var

TD_FORMAT = "wormti-td"
TD_FORMAT_VERSION = 3
"""2: adds the buckling datasets (profiles, row summaries, the `onset` dimension); 3: the torque (`torque_n_m`,
`surface_torque_n_m`, engineering.md §17), and the torsional row summaries (`max_torsion_ratio`, ...,
engineering.md §17.5; optional datasets that a reader without them skips). Older files open without them."""

# dataset -> (dims, units, long name)
TD_SCHEMA: dict[str, tuple[tuple[str, ...], str, str]] = {
    "friction": (("row",), "1", "friction factor (NaN: the case's own, per hole section)"),
    "bit_depth_m": (("row",), "m", "bit depth (measured) the string is tripped to"),
    "hook_load_n": (("row",), "N", "hook load: top tension + block weight (positive = tension)"),
    "top_tension_n": (("row",), "N", "tension at the top of the string"),
    "md_m": (("row", "node"), "m", "measured depth of the node (NaN past the bit)"),
    "tension_n": (("row", "node"), "N", "node tension (positive = tension)"),
    "normal_force_n_per_m": (("row", "node"), "N/m", "contact force per length"),
    "surface_torque_n_m": (("row",), "N m", "torque at the top of the string (positive in the sense of rotation)"),
    "torque_n_m": (("row", "node"), "N m", "node torque (positive in the sense of rotation; 0 without rotation)"),
    "sinusoidal_critical_n": (("row", "node"), "N", "critical compression for sinusoidal buckling"),
    "helical_critical_n": (("row", "node"), "N", "critical compression for helical buckling"),
    "yield_force_n": (("row", "node"), "N", "pipe-body yield force"),
    "buckling_state": (("row", "node"), "1", "buckling state of the node (-1: no node)"),
    "sinusoidal_length_m": (("row",), "m", "length of string buckled sinusoidally (not helically)"),
    "helical_length_m": (("row",), "m", "length of string buckled helically"),
    "deepest_helical_md_m": (("row",), "m", "deepest helically buckled node (NaN: none)"),
    "max_compression_ratio": (("row",), "1", "max over the string of compression / helical critical compression"),
    "max_yield_ratio": (("row",), "1", "max over the string of |tension| / pipe-body yield force"),
    "yielded": (("row",), "1", "1 where the pipe body yields somewhere"),
    "max_torsion_ratio": (("row",), "1", "max over the string of |torque| / pipe-body torsional yield"),
    "max_torsion_md_m": (("row",), "m", "measured depth of the max torque / torsional yield"),
    "max_von_mises_ratio": (("row",), "1", "max over the string of von Mises stress (tension and torque) / yield"),
    "max_von_mises_md_m": (("row",), "m", "measured depth of the max von Mises stress / yield"),
    "make_up_torque_exceeded": (("row",), "1", "1 where the torque exceeds the joints' make-up torque somewhere"),
    "deepest_make_up_exceeded_md_m": (("row",), "m", "deepest node above its make-up torque (NaN: none)"),
    "onset_friction": (("onset",), "1", "surface weight to helical buckling: friction factor (NaN: the case's)"),
    "onset_bit_depth_m": (("onset",), "m", "surface weight to helical buckling: bit depth"),
    "onset_wob_n": (("onset",), "N", "surface weight to helical buckling: WOB sliding on bottom"),
    "onset_hook_load_n": (("onset",), "N", "surface weight to helical buckling: hook load"),
    "onset_max_compression_ratio": (("onset",), "1", "surface weight to helical buckling: max F/F_h (1)"),
    "measured_md_m": (("point",), "m", "measured point: bit depth"),
    "measured_hook_load_n": (("point",), "N", "measured point: hook load"),
    "measured_residual_n": (("point",), "N", "measured point: model minus measured hook load (calibration)"),
    "measured_surface_torque_n_m": (("point",), "N m", "measured point: surface torque (NaN: none measured)"),
    "measured_torque_residual_n_m": (("point",), "N m",
                                     "measured point: model minus measured surface torque (calibration; NaN: none)"),
}
INT_DATASETS = ("buckling_state", "yielded", "make_up_torque_exceeded")
STRINGS = {"mode": ("row", "load case (pickup, slackoff, rotating, sliding, drilling, reaming, backreaming)"),
           "label": ("row", "line label (e.g. fitted)"),
           "measured_mode": ("point", "measured point: load case")}


@dataclass
class TDStore:
    """A torque-and-drag store's contents: `data` maps TD_SCHEMA names to arrays, `strings` STRINGS names to lists."""

    data: dict[str, np.ndarray]
    strings: dict[str, list[str]]
    attrs: dict[str, Any] = field(default_factory=dict)

    @property
    def has_measured(self) -> bool:
        return "measured_md_m" in self.data


def write_td(path: str | Path, store: TDStore) -> Path:
    """Write `store` to HDF5 at `path` atomically."""

    def fill(f: h5py.File) -> None:
        n_rows = len(store.strings["mode"])
        scales = {"row": _write_coord(f, "row", np.arange(n_rows), "1", "row index"),
                  "node": _write_coord(f, "node", np.arange(store.data["md_m"].shape[1]), "1", "node index")}
        if "measured_md_m" in store.data:
            scales["point"] = _write_coord(f, "point", np.arange(store.data["measured_md_m"].size), "1",
                                           "measured point index")
        if "onset_bit_depth_m" in store.data:
            scales["onset"] = _write_coord(f, "onset", np.arange(store.data["onset_bit_depth_m"].size), "1",
                                           "surface-weight-to-helical point index")
        for name, arr in store.data.items():
            dims, units, long_name = TD_SCHEMA[name]
            kind = np.int8 if name in INT_DATASETS else float
            _write_var(f, name, np.asarray(arr, dtype=kind), dims, units, long_name, scales)
        for name, vals in store.strings.items():
            dim, long_name = STRINGS[name]
            ds = f.create_dataset(name, data=np.array(vals, dtype=object), dtype=h5py.string_dtype())
            ds.attrs["units"] = "1"
            ds.attrs["long_name"] = long_name
            ds.dims[0].attach_scale(scales[dim])
        f.attrs["format"] = TD_FORMAT
        f.attrs["format_version"] = TD_FORMAT_VERSION
        f.attrs["created"] = _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")
        for k, v in store.attrs.items():
            f.attrs[k] = v

    return _write_atomic(path, fill)


def open_td(path: str | Path) -> TDStore:
    """Read a store written by `write_td`; ResultsError naming the file when it is not one."""

    def read(f: h5py.File) -> TDStore:
        data = {k: f[k][()] for k in TD_SCHEMA if k in f}
        for k in ("hook_load_n", "bit_depth_m", "friction", "md_m"):
            if k not in data:
                raise KeyError(f"missing dataset {k}")
        strings = {k: [s.decode() if isinstance(s, bytes) else str(s) for s in f[k][()]] for k in STRINGS if k in f}
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()
                 if k not in ("format", "format_version", "created")}
        return TDStore(data, strings, attrs)

    return _read_checked(path, TD_FORMAT, "torque-and-drag", read)


def is_td(path: str | Path) -> bool:
    """Whether `path` is a torque-and-drag store (False for anything else, readable or not)."""
    try:
        with h5py.File(path, "r") as f:
            fmt = f.attrs.get("format")
    except OSError:
        return False
    return (fmt.decode() if isinstance(fmt, bytes) else fmt) == TD_FORMAT
