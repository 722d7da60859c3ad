"""Taichi initialisation: explicit, once per process (arch, threads, float64). Never at import time."""

from __future__ import annotations

import contextlib
import functools
import io
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..errors import EngineError

ARCHS = ("cpu", "cuda", "vulkan")
"""cuda: NVIDIA GPUs; vulkan: the same GPU kernel through Vulkan (needs float64 shaders; Mesa's lavapipe
runs it on a CPU, which the tests use to check the GPU kernel where no GPU is present)."""


GPU_ARCHS = ("cuda", "vulkan")
"""Arches that run the GPU kernel (one thread block per instance)."""
GPU_MAX_REGISTERS = 128
"""CUDA registers per thread at most (ptxas): 512 threads x 128 fill one block's 65536. The environment
variable WORMTI_GPU_MAX_REGISTERS overrides it, for trying larger blocks (1024 threads need <= 64)."""


CACHE_ENV = "WORMTI_CACHE_DIR"
"""Where compiled kernels are kept between runs (Taichi's offline cache); unset: Taichi's own default
(~/.cache/taichi/ticache, or $TI_OFFLINE_CACHE_FILE_PATH)."""


def cache_dir() -> Path:
    """The folder of Taichi's offline cache that `init` uses (it need not exist yet)."""
    env = os.environ.get(CACHE_ENV) or os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "taichi" / "ticache"


class BackendError(EngineError):
    """The requested arch cannot be used (e.g. cuda without a GPU)."""


@dataclass(frozen=True)
class BackendConfig:
    """What Taichi is initialised with: the arch and, on the CPU, the thread count (resolved: never None)."""

    arch: str = "cpu"
    threads: int | None = None

    @classmethod
    def of(cls, arch: str = "cpu", threads: int | None = None) -> BackendConfig:
        """The effective config: `threads=None` means every core on the CPU and nothing on a GPU, so
        init("cpu", None) after init("cpu", os.cpu_count()) does not re-initialise."""
        if arch not in ARCHS:
            raise BackendError(f"--arch {arch!r}: choose one of {', '.join(ARCHS)}")
        if threads is not None and threads < 1:
            raise BackendError("--threads must be >= 1")
        return cls(arch, (threads or os.cpu_count() or 1) if arch == "cpu" else None)


TAICHI_LOG: list[str] = []
"""What Taichi printed (its banner, "Starting on arch=..."): kept here, not on the console, so stdout stays
clean for --json and an error stays one line; printed to stderr too when WORMTI_DEBUG is set."""


@contextlib.contextmanager
def _quiet_stdout():
    """Taichi prints its banner with plain print: collect it in TAICHI_LOG instead."""
    saved = sys.stdout
    buf = io.StringIO()
    sys.stdout = buf
    try:
        yield
    finally:
        sys.stdout = saved
        text = buf.getvalue()
        TAICHI_LOG.extend(line for line in text.splitlines() if line.strip())
        if text and os.environ.get("WORMTI_DEBUG"):
            sys.stderr.write(text)


@functools.cache
def taichi():
    """Import taichi (its banner kept in TAICHI_LOG, no network version check) and return the module."""
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    os.environ.setdefault("TI_ENABLE_TORCH", "0")
    # Taichi buffers kernel prints for notebooks whenever sys.stdout is not the console's (as under the
    # redirect below) and then wraps every kernel call; the kernels print nothing
    os.environ.setdefault("TI_ENABLE_PYBUF", "0")
    with _quiet_stdout():
        import taichi as ti
    return ti


class Runtime:
    """The process's Taichi runtime: the one owner of `ti.init` and of the engines compiled under it.

    Taichi keeps one runtime per process, so there is one `Runtime` (`RUNTIME`, reached through the module
    functions below); re-initialising drops every compiled engine, so it happens only when the effective
    config changes. `engines` is filled by `wormti.engine.engine.engine_for` (this module imports no kernel).
    """

    def __init__(self) -> None:
        self.config: BackendConfig | None = None
        self.engines: dict[tuple[int, int, int], Any] = {}

    def init(self, arch: str = "cpu", threads: int | None = None) -> BackendConfig:
        cfg = BackendConfig.of(arch, threads)
        if self.config == cfg:
            return cfg
        ti = taichi()
        if self.config is not None:
            ti.reset()
            self.engines.clear()
        self.config = None
        _ti_init(ti, cfg)
        self.config = cfg
        return cfg

    @property
    def arch(self) -> str | None:
        return None if self.config is None else self.config.arch

    def require(self) -> BackendConfig:
        """The current config; RuntimeError before `init` (a bug in the caller, named plainly)."""
        if self.config is None:
            raise RuntimeError("Taichi is not initialised: call wormti.engine.backend.init(arch, threads) first")
        return self.config


