"""Well trajectory: profile or survey stations -> minimum curvature -> positions and tangents.

All lengths in m, angles in rad. Measured depth `s` is 0 at the surface, positive downhole.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import units
from ..errors import InputError

PROFILES = ("horizontal", "build", "survey")


@dataclass(frozen=True)
class Survey:
    """Survey stations: measured depth (m), inclination (rad), azimuth (rad), strictly increasing MD."""

    md_m: tuple[float, ...]
    inc_rad: tuple[float, ...]
    azi_rad: tuple[float, ...]
    source: str = ""
    md_unit: str = "m"
    """The measured-depth unit of the source file, for messages."""

    def __post_init__(self) -> None:
        n = len(self.md_m)
        if n < 2 or len(self.inc_rad) != n or len(self.azi_rad) != n:
            raise InputError(
                f"survey {self.source!r}: needs at least 2 stations with md, inc and azi each; "
                "add stations"
            )
        md = np.asarray(self.md_m)
        if np.any(np.diff(md) <= 0):
            i = int(np.argmax(np.diff(md) <= 0)) + 1
            raise InputError(
                f"survey {self.source!r}: measured depth must increase strictly "
                f"(station {i + 1}: {md[i]:g} m after {md[i - 1]:g} m); sort or remove duplicates"
            )
        if md[0] < 0:
            raise InputError(f"survey {self.source!r}: measured depth must be >= 0; fix the first station")
        inc = np.asarray(self.inc_rad)
        if np.any(inc < 0) or np.any(inc > math.pi):
            raise InputError(f"survey {self.source!r}: inclination must lie in 0..180 deg")


SURVEY_COLUMNS = {"md": ("md", "measured depth", "depth"), "inc": ("inc", "inclination", "incl"),
                  "azi": ("azi", "azimuth", "az", "azim")}
"""Survey CSV column -> the header names it may go by (any case), each with its unit: `md_ft`, `MD (ft)`."""


def read_survey_csv(path: str | Path) -> Survey:
    """Read a survey CSV (tab, semicolon or comma separated) whose headers carry units in the case files'
    vocabulary: `md_m`, `md_ft`, `MD (ft)`, `Inc (deg)`, `azi_rad`, `Azimuth [deg]`. Messages speak the
    file's own units."""
    path = Path(path)
    where = f"well.survey_csv: {str(path)!r}"
    try:
        text = path.read_text()
    except OSError as exc:
        raise InputError(f"well.survey_csv: cannot read {str(path)!r} ({exc.strerror}); check the path") from None
    except UnicodeDecodeError:
        raise InputError(f"{where} is not a text (UTF-8) CSV file") from None
    rows = units.split_rows(text)
    if not rows:
        raise InputError(f"{where} is empty; it needs a header md_m,inc_deg,azi_deg")
    header = rows[0]
    cols: dict[str, tuple[int, str, float]] = {}  # column -> (index, file unit, factor to SI)
    for idx, name in enumerate(header):
        base, unit = units.header_unit(name)
        col = next((c for c, names in SURVEY_COLUMNS.items() if base in names), None)
        if col is None or unit is None or col in cols:
            continue
        kind, si = ("length", "m") if col == "md" else ("angle", "rad")
        try:
            cols[col] = (idx, unit, units.factor(_pint(unit), si))
        except Exception:  # pint: an unknown unit or another dimension
            raise InputError(f"{where}: column {name!r}: {unit!r} is not a unit of {kind}; use e.g. "
                             f"{'md_m or md_ft' if col == 'md' else 'inc_deg'}") from None
    missing = [b for b in SURVEY_COLUMNS if b not in cols]
    if missing:
        raise InputError(
            f"{where} lacks column(s) {', '.join(missing)} with units (header is {','.join(header)}); "
            "use a header like md_m,inc_deg,azi_deg or MD (ft),Inc (deg),Azi (deg)"
        )
    out: dict[str, list[float]] = {b: [] for b in cols}
    for lineno, row in enumerate(rows[1:], start=2):
        for base, (idx, _, _) in cols.items():
            try:
                out[base].append(float(row[idx]))
            except (IndexError, ValueError):
                raise InputError(f"{where} row {lineno}: column {header[idx]!r} is not a number; fix the row") from None
    md_unit = cols["md"][1]
    md = out["md"]
    for i in range(1, len(md)):  # in the file's units, before converting
        if md[i] <= md[i - 1]:
            raise InputError(f"{where}: measured depth must increase strictly (station {i + 1}: {md[i]:g} "
                             f"{md_unit} after {md[i - 1]:g} {md_unit}); sort or remove duplicates")
    si = {b: tuple(x * cols[b][2] for x in v) for b, v in out.items()}
    return Survey(si["md"], si["inc"], si["azi"], source=str(path), md_unit=md_unit)


