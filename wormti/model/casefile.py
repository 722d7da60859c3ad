"""Case files (TOML) <-> Case: strict keys, layered defaults, `--set a.b=value` overrides, provenance hash.

Layering: built-in defaults  <  the case file  <  `--set` overrides. The fully resolved form (every key,
file units) is what `resolved_toml` writes and `case_hash` hashes; it reloads to the same Case.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import re
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from .. import units
from ..errors import InputError
from .case import Case, Drilling, Fluid, Friction, Numerics, check_stability
from .drillstring import DrillString, Section
from .rotation import Rotation
from .tools import Tools
from .well import HoleSection, Well, read_survey_csv

_NUM = (int, float)
_NUMSTR = (str, int, float)

# The accepted types of every file key, by table. The defaults are the dataclasses' own (written once, there);
# keys in file units differ from their field only by the conversion in FILE_UNITS.
TYPES: dict[str, dict[str, tuple[type, ...]]] = {
    "well": {"profile": (str,), "td_m": _NUM, "kickoff_m": _NUM, "build_rate_deg_per_30m": _NUM,
             "landing_inc_deg": _NUM, "azimuth_deg": _NUM, "survey_csv": (str,)},
    "fluid": {"density_kg_m3": _NUM, "plastic_viscosity_pa_s": _NUM, "pulse_speed_m_s": _NUM, "drag_n_s_m2": _NUM,
              "torsional_drag_n_m_s": _NUM},
    "friction": {"static": _NUM, "dynamic": _NUM, "law": (str,), "normal_force_sign": (str,),
                 "buckling_contact": (str,), "rotating": _NUM},
    "drilling": {"rop_m_s": _NUM, "bit_bc": (str,), "initial_wob_n": _NUM, "top_force_n": _NUMSTR,
                 "initial_state": (str,), "block_weight_n": _NUM, "torque_on_bit_n_m": _NUM, "rpm": _NUM,
                 "trip_speed_m_s": _NUM, "top_drive_torque_limit_n_m": _NUM},
    "tools": {"arrangement": (str,), "shaker_positions_m": (list,), "shaker_above_bit_m": (list,),
              "shaker_length_m": _NUM,
              "carrying_area_m2": _NUMSTR, "pressure_amplitude_pa": _NUM, "frequency_hz": _NUM, "start_s": _NUM,
              "pulse_shape": (str,)},
    "numerics": {"node_spacing_m": _NUM, "time_step_s": _NUM, "duration_s": _NUM, "output_interval_s": _NUM,
                 "settle_s": _NUM},
    "rotation": {"top": (str,), "bit": (str,), "ramp_s": _NUM, "start_s": _NUM, "rocking_amplitude_deg": _NUM,
                 "rocking_period_s": _NUM, "bit_torque_factor": _NUM, "bit_diameter_m": _NUM},
}
SECTION_TYPES: dict[str, tuple[type, ...]] = {"length_m": _NUM, "od_m": _NUM, "id_m": _NUM, "weight_kg_per_m": _NUM,
                                              "density_kg_m3": _NUM, "youngs_modulus_pa": _NUM, "grade": (str,),
                                              "yield_strength_pa": _NUM, "tool_joint_od_m": _NUM,
                                              "make_up_torque_n_m": _NUM, "shear_modulus_pa": _NUM}
HOLE_TYPES: dict[str, tuple[type, ...]] = {"bottom_md_m": _NUM, "diameter_m": _NUM, "cased": (bool,),
                                           "friction_static": _NUM, "friction_dynamic": _NUM,
                                           "friction_rotating": _NUM}
"""Keys of each `[[well.hole]]` table (engineering.md §13); those whose default is None are optional."""
OPTIONAL_KEYS = {("drilling", "block_weight_n"), ("drilling", "torque_on_bit_n_m"), ("drilling", "rpm"),
                 ("drilling", "trip_speed_m_s"), *(("rotation", k) for k in TYPES["rotation"])}
"""Keys added after case hashes were first recorded: written into the resolved form only when given, so a case
that does not use them resolves (and hashes) exactly as before. `[[well.hole]]` and `[rotation]` (absent when
none of its keys is given) are treated the same way."""
CLASSES = {"well": Well, "fluid": Fluid, "friction": Friction, "drilling": Drilling, "tools": Tools,
           "numerics": Numerics, "rotation": Rotation}
FILE_UNITS: dict[str, tuple[str, units.Conversion]] = {
    key: (field, units.TO_SI[units.unit_of_key(key)]) for key, field in (
        ("build_rate_deg_per_30m", "build_rate_rad_per_m"), ("landing_inc_deg", "landing_inc_rad"),
        ("azimuth_deg", "azimuth_rad"))}
"""[well] keys in a file unit other than their field's -> (dataclass field, the conversion of the key's unit,
`units.TO_SI`): converted here, in `build_case` and back for the defaults."""
REQUIRED = {"well": ("profile", "td_m")}
FILE_ONLY_DEFAULTS = {("well", "survey_csv"): "", ("tools", "shaker_above_bit_m"): None,
                      ("section", "weight_kg_per_m"): None}
"""Keys with no dataclass field of their own (the survey file is read into `Well.survey`; above-bit distances
and a weight per length become `Tools.shaker_positions_m` and `Section.id_m` in `build_case`). None: optional,
left out of the resolved case when not given (so the hashes of the files without them do not change)."""
EXCLUSIVE = {"shaker_above_bit_m": "shaker_positions_m", "shaker_positions_m": "shaker_above_bit_m",
             "weight_kg_per_m": "id_m", "id_m": "weight_kg_per_m"}
"""Pairs of keys saying the same thing two ways: a file gives one; a later layer (--set, [overrides], a sweep
point) setting one replaces the other."""


def _file_default(sec: str, key: str, defaults: dict[str, Any]) -> Any:
    if (sec, key) in FILE_ONLY_DEFAULTS:
        return FILE_ONLY_DEFAULTS[sec, key]
    if key in FILE_UNITS:
        field_name, conversion = FILE_UNITS[key]
        return float(f"{conversion.from_si(defaults[field_name]):.12g}")  # 3 deg/30m, not 2.9999999999999996
    value = defaults[key]
    return list(value) if isinstance(value, tuple) else value


def _schema(cls, types: dict[str, tuple[type, ...]], required=()) -> dict[str, tuple[tuple[type, ...], Any]]:
    defaults = {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}
    return {key: (t, None if key in required else _file_default(cls.__name__.lower(), key, defaults))
            for key, t in types.items()}


# key -> (accepted python types, default); default None: required (well) or optional (sections' length_m)
SCHEMA: dict[str, dict[str, tuple[tuple[type, ...], Any]]] = {
    sec: _schema(CLASSES[sec], t, REQUIRED.get(sec, ())) for sec, t in TYPES.items()}
SECTION_SCHEMA: dict[str, tuple[tuple[type, ...], Any]] = _schema(Section, SECTION_TYPES, ("length_m",))
HOLE_SCHEMA: dict[str, tuple[tuple[type, ...], Any]] = _schema(HoleSection, HOLE_TYPES)
TOP_KEYS = ("name", "well", "string", *[k for k in SCHEMA if k != "well"])

DEFAULT_CASE_TOML = """\
# The built-in default: the paper's 3000 m horizontal string, three-shaker earthworm at 4 MPa, 24 Hz, 50 s,
# drilling ahead in steady sliding with 20 kN WOB (the paper's own start is initial_state = "static_limit").
name = "horizontal_3000_earthworm"