RUNTIME = Runtime()


def init(arch: str = "cpu", threads: int | None = None) -> BackendConfig:
    """Initialise Taichi for (arch, threads); a no-op when that is already the effective config."""
    return RUNTIME.init(arch, threads)


def _ti_init(ti, cfg: BackendConfig) -> None:
    arch = cfg.arch
    kwargs = dict(default_fp=ti.f64, default_ip=ti.i32, fast_math=False, log_level=ti.WARN,
                  offline_cache=True)
    if os.environ.get(CACHE_ENV):
        kwargs.update(offline_cache_file_path=str(cache_dir()))
    if arch == "cpu":
        # one task per instance: Taichi otherwise hands a thread blocks of >= 512 loop iterations, so a
        # batch of fewer than 512 x threads instances would run on one thread
        # Taichi's control-flow-graph pass costs half the cold compile of the instance-parallel kernel and
        # gains nothing at run time there (docs/performance.md, the cold start), so it is off on the CPU
        kwargs.update(cpu_max_num_threads=cfg.threads, make_cpu_multithreading_loop=False,
                      cpu_block_dim_adaptive=False, cfg_optimization=False)
        target = ti.cpu
    else:
        target = ti.cuda if arch == "cuda" else ti.vulkan
        # quiet while probing: a missing driver is reported below in one line, not as Taichi's log lines
        kwargs.update(enable_fallback=False, log_level=ti.ERROR)
        if arch == "cuda":
            # the GPU kernel runs up to MAX_BLOCK_THREADS = 512 threads per block: capping registers at
            # 65536 / 512 = 128 per thread makes such a block always launchable (spilling, not failing)
            kwargs.update(gpu_max_reg=int(os.environ.get("WORMTI_GPU_MAX_REGISTERS", GPU_MAX_REGISTERS)))
    try:
        with _quiet_stdout():
            ti.init(arch=target, **kwargs)
            if arch == "vulkan":
                _check_float64(ti)
            ti.set_logging_level(ti.WARN)
    except Exception as exc:  # Taichi raises RuntimeError and others when CUDA is missing
        why = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        if "is not supported" in why:  # Taichi's words when the driver (libcuda / a Vulkan loader) is absent
            why = f"no {'CUDA driver and GPU' if arch == 'cuda' else 'Vulkan device'} found"
        raise BackendError(f"--arch {arch} is not available here ({why}); use --arch cpu") from None


def _check_float64(ti) -> None:
    """Compile and run a float64 kernel: Vulkan devices without float64 shaders fail here, not mid-run."""
    x = ti.field(ti.f64, shape=1)

    @ti.kernel
    def probe():
        x[0] = ti.sqrt(x[0] + 2.0)

    probe()
    if abs(x[0] - 2.0 ** 0.5) > 1e-15:
        raise RuntimeError("float64 arithmetic is not exact on this device")


def device_name() -> str:
    """What the current arch runs on, in words (best effort: a GPU's model, a CPU's model name)."""
    return _device_name(current_arch() or "cpu")


@functools.cache
def _device_name(arch: str) -> str:
    import subprocess

    try:
        if arch == "cuda":
            r = subprocess.run(["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"], capture_output=True,
                               text=True, timeout=20)
            return r.stdout.strip().splitlines()[0]
        if arch == "vulkan":
            r = subprocess.run(["vulkaninfo", "--summary"], capture_output=True, text=True, timeout=20)
            names = [ln.split("=", 1)[1].strip() for ln in r.stdout.splitlines() if "deviceName" in ln]
            return names[0]
        with open("/proc/cpuinfo") as fh:
            return next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, IndexError, StopIteration, subprocess.SubprocessError):
        return f"{arch} (model unknown)"


def current_arch() -> str | None:
    """The arch Taichi was initialised with (None before `init`)."""
    return RUNTIME.arch


def threads_in_use() -> int:
    """CPU threads of the current runtime (0 before `init` or on a GPU arch)."""
    return (RUNTIME.config.threads or 0) if RUNTIME.config is not None else 0