def _pint(unit: str) -> str:
    return {"°": "deg", "degrees": "deg"}.get(unit, unit)


@dataclass(frozen=True)
class HoleSection:
    """One stretch of hole (engineering.md §13), from the previous section's bottom (or the surface) down to
    `bottom_md_m` (None on the last: to TD). `friction_static` / `friction_dynamic` / `friction_rotating` (None:
    `[friction]`'s) override the coefficients in this stretch."""

    diameter_m: float = 0.2159
    cased: bool = False
    bottom_md_m: float | None = None
    friction_static: float | None = None
    friction_dynamic: float | None = None
    friction_rotating: float | None = None  # replaces friction.rotating here (engineering.md §17.6)

    def __post_init__(self) -> None:
        if not (self.diameter_m > 0):
            raise InputError(f"well.hole.diameter_m must be > 0 m (got {self.diameter_m:g}); give the hole size in m")
        if self.bottom_md_m is not None and not (self.bottom_md_m > 0):
            raise InputError(f"well.hole.bottom_md_m must be > 0 m (got {self.bottom_md_m:g}); or omit it on the "
                             "last section (to TD)")
        for name in ("friction_static", "friction_dynamic"):
            v = getattr(self, name)
            if v is not None and not (v >= 0):
                raise InputError(f"well.hole.{name} must be >= 0 (got {v:g}); or omit it to use [friction]'s")
        r = self.friction_rotating
        if r is not None and not (0.0 <= r <= 2.0):
            raise InputError(f"well.hole.friction_rotating must be from 0 to 2 (got {r:g}); or omit it to use "
                             "[friction]'s")


