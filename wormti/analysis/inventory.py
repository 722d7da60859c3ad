"""What a results file holds (`wormti info`) and its scalar table in display units (`wormti table`)."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..io.results import OPT_FORMAT, Results, file_format, file_kind, open_optimization, open_results
from ..units import KEY_SUFFIXES, display_key, display_unit, kind_of_key
from .queries import ROTATION_TABLE_SCALARS, TABLE_SCALARS, scalar_table


@dataclass(frozen=True)
class StoreInfo:
    """The facts of a results file, sweep store or optimisation record (SI, the unit in each key), and the
    case and sweep files it was written from (TOML text, as stored)."""

    fields: dict[str, Any]
    label_width: int                                   # the width of the printed names
    sources: tuple[tuple[str, str], ...] = ()          # (title, TOML text)

    def lines(self, unit_system: str = "si") -> list[tuple[str, Any] | str]:
        """(name, value) lines in the display units (a value of a unit-suffixed key converted, its unit in the
        name), then each source file under its title."""
        out: list[tuple[str, Any] | str] = []
        for k, v in self.fields.items():
            if unit_system != "si":
                k, v = display_key(k, v, unit_system)
                v = shown(v)
            out.append((k, v))
        return out + [f"\n# {title}\n{text}" for title, text in self.sources]


def shown(v):
    """A value as `wormti info` prints it: numbers to 6 significant digits."""
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, list) and v and all(isinstance(x, float) for x in v):
        return "[" + ", ".join(f"{x:.6g}" for x in v) + "]"
    return v


def store_info(path: str | Path) -> StoreInfo:
    """What the file at `path` holds: an optimisation record's summary, or a results store's instances,
    swept keys, completeness, samples, nodes and provenance."""
    if file_format(path) == OPT_FORMAT:
        _, attrs, _ = open_optimization(path)
        summary = json.loads(attrs.get("summary", "{}"))
        return StoreInfo({"path": str(path), "kind": "optimization", "name": attrs.get("case_name", ""), **summary,
                          "arch": attrs.get("arch", ""), "wormti_version": attrs.get("wormti_version", ""),
                          "hash": attrs.get("case_hash", "")}, 24)
    r = open_results(path)
    a = r.attrs
    fields = {"path": str(path), "kind": file_kind(path), "name": a.get("sweep_name", a.get("case_name", "")),
              "instances": int(r.n_instances), "baselines": int(np.sum(r.data["is_baseline"])),
              "swept_keys": json.loads(a.get("swept_keys", "[]")), "complete": bool(a.get("complete", 1)),
              "batches": int(a.get("n_batches", 1)), "samples": int(r.time_s.size),
              "duration_s": float(r.time_s[-1]), "nodes": int(np.shape(r.md_m)[-1]), "arch": a.get("arch", ""),
              "wormti_version": a.get("wormti_version", ""), "taichi_version": a.get("taichi_version", ""),
              "hash": a.get("sweep_hash", a.get("case_hash", ""))}
    sources = tuple((title, a[key]) for title, key in (("resolved case", "case_toml"), ("sweep file", "sweep_toml"))
                    if key in a)
    return StoreInfo(fields, 15, sources)


def _scaled(x, f: float):
    """A table cell in display units: a number, or a layout written "750/1500/2250" (m)."""
    if isinstance(x, float):
        return x * f
    if isinstance(x, str) and "/" in x:
        try:
            return "/".join(f"{float(v) * f:.6g}" for v in x.split("/"))
        except ValueError:
            return x
    return x


def display_table(res: Results, by: Sequence[str] = (), baselines: bool = False,
                  unit_system: str = "si") -> tuple[list[str], list[list]]:
    """`scalar_table` in the display units: the scalars' unit suffix becomes the display unit's
    (wob_mean_n -> wob_mean_kn, surface_torque_mean_n_m -> surface_torque_mean_kn_m), and in field units a numeric
    swept key's values are converted, its header naming the unit ("tools.pressure_amplitude_pa [psi]")."""
    head, rows = scalar_table(res, by, baselines)
    scalars = TABLE_SCALARS + ROTATION_TABLE_SCALARS
    scale: dict[int, float] = {}
    for i, c in enumerate(head):
        kind = kind_of_key(c)
        if kind is None or (c not in scalars and unit_system == "si"):
            continue
        unit, f = display_unit(kind.unit, unit_system, c)
        if unit == kind.unit:
            continue
        scale[i] = f
        tag = unit.replace("/", "_per_").replace(" ", "_").lower()
        suffix = next((s for s, k in KEY_SUFFIXES if k == kind.name and c.endswith(s)), None)
        head[i] = f"{c[: -len(suffix)]}_{tag}" if c in scalars and suffix else f"{c} [{unit}]"
    return head, [[_scaled(x, scale[i]) if i in scale else x for i, x in enumerate(row)] for row in rows]
