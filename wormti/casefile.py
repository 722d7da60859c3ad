"""Case files (TOML) <-> Case: strict keys, layered defaults, `--set a.b=value` overrides, provenance hash.

Layering: built-in defaults  <  the case file  <  `--set` overrides. The fully resolved form (every key,
file units) is what `resolved_toml` writes and `case_hash` hashes; it reloads to the same Case.
"""

from __future__ import annotations

import copy
import hashlib
import math
import tomllib
from pathlib import Path
from typing import Any

import tomli_w

from . import units
from .case import Case, Drilling, Fluid, Friction, Numerics
from .discretise import check_stability
from .drillstring import DrillString, Section
from .tools import Tools
from .well import Well, read_survey_csv

_NUM = (int, float)

# key -> (accepted python types, default). `None` default: optional / required as noted.
SCHEMA: dict[str, dict[str, tuple[tuple[type, ...], Any]]] = {
    "well": {
        "profile": ((str,), None),
        "td_m": (_NUM, None),
        "kickoff_m": (_NUM, 0.0),
        "build_rate_deg_per_30m": (_NUM, 3.0),
        "landing_inc_deg": (_NUM, 90.0),
        "azimuth_deg": (_NUM, 0.0),
        "survey_csv": ((str,), ""),
    },
    "fluid": {
        "density_kg_m3": (_NUM, 1200.0),
        "plastic_viscosity_pa_s": (_NUM, 0.02),
        "pulse_speed_m_s": (_NUM, 1200.0),
        "drag_n_s_m2": (_NUM, 50.0),
    },
    "friction": {
        "static": (_NUM, 0.35),
        "dynamic": (_NUM, 0.25),
        "law": ((str,), "stick_slip"),
        "normal_force_sign": ((str,), "physical"),
    },
    "drilling": {
        "rop_m_s": (_NUM, 0.001),
        "bit_bc": ((str,), "unilateral"),
        "initial_wob_n": (_NUM, 0.0),
        "top_force_n": ((str, int, float), "static"),
    },
    "tools": {
        "arrangement": ((str,), "none"),
        "shaker_positions_m": ((list,), []),
        "shaker_length_m": (_NUM, 5.0),
        "carrying_area_m2": ((str, int, float), "bore"),
        "pressure_amplitude_pa": (_NUM, 4e6),
        "frequency_hz": (_NUM, 24.0),
        "start_s": (_NUM, 0.5),
        "pulse_shape": ((str,), "sine"),
    },
    "numerics": {
        "node_spacing_m": (_NUM, 5.0),
        "time_step_s": (_NUM, 5e-4),
        "duration_s": (_NUM, 50.0),
        "output_interval_s": (_NUM, 0.01),
        "settle_s": (_NUM, 5.0),
    },
}
SECTION_SCHEMA: dict[str, tuple[tuple[type, ...], Any]] = {
    "length_m": (_NUM, None),
    "od_m": (_NUM, 0.127),
    "id_m": (_NUM, 0.1086),
    "density_kg_m3": (_NUM, 7850.0),
    "youngs_modulus_pa": (_NUM, 210e9),
}
TOP_KEYS = ("name", "well", "string", *[k for k in SCHEMA if k != "well"])

DEFAULT_CASE_TOML = """\
# The built-in default: the paper's 3000 m horizontal string, three-shaker earthworm at 4 MPa, 24 Hz, 50 s.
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
"""


class CaseError(ValueError):
    """A case file or override that cannot be used; the message names the key and the fix."""


def _closest(name: str, options) -> str:
    import difflib

    match = difflib.get_close_matches(name, list(options), n=1)
    return f" (did you mean {match[0]!r}?)" if match else ""


def _check_type(where: str, value: Any, types: tuple[type, ...]) -> Any:
    if isinstance(value, bool) or not isinstance(value, types):
        names = " or ".join(dict.fromkeys("number" if t in _NUM else t.__name__ for t in types))
        hint = " (write numbers without quotes)" if isinstance(value, str) and "number" in names else ""
        raise CaseError(f"{where}: expected {names}, got {value!r}{hint}")
    if isinstance(value, float) and not math.isfinite(value):
        raise CaseError(f"{where}: must be finite, got {value!r}")
    return float(value) if (isinstance(value, int) and float in types) else value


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
        for key in given:
            if key not in schema:
                raise CaseError(
                    f"unknown key {sec}.{key}{_closest(key, schema)}; allowed in [{sec}]: {', '.join(schema)}"
                )
        res = {}
        for key, (types, default) in schema.items():
            if key in given:
                res[key] = _check_type(f"{sec}.{key}", given[key], types)
            elif default is None:
                if sec == "well":
                    raise CaseError(f"{sec}.{key} is required; add it to [{sec}]")
            else:
                res[key] = copy.copy(default)
        out[sec] = res
    string = raw.get("string", {})
    if not isinstance(string, dict):
        raise CaseError("[string] must be a table with [[string.sections]]")
    for key in string:
        if key != "sections":
            raise CaseError(f"unknown key string.{key}{_closest(key, ['sections'])}; use [[string.sections]]")
    sections = string.get("sections", [{}])
    if not isinstance(sections, list) or not sections:
        raise CaseError("string.sections: give at least one [[string.sections]] table")
    res_secs = []
    for i, s in enumerate(sections):
        if not isinstance(s, dict):
            raise CaseError(f"string.sections[{i}] must be a table")
        for key in s:
            if key not in SECTION_SCHEMA:
                raise CaseError(
                    f"unknown key string.sections[{i}].{key}{_closest(key, SECTION_SCHEMA)}; "
                    f"allowed: {', '.join(SECTION_SCHEMA)}"
                )
        rs = {}
        for key, (types, default) in SECTION_SCHEMA.items():
            if key in s:
                rs[key] = _check_type(f"string.sections[{i}].{key}", s[key], types)
            elif default is not None:
                rs[key] = default
        res_secs.append(rs)
    out["string"] = {"sections": res_secs}
    pos = out["tools"]["shaker_positions_m"]
    out["tools"]["shaker_positions_m"] = [
        _check_type(f"tools.shaker_positions_m[{i}]", x, _NUM) for i, x in enumerate(pos)
    ]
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
            build_rate_rad_per_m=units.deg_per_30m_to_rad_per_m(w["build_rate_deg_per_30m"]),
            landing_inc_rad=w["landing_inc_deg"] * units.DEG_TO_RAD,
            azimuth_rad=w["azimuth_deg"] * units.DEG_TO_RAD,
            survey=survey,
        )
        t = dict(res["tools"])
        t["shaker_positions_m"] = tuple(t["shaker_positions_m"])
        if not isinstance(t["carrying_area_m2"], str):
            t["carrying_area_m2"] = float(t["carrying_area_m2"])
        d = dict(res["drilling"])
        if not isinstance(d["top_force_n"], str):
            d["top_force_n"] = float(d["top_force_n"])
        case = Case(
            name=res["name"],
            well=well,
            string=DrillString(tuple(Section(**s) for s in res["string"]["sections"])),
            fluid=Fluid(**res["fluid"]),
            friction=Friction(**res["friction"]),
            drilling=Drilling(**d),
            tools=Tools(**t),
            numerics=Numerics(**res["numerics"]),
        )
        check_stability(case)  # every path to a Case (case files, sweep points, placement) refuses it here
        return case
    except CaseError:
        raise
    except ValueError as exc:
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