@dataclass(frozen=True)
class Well:
    """The hole the string lies in. `td_m` is the bit depth (= string length). `hole`: the hole sections top
    to bottom (empty: one open hole with `[friction]`'s coefficients everywhere)."""

    profile: str
    td_m: float
    kickoff_m: float = 0.0
    build_rate_rad_per_m: float = units.deg_per_30m_to_rad_per_m(3.0)
    landing_inc_rad: float = math.pi / 2
    azimuth_rad: float = 0.0
    survey: Survey | None = None
    hole: tuple[HoleSection, ...] = ()

    def __post_init__(self) -> None:
        self.hole_bounds_m()  # raises on depths that do not increase or do not reach TD
        if self.profile not in PROFILES:
            raise InputError(f"well.profile: {self.profile!r} is not one of {', '.join(PROFILES)}")
        if not (self.td_m > 0):
            raise InputError(f"well.td_m must be > 0 m (got {self.td_m:g}); give the bit depth")
        if self.profile == "build":
            if not (0 <= self.kickoff_m < self.td_m):
                raise InputError(
                    f"well.kickoff_m must lie in [0, td_m) (got {self.kickoff_m:g} m, td {self.td_m:g} m)"
                )
            if not (self.build_rate_rad_per_m > 0):
                raise InputError("well.build_rate_deg_per_30m must be > 0 for a build profile")
            if not (0 < self.landing_inc_rad <= math.pi):
                raise InputError("well.landing_inc_deg must lie in (0, 180] deg")
        if self.profile == "survey":
            if self.survey is None:
                raise InputError("well.survey_csv is required for profile = \"survey\"")
            if self.td_m > self.survey.md_m[-1] + 1e-9:
                last = self.survey.md_m[-1]
                in_file = "" if self.survey.md_unit == "m" else \
                    f" = {last * units.factor('m', self.survey.md_unit):g} {self.survey.md_unit}"
                raise InputError(
                    f"well.td_m ({self.td_m:g} m) is beyond the last survey station "
                    f"({last:g} m{in_file}); extend the survey or lower td_m"
                )

    def hole_bounds_m(self) -> list[tuple[float, float, HoleSection]]:
        """(top_md, bottom_md, section) of each hole section above TD, the last one cut (or extended) to TD."""
        out = []
        top = 0.0
        for i, sec in enumerate(self.hole):
            last = i == len(self.hole) - 1
            if sec.bottom_md_m is None and not last:
                raise InputError(f"well.hole[{i}].bottom_md_m is required (only the last hole section may omit it: "
                                 "it then reaches TD)")
            if sec.bottom_md_m is None and top >= self.td_m:
                break  # an open-ended last section wholly below the bit (the string tripped out)
            bottom = self.td_m if sec.bottom_md_m is None else float(sec.bottom_md_m)
            if bottom <= top:
                raise InputError(f"well.hole[{i}].bottom_md_m = {bottom:g} m is not below the section above "
                                 f"(which ends at {top:g} m); give increasing depths, top to bottom")
            if last and bottom < self.td_m - 1e-9:
                raise InputError(f"well.hole: the last section ends at {bottom:g} m, above TD ({self.td_m:g} m); "
                                 "omit its bottom_md_m to reach TD, or add a section")
            if top < self.td_m:  # sections below the bit (a string tripped out) hold no node
                out.append((top, min(bottom, self.td_m), sec))
            top = bottom
        return out

    # -- trajectory ---------------------------------------------------------------------------
    def stations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Breakpoints (md, inc, azi), arrays of shape (K,), between which the hole is a circular arc."""
        if self.profile == "horizontal":
            return (np.array([0.0, self.td_m]), np.full(2, math.pi / 2), np.full(2, self.azimuth_rad))
        if self.profile == "build":
            md = [0.0, self.kickoff_m]
            inc = [0.0, 0.0]
            end_build = self.kickoff_m + self.landing_inc_rad / self.build_rate_rad_per_m
            if end_build < self.td_m:
                md += [end_build, self.td_m]
                inc += [self.landing_inc_rad, self.landing_inc_rad]
            else:
                md.append(self.td_m)
                inc.append((self.td_m - self.kickoff_m) * self.build_rate_rad_per_m)
            md_a = np.array(md)
            keep = np.concatenate([[True], np.diff(md_a) > 0])
            return md_a[keep], np.array(inc)[keep], np.full(int(keep.sum()), self.azimuth_rad)
        assert self.survey is not None
        md = np.asarray(self.survey.md_m)
        inc = np.asarray(self.survey.inc_rad)
        azi = np.asarray(self.survey.azi_rad)
        if md[0] > 0:  # vertical from surface to the first station's inclination is not assumed: extend
            md, inc, azi = np.r_[0.0, md], np.r_[inc[0], inc], np.r_[azi[0], azi]
        return md, inc, azi

    def tangent(self, s_m: np.ndarray) -> np.ndarray:
        """Unit tangent (north, east, down) at measured depths `s_m`, shape (..., 3)."""
        return self._eval(np.asarray(s_m, dtype=float))[1]

    def tvd(self, s_m: np.ndarray) -> np.ndarray:
        """True vertical depth (m) at measured depths `s_m` (exact on the minimum-curvature arcs)."""
        return self._eval(np.asarray(s_m, dtype=float))[0][..., 2]

    def position(self, s_m: np.ndarray) -> np.ndarray:
        """Position (north, east, down) in m at measured depths `s_m`, shape (..., 3)."""
        return self._eval(np.asarray(s_m, dtype=float))[0]

    def inclination(self, s_m: np.ndarray) -> np.ndarray:
        t = self.tangent(s_m)
        return np.arccos(np.clip(t[..., 2], -1.0, 1.0))

    def _eval(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        md, inc, azi = self.stations()
        t_st = _unit(inc, azi)
        # positions at stations by minimum curvature
        pos_st = np.zeros((len(md), 3))
        for k in range(1, len(md)):
            dl = _dogleg(t_st[k - 1], t_st[k])
            rf = 1.0 if dl < 1e-12 else 2.0 / dl * math.tan(dl / 2)
            pos_st[k] = pos_st[k - 1] + 0.5 * (md[k] - md[k - 1]) * rf * (t_st[k - 1] + t_st[k])
        s_flat = np.clip(s.reshape(-1), md[0], md[-1])
        k = np.clip(np.searchsorted(md, s_flat, side="right") - 1, 0, len(md) - 2)
        pos = np.empty((s_flat.size, 3))
        tan = np.empty((s_flat.size, 3))
        for j in np.unique(k):
            sel = k == j
            ds = s_flat[sel] - md[j]
            t0, t1 = t_st[j], t_st[j + 1]
            length = md[j + 1] - md[j]
            dl = _dogleg(t0, t1)
            if dl < 1e-12:
                tan[sel] = t0
                pos[sel] = pos_st[j] + ds[:, None] * t0
                continue
            # circular arc: t(s) = cos(th) t0 + sin(th) n, th = dl * ds / length
            n = t1 - math.cos(dl) * t0
            n /= np.linalg.norm(n)
            kappa = dl / length
            th = kappa * ds
            tan[sel] = np.cos(th)[:, None] * t0 + np.sin(th)[:, None] * n
            pos[sel] = pos_st[j] + (np.sin(th)[:, None] * t0 + (1 - np.cos(th))[:, None] * n) / kappa
        return pos.reshape(s.shape + (3,)), tan.reshape(s.shape + (3,))


def _unit(inc: np.ndarray, azi: np.ndarray) -> np.ndarray:
    return np.stack([np.sin(inc) * np.cos(azi), np.sin(inc) * np.sin(azi), np.cos(inc)], axis=-1)


def _dogleg(t0: np.ndarray, t1: np.ndarray) -> float:
    # atan2 form: accurate for tiny and near-pi doglegs alike
    return float(math.atan2(np.linalg.norm(np.cross(t0, t1)), float(np.dot(t0, t1))))
