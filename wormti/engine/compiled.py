"""Which engine variants this machine has compiled: the notice before a cold compile and its time estimate.

Taichi's offline cache keeps compiled kernels on disk but cannot say beforehand whether a launch will hit it. A
small JSON file beside it (`variants.json` in `backend.cache_dir()`) records each variant the engine compiled:
its key (the engine's source, Taichi's version, the arch and CPU, the template values) and the seconds it took.
A launch whose variant is not there announces the compile (`logging`, logger "wormti.engine"; the CLI prints it
on stderr) with an estimate from the recorded ones. The file is advisory: lost, stale or unreadable, it only
changes whether the notice is shown.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import platform
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from . import backend

LOG = logging.getLogger("wormti.engine")
REGISTRY = "variants.json"
SECONDS_PER_BODY = 3.0
"""Cold compile per node-run body, its step around it included, on the 2-core CI machine: the default run's
two-body variant took 3.4-6.5 s there (quiet to loaded). The estimate before this machine has compiled anything."""


@functools.cache
def engine_digest() -> str:
    """A digest of the engine's kernel sources: a change to any of them is a new variant for the registry (this
    file, the registry's own code, is left out)."""
    h = hashlib.sha256()
    for p in sorted(Path(__file__).parent.glob("*.py")):
        if p.name != Path(__file__).name:
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


def variant_key(kernel: str, templates: tuple) -> str:
    cfg = backend.RUNTIME.require()
    return "|".join([engine_digest(), _taichi_version(), cfg.arch, platform.machine(), backend.device_name(), kernel,
                     repr(templates)])


def _path(folder: Path | None = None) -> Path:
    return (backend.cache_dir() if folder is None else folder) / REGISTRY


def _read(folder: Path | None = None) -> dict:
    try:
        return json.loads(_path(folder).read_text())
    except (OSError, ValueError):
        return {}


def _write(entries: dict) -> None:
    """Atomic replace, so a second process never reads half a file (a lost entry only repeats a notice)."""
    path = _path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".variants.")
        with os.fdopen(fd, "w") as fh:
            json.dump(entries, fh)
        os.replace(tmp, path)
    except OSError:
        pass


def estimate_s(bodies: int, entries: dict | None = None) -> float:
    """Seconds a cold compile of a variant with `bodies` node-run bodies should take here: the mean per body of
    this machine's recorded compiles, else SECONDS_PER_BODY."""
    entries = _read() if entries is None else entries
    per = [e["seconds"] / max(e["bodies"], 1) for e in entries.values() if e.get("seconds")]
    return max(bodies, 1) * (sum(per) / len(per) if per else SECONDS_PER_BODY)


@contextmanager
def compiling(kernel: str, templates: tuple, bodies: int, what: str):
    """Around the first launch of a variant in this process: if this machine never compiled it, announce the
    compile with its estimate, then record how long it took."""
    key = variant_key(kernel, templates)
    entries = _read()
    new = key not in entries
    if new:
        LOG.info("compiling the engine for %s (first run only, about %.0f s)", what, estimate_s(bodies, entries))
    t0 = time.perf_counter()
    yield
    if new:
        entries = _read()
        entries[key] = {"seconds": round(time.perf_counter() - t0, 2), "bodies": bodies}
        _write(entries)


def compiled_variants(folder: Path | None = None) -> list[str]:
    """Keys of the variants recorded in the cache `folder` (None: this process's, `backend.cache_dir()`)."""
    return sorted(_read(folder))


def _taichi_version() -> str:
    v = backend.taichi().__version__
    return ".".join(map(str, v)) if isinstance(v, tuple) else str(v)


@dataclass(frozen=True)
class EngineInfo:
    """Where the compiled engine lives and what this machine has compiled (`wormti info --engine`)."""

    cache_dir: str
    cache_env: str
    cache_bytes: int
    taichi_version: str
    variants: tuple[dict, ...]
    """Per recorded variant: kernel, arch, device, templates, seconds, current (compiled from today's sources)."""

    def to_json(self) -> dict:
        return {"cache_dir": self.cache_dir, "cache_env": self.cache_env, "cache_bytes": self.cache_bytes,
                "taichi_version": self.taichi_version, "variants": list(self.variants)}

    def lines(self) -> list[tuple[str, str]]:
        """(label, text) lines: the cache, how to move it, Taichi's version, one line per compiled variant."""
        now = [v for v in self.variants if v["current"]]
        out = [("cache", f"{self.cache_dir}  ({self.cache_bytes / 2**20:.1f} MiB)"),
               ("set by", f"{self.cache_env}=DIR (a cold start compiles into an empty one)"),
               ("taichi", self.taichi_version),
               ("compiled", f"{len(now)} variant(s) of today's engine, {len(self.variants) - len(now)} older")]
        return out + [("variant", f"{v['kernel']} {v['templates']} on {v['arch']} ({v['device']}): "
                                  f"{v['seconds']:.1f} s") for v in now]


def engine_info() -> EngineInfo:
    """The offline cache's folder and size, Taichi's version and the variants recorded in the cache's registry."""
    folder = backend.cache_dir()
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file()) if folder.is_dir() else 0
    variants = []
    for key, entry in sorted(_read().items()):
        parts = key.split("|")
        if len(parts) != 7:
            continue  # a registry entry from another layout of the key: not this engine's
        digest, _version, arch, _machine, device, kernel, templates = parts
        variants.append({"kernel": kernel, "arch": arch, "device": device, "templates": templates,
                         "seconds": float(entry.get("seconds", 0.0)), "current": digest == engine_digest()})
    return EngineInfo(str(folder), backend.CACHE_ENV, size, _taichi_version(), tuple(variants))
