"""The package's architecture: layers import only downwards, heavy libraries stay in their room, the paper is a
layer on top, the Taichi runtime re-initialises only on a real change, and the study files ship with the package."""

from __future__ import annotations

import ast
import functools
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

LAYERS = [
    ("wormti.errors", "wormti.units", "wormti._version"),
    ("wormti.model",),
    ("wormti.numerics",),
    ("wormti.engine",),
    ("wormti.io",),
    ("wormti.simulate",),
    ("wormti.studies", "wormti.placement", "wormti.limits"),
    ("wormti.analysis",),
    ("wormti.viz",),
    ("wormti",),                 # the package root: the public names
    ("wormti_paper",),
    ("wormti_cli",),
]
"""Bottom to top. A module may import its own layer and those below (siblings in one layer: each other)."""

ROOMS = {"taichi": ("wormti.engine",), "h5py": ("wormti.io",), "matplotlib": ("wormti.viz",),
         "dask": ("wormti.studies.dask",), "distributed": ("wormti.studies.dask",), "click": ("wormti_cli",)}
"""Heavy libraries and the only places that may import them."""


@functools.cache
def _modules() -> dict[str, Path]:
    out = {}
    for pkg, folder in (("wormti", "wormti"), ("wormti_paper", "wormti_paper"), ("wormti_cli", "cli")):
        for p in (ROOT / folder).rglob("*.py"):
            parts = [pkg, *p.relative_to(ROOT / folder).with_suffix("").parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _layer(mod: str) -> int:
    best = None
    for i, prefixes in enumerate(LAYERS):
        for pre in prefixes:
            if (mod == pre or mod.startswith(pre + ".")) and (best is None or len(pre) > len(best[1])):
                best = (i, pre)
    assert best is not None, mod
    return best[0]


def _imports(mod: str, path: Path):
    """Every module `mod` imports, at the top or inside functions, resolved to absolute names (for
    `from PKG import a`: PKG.a where that is a module, else PKG)."""
    mods = _modules()
    is_pkg = path.name == "__init__.py"
    package = mod if is_pkg else mod.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            for a in node.names:
                sub = f"{target}.{a.name}"
                yield (sub if sub in mods else target), node.lineno


def test_layers_import_only_downwards():
    mods = _modules()
    bad = []
    for mod, path in mods.items():
        for target, line in _imports(mod, path):
            if not target.startswith(("wormti", "wormti_paper", "wormti_cli")):
                continue
            # `from ..engine import backend` names a module; `from .case import Case` a name: use the module
            while target not in mods and "." in target:
                target = target.rpartition(".")[0]
            if target not in mods or target == mod:
                continue
            if _layer(target) > _layer(mod) and not (target == "wormti" and mod.startswith("wormti.")):
                bad.append(f"{path.relative_to(ROOT)}:{line} {mod} imports {target}")
            if target == "wormti" and mod.startswith("wormti."):
                bad.append(f"{path.relative_to(ROOT)}:{line} {mod} imports the package root (a cycle)")
    assert not bad, "imports against the layers:\n" + "\n".join(bad)


def test_heavy_libraries_stay_in_their_room():
    bad = []
    for mod, path in _modules().items():
        for target, line in _imports(mod, path):
            top = target.split(".")[0]
            if top in ROOMS and not any(mod == r or mod.startswith(r + ".") for r in ROOMS[top]):
                bad.append(f"{path.relative_to(ROOT)}:{line} {mod} imports {top} (allowed in {ROOMS[top]})")
    assert not bad, "\n".join(bad)


def test_the_layer_check_catches_an_upward_import(tmp_path, monkeypatch):
    """The contract can fail: a model module importing the engine is reported."""
    fake = tmp_path / "fake.py"
    fake.write_text("from ..engine import backend\n")
    found = [t for t, _ in _imports("wormti.model.fake", fake)]
    assert "wormti.engine.backend" in found and _layer("wormti.engine.backend") > _layer("wormti.model.fake")


def test_a_plain_simulation_imports_nothing_of_the_paper_or_the_plots():
    code = ("import sys, wormti\n"
            "case, _ = wormti.load_case(None, ['numerics.duration_s=0.2', 'numerics.settle_s=0.0', "
            "'tools.start_s=0.05', 'well.td_m=200', 'tools.shaker_positions_m=[100.0]', "
            "'tools.arrangement=\"single\"'])\n"
            "r = wormti.simulate(case, engine='reference')\n"
            "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('wormti_paper', 'wormti_cli', 'matplotlib', "
            "'click', 'dask', 'distributed') or m.startswith('wormti.viz'))\n"
            "print(repr(bad))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"


def test_runtime_reinitialises_only_on_a_real_change():
    """init("cpu", 2) then init("cpu", None) on a 2-core machine is the same runtime: compiled engines stay."""
    from wormti.engine import backend
    from wormti.engine.engine import engine_for

    rt = backend.RUNTIME
    cfg = backend.init("cpu", 2)
    eng = engine_for(4, 16, 1)
    assert backend.init("cpu", 2) is not None and rt.config == cfg
    if (os.cpu_count() or 1) == 2:
        backend.init("cpu", None)
    assert engine_for(4, 16, 1) is eng and rt.config == cfg
    assert backend.BackendConfig.of("cpu", None).threads == (os.cpu_count() or 1)
    assert backend.BackendConfig.of("vulkan", 3).threads is None  # threads mean nothing on a GPU arch


def test_memory_estimate_covers_the_engines_own_fields():
    """The plan's memory estimate derives from the engine's layout: at least the fields an engine allocates."""
    from wormti.engine.engine import engine_for
    from wormti.engine.layout import LANES, N_SLOTS, batch_bytes, engine_capacity

    B, N, S = 6, 41, 2
    eng = engine_for(B, N, S)
    assert (eng.cap_b, eng.cap_n, eng.cap_s) == engine_capacity(B, N, S) or eng.fits(B, N, S)
    node_fields = 8 * N_SLOTS * eng.nd.shape[0] * LANES * eng.nd.shape[1]
    assert batch_bytes(B, N, 100, S) >= node_fields


def test_study_files_ship_with_the_package(tmp_path):
    """A non-editable install has the paper's studies and cases: build the wheel, unpack it elsewhere, and load
    every study from there with the working directory outside the source tree."""
    wheel_dir = tmp_path / "wheel"
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                        str(wheel_dir), str(ROOT)], capture_output=True, text=True, timeout=300)
    if r.returncode != 0 and ("No matching distribution" in r.stderr or "Could not find a version" in r.stderr):
        pytest.skip(f"no build backend from the package index here: {r.stderr.strip().splitlines()[-1]}")
    assert r.returncode == 0, r.stderr
    site = tmp_path / "site"
    with zipfile.ZipFile(next(wheel_dir.glob("wormti-*.whl"))) as z:
        z.extractall(site)
    code = ("import wormti_paper.studies as s\n"
            f"assert str(s.data_dir()).startswith({str(site)!r}), s.data_dir()\n"
            "for name in s.STUDIES:\n"
            "    s.load_study(s.data_dir() / f'{name}.toml', [], quick=True)\n"
            "print(len(s.STUDIES))\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, env=env,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "7"


def test_no_import_cycles():
    """No two modules import each other, directly or through others (lazy imports inside functions included)."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for mod, path in mods.items():
        for target, _ in _imports(mod, path):
            while target not in mods and "." in target:
                target = target.rpartition(".")[0]
            # a package's __init__ re-exporting its own modules is not a cycle of theirs
            if target in mods and target != mod and not mod.startswith(target + "."):
                graph[mod].add(target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, cycles


def test_pyproject_lists_every_package():
    """pyproject.toml lists the packages (the CLI's folder cli/ is mapped to wormti_cli): none may be missing."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {m for m, p in _modules().items() if p.name == "__init__.py" or p.parent.name == "viz"}
    found = {m if (_modules()[m].name == "__init__.py") else m.rpartition(".")[0] for m in found}
    assert found == listed


def _imported_modules(source: str) -> set[str]:
    out = set()
    for n in ast.walk(ast.parse(source)):
        if isinstance(n, ast.Import):
            out |= {a.name.split(".")[0] for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
            out.add(n.module.split(".")[0])
    return out


def test_no_test_imports_another_test_module():
    """Shared test code lives in tests/conftest.py (fixtures) and the plain modules tests/helpers.py and
    tests/engine_cases.py; a test file importing another would run that file's tests' imports and fixtures twice."""
    tests = sorted((ROOT / "tests").glob("test_*.py"))
    names = {p.stem for p in tests}
    bad = {p.name: sorted(_imported_modules(p.read_text()) & names) for p in tests}
    assert {k: v for k, v in bad.items() if v} == {}
    assert _imported_modules("from test_cli import x\nimport os\n") & {"test_cli"}  # the check sees an import
