"""The command line stays a thin skin: short functions, no private names of the library, one way to print."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from wormti_cli.common import Column, echo_lines, output_lines, show, table_lines

CLI = Path(__file__).resolve().parent.parent / "cli"
MAX_LINES = 60
"""The longest a function in cli/ may be, from its `def` line to the end of its body (decorators not counted)."""
PENDING: set[str] = set()
"""Commands still being thinned by their owners: skipped by the two checks below until they comply (then removed
from this set)."""
LIBRARY = ("wormti", "wormti_paper")


def _modules():
    return [p for p in sorted(CLI.glob("*.py")) if p.name not in PENDING]


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def long_functions(source: str, limit: int = MAX_LINES) -> list[tuple[str, int]]:
    """(name, length) of every function in `source` longer than `limit` lines, nested ones included."""
    return [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(ast.parse(source))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > limit]


def private_imports(source: str) -> list[str]:
    """Every `module.name` imported from the library (`wormti`, `wormti_paper`) whose name or module path is
    private (`_name`; dunders such as `__version__` are public)."""
    out = []
    for n in ast.walk(ast.parse(source)):
        if isinstance(n, ast.ImportFrom) and n.level == 0 and n.module and n.module.split(".")[0] in LIBRARY:
            parts = n.module.split(".")
            out += [f"{n.module}.{a.name}" for a in n.names if _private(a.name) or any(map(_private, parts))]
        elif isinstance(n, ast.Import):
            out += [a.name for a in n.names if a.name.split(".")[0] in LIBRARY and any(map(_private,
                                                                                           a.name.split(".")))]
    return out


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.name)
def test_no_long_functions_in_the_cli(path):
    assert long_functions(path.read_text()) == [], f"{path.name}: split these (helpers go in the library)"


@pytest.mark.parametrize("path", _modules(), ids=lambda p: p.name)
def test_no_private_library_names_in_the_cli(path):
    assert private_imports(path.read_text()) == [], f"{path.name}: make the name public in the library"


def test_pending_files_exist():
    """A name left in PENDING after its file was renamed would silently skip nothing."""
    assert all((CLI / name).is_file() for name in PENDING)


def test_the_checks_catch_what_they_look_for():
    long = "def f():\n" + "    x = 1\n" * MAX_LINES
    assert long_functions(long) == [("f", MAX_LINES + 1)] and long_functions(long, MAX_LINES + 1) == []
    assert long_functions("@click.command()\n@more\ndef f():\n" + "    x = 1\n" * (MAX_LINES - 1)) == []
    src = ("from wormti.studies.sweepfile import _monte_carlo, load_sweep\nfrom wormti import __version__\n"
           "from wormti._version import v\nimport wormti_paper._x\nfrom ._own import y\nfrom numpy import _z\n")
    assert private_imports(src) == ["wormti.studies.sweepfile._monte_carlo", "wormti._version.v", "wormti_paper._x"]


# ----------------------------------------------------------------------------- the shared printer


def test_table_lines_scale_to_the_display_units_and_name_them():
    cols = (Column("mode", "mode", width=8, align="<"), Column("depth", "md_m", ".1f", 10, unit="m"),
            Column("load", "f_n", ".2f", 11, unit="N", gap=1), Column("ok", get=lambda r: "yes" if r["ok"] else "NO"))
    rows = [{"mode": "pickup", "md_m": 304.8, "f_n": 4448.2216152605, "ok": True}]
    assert table_lines(cols, rows) == ["   mode        depth (m)   load (kN)   ok",
                                       "   pickup          304.8        4.45   yes"]
    assert table_lines(cols, rows, "field") == ["   mode       depth (ft) load (klbf)   ok",
                                                "   pickup         1000.0        1.00   yes"]
    assert table_lines(cols, rows, header=False) == table_lines(cols, rows)[1:]


def test_show_prints_lines_or_one_json_object(capsys):
    show(False, {"a": 1}, [("case", "x"), "plain", *output_lines(store="s.h5", figure=None)])
    assert capsys.readouterr().out == "case        x\nplain\nstore       s.h5\n"
    show(True, lambda: {"a": float("nan")}, lambda: 1 / 0)  # the text is not formed for --json
    assert json.loads(capsys.readouterr().out) == {"a": None}
    echo_lines([("report", "r.md"), ("", "r.html")], width=7)
    assert capsys.readouterr().out == "report  r.md\n        r.html\n"


def test_the_reproduce_verdicts_keep_their_columns():
    from wormti_cli.reproduce import CLAIM_COLUMNS

    claims = [{"figure": "Fig. 4", "verdict": "agrees", "finding": "delta WOB grows with amplitude"}]
    assert table_lines(CLAIM_COLUMNS, claims, header=False) == ["Fig. 4  agrees     delta WOB grows with amplitude"]
