"""Units at the edges (spec §16): quantity strings on reading, unit systems for display, CSV headers with units.

Inside, everything is SI (the dataclasses' field names say the unit). A file key's unit is read off its name's
suffix (`td_m` -> m, `density_kg_m3` -> kg/m3, `build_rate_deg_per_30m` -> deg/30m); a value may be a bare
number (in that unit) or a quantity string (`"15000 ft"`, `"10 ppg"`, `"3 deg/100ft"`), converted once, on
reading, by pint with the oilfield units it lacks defined here (`OILFIELD_UNITS`). pint is imported only
when a quantity string or a non-SI display unit is met.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass

from .errors import InputError

FT_TO_M = 0.3048
DEG_TO_RAD = math.pi / 180.0
RAD_TO_DEG = 180.0 / math.pi
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
LBF_TO_N = 4.4482216152605
PSI_TO_PA = 6894.757293168
PPG_TO_KG_M3 = 119.826427
N_TO_KN = 1e-3
PA_TO_MPA = 1e-6
G_M_S2 = 9.81
"""Gravity used throughout the model (spec §2)."""


@dataclass(frozen=True)
class Conversion:
    """A unit read in files (case keys, CSV headers) -> the SI unit the model holds: value * factor / per."""

    si_unit: str
    factor: float
    per: float = 1.0  # a rate per so many of a unit ("deg/30m"): divided after the multiplication, as written

    def to_si(self, value):
        return value * self.factor / self.per

    def from_si(self, value):
        return value * self.per / self.factor


TO_SI: dict[str, Conversion] = {
    "m": Conversion("m", 1.0), "ft": Conversion("m", FT_TO_M),
    "N": Conversion("N", 1.0), "kN": Conversion("N", 1e3), "klbf": Conversion("N", 1e3 * LBF_TO_N),
    "deg": Conversion("rad", DEG_TO_RAD), "deg/30m": Conversion("rad/m", DEG_TO_RAD, 30.0),
    "N m": Conversion("N m", 1.0), "kN m": Conversion("N m", 1e3),
    "kft lbf": Conversion("N m", 1e3 * FT_TO_M * LBF_TO_N),
}
"""The one table of the fixed conversions at the edges: a file's unit -> its SI one (angles to radians, which the
model holds: a key in `deg` fills a field in `rad`). Quantity strings go through pint (`quantity`)."""


def deg_per_30m_to_rad_per_m(rate_deg_per_30m: float) -> float:
    """Build rate in deg/30 m (oilfield habit) -> rad/m."""
    return TO_SI["deg/30m"].to_si(rate_deg_per_30m)


# ----------------------------------------------------------------------------- the units of keys


@dataclass(frozen=True)
class Kind:
    """A quantity kind: its name in messages, its unit in keys (pint's spelling), an example of a string."""

    name: str
    unit: str          # as written in keys' units and labels ("deg/30m", "kg/m3")
    pint: str          # the same unit in pint's spelling ("deg/(30 m)", "kg/m**3")
    example: str


KINDS: dict[str, Kind] = {k.name: k for k in (
    Kind("length", "m", "m", "15000 ft"),
    Kind("force", "N", "N", "10 klbf"),
    Kind("pressure", "Pa", "Pa", "580 psi"),
    Kind("density", "kg/m3", "kg/m**3", "10 ppg"),
    Kind("build rate", "deg/30m", "deg/(30 m)", "3 deg/100ft"),
    Kind("angle", "deg", "deg", "90 deg"),
    Kind("frequency", "Hz", "Hz", "18 Hz"),
    Kind("time", "s", "s", "50 s"),
    Kind("speed", "m/s", "m/s", "60 ft/h"),
    Kind("acceleration", "m/s2", "m/s**2", "9.81 m/s**2"),
    Kind("viscosity", "Pa s", "Pa*s", "20 cP"),
    Kind("drag coefficient", "N s/m2", "N*s/m**2", "50 N*s/m**2"),
    Kind("area", "m2", "m**2", "10 in**2"),
    Kind("weight per length", "kg/m", "kg/m", "19.5 lb/ft"),
    Kind("force per length", "N/m", "N/m", "100 lbf/ft"),
    Kind("torque", "N m", "N*m", "15 kft*lbf"),
)}

KEY_SUFFIXES: tuple[tuple[str, str], ...] = (
    # longer suffixes first (_pa_s before _s, _n_s_m2 before _m2, _m_s2 before _s2 and _m, _n_m (a torque) before _m)
    ("_deg_per_30m", "build rate"), ("_n_s_m2", "drag coefficient"), ("_pa_s", "viscosity"), ("_n_m", "torque"),
    ("_kg_per_m", "weight per length"), ("_n_per_m", "force per length"), ("_kg_m3", "density"),
    ("_m_s2", "acceleration"), ("_m_s", "speed"), ("_pa", "pressure"), ("_hz", "frequency"), ("_deg", "angle"),
    ("_m2", "area"), ("_m", "length"), ("_s", "time"), ("_n", "force"),
)
"""Key-name suffix -> quantity kind: the one table of the units of keys (case, sweep, optimisation, CSV)."""


def kind_of_key(key: str) -> Kind | None:
    """The quantity kind of a dotted key, read off its name's suffix (None: dimensionless or not a quantity)."""
    name = re.sub(r"\[\d+\]$", "", key.split(".")[-1])
    for suffix, kind in KEY_SUFFIXES:
        if name.endswith(suffix):
            return KINDS[kind]
    return None


def unit_of_key(key: str) -> str:
    """The unit of a dotted case key, read off its name's suffix ("tools.frequency_hz" -> "Hz"; "1" if none)."""
    kind = kind_of_key(key)
    return "1" if kind is None else kind.unit


def kind_of_unit(unit: str) -> Kind | None:
    """The kind whose SI unit is written `unit` ("N" -> force), None for "1" or an unknown unit."""
    return next((k for k in KINDS.values() if k.unit == unit), None)


# ----------------------------------------------------------------------------- pint

OILFIELD_UNITS = (
    "ppg = pound / gallon",          # pounds (mass) per US gallon: 119.826427 kg/m3
    "klbf = 1000 * force_pound",     # 4448.2216152605 N
    "klb = 1000 * pound",
)
"""The oilfield units pint lacks (its `gallon` is the US liquid gallon, `pound` the avoirdupois pound)."""

# "3 deg/100ft" means 3 deg per (100 ft): pint would read it as (3 deg / 100) * ft, so a divisor that is a
# number with a unit is bracketed first
_DIVISOR = re.compile(r"/\s*(\d+(?:\.\d*)?(?:[eE][-+]?\d+)?)\s*([A-Za-z_]+)")


def _preprocess(text: str) -> str:
    text = text.replace("°", " deg ").replace("²", "**2").replace("³", "**3").replace("·", "*")
    return _DIVISOR.sub(r"/(\1 \2)", text)


@functools.cache
def registry():
    """The shared pint UnitRegistry, with `OILFIELD_UNITS` defined (built on first use)."""
    import pint

    ureg = pint.UnitRegistry(preprocessors=[_preprocess], autoconvert_offset_to_baseunit=True)
    for definition in OILFIELD_UNITS:
        ureg.define(definition)
    return ureg


@functools.cache
def factor(from_unit: str, to_unit: str) -> float:
    """Multiply a number in `from_unit` by this to get it in `to_unit` (pint spellings; "ft", "m")."""
    if from_unit == to_unit:
        return 1.0
    ureg = registry()
    return _clean(float((ureg.Quantity(from_unit) / ureg.Quantity(to_unit)).to("").magnitude))


def _clean(x: float) -> float:
    """Snap a conversion's result to the round decimal it is within float noise of (1e-14): 0.3048, not pint's
    0.30479999999999996, so that "15000 ft" is 4572.0 m as its SI twin; pi/180 and 580 psi stay as computed."""
    r = float(f"{x:.12g}")
    return r if abs(r - x) <= 1e-14 * abs(x) else x


def quantity(text: str, kind: Kind, where: str) -> float:
    """A quantity string (`"15000 ft"`) -> the number in `kind`'s unit. A bare number is in that unit.

    InputError (one line, naming `where` and the expected dimension) when the text is not a quantity or has
    another dimension."""
    import pint

    ureg = registry()
    try:
        q = ureg.Quantity(text)
    except Exception as exc:  # pint's parser raises many kinds on user text; any of them means "not a quantity"
        what = f"unknown unit {exc.args[0]!r}" if isinstance(exc, pint.errors.UndefinedUnitError) and exc.args \
            else "not a quantity"
        raise InputError(f"{where}: cannot read {text!r} ({what}); give {'an' if kind.name[0] in 'aeiou' else 'a'} "
                         f"{kind.name} as a number in {kind.unit} "
                         f"or with its unit, e.g. \"{kind.example}\"") from None
    if not isinstance(q, ureg.Quantity) or not q.units._units:  # a bare number ("4e6"): the key's unit
        return float(q.magnitude if isinstance(q, ureg.Quantity) else q)
    try:
        # a ratio, so that units with a number in them ("deg/(30 m)") convert too
        value = _clean(float((q / ureg.Quantity(kind.pint)).to("").magnitude))
    except pint.errors.DimensionalityError:
        a = "an" if kind.name[0] in "aeiou" else "a"
        raise InputError(f"{where}: {text!r} is not {a} {kind.name} (it is {_kind_name(q)}); give {a} {kind.name} "
                         f"in {kind.unit} or with its unit, e.g. \"{kind.example}\"") from None
    if not math.isfinite(value):
        raise InputError(f"{where}: must be finite, got {text!r}")
    return value


def _kind_name(q) -> str:
    if q.dimensionless:  # pint's angles are dimensionless too: name the unit
        return f"dimensionless ({q.units:~})"
    ureg = registry()
    for kind in KINDS.values():
        if ureg.Quantity(kind.pint).dimensionality == q.dimensionality:
            return f"{'an' if kind.name[0] in 'aeiou' else 'a'} {kind.name}"
    return f"in {q.units:~}"


def key_value(key: str, value, where: str | None = None):
    """A value read for dotted `key` (`tools.shaker_positions_m[2]` names an element): a quantity string
    becomes a number in the key's unit (converted once, here); anything else (numbers, lists, the value of a
    key without a unit) is returned unchanged for the type check."""
    kind = kind_of_key(key)
    if not isinstance(value, str) or kind is None or _is_number(value):
        return value  # a quoted bare number ("600") is left to the type check, which says to unquote it
    return quantity(value, kind, where or key)


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


# ----------------------------------------------------------------------------- display unit systems

SYSTEMS = ("si", "field")
DISPLAY: dict[str, dict[str, str]] = {
    "si": {"length": "m", "force": "kN", "pressure": "MPa", "density": "kg/m3", "build rate": "deg/30m",
           "force per length": "N/m", "weight per length": "kg/m", "torque": "kN m"},
    "field": {"length": "ft", "force": "klbf", "pressure": "psi", "density": "ppg", "build rate": "deg/100ft",
              "force per length": "lbf/ft", "weight per length": "lb/ft", "speed": "ft/s",
              "acceleration": "ft/s2", "area": "in2", "rop": "ft/h", "torque": "kft lbf"},
}
"""Unit system -> quantity kind -> display unit (kinds not named show in their SI unit). `rop`: a rate of
penetration (a speed drilled, shown per hour)."""

SI_DISPLAY = {"kN": 1e-3, "MPa": 1e-6, "kN m": 1e-3}
"""The SI display units that are a power of ten of their key unit (no pint needed)."""


def _pint_unit(unit: str) -> str:
    """A display unit in pint's spelling: "N s/m2" -> "N*s/m**2" (a divisor with a number is bracketed later)."""
    return re.sub(r"([A-Za-z])(\d)", r"\1**\2", unit).replace(" ", "*")


def display_unit(si_unit: str, system: str = "si", key: str = "") -> tuple[str, float]:
    """(display unit, factor SI -> display) of a value in `si_unit` ("N", "m", "Pa", ...) in a unit system.

    `key` (a dataset or case key) picks a special kind: a rate of penetration (`rop`) shows per hour."""
    if system not in DISPLAY:
        raise InputError(f"unknown unit system {system!r}; choose one of {', '.join(SYSTEMS)}")
    kind = kind_of_unit(si_unit)
    if kind is None:
        return si_unit, 1.0
    name = "rop" if "rop" in key.split(".")[-1] and kind.name == "speed" else kind.name
    unit = DISPLAY[system].get(name, kind.unit)
    if unit == kind.unit:
        return unit, 1.0
    if unit in SI_DISPLAY:  # the SI display units, without loading pint
        return unit, SI_DISPLAY[unit]
    return unit, factor(kind.pint, _pint_unit(unit))


def display(value, si_unit: str, system: str = "si", key: str = ""):
    """(value in display units, display unit) of a value (number or array) in `si_unit`."""
    unit, f = display_unit(si_unit, system, key)
    return value * f if f != 1.0 else value, unit


def display_key(key: str, value, system: str = "si"):
    """(label, value) of a value under a unit-suffixed key: ("delta_wob (klbf)", 2.1) for ("delta_wob_n", 9341.0)
    in field units; a key without a unit, or a value that is not a number or a list of numbers, is unchanged."""
    kind = kind_of_key(key)
    numeric = isinstance(value, (int, float)) and not isinstance(value, bool)
    numbers = isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value)
    if kind is None or not (numeric or numbers):
        return key, value
    unit, f = display_unit(kind.unit, system, key)
    suffix = next(s for s, k in KEY_SUFFIXES if k == kind.name and re.sub(r"\[\d+\]$", "", key).endswith(s))
    name = key[: len(key) - len(suffix)] if key.endswith(suffix) else key
    return f"{name} ({unit})", [v * f for v in value] if numbers else value * f


