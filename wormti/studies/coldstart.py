"""The cold start: a command's wall time with an empty kernel cache, and right after it with the cache it left.

`wormti bench --cold` times `wormti run` (the default case, `--rotation`: its top drive) this way, each cold run
in a fresh cache folder (`WORMTI_CACHE_DIR`), so the figure is what a new machine or a new CI runner sees. Runs
alternate cold and warm, so a shared machine's drift falls on both.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ..engine.backend import CACHE_ENV
from ..engine.compiled import compiled_variants
from ..errors import InputError

COLD_TIMEOUT_S = 1800.0
"""A cold run taking longer than this is reported as failed (the command hangs or the machine is overloaded)."""


def _timed(command: Sequence[str], cache: Path) -> float:
    """Wall seconds of `command` run in the folder above `cache` (where its outputs go) with that kernel cache."""
    env = {**os.environ, CACHE_ENV: str(cache)}
    t0 = time.perf_counter()
    r = subprocess.run(list(command), env=env, cwd=cache.parent, capture_output=True, text=True,
                       timeout=COLD_TIMEOUT_S)
    seconds = time.perf_counter() - t0
    if r.returncode != 0:
        tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{' '.join(command)} failed (exit {r.returncode}): {tail[0]}")
    return seconds


def cold_command(python: str, arch: str = "cpu", threads: int | None = None, rotation: str = "fixed") -> list[str]:
    """The timed command: `wormti run --json --no-plot` of the default case on `arch`, its top drive `rotation`
    (`wormti bench --cold --rotation rocking`: the turning kernel's first compile)."""
    command = [python, "-m", "wormti_cli.main", "run", "--json", "--no-plot", "--arch", arch]
    if threads:
        command += ["--threads", str(threads)]
    if rotation != "fixed":
        command += ["--set", f'rotation.top="{rotation}"']
    return command


def cold_start(command: Sequence[str], repeats: int = 1,
               progress: Callable[[int, int], None] | None = None) -> dict:
    """Time `command` `repeats` times with an empty kernel cache and each time right after with the warm one ->
    {"cold_s": [...], "warm_s": [...], "cold_median_s", "warm_median_s", "ratio", "variants_compiled", "command"}.
    `variants_compiled`: the engine variants the first cold run compiled (from the cache's registry). Each pair
    runs in a fresh temporary folder (its outputs and its cache), removed after."""
    if repeats < 1:
        raise InputError("--repeats must be >= 1")
    cold, warm, variants = [], [], None
    for i in range(repeats):
        with tempfile.TemporaryDirectory(prefix="wormti-cold-") as tmp:
            cache = Path(tmp) / "cache"
            cold.append(_timed(command, cache))
            if variants is None:
                variants = len(compiled_variants(cache))
            warm.append(_timed(command, cache))
        if progress is not None:
            progress(i + 1, repeats)
    cm, wm = statistics.median(cold), statistics.median(warm)
    return {"command": " ".join(command), "cold_s": cold, "warm_s": warm, "cold_median_s": cm, "warm_median_s": wm,
            "ratio": cm / wm, "variants_compiled": variants}


def cold_lines(r: dict) -> list[tuple[str, str]]:
    """The (label, text) lines of `wormti bench --cold` for `cold_start`'s result `r`."""
    n = len(r["cold_s"])
    each = "" if n == 1 else f" (median of {n})"
    return [("command", r["command"]),
            ("cold", f"{r['cold_median_s']:.1f} s{each}, an empty kernel cache: compiles "
                     f"{r['variants_compiled']} engine variant(s)"),
            ("warm", f"{r['warm_median_s']:.1f} s{each}, right after, with the cache the cold run left"),
            ("ratio", f"{r['ratio']:.1f}x")]
