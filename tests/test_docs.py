"""The repository carries its own knowledge: every file the docs, the code and `--help` cite exists, the docs'
examples are real input, and the README is a front door.

What counts as a reference to a repository file (the token rule, kept simple on purpose):
- a markdown link target `](path)` that is not a URL (`http...`, `mailto:`) or a bare `#anchor` (an anchor
  after a path is dropped);
- a token with at least one `/` ending in .md, .py, .toml, .csv, .sh, .json, .png, .svg, .html or .txt
  (`docs/spec/model.md`, `sweeps/cases/reach_well_4200.toml`, `../reach.md`);
- a bare `NAME.md` (`engineering.md §13`, `model.md`) or `NAME.py` (`statics.py`).
A path resolves relative to the repository root, to the citing file's folder or to one of that folder's parents
(a `../x/y` example relative to some folder: where `x/y` is the tail of a repository path);
a bare `NAME.md` must name exactly one file in the repository, a bare `NAME.py` at least one (modules of one name
live in several packages). Placeholders are not references: a name whose stem is upper case (`CASE.toml`,
`FIG.png`, but not `README.md`) or folder (`DIR/report.md`), `NAME`, a path holding `*`, `<`, `{` or `NNNN`,
and a path under `wormti-results/` (an output). Bare .toml / .csv / .png names are
outputs and temporary files in examples, so they are not checked. Any path into a `shared` folder above the
repository (its notes or spec: `OUTSIDE`) is a failure: nothing may point outside the repository. In Python
files only docstrings and comments are read (string literals are data; the CLI's help is read through
`--help`); this file is not scanned (it cites made-up references to test the checker).
"""

from __future__ import annotations

import os
import re
from functools import cache
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

ROOT = Path(__file__).resolve().parent.parent
SKIP_DIRS = {".git", ".venv", "node_modules", "__pycache__", ".pytest_cache", ".ruff_cache", "build", "dist"}
EXTS = "md|py|toml|csv|sh|json|png|svg|html|txt"
LINK = re.compile(r"\]\(([^)\s]+)\)")
PATH = re.compile(rf"(?<![\w./~-])((?:\.\.?/)*[\w.-]+(?:/[\w.-]+)+\.(?:{EXTS}))(?![\w/-])")
BARE = re.compile(r"(?<![\w./~-])([\w-]+\.(?:md|py))(?![\w/-])")
OUTSIDE = re.compile(r"\.\./shared\b|\bshared/(?:notes|spec)\b")
OUTPUT_DIRS = ("wormti-results/",)
"""Where commands write by default: a path under it names an output, not a file of the repository."""
PLACEHOLDER = re.compile(r"[*<{]|NNNN|(?<![A-Za-z])NAME(?![a-z])")


@cache
def repo_files() -> tuple[Path, ...]:
    """Every file of the working tree (not .git, not virtual environments or caches)."""
    out = []
    for folder, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if d not in SKIP_DIRS and not d.endswith(".egg-info")]
        out += [Path(folder) / f for f in files]
    return tuple(out)


@cache
def names() -> dict[str, int]:
    out: dict[str, int] = {}
    for p in repo_files():
        out[p.name] = out.get(p.name, 0) + 1
    return out


def is_placeholder(token: str) -> bool:
    *dirs, name = token.split("/")
    stem, ext = name.split(".", 1) if "." in name else (name, "")
    upper = [d.split(".")[0] for d in dirs] + ([stem] if ext != "md" else [])
    if token.startswith(OUTPUT_DIRS):
        return True
    return bool(PLACEHOLDER.search(token)) or any(re.fullmatch(r"[A-Z][A-Z0-9_]*", u) for u in upper)


def resolves(token: str, folder: Path, root: Path, counts: dict[str, int]) -> bool:
    """Whether `token` (cited from a file in `folder`) names a file or folder of the repository at `root`."""
    bases = [b for b in (folder, *folder.parents) if b.is_relative_to(root)] or [root]
    if any((b / token).exists() for b in bases):
        return True
    if "/" not in token:
        n = counts.get(token, 0)
        return n == 1 if token.endswith(".md") else n >= 1
    if token.startswith("../"):  # an example relative to some folder: its tail exists under one
        tail = re.sub(r"^(\.\./)+", "", token)
        files = repo_files() if root == ROOT else [p for p in root.rglob("*") if p.is_file()]
        return any(str(p).endswith("/" + tail) for p in files)
    return False