[well]
profile = "horizontal"
td_m = 3000.0

[[string.sections]]
od_m = 0.127
id_m = 0.1086

[tools]
arrangement = "earthworm"
shaker_positions_m = [750.0, 1500.0, 2250.0]
pressure_amplitude_pa = 4e6
frequency_hz = 24.0

[drilling]
# steady sliding at the ROP with 20 kN on the bit (engineering.md §11): the gain at constant surface load
initial_state = "sliding"
initial_wob_n = 20000.0
"""


class CaseError(InputError):
    """A case file or override that cannot be used; the message names the key and the fix."""


def _closest(name: str, options) -> str:
    import difflib

    match = difflib.get_close_matches(name, list(options), n=1)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _check_type(where: str, value: Any, types: tuple[type, ...]) -> Any:
    """The value of the file key at `where` (dotted), a quantity string converted to the key's unit, its type
    checked. Keys taking words as well as numbers ("bore", "static") keep a word for their dataclass to check."""
    if isinstance(value, str) and (str not in types or _numeric(value)):
        try:
            value = units.key_value(where, value)
        except InputError as exc:
            raise CaseError(str(exc)) from None
    if (isinstance(value, bool) and bool not in types) or not isinstance(value, types):
        names = " or ".join(dict.fromkeys("number" if t in _NUM else t.__name__ for t in types))
        hint = " (write numbers without quotes)" if isinstance(value, str) and "number" in names else ""
        raise CaseError(f"{where}: expected {names}, got {value!r}{hint}")
    if isinstance(value, float) and not math.isfinite(value):
        raise CaseError(f"{where}: must be finite, got {value!r}")
    return float(value) if (isinstance(value, int) and float in types) else value


def _numeric(text: str) -> bool:
    return bool(re.match(r"\s*[-+]?(\d|\.\d)", text))


def _resolve_table(where: str, table: str, given: dict[str, Any], schema: dict[str, tuple[tuple[type, ...], Any]],
                   required: tuple[str, ...] = (), other_tables: bool = False, no_default: tuple[str, ...] = (),
                   extra: tuple[str, ...] = ()) -> dict[str, Any]:
    """One table of a case file checked against its schema (keys, types; quantity strings converted) with its
    defaults filled in. A key without a default is required when listed in `required`, else optional (left
    out); keys in `no_default` get none. `other_tables`: an unknown key also suggests another table's key.
    `extra`: names of the sub-tables the caller resolves (e.g. well.hole), allowed and named in the message."""
    for key in given:
        if key not in schema:  # a close name in this table, else the same name in another
            hint = _closest(key, [*schema, *extra])
            if not hint and other_tables:
                other = _suggest_key(f"{where}.{key}").strip()
                hint = f" ({other})" if other else ""
            allowed = [*schema, *(f"[[{where}.{e}]]" for e in extra)]
            raise CaseError(f"unknown key {where}.{key}{hint}; allowed in {table}: {', '.join(allowed)}")
    res = {}
    for key, (types, default) in schema.items():
        if key in given:
            res[key] = _check_type(f"{where}.{key}", given[key], types)
        elif key in required:
            raise CaseError(f"{where}.{key} is required; add it to {table}")
        elif default is not None and key not in no_default:
            res[key] = copy.copy(default)
    return res


def resolve(raw: dict[str, Any]) -> dict[str, Any]:
    """Fill defaults and check keys and types. Returns the file-form dict with every key present."""
    for key in raw:
        if key not in TOP_KEYS:
            raise CaseError(f"unknown case key {key!r}{_closest(key, TOP_KEYS)}; allowed: {', '.join(TOP_KEYS)}")
    out: dict[str, Any] = {"name": raw.get("name", "case")}
    if not isinstance(out["name"], str):
        raise CaseError("name: expected a string")
    if not out["name"] or out["name"] in (".", "..") or any(c in out["name"] for c in "/\\\0"):
        raise CaseError(f"name {out['name']!r}: it names the results file, so it must be a plain name without "
                        "path separators (e.g. \"well_4200\"); give the folder with -o")
    for sec, schema in SCHEMA.items():
        given = raw.get(sec, {})
        if not isinstance(given, dict):
            raise CaseError(f"[{sec}] must be a table")
        extra = ("hole",) if sec == "well" else ()
        out[sec] = _resolve_table(sec, f"[{sec}]", {k: v for k, v in given.items() if k not in extra}, schema,
                                  REQUIRED.get(sec, ()), other_tables=True,
                                  no_default=tuple(k for s_, k in OPTIONAL_KEYS if s_ == sec), extra=extra)
        if "hole" in extra and "hole" in given:
            out[sec]["hole"] = _resolve_list("well.hole", given["hole"], HOLE_SCHEMA, "[[well.hole]]")
        if sec == "rotation" and not out[sec]:
            del out[sec]
        if sec == "tools" and given.get("shaker_above_bit_m") and given.get("shaker_positions_m"):
            raise CaseError("tools.shaker_positions_m (measured depths) and tools.shaker_above_bit_m (distances "
                            "above the bit) say the same thing; give one of them")
    string = raw.get("string", {})
    if not isinstance(string, dict):
        raise CaseError("[string] must be a table with [[string.sections]]")
    for key in string:
        if key != "sections":
            raise CaseError(f"unknown key string.{key}{_closest(key, ['sections'])}; use [[string.sections]]")
    sections = string.get("sections", [{}])
    for i, sec in enumerate(sections if isinstance(sections, list) else []):
        if isinstance(sec, dict) and "weight_kg_per_m" in sec and "id_m" in sec:
            raise CaseError(f"string.sections[{i}]: give id_m or weight_kg_per_m (the ID is derived from the "
                            "weight), not both")
    out["string"] = {"sections": _resolve_list(
        "string.sections", sections, SECTION_SCHEMA, "[[string.sections]]",
        no_default=lambda t: ("id_m",) if "weight_kg_per_m" in t else ())}
    for key in ("shaker_positions_m", "shaker_above_bit_m"):
        if key in out["tools"]:
            out["tools"][key] = [_check_type(f"tools.{key}[{i}]", x, _NUM) for i, x in enumerate(out["tools"][key])]
    return out


def _resolve_list(where: str, tables: Any, schema: dict[str, tuple[tuple[type, ...], Any]], form: str,
                  no_default=lambda table: ()) -> list:
    """Resolve an array of tables (`[[string.sections]]`, `[[well.hole]]`), each by `_resolve_table`: keys and
    types checked, defaults filled; a key whose default is None stays absent (optional)."""
    if not isinstance(tables, list) or not tables:
        raise CaseError(f"{where}: give at least one {form} table")
    out = []
    for i, t in enumerate(tables):
        if not isinstance(t, dict):
            raise CaseError(f"{where}[{i}] must be a table")
        out.append(_resolve_table(f"{where}[{i}]", form, t, schema, no_default=no_default(t)))
    return out


def build_case(res: dict[str, Any]) -> Case:
    """Resolved file-form dict -> Case (units converted to SI here). Raises CaseError.

    A relative `well.survey_csv` is read from the working directory: `absolute_paths` anchors it first.
    """
    try:
        w = res["well"]
        survey = None
        if w["profile"] == "survey":
            if not w.get("survey_csv"):
                raise CaseError('well.survey_csv is required for profile = "survey"; give the CSV path')
            survey = read_survey_csv(Path(w["survey_csv"]))
        well = Well(
            profile=w["profile"],
            td_m=w["td_m"],
            kickoff_m=w["kickoff_m"],
            **{field: conversion.to_si(w[key]) for key, (field, conversion) in FILE_UNITS.items()},
            survey=survey,
            hole=tuple(HoleSection(**h) for h in w.get("hole", ())),
        )
        t = dict(res["tools"])
        above = t.pop("shaker_above_bit_m", None)
        # distances above the bit -> measured depths, once, here (the string reaches TD)
        t["shaker_positions_m"] = tuple(t["shaker_positions_m"]) if not above else \
            tuple(w["td_m"] - a for a in above)
        sections = []
        for s in res["string"]["sections"]:
            s = dict(s)
            if "weight_kg_per_m" in s:
                s["id_m"] = Section.id_from_weight_m(s["od_m"], s.pop("weight_kg_per_m"), s["density_kg_m3"])
            sections.append(Section(**s))
        if not isinstance(t["carrying_area_m2"], str):
            t["carrying_area_m2"] = float(t["carrying_area_m2"])
        d = dict(res["drilling"])
        if not isinstance(d["top_force_n"], str):
            d["top_force_n"] = float(d["top_force_n"])
        case = Case(
            name=res["name"],
            well=well,
            string=DrillString(tuple(sections)),
            fluid=Fluid(**res["fluid"]),
            friction=Friction(**res["friction"]),
            drilling=Drilling(**d),
            tools=Tools(**t),
            numerics=Numerics(**res["numerics"]),
            rotation=Rotation(**res.get("rotation", {})),
        )
        check_stability(case)  # every path to a Case (case files, sweep points, placement) refuses it here
        return case
    except CaseError:
        raise
    except InputError as exc:  # a dataclass's validation
        raise CaseError(str(exc)) from None


def parse_set(assignment: str) -> tuple[list[str], Any]:
    """'a.b=value' -> (['a', 'b'], value); value parsed as TOML (numbers, strings, lists), else a bare string."""
    if "=" not in assignment:
        raise CaseError(f"--set {assignment!r}: expected section.key=value, e.g. --set friction.static=0.3")
    key, _, text = assignment.partition("=")
    path = [k for k in key.strip().split(".") if k]
    if not path:
        raise CaseError(f"--set {assignment!r}: empty key")
    text = text.strip()
    try:
        value = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        value = text
    return path, value


def apply_overrides(raw: dict[str, Any], sets: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """Apply `--set` assignments to a raw case dict (not in place). `string.sections.0.od_m` indexes lists."""
    out = copy.deepcopy(raw)
    for assignment in sets:
        path, value = parse_set(assignment)
        if path[0] not in TOP_KEYS:  # e.g. frequency_hz for tools.frequency_hz
            raise CaseError(f"--set {assignment}: unknown case key {path[0]!r} ({_suggest_key('.'.join(path))}"
                            "use section.key, e.g. --set tools.frequency_hz=18)")
        set_path(out, path, value)
    return out


def set_path(d: dict[str, Any], path: list[str], value: Any) -> None:
    node: Any = d
    for i, k in enumerate(path[:-1]):
        if isinstance(node, list):
            try:
                node = node[int(k)]
            except (ValueError, IndexError):
                raise CaseError(f"{'.'.join(path)}: {k!r} is not a valid index; {'.'.join(path[:i])} is a list "
                                f"of {len(node)}, indexed from 0 (e.g. {'.'.join([*path[:i], '0', *path[i:][1:]])})"
                                ) from None
            continue
        if k == "sections" and isinstance(node, dict) and k not in node:
            node[k] = [{}]
        node = node.setdefault(k, {})
        if not isinstance(node, (dict, list)):
            raise CaseError(f"{'.'.join(path[: i + 1])} is not a table; cannot set {'.'.join(path)}")
    last = path[-1]
    if isinstance(node, dict) and last in EXCLUSIVE:  # a later layer's way of saying it replaces the earlier's
        node.pop(EXCLUSIVE[last], None)
    if isinstance(node, list):
        try:
            node[int(last)] = value
        except (ValueError, IndexError):
            raise CaseError(f"{'.'.join(path)}: {last!r} is not a valid index; {'.'.join(path[:-1])} is a list "
                            f"of {len(node)}, indexed from 0 (e.g. {'.'.join([*path[:-1], '0', last])})") from None
    else:
        node[last] = value


def read_toml_text(path: str | Path, what: str = "file") -> tuple[str, dict[str, Any]]:
    """(text, parsed) of a TOML file; CaseError naming the file on a read or syntax error."""
    path = Path(path)
    try:
        text = path.read_text()
        return text, tomllib.loads(text)
    except OSError as exc:
        raise CaseError(f"cannot read {what} {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise CaseError(f"{str(path)!r} is not a text (UTF-8) TOML file; give the {what} itself") from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{str(path)!r} is not valid TOML: {exc}") from None


FILE_KEYS = (("well", "survey_csv"),)
"""Case keys naming a file: a relative path there is relative to the file that set it."""


def absolute_paths(raw: dict[str, Any], folder: Path) -> dict[str, Any]:
    """Anchor the relative file paths of a (raw or resolved) case dict at `folder`, in place; returns it.

    Called once per layer: a case file (its folder), a sweep's or optimisation file's [overrides] (that
    file's folder), --set (the working directory). Paths already absolute are left alone.
    """
    for section, key in FILE_KEYS:
        sec = raw.get(section)
        v = sec.get(key) if isinstance(sec, dict) else None
        if isinstance(v, str) and v and not Path(v).is_absolute():
            sec[key] = str((Path(folder) / v).resolve())
    return raw


def read_case_file(path: str | Path) -> dict[str, Any]:
    """A case file's raw dict, its relative file paths anchored at its folder. Raises CaseError."""
    return absolute_paths(read_toml(path), Path(path).parent)


def read_toml(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except OSError as exc:
        raise CaseError(f"cannot read case file {str(path)!r}: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise CaseError(f"{str(path)!r} is not a text (UTF-8) TOML file; give the case file itself") from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{str(path)!r} is not valid TOML: {exc}") from None


def default_raw() -> dict[str, Any]:
    return tomllib.loads(DEFAULT_CASE_TOML)


def load_case(path: str | Path | None = None, sets: list[str] | tuple[str, ...] = ()) -> tuple[Case, dict[str, Any]]:
    """Load a case file (None: the built-in default) with overrides -> (Case, resolved dict)."""
    raw = default_raw() if path is None else read_case_file(path)
    raw = absolute_paths(apply_overrides(raw, sets), Path.cwd())
    res = resolve(raw)
    return build_case(res), res  # stable (build_case checks); the numerics warnings come with the batch


def resolved_toml(res: dict[str, Any]) -> str:
    """The fully resolved case as TOML text (every key, file units)."""
    return tomli_w.dumps(res)


def case_hash(res: dict[str, Any]) -> str:
    """sha256 of the resolved TOML, plus the survey file's bytes when there is one."""
    h = hashlib.sha256(resolved_toml(res).encode())
    survey = res.get("well", {}).get("survey_csv")
    if survey:
        try:
            h.update(Path(survey).read_bytes())
        except OSError:
            pass
    return h.hexdigest()


# ----------------------------------------------------------------------------- study files

STUDY_KEYS = ("name", "description", "base", "overrides")
"""Top-level keys every study file (sweep, optimisation) has; each kind adds its own table."""


def check_case_key(key: str, where: str) -> None:
    """CaseError unless `key` is a dotted case key (`section.key`, `string.sections.N.key` or `name`)."""
    parts = key.split(".")
    if len(parts) == 1 and parts[0] == "name":
        return
    if len(parts) == 2 and parts[0] in SCHEMA and parts[1] in SCHEMA[parts[0]]:
        return
    if len(parts) == 4 and parts[:2] == ["string", "sections"] and parts[2].isdigit() and parts[3] in SECTION_SCHEMA:
        return
    raise CaseError(f"{where}: {key!r} is not a case key ({_suggest_key(key)}use section.key, e.g. friction.static, "
                    "or string.sections.0.od_m)")


def _suggest_key(key: str) -> str:
    """"did you mean 'tools.frequency_hz'? " for a dotted key that is not one ("" when nothing is close): a key
    whose name is the same comes first (frequency_hz -> tools.frequency_hz), then the closest spelling."""
    import difflib

    known = [f"{sec}.{k}" for sec in SCHEMA for k in SCHEMA[sec]] + [f"string.sections.0.{k}" for k in SECTION_SCHEMA]
    name = key.split(".")[-1]
    match = [k for k in known if k.split(".")[-1] == name] or difflib.get_close_matches(key, known, n=1)
    return f"did you mean {match[0]!r}? " if match else ""


def study_base(raw: dict[str, Any], base_dir: Path | None, sets: list[str] | tuple[str, ...] = ()) -> dict[str, Any]:
    """The base case (raw dict) of a study file: its `base` ("default" or a case file, relative to the study
    file's folder `base_dir`), then its `[overrides]` (dotted case keys), then `sets` (`--set`). Relative file
    paths are anchored once per layer (the case file, the study file, the working directory). CaseError
    names the key at fault. The one loader of sweep and optimisation files."""
    base = raw.get("base", "default")
    if not isinstance(base, str):
        raise CaseError(f'base must be a case file path or "default", got {base!r}')
    if base == "default":
        case_raw = default_raw()
    else:
        p = Path(base)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        try:
            case_raw = read_case_file(p)
        except CaseError as exc:
            raise CaseError(f"base: {exc}") from None
    overrides = raw.get("overrides", {})
    if not isinstance(overrides, dict):
        raise CaseError('[overrides] must be a table of "section.key" = value')
    for k, v in overrides.items():
        check_case_key(k, "overrides")
        set_path(case_raw, k.split("."), copy.deepcopy(v))
    if base_dir is not None:
        absolute_paths(case_raw, base_dir)  # a file path set in [overrides] is relative to the study file
    return absolute_paths(apply_overrides(case_raw, list(sets)), Path.cwd())