# ----------------------------------------------------------------------------- CSV headers with units

_HEADER = re.compile(r"^\s*([A-Za-z][A-Za-z ]*?)\s*(?:[\[(]\s*([^\])]+?)\s*[\])])?\s*$")


def header_unit(name: str) -> tuple[str, str | None]:
    """A CSV column header -> (base name in lower case, unit or None): `md_ft`, `MD (ft)`, `MD [ft]`, `md`.

    The unit is the text in brackets, or the last `_`-separated part (`inc_deg` -> deg)."""
    m = _HEADER.match(name.replace("°", "deg"))
    if m and m.group(2):
        return m.group(1).strip().lower(), m.group(2).strip()
    base, _, unit = name.strip().lower().rpartition("_")
    if base:
        return base, unit
    return name.strip().lower(), None


def split_rows(text: str) -> list[list[str]]:
    """The rows of a CSV text (lines starting with # and blank lines skipped): the separator (tab, semicolon
    or comma) detected from the header; with semicolons, decimal commas ("1432,56") are read as points."""
    import csv

    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        return []
    head = lines[0]
    sep = "\t" if "\t" in head else ";" if ";" in head else ","
    rows = [[c.strip() for c in row] for row in csv.reader(lines, delimiter=sep)]
    if sep == ";":
        rows = [rows[0]] + [[re.sub(r"^([-+]?\d+),(\d+)$", r"\1.\2", c) for c in row] for row in rows[1:]]
    return rows