def references(text: str) -> list[str]:
    """The repository references in `text`, by the token rule of this module."""
    found = []
    for m in LINK.finditer(text):
        target = m.group(1).split("#", 1)[0]
        if target and not re.match(r"[a-z]+:", target):
            found.append(target)
    found += [m.group(1) for m in PATH.finditer(text)]
    found += [m.group(1) for m in BARE.finditer(text)]
    return [t for t in found if not is_placeholder(t)]


def missing(text: str, folder: Path, root: Path = ROOT, counts: dict[str, int] | None = None) -> list[str]:
    """The references in `text` that do not resolve, and any reference outside the repository."""
    counts = names() if counts is None else counts
    bad = [t for t in references(text) if not resolves(t, folder, root, counts)]
    return list(dict.fromkeys(bad + [m.group(0) for m in OUTSIDE.finditer(text)]))


def python_prose(source: str) -> str:
    """The docstrings and comments of a Python source: what its code cites (its string literals are data, e.g. a
    test's made-up file names; the CLI's help strings are checked through `--help`)."""
    import ast
    import io
    import tokenize

    out = [tok.string for tok in tokenize.generate_tokens(io.StringIO(source).readline) if tok.type == tokenize.COMMENT]
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            out.append(ast.get_docstring(node, clean=False) or "")
        elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
            out.append(node.value.value)  # attribute docstrings ("""...""" under an assignment)
    return "\n".join(out)


def cited_text(path: Path) -> str:
    return python_prose(path.read_text()) if path.suffix == ".py" else path.read_text()


def cited_files() -> list[Path]:
    """README.md, CHANGELOG.md, docs/**/*.md and the Python of the library, the CLI, the paper and the tests."""
    files = [ROOT / "README.md", ROOT / "CHANGELOG.md", *sorted((ROOT / "docs").rglob("*.md"))]
    for pkg in ("wormti", "cli", "wormti_paper", "tests"):
        files += sorted((ROOT / pkg).rglob("*.py"))
    return [f for f in files if f != Path(__file__).resolve()]  # this file cites made-up references on purpose


def help_texts() -> dict[str, str]:
    """The `--help` text of every command and subcommand of the CLI."""
    from wormti_cli.main import cli

    out = {}

    def walk(group: click.Group, path: list[str]) -> None:
        for name, cmd in group.commands.items():
            r = CliRunner().invoke(cli, [*path, name, "--help"])
            assert r.exit_code == 0, r.output
            out[" ".join([*path, name])] = r.output
            if isinstance(cmd, click.Group):
                walk(cmd, [*path, name])

    walk(cli, [])
    return out


# ----------------------------------------------------------------------------- the checker itself


def test_the_checker_finds_made_up_references(tmp_path):
    """On a small tree: real references pass, made-up ones and references outside the repository fail."""
    (tmp_path / "docs" / "spec").mkdir(parents=True)
    (tmp_path / "docs" / "spec" / "engineering.md").write_text("x")
    (tmp_path / "docs" / "guide.md").write_text("x")
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "statics.py").write_text("x")
    counts = {"engineering.md": 1, "guide.md": 1, "statics.py": 1}
    good = ("see [the guide](guide.md#units), `docs/spec/engineering.md`, engineering.md §13, `statics.py`, "
            "pkg/statics.py, run `wormti run CASE.toml -o OUT.h5 --plot FIG.png`, https://x.org/a/b.md, "
            "[top](#quick-start), out.toml, stations.csv")
    assert missing(good, tmp_path / "docs", tmp_path, counts) == []
    assert missing("engineering.md §13", tmp_path, tmp_path, counts | {"engineering.md": 2}) == ["engineering.md"]
    # a made-up note outside the repository, assembled so that this file does not itself cite one
    outside_note, outside_spec = "/".join(("..", "shared", "notes", "no-such-note.md")), "/".join(("shared", "spec"))
    bad = ("[x](docs/nothere.md) docs/spec/torque.md cli/nothere.py nothere.md gone.py "
           f"see {outside_note} and {outside_spec}/model.md")
    found = missing(bad, tmp_path / "docs", tmp_path, counts)
    for token in ("docs/nothere.md", "docs/spec/torque.md", "cli/nothere.py", "nothere.md", "gone.py",
                  outside_note, "/".join(("..", "shared")), outside_spec):
        assert token in found, (token, found)


def test_a_path_resolves_from_the_citing_folder_or_a_parent(tmp_path):
    (tmp_path / "wormti" / "engine").mkdir(parents=True)
    (tmp_path / "wormti" / "numerics").mkdir()
    (tmp_path / "wormti" / "numerics" / "statics.py").write_text("x")
    counts = {"statics.py": 1}
    assert missing("numerics/statics.py", tmp_path / "wormti" / "engine", tmp_path, counts) == []
    assert missing("../numerics/statics.py", tmp_path / "wormti" / "engine", tmp_path, counts) == []
    assert missing("engine/statics.py", tmp_path / "wormti" / "engine", tmp_path, counts) == ["engine/statics.py"]
    assert missing('base = "../numerics/statics.py"', tmp_path / "docs", tmp_path, counts) == []
    assert missing('base = "../cases/x.toml"', tmp_path / "docs", tmp_path, counts) == ["../cases/x.toml"]


# ----------------------------------------------------------------------------- the repository


@pytest.mark.parametrize("path", cited_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_reference_in_a_file_resolves(path):
    assert missing(cited_text(path), path.parent) == []


def test_every_reference_in_the_help_resolves():
    bad = {cmd: m for cmd, text in help_texts().items() if (m := missing(text, ROOT))}
    assert bad == {}


def test_the_spec_has_the_sections_the_code_cites():
    """Every `engineering.md §N` / `model.md §N` / `spec §N` in the code and docs is a section heading of the spec
    (§1-10 in model.md, §11-17 in engineering.md)."""
    spec = ROOT / "docs" / "spec"
    heads = {int(m.group(1)) for f in ("model.md", "engineering.md")
             for m in re.finditer(r"^## (\d+)\. ", (spec / f).read_text(), flags=re.M)}
    assert heads == set(range(1, 19))
    cite = re.compile(r"(engineering\.md|model\.md|spec) ?§ ?(\d+)")
    wrong = set()
    for path in cited_files():
        for m in cite.finditer(cited_text(path)):
            n = int(m.group(2))
            where = {"model.md": range(1, 11), "engineering.md": range(11, 19), "spec": range(1, 19)}[m.group(1)]
            if n not in where:
                wrong.add(f"{path.relative_to(ROOT)}: {m.group(0)}")
    assert wrong == set()


# ----------------------------------------------------------------------------- the README


QUICK_START = ("python3 -m venv .venv && .venv/bin/pip install -q . && .venv/bin/wormti run",
               'python3 -m venv .venv && .venv/bin/pip install -q -e ".[test]" && .venv/bin/python -m pytest')


def test_the_readme_is_a_front_door():
    """At most ~260 lines, and its first two code blocks are the two quick-start commands."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 260
    blocks = re.findall(r"```bash\n(.*?)\n```", text, flags=re.S)
    assert tuple(blocks[:2]) == QUICK_START
    assert text.index("## Quick start") < text.index(QUICK_START[0])
    assert text.index(QUICK_START[1]) < text.index("\n## ", text.index("## Quick start") + 1)


def test_the_readme_links_every_manual():
    text = (ROOT / "README.md").read_text()
    for page in ("cases.md", "sweeps.md", "td.md", "reach.md", "placement.md", "verification.md", "performance.md",
                 "gpu.md", "layout.md", "development.md", "results.md", "spec/README.md", "taichi.md"):
        assert f"](docs/{page}" in text, page


# ----------------------------------------------------------------------------- the docs' examples


def doc_texts() -> dict[str, str]:
    pages = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    return {str(p.relative_to(ROOT)): p.read_text() for p in pages}


def toml_blocks() -> list[tuple[str, str]]:
    return [(name, b) for name, text in doc_texts().items() for b in re.findall(r"```toml\n(.*?)```", text, flags=re.S)]


def test_every_toml_block_of_the_docs_is_toml():
    """Every TOML block of README.md and docs/ parses (the ones that are whole files load as cases, sweeps or
    optimisations in tests/test_casefile.py and tests/test_td.py)."""
    import tomllib

    blocks = toml_blocks()
    assert len(blocks) >= 6
    for name, b in blocks:
        try:
            tomllib.loads(b)
        except tomllib.TOMLDecodeError as e:
            pytest.fail(f"{name}: {e}\n{b}")


COMMAND = re.compile(r"(?:^|&&|\|)\s*(?:[A-Z_]+=\S+\s+)*(?:\S*/)?wormti ([a-z]+(?: [a-z]+(?=\s|$))?)(.*)")
"""A command line: `wormti CMD ...` at the start of a line or after `&&` / `|` (env settings and a path before
`wormti` allowed), in a bash or plain code block."""


def option_names(param: click.Parameter) -> list[str]:
    return [*param.opts, *param.secondary_opts] if isinstance(param, click.Option) else []


def command_problems(text: str) -> tuple[list[str], int]:
    """The `wormti` command lines of `text`'s code blocks that name no command, or an option their command does
    not have (checked against click, without running them); and how many command lines there were."""
    from wormti_cli.main import cli

    problems, n = [], 0
    for block in re.findall(r"```(?:bash)?\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            m = COMMAND.search(line)
            if not m:
                continue
            n += 1
            words = m.group(1).split()
            cmd = cli.commands.get(words[0])
            if cmd is None:
                problems.append(f"no command {words[0]!r}: {line}")
                continue
            cmds = [cmd]
            if isinstance(cmd, click.Group):  # its subcommand, or (a group with a default action) any of them
                sub = cmd.commands.get(words[1]) if len(words) > 1 else None
                cmds = [sub] if sub else [cmd, *cmd.commands.values()]
            opts = {o for c in cmds for p in c.params for o in option_names(p)} | {"--help"}
            problems += [f"{opt} is not an option of wormti {' '.join(words)}: {line}"
                         for opt in re.findall(r"(?<![\w-])(--[a-z][\w-]*)", m.group(2).split("#")[0])
                         if opt not in opts]
    return problems, n


def test_the_command_checker_finds_made_up_commands_and_options():
    text = "```bash\nwormti run --json\nwormti run --nope\n.venv/bin/wormti frobnicate x\n```\n" \
           "```\nwormti td calibrate C.toml M.csv --per-hole-kind --made-up\n```\nnothing in wormti imports it"
    problems, n = command_problems(text)
    assert n == 4 and len(problems) == 3
    assert "--nope" in problems[0] and "frobnicate" in problems[1] and "--made-up" in problems[2]


def test_every_wormti_command_of_the_docs_names_a_command_and_its_options():
    """Each `wormti CMD ...` line in a code block of README.md or docs/ (commands and synopses) names a real
    command and only that command's options."""
    total = 0
    for name, text in doc_texts().items():
        problems, n = command_problems(text)
        assert problems == [], name
        total += n
    assert total >= 12


def default_text(value) -> str:
    """A default as the key table of docs/cases.md writes it."""
    if value is None:
        return "—"
    if isinstance(value, bool):
        return f"`{str(value).lower()}`"
    if isinstance(value, str):
        return f'`"{value}"`'
    return f"`{value:g}`" if isinstance(value, float) else f"`{value}`"


def test_the_key_table_of_cases_md_is_the_codes_defaults():
    """docs/cases.md lists every case key once, with the default the case file reader uses."""
    from wormti.model.casefile import HOLE_SCHEMA, SCHEMA, SECTION_SCHEMA

    code = {f"{sec}.{k}": default_text(d) for sec, sch in SCHEMA.items() for k, (_, d) in sch.items()}
    code |= {f"string.sections.{k}": default_text(d) for k, (_, d) in SECTION_SCHEMA.items()}
    code |= {f"well.hole.{k}": default_text(d) for k, (_, d) in HOLE_SCHEMA.items()}
    rows = re.findall(r"^\| `([a-z0-9_.]+)` \| (.+?) \|", (ROOT / "docs" / "cases.md").read_text(), flags=re.M)
    assert len(rows) == len(dict(rows))  # each key once
    assert dict(rows) == code
